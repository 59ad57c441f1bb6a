//! The rigid-body models the controller and the observer use (from `canjoint-dynamics`), and
//! the gateway's default: the reference bench joint.

pub use canjoint_dynamics::{
    ArmModel, ArmSource, ArmTerms, BlockDiagonal, Decoupled, Planar2, RigidBodyModel, SingleJoint,
    UrdfArm, UrdfError,
};

/// The reference bench joint the defaults describe: a 1 kg link (0.05 kg·m² about the axis,
/// centre of mass at 0.15 m) behind a 50:1 gear whose 1e-4 kg·m² rotor reflects
/// B = 50²·1e-4 = 0.25 kg·m², turning in a horizontal plane (no gravity torque), without
/// payload (a payload's point mass would sit at 0.3 m).
pub fn bench_joint() -> SingleJoint {
    SingleJoint {
        link_inertia_kg_m2: 0.05,
        rotor_inertia_kg_m2: 0.25,
        link_mass_kg: 1.0,
        link_com_m: 0.15,
        payload_kg: 0.0,
        payload_arm_m: 0.3,
        gravity_m_s2: 0.0,
    }
}
