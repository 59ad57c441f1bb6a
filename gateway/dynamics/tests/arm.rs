//! Run-time sized models: the fixed-size models seen through `ArmModel`, and side by side.

use canjoint_dynamics::{ArmModel, BlockDiagonal, Planar2, RigidBodyModel, SingleJoint};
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
