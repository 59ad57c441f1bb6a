//! Run-time sized models: the fixed-size models seen through `ArmModel`, and side by side.

use canjoint_dynamics::{
    ArmModel, ArmSource, ArmSourceError, BlockDiagonal, Planar2, Planar2Error, RigidBodyModel,
    SingleJoint,
};
use nalgebra::{DVector, Vector1, Vector2};

fn joint() -> SingleJoint {
    SingleJoint {
        link_inertia_kg_m2: 0.05,
        rotor_inertia_kg_m2: 0.25,
        link_mass_kg: 1.0,
        link_com_m: 0.15,
        payload_kg: 1.0,
        payload_arm_m: 0.3,
        gravity_m_s2: 9.81,
    }
}

#[test]
fn side_by_side_models_do_not_couple() {
    let arm = BlockDiagonal::new(vec![Box::new(joint()), Box::new(Planar2::default())]);
    assert_eq!(arm.dof(), 3);
    let q = DVector::from_vec(vec![0.4, 0.3, -0.8]);
    let qd = DVector::from_vec(vec![1.0, -2.0, 1.5]);
    let t = arm.terms(&q, &qd);
    let (q2, qd2) = (Vector2::new(0.3, -0.8), Vector2::new(-2.0, 1.5));
    let p = Planar2::default();
    let m2 = RigidBodyModel::<2>::total_inertia(&p, &q2);
    let single = RigidBodyModel::<1>::total_inertia(&joint(), &Vector1::new(0.4))[(0, 0)];
    assert!((t.total_inertia[(0, 0)] - single).abs() < 1e-12);
    assert_eq!(t.total_inertia[(0, 1)], 0.0);
    assert_eq!(t.total_inertia[(2, 0)], 0.0);
    assert!((t.total_inertia[(1, 2)] - m2[(0, 1)]).abs() < 1e-12);
    let ct = RigidBodyModel::<2>::coriolis_transpose_qd_nm(&p, &q2, &qd2);
    assert!((t.coriolis_transpose_qd_nm[2] - ct[1]).abs() < 1e-12);
    let c_qd = RigidBodyModel::<2>::coriolis_matrix(&p, &q2, &qd2) * qd2;
    assert!((t.coriolis_qd_nm[1] - c_qd[0]).abs() < 1e-12);
    let g = RigidBodyModel::<1>::gravity_nm(&joint(), &Vector1::new(0.4))[0];
    assert!((t.gravity_nm[0] - g).abs() < 1e-12);
    assert_eq!(arm.rotor_inertia().as_slice(), &[0.25, 0.25, 0.25]);
}

#[test]
fn a_planar_arm_out_of_range_is_refused_naming_the_field_and_value() {
    let arm = Planar2::default();
    let refused = |changed: Planar2| changed.check().unwrap_err();
    for (changed, key) in [
        (Planar2 { m1_kg: -1.0, ..arm }, "m1_kg"),
        (
            Planar2 {
                m2_kg: f64::NAN,
                ..arm
            },
            "m2_kg",
        ),
        (Planar2 { l1_m: -0.4, ..arm }, "l1_m"),
        (
            Planar2 {
                lc2_m: f64::INFINITY,
                ..arm
            },
            "lc2_m",
        ),
        (
            Planar2 {
                i2_kg_m2: -0.01,
                ..arm
            },
            "i2_kg_m2",
        ),
        (
            Planar2 {
                rotor_inertia_kg_m2: [0.25, -0.25],
                ..arm
            },
            "rotor_inertia_kg_m2[1]",
        ),
        (
            Planar2 {
                gravity_m_s2: -9.81,
                ..arm
            },
            "gravity_m_s2",
        ),
    ] {
        assert_eq!(refused(changed).key, key);
    }
    assert_eq!(
        refused(Planar2 { m1_kg: -1.0, ..arm }),
        Planar2Error {
            key: "m1_kg",
            value: -1.0,
            reason: "must be a finite number ≥ 0"
        }
    );
    // Finite values whose inertia overflows, and an arm with no inertia at all.
    let e = refused(Planar2 {
        m2_kg: 1e300,
        ..arm
    })
    .to_string();
    assert!(e.contains("positive definite"), "{e}");
    let massless = Planar2 {
        m1_kg: 0.0,
        m2_kg: 0.0,
        i1_kg_m2: 0.0,
        i2_kg_m2: 0.0,
        rotor_inertia_kg_m2: [0.0; 2],
        ..arm
    };
    assert!(refused(massless).to_string().contains("positive definite"));
    // A centre of mass behind its joint (a counterweight) is an arm.
    assert!(Planar2 { lc1_m: -0.1, ..arm }.check().is_ok());
}

#[test]
fn an_arm_source_checks_its_planar_arm_and_payload() {
    let source = |planar2: Planar2, payload_kg: f64| ArmSource {
        urdf: None,
        planar2: Some(planar2),
        gravity_m_s2: [0.0, 0.0, -9.81],
        payload_kg,
        payload_at_m: [0.0; 3],
        joints: vec!["shoulder".into(), "elbow".into()],
        rotor_inertia_kg_m2: vec![0.25, 0.25],
    };
    let arm = Planar2::default();
    assert_eq!(source(arm, 1.0).build().unwrap().dof(), 2);
    let e = source(Planar2 { m1_kg: -2.0, ..arm }, 0.0)
        .build()
        .err()
        .unwrap();
    assert!(matches!(e, ArmSourceError::Planar(_)), "{e:?}");
    assert_eq!(
        e.to_string(),
        "planar2.m1_kg = -2: must be a finite number ≥ 0"
    );
    let e = source(arm, -1.0).build().err().unwrap();
    assert!(matches!(e, ArmSourceError::Payload { .. }), "{e:?}");
    assert_eq!(
        e.to_string(),
        "payload_kg = -1: must be a finite number ≥ 0"
    );
    let mut negative_rotor = source(arm, 0.0);
    negative_rotor.rotor_inertia_kg_m2[0] = -0.25;
    let e = negative_rotor.build().err().unwrap();
    assert!(matches!(e, ArmSourceError::PlanarWithJoints(_)), "{e:?}");
    assert!(
        e.to_string().contains("rotor_inertia_kg_m2[0] = -0.25"),
        "{e}"
    );
}
