//! The 2-DOF planar arm of the paper's simulation section: its configuration, whose plant is
//! an [`ArmPlant`] of the closed-form [`Planar2`] model.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use super::arm::{ArmJointConfig, ArmPlant};
use super::config::{ConfigError, IntegrationConfig, finite, invalid, non_negative, positive};
use canjoint_dynamics::{Planar2, RigidBodyModel};

/// The arm, its two joints and the sub-step rate.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Planar2Config {
    /// Masses, lengths, inertias (with the reflected rotor inertias) and gravity of the arm;
    /// `M(q) + B` must be positive definite.
    pub arm: Planar2,
    /// Drive, gear and friction of each joint: index 0 = shoulder, 1 = elbow.
    pub joints: [ArmJointConfig; 2],
    /// The integrator's sub-step rate, shared by both joints.
    pub integration: IntegrationConfig,
}

impl Planar2Config {
    /// Checks every value; the error names the key, e.g. `joints[1].friction.link.coulomb_nm`.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let a = &self.arm;
        non_negative("arm.m1_kg", a.m1_kg)?;
        non_negative("arm.m2_kg", a.m2_kg)?;
        finite("arm.l1_m", a.l1_m)?;
        finite("arm.lc1_m", a.lc1_m)?;
        finite("arm.lc2_m", a.lc2_m)?;
        non_negative("arm.i1_kg_m2", a.i1_kg_m2)?;
        non_negative("arm.i2_kg_m2", a.i2_kg_m2)?;
        non_negative("arm.rotor_inertia_kg_m2[0]", a.rotor_inertia_kg_m2[0])?;
        non_negative("arm.rotor_inertia_kg_m2[1]", a.rotor_inertia_kg_m2[1])?;
        non_negative("arm.gravity_m_s2", a.gravity_m_s2)?;
        // det(M + B) is concave in cos q₂, so checking q₂ = 0 and π covers every pose.
        for q2 in [0.0, std::f64::consts::PI] {
            let inertia = a.total_inertia(&Vector2::new(0.0, q2));
            if inertia[(0, 0)] <= 0.0 || inertia.determinant() <= 0.0 {
                return Err(invalid(
                    "arm.i1_kg_m2",
                    a.i1_kg_m2,
                    "M(q) + B must be positive definite",
                ));
            }
        }
        for (i, j) in self.joints.iter().enumerate() {
            j.validate(&format!("joints[{i}]"))?;
        }
        positive("integration.rate_hz", self.integration.rate_hz)
    }

    /// The arm's plant (validated first), its noise drawn from `seed`.
    pub fn plant(&self, seed: u64) -> Result<ArmPlant, ConfigError> {
        self.validate()?;
        ArmPlant::new(
            std::sync::Arc::new(self.arm),
            &self.joints,
            &self.integration,
            seed,
        )
    }
}
