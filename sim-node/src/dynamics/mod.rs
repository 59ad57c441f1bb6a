//! Rigid-body joint dynamics in link-side coordinates, shared by the simulated plant (the truth)
//! and the gateway's controller and observer (the model).
//!
//! Equation of motion (link side): `M(q)·q̈ + C(q,q̇)·q̇ + g(q) + τ_f = τ_m`, with the rotor
//! inertia reflected through the gear, `B = N²·J_m`, added to `M` for the total momentum
//! `p = (M(q) + B)·q̇` of a rigid joint (or `M(q)·q̇ + B·θ̇` with a second encoder).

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

mod planar2;
mod single_joint;

pub use planar2::Planar2;
pub use single_joint::SingleJoint;
