//! Two-link planar arm (the paper's simulation section), Christoffel form.

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use super::RigidBodyModel;

/// Two-link planar arm, link-side coordinates (the paper's 2-DOF simulation).
///
/// With `h = −m₂·l₁·lc₂·sin q₂`:
/// `M11 = I₁+I₂+m₁lc₁²+m₂(l₁²+lc₂²+2l₁lc₂cos q₂)`, `M12 = M21 = I₂+m₂(lc₂²+l₁lc₂cos q₂)`,
/// `M22 = I₂+m₂lc₂²`, `C = [[h q̇₂, h(q̇₁+q̇₂)], [−h q̇₁, 0]]`. Gravity acts in the plane of motion
/// (vertical arm, angles from the horizontal) when `gravity_m_s2 > 0`:
/// `g₁ = (m₁lc₁+m₂l₁)g₀cos q₁ + m₂lc₂g₀cos(q₁+q₂)`, `g₂ = m₂lc₂g₀cos(q₁+q₂)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Planar2 {
    /// Mass of link 1, kg.
    pub m1_kg: f64,
    /// Mass of link 2 (including anything it carries), kg.
    pub m2_kg: f64,
    /// Length of link 1, m.
    pub l1_m: f64,
    /// Joint 1 to centre of mass of link 1, m.
    pub lc1_m: f64,
    /// Joint 2 to centre of mass of link 2, m.
    pub lc2_m: f64,
    /// Inertia of link 1 about its centre of mass, kg·m².
    pub i1_kg_m2: f64,
    /// Inertia of link 2 about its centre of mass, kg·m².
    pub i2_kg_m2: f64,
    /// Reflected rotor inertias `N²·J_m` per joint, link side, kg·m².
    pub rotor_inertia_kg_m2: [f64; 2],
    /// Gravity in the plane of motion, m/s² (0 for a horizontal arm).
    pub gravity_m_s2: f64,
}

impl Default for Planar2 {
    /// A small vertical arm: 2 kg / 1.5 kg links, 0.4 m upper arm, `B = 0.25 kg·m²` per joint
    /// (N = 50, J_m = 1e-4 kg·m²), gravity 9.81 m/s².
    fn default() -> Self {
        Planar2 {
            m1_kg: 2.0,
            m2_kg: 1.5,
            l1_m: 0.4,
            lc1_m: 0.2,
            lc2_m: 0.15,
            i1_kg_m2: 0.03,
            i2_kg_m2: 0.015,
            rotor_inertia_kg_m2: [0.25, 0.25],
            gravity_m_s2: 9.81,
        }
    }
}

/// A parameter of a [`Planar2`] out of its range; the message names the field and the value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key} = {value}: {reason}")]
pub struct Planar2Error {
    /// The field, as the TOML key (`m1_kg`, `rotor_inertia_kg_m2[1]`).
    pub key: &'static str,
    /// Its value.
    pub value: f64,
    /// What it must be.
    pub reason: &'static str,
}

impl Planar2 {
    /// Checks every parameter: masses, the upper arm's length, inertias and gravity finite and
    /// ≥ 0, the centres of mass finite (either side of their joint), and `M(q) + B` positive
    /// definite in every pose. The error names the first field out of range.
    ///
    /// ```
    /// use canjoint_dynamics::Planar2;
    ///
    /// assert!(Planar2::default().check().is_ok());
    /// let light = Planar2 { m1_kg: -2.0, ..Planar2::default() };
    /// assert_eq!(light.check().unwrap_err().to_string(), "m1_kg = -2: must be a finite number ≥ 0");
    /// ```
    pub fn check(&self) -> Result<(), Planar2Error> {
        for (key, value) in [
            ("m1_kg", self.m1_kg),
            ("m2_kg", self.m2_kg),
            ("l1_m", self.l1_m),
            ("i1_kg_m2", self.i1_kg_m2),
            ("i2_kg_m2", self.i2_kg_m2),
            ("rotor_inertia_kg_m2[0]", self.rotor_inertia_kg_m2[0]),
            ("rotor_inertia_kg_m2[1]", self.rotor_inertia_kg_m2[1]),
            ("gravity_m_s2", self.gravity_m_s2),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                let reason = "must be a finite number ≥ 0";
                return Err(Planar2Error { key, value, reason });
            }
        }
        for (key, value) in [("lc1_m", self.lc1_m), ("lc2_m", self.lc2_m)] {
            if !value.is_finite() {
                let reason = "must be a finite number";
                return Err(Planar2Error { key, value, reason });
            }
        }
        // det(M + B) is concave in cos q₂, so checking q₂ = 0 and π covers every pose.
        for q2_rad in [0.0, std::f64::consts::PI] {
            let inertia = self.total_inertia(&SVector::from([0.0, q2_rad]));
            let det = inertia.determinant();
            if !(inertia[(0, 0)] > 0.0 && det > 0.0 && det.is_finite()) {
                return Err(Planar2Error {
                    key: "i1_kg_m2",
                    value: self.i1_kg_m2,
                    reason: "M(q) + B must be finite and positive definite (masses, lengths, \
                             inertias)",
                });
            }
        }
        Ok(())
    }

    fn h(&self, q2_rad: f64) -> f64 {
        -self.m2_kg * self.l1_m * self.lc2_m * q2_rad.sin()
    }

    /// Potential energy, J, zero with both links horizontal; its gradient is `g(q)`.
    pub fn potential_energy_j(&self, q_rad: &SVector<f64, 2>) -> f64 {
        let g0 = self.gravity_m_s2;
        (self.m1_kg * self.lc1_m + self.m2_kg * self.l1_m) * g0 * q_rad[0].sin()
            + self.m2_kg * self.lc2_m * g0 * (q_rad[0] + q_rad[1]).sin()
    }
}

impl RigidBodyModel<2> for Planar2 {
    fn mass_matrix(&self, q_rad: &SVector<f64, 2>) -> SMatrix<f64, 2, 2> {
        let c2 = q_rad[1].cos();
        let (m1, m2, l1, lc1, lc2) = (self.m1_kg, self.m2_kg, self.l1_m, self.lc1_m, self.lc2_m);
        let m11 = self.i1_kg_m2
            + self.i2_kg_m2
            + m1 * lc1 * lc1
            + m2 * (l1 * l1 + lc2 * lc2 + 2.0 * l1 * lc2 * c2);
        let m12 = self.i2_kg_m2 + m2 * (lc2 * lc2 + l1 * lc2 * c2);
        let m22 = self.i2_kg_m2 + m2 * lc2 * lc2;
        SMatrix::<f64, 2, 2>::new(m11, m12, m12, m22)
    }

    fn coriolis_matrix(
        &self,
        q_rad: &SVector<f64, 2>,
        qd_rad_s: &SVector<f64, 2>,
    ) -> SMatrix<f64, 2, 2> {
        let h = self.h(q_rad[1]);
        SMatrix::<f64, 2, 2>::new(
            h * qd_rad_s[1],
            h * (qd_rad_s[0] + qd_rad_s[1]),
            -h * qd_rad_s[0],
            0.0,
        )
    }

    fn gravity_nm(&self, q_rad: &SVector<f64, 2>) -> SVector<f64, 2> {
        let g0 = self.gravity_m_s2;
        let g12 = self.m2_kg * self.lc2_m * g0 * (q_rad[0] + q_rad[1]).cos();
        SVector::from([
            (self.m1_kg * self.lc1_m + self.m2_kg * self.l1_m) * g0 * q_rad[0].cos() + g12,
            g12,
        ])
    }

    fn rotor_inertia(&self) -> SVector<f64, 2> {
        SVector::from(self.rotor_inertia_kg_m2)
    }

    fn coriolis_transpose_qd_nm(
        &self,
        q_rad: &SVector<f64, 2>,
        qd_rad_s: &SVector<f64, 2>,
    ) -> SVector<f64, 2> {
        let h = self.h(q_rad[1]);
        SVector::from([0.0, h * qd_rad_s[0] * (qd_rad_s[0] + qd_rad_s[1])])
    }
}
