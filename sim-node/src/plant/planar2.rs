//! The 2-DOF planar arm of the paper's simulation section: its configuration, whose plant is
//! an [`ArmPlant`] of the closed-form [`Planar2`] model.

use serde::{Deserialize, Serialize};

use super::arm::{ArmJointConfig, ArmPlant};
use super::config::{ConfigError, IntegrationConfig, invalid};
use canjoint_dynamics::Planar2;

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
        self.arm
            .check()
            .map_err(|e| invalid(&format!("arm.{}", e.key), e.value, e.reason))?;
        for (i, j) in self.joints.iter().enumerate() {
            j.validate(&format!("joints[{i}]"))?;
        }
        self.integration.validate()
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
