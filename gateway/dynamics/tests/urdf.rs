//! The URDF arm's recursive algorithms against the closed-form planar arm (two independent
//! implementations), against the generic identities, and the example arm by hand.

use canjoint_dynamics::{ArmModel, Planar2, RigidBodyModel, UrdfArm, UrdfError};
use nalgebra::{DMatrix, DVector, Vector2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const ARM3: &str = include_str!("../../arms/arm3.urdf");
const ARM3_JOINTS: [&str; 3] = ["base_yaw", "shoulder", "elbow"];
const G0: f64 = 9.81;

/// `Planar2` as URDF: both axes along z, the links along x, gravity along −y (the arm turns in
/// the vertical x-y plane, angles from the horizontal, as in the closed form).
fn planar2_urdf(p: &Planar2) -> String {
    format!(
        r#"<robot name="planar2">
  <link name="base"/>
  <link name="link1"><inertial><origin xyz="{lc1} 0 0"/><mass value="{m1}"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="{i1}"/></inertial></link>
  <link name="link2"><inertial><origin xyz="{lc2} 0 0"/><mass value="{m2}"/>
    <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="{i2}"/></inertial></link>
  <joint name="shoulder" type="continuous"><parent link="base"/><child link="link1"/>
    <axis xyz="0 0 1"/></joint>
  <joint name="elbow" type="continuous"><origin xyz="{l1} 0 0"/><parent link="link1"/>
    <child link="link2"/><axis xyz="0 0 1"/></joint>
</robot>"#,
        lc1 = p.lc1_m,
        m1 = p.m1_kg,
        i1 = p.i1_kg_m2,
        lc2 = p.lc2_m,
        m2 = p.m2_kg,
        i2 = p.i2_kg_m2,
        l1 = p.l1_m,
    )
}

fn planar2_pair() -> (Planar2, UrdfArm) {
    let closed = Planar2::default();
    let urdf = UrdfArm::from_urdf_str(
        &planar2_urdf(&closed),
        &["shoulder", "elbow"],
        &closed.rotor_inertia_kg_m2,
        [0.0, -closed.gravity_m_s2, 0.0],
    )
    .unwrap();
    (closed, urdf)
}

fn arm3() -> UrdfArm {
    UrdfArm::from_urdf_str(ARM3, &ARM3_JOINTS, &[0.25, 0.25, 0.1], [0.0, 0.0, -G0]).unwrap()
}

fn random_states(seed: u64, n: usize, count: usize) -> Vec<(DVector<f64>, DVector<f64>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            (
                DVector::from_fn(n, |_, _| rng.random_range(-3.2..3.2)),
                DVector::from_fn(n, |_, _| rng.random_range(-5.0..5.0)),
            )
        })
        .collect()
}

#[test]
fn urdf_planar_arm_matches_the_closed_form_to_1e_9() {
    let (closed, urdf) = planar2_pair();
    let mut worst = 0.0f64;
    for (q, qd) in random_states(11, 2, 500) {
        let (qs, qds) = (Vector2::new(q[0], q[1]), Vector2::new(qd[0], qd[1]));
        let m = RigidBodyModel::<2>::mass_matrix(&closed, &qs);
        let c_qd = RigidBodyModel::<2>::coriolis_matrix(&closed, &qs, &qds) * qds;
        let ct_qd = RigidBodyModel::<2>::coriolis_transpose_qd_nm(&closed, &qs, &qds);
        let g = RigidBodyModel::<2>::gravity_nm(&closed, &qs);
        let terms = urdf.terms(&q, &qd);
        let total = RigidBodyModel::<2>::total_inertia(&closed, &qs);
        for i in 0..2 {
            for j in 0..2 {
                worst = worst.max((urdf.mass_matrix(&q)[(i, j)] - m[(i, j)]).abs());
                worst = worst.max((terms.total_inertia[(i, j)] - total[(i, j)]).abs());
            }
            for (a, b) in [
                (urdf.coriolis_qd_nm(&q, &qd)[i], c_qd[i]),
                (terms.coriolis_qd_nm[i], c_qd[i]),
                (urdf.coriolis_transpose_qd_nm(&q, &qd)[i], ct_qd[i]),
                (terms.coriolis_transpose_qd_nm[i], ct_qd[i]),
                (urdf.gravity_nm(&q)[i], g[i]),
                (terms.gravity_nm[i], g[i]),
            ] {
                worst = worst.max((a - b).abs());
            }
        }
    }
    assert!(worst < 1e-9, "largest difference {worst:e}");
}

#[test]
fn listing_the_joints_in_another_order_permutes_every_term() {
    let (closed, _) = planar2_pair();
    let swapped = UrdfArm::from_urdf_str(
        &planar2_urdf(&closed),
        &["elbow", "shoulder"],
        &[0.25, 0.25],
        [0.0, -G0, 0.0],
    )
    .unwrap();
    let q = DVector::from_vec(vec![0.7, -0.3]); // elbow, shoulder
    let qd = DVector::from_vec(vec![1.5, 2.0]);
    let (qs, qds) = (Vector2::new(-0.3, 0.7), Vector2::new(2.0, 1.5));
    let m = RigidBodyModel::<2>::mass_matrix(&closed, &qs);
    let mu = swapped.mass_matrix(&q);
    assert!((mu[(0, 0)] - m[(1, 1)]).abs() < 1e-12);
    assert!((mu[(0, 1)] - m[(1, 0)]).abs() < 1e-12);
    assert!((mu[(1, 1)] - m[(0, 0)]).abs() < 1e-12);
    let g = RigidBodyModel::<2>::gravity_nm(&closed, &qs);
    assert!((swapped.gravity_nm(&q)[0] - g[1]).abs() < 1e-12);
    let ct = RigidBodyModel::<2>::coriolis_transpose_qd_nm(&closed, &qs, &qds);
    assert!((swapped.coriolis_transpose_qd_nm(&q, &qd)[0] - ct[1]).abs() < 1e-12);
    assert_eq!(swapped.joint_names(), ["elbow", "shoulder"]);
}

/// `f` differentiated at `q` along `direction`, by central differences.
fn directional<T>(f: impl Fn(&DVector<f64>) -> T, q: &DVector<f64>, dir: &DVector<f64>) -> T
where
    T: std::ops::Sub<Output = T> + std::ops::Div<f64, Output = T>,
{
    let h = 1e-6;
    (f(&(q + dir * h)) - f(&(q - dir * h))) / (2.0 * h)
}

#[test]
fn example_arm_obeys_the_rigid_body_identities() {
    let arm = arm3();
    for (q, qd) in random_states(5, 3, 100) {
        let m = arm.mass_matrix(&q);
        assert!((&m - m.transpose()).amax() < 1e-12);
        assert!(
            m.clone().cholesky().is_some(),
            "M not positive definite at {q}"
        );
        // Ṁ·q̇ = (C + Cᵀ)·q̇, with Ṁ from CRBA along q̇ and C·q̇ from RNEA.
        let m_dot: DMatrix<f64> = directional(|q| arm.mass_matrix(q), &q, &qd);
        let sum = arm.coriolis_qd_nm(&q, &qd) + arm.coriolis_transpose_qd_nm(&q, &qd);
        assert!((m_dot * &qd - &sum).amax() < 1e-5, "Ṁq̇ vs (C+Cᵀ)q̇ at {q}");
        // Cᵀ·q̇ = ½·∂(q̇ᵀMq̇)/∂q.
        let ct = arm.coriolis_transpose_qd_nm(&q, &qd);
        for i in 0..3 {
            let e = DVector::from_fn(3, |k, _| f64::from(u8::from(k == i)));
            let dt = directional(
                |q| 0.5 * (qd.transpose() * arm.mass_matrix(q) * &qd)[0],
                &q,
                &e,
            );
            assert!(
                (dt - ct[i]).abs() < 1e-5,
                "joint {i}: ∂T/∂q {dt} vs Cᵀq̇ {}",
                ct[i]
            );
        }
        // g(q) is the gradient of a potential: its Jacobian is symmetric.
        let jac = DMatrix::from_fn(3, 3, |i, j| {
            let e = DVector::from_fn(3, |k, _| f64::from(u8::from(k == j)));
            directional(|q| arm.gravity_nm(q)[i], &q, &e)
        });
        assert!((&jac - jac.transpose()).amax() < 1e-5);
    }
}

#[test]
fn example_arm_gravity_and_inertia_by_hand() {
    let arm = arm3();
    let q = DVector::zeros(3);
    let g = arm.gravity_nm(&q);
    // Level: the shoulder carries the upper arm, forearm and tool; the elbow the last two.
    let shoulder = G0 * (1.2 * 0.15 + 0.8 * (0.3 + 0.12) + 0.2 * (0.3 + 0.25 + 0.02));
    let elbow = G0 * (0.8 * 0.12 + 0.2 * (0.25 + 0.02));
    assert!(
        g[0].abs() < 1e-12,
        "the turret's axis is vertical: {}",
        g[0]
    );
    assert!((g[1] - shoulder).abs() < 1e-12, "{} vs {shoulder}", g[1]);
    assert!((g[2] - elbow).abs() < 1e-12, "{} vs {elbow}", g[2]);
    // Pointing straight up (shoulder at π/2), gravity acts along every axis: no torque.
    let up = DVector::from_vec(vec![0.3, std::f64::consts::FRAC_PI_2, 0.0]);
    assert!(arm.gravity_nm(&up).amax() < 1e-12);
    // The elbow's own inertia: forearm about its axis plus the tool, point-like here.
    let m22 = 0.005 + 0.8 * 0.12f64.powi(2) + 0.0001 + 0.2 * 0.27f64.powi(2);
    assert!((arm.mass_matrix(&q)[(2, 2)] - m22).abs() < 1e-12);
    assert!((arm.terms(&q, &q).total_inertia[(2, 2)] - m22 - 0.1).abs() < 1e-12);
}

#[test]
fn a_point_mass_on_the_last_link_is_a_payload() {
    let mut arm = arm3();
    let before = arm.gravity_nm(&DVector::zeros(3));
    arm.add_point_mass("elbow", 1.0, [0.25, 0.0, 0.0]).unwrap();
    let after = arm.gravity_nm(&DVector::zeros(3));
    assert!((after[2] - before[2] - G0 * 0.25).abs() < 1e-12);
    assert!((after[1] - before[1] - G0 * 0.55).abs() < 1e-12);
    assert!(matches!(
        arm.add_point_mass("wrist", 1.0, [0.0; 3]),
        Err(UrdfError::UnknownJoint(..))
    ));
}

#[test]
fn bad_arms_are_refused_with_the_name() {
    let err = |joints: &[&str], rotors: &[f64]| {
        UrdfArm::from_urdf_str(ARM3, joints, rotors, [0.0, 0.0, -G0])
            .unwrap_err()
            .to_string()
    };
    let e = err(&["base_yaw", "wrist"], &[0.1, 0.1]);
    assert!(e.contains("`wrist`") && e.contains("shoulder"), "{e}");
    let e = err(&["tool_flange"], &[0.1]);
    assert!(e.contains("`tool_flange` is fixed"), "{e}");
    let e = err(&["elbow", "elbow"], &[0.1, 0.1]);
    assert!(e.contains("listed twice"), "{e}");
    let e = err(&["elbow"], &[0.1, 0.1]);
    assert!(e.contains("2 rotor inertias for 1 joints"), "{e}");
    let e = err(&["elbow"], &[-0.1]);
    assert!(e.contains("rotor inertia of joint `elbow`"), "{e}");
    let e = err(&[], &[]);
    assert!(e.contains("no joints"), "{e}");
    let broken = ARM3.replace(r#"<mass value="0.8"/>"#, r#"<mass value="-0.8"/>"#);
    let e = UrdfArm::from_urdf_str(&broken, &ARM3_JOINTS, &[0.1; 3], [0.0; 3])
        .unwrap_err()
        .to_string();
    assert!(e.contains("link `forearm` inertial mass is -0.8"), "{e}");
    let e = UrdfArm::from_urdf_str("<robot", &ARM3_JOINTS, &[0.1; 3], [0.0; 3])
        .unwrap_err()
        .to_string();
    assert!(e.contains("not a valid URDF"), "{e}");
}

#[test]
fn unlisted_movable_joints_are_held_at_zero() {
    // Only the elbow moves: the shoulder is welded level, so the elbow still lifts the forearm.
    let arm = UrdfArm::from_urdf_str(ARM3, &["elbow"], &[0.1], [0.0, 0.0, -G0]).unwrap();
    let full = arm3();
    let q = DVector::from_vec(vec![0.4]);
    let q_full = DVector::from_vec(vec![0.0, 0.0, 0.4]);
    assert!((arm.gravity_nm(&q)[0] - full.gravity_nm(&q_full)[2]).abs() < 1e-12);
    assert!((arm.mass_matrix(&q)[(0, 0)] - full.mass_matrix(&q_full)[(2, 2)]).abs() < 1e-12);
}

/// A chain of `links` links, each `step_m` beyond the last along x, joined by fixed joints
/// `j1`, `j2`, … except the last, `tip`, a revolute joint about z; the last link a point mass
/// of `tip_kg` 0.5 m further out along x.
fn chain_urdf(links: usize, step_m: f64, tip_kg: f64) -> String {
    let mut text = String::from("<robot name=\"chain\">\n<link name=\"l0\"/>\n");
    for k in 1..links {
        let (name, kind) = if k + 1 == links {
            ("tip".to_string(), "revolute")
        } else {
            (format!("j{k}"), "fixed")
        };
        let inertial = if k + 1 == links {
            format!(
                "<inertial><origin xyz=\"0.5 0 0\"/><mass value=\"{tip_kg}\"/><inertia ixx=\"0\" ixy=\"0\" ixz=\"0\" \
                 iyy=\"0\" iyz=\"0\" izz=\"0\"/></inertial>"
            )
        } else {
            String::new()
        };
        text += &format!(
            "<link name=\"l{k}\">{inertial}</link>\n<joint name=\"{name}\" type=\"{kind}\">\
             <origin xyz=\"{step_m} 0 0\"/><parent link=\"l{}\"/><child link=\"l{k}\"/>\
             <axis xyz=\"0 0 1\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/>\
             </joint>\n",
            k - 1
        );
    }
    text + "</robot>\n"
}

#[test]
fn a_chain_too_long_is_refused_naming_its_size_and_the_limit() {
    let urdf = chain_urdf(5000, 0.001, 1.0);
    let e = UrdfArm::from_urdf_str(&urdf, &["tip"], &[0.1], [0.0, -G0, 0.0])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("4999 joints") && e.contains(&canjoint_dynamics::MAX_URDF_JOINTS.to_string()),
        "{e}"
    );
}

#[test]
fn a_chain_as_long_as_allowed_is_walked_on_a_small_stack() {
    let joints = canjoint_dynamics::MAX_URDF_JOINTS;
    let urdf = chain_urdf(joints + 1, 0.001, 2.0);
    // 256 KiB of stack: a walk that recursed once per link overflowed it.
    let arm = std::thread::Builder::new()
        .stack_size(256 * 1024)
        .spawn(move || UrdfArm::from_urdf_str(&urdf, &["tip"], &[0.1], [0.0, -G0, 0.0]))
        .unwrap()
        .join()
        .expect("the walk does not overflow its stack")
        .unwrap();
    // Level, the tip joint carries 2 kg at 0.5 m, however far out it sits.
    let q = DVector::zeros(1);
    let g = arm.gravity_nm(&q)[0];
    assert!((g - 2.0 * G0 * 0.5).abs() < 1e-9, "{g}");
    let m = arm.mass_matrix(&q)[(0, 0)];
    assert!((m - 2.0 * 0.25).abs() < 1e-9, "{m}");
}

#[test]
fn a_link_with_two_parents_is_not_a_tree() {
    let diamond = r#"<robot name="diamond">
  <link name="base"/><link name="a"/><link name="b"/><link name="c"/>
  <joint name="ja" type="fixed"><parent link="base"/><child link="a"/></joint>
  <joint name="jb" type="fixed"><parent link="base"/><child link="b"/></joint>
  <joint name="jc1" type="continuous"><parent link="a"/><child link="c"/></joint>
  <joint name="jc2" type="fixed"><parent link="b"/><child link="c"/></joint>
</robot>"#;
    let e = UrdfArm::from_urdf_str(diamond, &["jc1"], &[0.1], [0.0; 3])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("link `c`") && e.contains("jc1") && e.contains("jc2"),
        "{e}"
    );
}

/// `from_urdf_file` on `path`, on a thread of its own, bounded: a read that hung would fail the
/// test instead of holding it.
fn from_file_bounded(path: std::path::PathBuf) -> Result<UrdfArm, UrdfError> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(UrdfArm::from_urdf_file(&path, &["elbow"], &[0.1], [0.0; 3]));
    });
    rx.recv_timeout(std::time::Duration::from_secs(5))
        .expect("from_urdf_file returned within 5 s")
}

#[test]
fn only_a_regular_urdf_file_of_bounded_size_is_read() {
    let dir = std::env::temp_dir().join(format!("canjoint-urdf-file-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = dir.join("arm3.urdf");
    std::fs::write(&good, ARM3).unwrap();
    assert_eq!(from_file_bounded(good).unwrap().dof(), 1);

    let e = from_file_bounded("/dev/zero".into())
        .unwrap_err()
        .to_string();
    assert_eq!(e, "cannot read URDF /dev/zero: not a regular file");

    let fifo = dir.join("arm.fifo");
    let made = std::process::Command::new("mkfifo").arg(&fifo).status();
    assert!(made.is_ok_and(|s| s.success()), "mkfifo {}", fifo.display());
    let e = from_file_bounded(fifo.clone()).unwrap_err().to_string();
    assert!(
        e.contains(&fifo.display().to_string()) && e.contains("not a regular file"),
        "{e}"
    );

    let big = dir.join("big.urdf");
    let limit = canjoint_dynamics::MAX_URDF_BYTES;
    std::fs::write(&big, vec![b' '; limit as usize + 1]).unwrap();
    let e = from_file_bounded(big.clone()).unwrap_err().to_string();
    assert!(
        e.contains(&big.display().to_string())
            && e.contains(&format!("{} bytes, more than the {limit}", limit + 1)),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
