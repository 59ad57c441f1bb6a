//! canjoint-dynamics: rigid-body models of robot joints in link-side coordinates.
//!
//! Equation of motion (link side): `M(q)·q̈ + C(q,q̇)·q̇ + g(q) + τ_f = τ_m`, with the rotor
//! inertia reflected through the gear, `B = N²·J_m`, added to `M` for the total momentum
//! `p = (M(q) + B)·q̇` of a rigid joint (or `M(q)·q̇ + B·θ̇` with a second encoder).
//!
//! Two kinds of model: the closed-form [`SingleJoint`] and [`Planar2`], fixed in size
//! ([`RigidBodyModel`]), and arms sized at run time ([`ArmModel`]): those two, several
//! independent ones side by side ([`BlockDiagonal`]), or any tree of revolute joints read from
//! URDF ([`UrdfArm`], with the composite-rigid-body and recursive Newton–Euler algorithms).
//!
//! This crate is the rigid-body math and, for the files that hold it and the configurations
//! beside them, one rule for reading a file a user names ([`small_file`]) and the schema of the
//! arm file both users read ([`arm_file`]); nothing else. Two users hold their own parameters:
//! the gateway's controller and observer hold a *model* of the joint (what the user believes
//! about it, from `[model]` in the gateway's configuration), and the simulator's plant holds
//! the *truth* it integrates (from its `[plant]`). Tests run the two with different
//! parameters, so that a model error shows up as it would on real hardware.
//!
//! # Example
//!
//! The total inertia of the single-joint bench with a 2 kg payload at 0.3 m:
//!
//! ```
//! use canjoint_dynamics::{RigidBodyModel, SingleJoint};
//! use nalgebra::Vector1;
//!
//! let joint = SingleJoint {
//!     link_inertia_kg_m2: 0.05,
//!     rotor_inertia_kg_m2: 0.25,
//!     link_mass_kg: 1.0,
//!     link_com_m: 0.15,
//!     payload_kg: 2.0,
//!     payload_arm_m: 0.3,
//!     gravity_m_s2: 0.0,
//! };
//! let total = joint.total_inertia(&Vector1::new(0.0))[(0, 0)];
//! assert!((total - (0.05 + 0.25 + 2.0 * 0.09)).abs() < 1e-12);
//! ```

#![deny(missing_docs)]

use nalgebra::{SMatrix, SVector};

/// A rigid-body model of `N` joints: inertia, Coriolis/centrifugal and gravity terms.
pub trait RigidBodyModel<const N: usize> {
    /// Link-side inertia matrix `M(q)` in kg·m² (without the reflected rotor inertia).
    fn mass_matrix(&self, q_rad: &SVector<f64, N>) -> SMatrix<f64, N, N>;

    /// Coriolis/centrifugal matrix `C(q, q̇)` in the Christoffel form, so `Ṁ − 2C` is skew-symmetric.
    fn coriolis_matrix(
        &self,
        q_rad: &SVector<f64, N>,
        qd_rad_s: &SVector<f64, N>,
    ) -> SMatrix<f64, N, N>;

    /// Gravity torque `g(q)` in N·m.
    fn gravity_nm(&self, q_rad: &SVector<f64, N>) -> SVector<f64, N>;

    /// Reflected rotor inertia `B = diag(N²·J_m)` in kg·m², one entry per joint.
    fn rotor_inertia(&self) -> SVector<f64, N>;

    /// `C(q, q̇)ᵀ·q̇` in N·m: the term the total-momentum observer needs.
    fn coriolis_transpose_qd_nm(
        &self,
        q_rad: &SVector<f64, N>,
        qd_rad_s: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        self.coriolis_matrix(q_rad, qd_rad_s).transpose() * qd_rad_s
    }

    /// Total inertia `M(q) + B` in kg·m².
    fn total_inertia(&self, q_rad: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        self.mass_matrix(q_rad) + SMatrix::from_diagonal(&self.rotor_inertia())
    }
}

mod arm;
pub mod arm_file;
mod planar2;
mod single_joint;
pub mod small_file;
mod source;
mod tree;
mod urdf;

pub use arm::{ArmModel, ArmTerms, BlockDiagonal, Decoupled};
pub use planar2::{Planar2, Planar2Error};
pub use single_joint::SingleJoint;
pub use source::{ArmSource, ArmSourceError};
pub use urdf::{MAX_URDF_BYTES, MAX_URDF_JOINTS, UrdfArm, UrdfError};
