//! The gateway's TOML configuration (`--config FILE`). Every section is optional; missing
//! keys take the defaults of the reference testbed (design.md §2 and §4). Unknown keys are
//! errors, and every value is checked on load with an error that names its key.
//!
//! ```toml
//! [drive]            # gear_ratio, kt_nm_per_a, efficiency, current_limit_a, vel_limit_rad_s, ...
//! [control]          # rate_hz, bandwidth_hz, k_mu_per_s, k_mu_reversal_per_s, reversal_window_s,
//!                    # ki_per_s3, max_missed_cycles, bitrate_bit_s
//! [model]            # the controller's rigid-body model (SingleJoint fields)
//! [friction_model]   # coulomb_nm, viscous_nm_s_per_rad (written by `gateway identify`)
//! [mit]              # preset, torque_limit_nm, zero_on_start
//! [sim.plant]        # the embedded simulated joint's plant (sim-node's PlantConfig)
//! [sim.node]         # its driver node (sim-node's NodeConfig)
//! ```

use std::path::Path;

use canjoint_sim::dynamics::SingleJoint;
use canjoint_sim::node_config::NodeConfig;
use canjoint_sim::plant::PlantConfig;
use serde::{Deserialize, Serialize};

use crate::friction_model::CoulombViscous;
use crate::units::DriveUnits;

/// Why a configuration could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("config {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// The TOML is malformed or has an unknown key.
    #[error("config {path}: {message}")]
    Parse { path: String, message: String },
    /// A value is out of range.
    #[error("config {path}: `{key}` = {value}: {reason}")]
    Invalid {
        path: String,
        key: String,
        value: String,
        reason: String,
    },
}

/// `[drive]`: the joint's drive.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DriveConfig {
    /// Gear ratio, torque constant, efficiency.
    #[serde(flatten)]
    pub units: DriveUnits,
    /// Current limit in A (controller clamp and Set_Limits).
    pub current_limit_a: f64,
    /// Velocity limit at the link in rad/s (Set_Limits).
    pub vel_limit_rad_s: f64,
    /// Heartbeat silence that counts as a lost node, s.
    pub heartbeat_timeout_s: f64,
    /// Request feedback each cycle instead of relying on the drive's cyclic messages.
    pub poll_feedback: bool,
}

impl Default for DriveConfig {
    fn default() -> Self {
        DriveConfig {
            units: DriveUnits::default(),
            current_limit_a: 20.0,
            vel_limit_rad_s: 10.0,
            heartbeat_timeout_s: 0.35,
            poll_feedback: false,
        }
    }
}

/// `[control]`: loop and controller settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControlConfig {
    /// Loop rate, Hz.
    pub rate_hz: f64,
    /// Closed-loop bandwidth of the critically damped PD, Hz (K_P = ω², K_D = 2ω).
    pub bandwidth_hz: f64,
    /// Integral gain, 1/s³ (0 = none, the paper's controller).
    pub ki_per_s3: f64,
    /// Observer gain K_μ, 1/s.
    pub k_mu_per_s: f64,
    /// K_μ scheduling (off when absent, the paper's plain observer): this gain within
    /// `reversal_window_s` of a reversal or start of the reference velocity, 1/s.
    pub k_mu_reversal_per_s: Option<f64>,
    /// Half width of the K_μ scheduling window, s.
    pub reversal_window_s: f64,
    /// Total momentum from two encoders, `p = M·q̇ + B·θ̇` (link encoder for q, the drive's
    /// motor encoder for θ), where the bus has a link encoder (the embedded sim); otherwise the
    /// joint is taken as rigid, `p = (M + B)·θ̇`.
    pub dual_encoder: bool,
    /// Consecutive cycles without feedback before the node counts as silent.
    pub max_missed_cycles: u32,
    /// Bus bitrate for the load figure, bit/s.
    pub bitrate_bit_s: f64,
}

impl Default for ControlConfig {
    fn default() -> Self {
        ControlConfig {
            rate_hz: 1000.0,
            bandwidth_hz: 10.0,
            ki_per_s3: 0.0,
            k_mu_per_s: 100.0,
            k_mu_reversal_per_s: None,
            reversal_window_s: 0.05,
            dual_encoder: false,
            max_missed_cycles: 20,
            bitrate_bit_s: 1e6,
        }
    }
}

/// `[mit]`: host-side MIT settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MitHostConfig {
    /// A range preset name (see `canjoint_protocol::mit::MitRanges::PRESET_NAMES`).
    pub preset: String,
    /// Overrides the preset's torque range ±T, N·m (the sim's default motor uses 100).
    pub torque_limit_nm: Option<f64>,
    /// Zero the motor position after entering motor mode.
    pub zero_on_start: bool,
}

impl Default for MitHostConfig {
    fn default() -> Self {
        let node = NodeConfig::default().mit;
        MitHostConfig {
            preset: node.preset,
            torque_limit_nm: node.torque_limit_nm,
            zero_on_start: false,
        }
    }
}

/// `[sim]`: the embedded simulated joint (`--bus sim`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimSection {
    /// Plant parameters.
    pub plant: PlantConfig,
    /// Driver-node parameters.
    pub node: NodeConfig,
    /// RNG seed.
    pub seed: u64,
}

impl Default for SimSection {
    fn default() -> Self {
        SimSection {
            plant: PlantConfig::default(),
            node: NodeConfig::default(),
            seed: 1,
        }
    }
}

/// The whole configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GatewayConfig {
    pub drive: DriveConfig,
    pub control: ControlConfig,
    /// The controller's and observer's model; defaults to the reference testbed without payload.
    pub model: SingleJoint,
    /// Coulomb + viscous parameters for `--compensation model`.
    pub friction_model: Option<CoulombViscous>,
    pub mit: MitHostConfig,
    pub sim: SimSection,
}

impl Default for GatewayConfig {
    fn default() -> Self {
        let sim = SimSection::default();
        GatewayConfig {
            drive: DriveConfig::default(),
            control: ControlConfig::default(),
            model: sim.plant.single_joint_model(),
            friction_model: None,
            mit: MitHostConfig::default(),
            sim,
        }
    }
}

impl GatewayConfig {
    /// Read and check `path`.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: shown.clone(),
            source,
        })?;
        Self::from_toml_str(&text, &shown)
    }

    /// Parse and check TOML text; `origin` names it in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let config: GatewayConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: origin.to_owned(),
            message: e.to_string(),
        })?;
        config.validate(origin)?;
        Ok(config)
    }

    /// Check every value; the error names the first bad key.
    pub fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        let invalid = |key: &str, value: f64, reason: &str| ConfigError::Invalid {
            path: origin.to_owned(),
            key: key.to_owned(),
            value: value.to_string(),
            reason: reason.to_owned(),
        };
        let positive = |key: &str, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(invalid(key, value, "must be a finite number > 0"))
            }
        };
        let non_negative = |key: &str, value: f64| {
            if value.is_finite() && value >= 0.0 {
                Ok(())
            } else {
                Err(invalid(key, value, "must be a finite number >= 0"))
            }
        };
        self.drive
            .units
            .validate()
            .map_err(|e| ConfigError::Invalid {
                path: origin.to_owned(),
                key: "drive".to_owned(),
                value: String::new(),
                reason: e.to_string(),
            })?;
        positive("drive.current_limit_a", self.drive.current_limit_a)?;
        positive("drive.vel_limit_rad_s", self.drive.vel_limit_rad_s)?;
        positive("drive.heartbeat_timeout_s", self.drive.heartbeat_timeout_s)?;
        positive("control.rate_hz", self.control.rate_hz)?;
        positive("control.bandwidth_hz", self.control.bandwidth_hz)?;
        non_negative("control.ki_per_s3", self.control.ki_per_s3)?;
        positive("control.k_mu_per_s", self.control.k_mu_per_s)?;
        if let Some(k) = self.control.k_mu_reversal_per_s {
            positive("control.k_mu_reversal_per_s", k)?;
        }
        positive("control.reversal_window_s", self.control.reversal_window_s)?;
        positive("control.bitrate_bit_s", self.control.bitrate_bit_s)?;
        let m = &self.model;
        for (key, value) in [
            ("model.link_inertia_kg_m2", m.link_inertia_kg_m2),
            ("model.rotor_inertia_kg_m2", m.rotor_inertia_kg_m2),
            ("model.link_mass_kg", m.link_mass_kg),
            ("model.link_com_m", m.link_com_m),
            ("model.payload_kg", m.payload_kg),
            ("model.payload_arm_m", m.payload_arm_m),
            ("model.gravity_m_s2", m.gravity_m_s2),
        ] {
            non_negative(key, value)?;
        }
        positive(
            "model.link_inertia_kg_m2 + model.rotor_inertia_kg_m2",
            m.link_inertia_kg_m2 + m.rotor_inertia_kg_m2,
        )?;
        if let Some(fm) = &self.friction_model {
            fm.validate().map_err(|e| ConfigError::Invalid {
                path: origin.to_owned(),
                key: "friction_model".to_owned(),
                value: String::new(),
                reason: e.to_string(),
            })?;
        }
        let sim_err = |e: &dyn std::fmt::Display| ConfigError::Invalid {
            path: origin.to_owned(),
            key: "sim".to_owned(),
            value: String::new(),
            reason: e.to_string(),
        };
        self.sim.plant.validate().map_err(|e| sim_err(&e))?;
        self.sim.node.validate().map_err(|e| sim_err(&e))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_file_is_the_reference_testbed() {
        let c = GatewayConfig::from_toml_str("", "test").unwrap();
        assert_eq!(c, GatewayConfig::default());
        assert_eq!(c.control.rate_hz, 1000.0);
        assert!((c.model.rotor_inertia_kg_m2 - 0.25).abs() < 1e-12);
    }

    #[test]
    fn bad_values_name_their_key() {
        let e = GatewayConfig::from_toml_str("[control]\nrate_hz = -5\n", "f.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("control.rate_hz") && e.contains("-5") && e.contains("f.toml"),
            "{e}"
        );
        let e = GatewayConfig::from_toml_str("[control]\nrate = 5\n", "f.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("rate"), "{e}");
        let e = GatewayConfig::from_toml_str("[model]\nlink_inertia_kg_m2 = nan\nrotor_inertia_kg_m2 = 0.25\nlink_mass_kg = 1\nlink_com_m = 0.1\npayload_kg = 0\npayload_arm_m = 0.3\ngravity_m_s2 = 0\n", "f.toml").unwrap_err().to_string();
        assert!(e.contains("model.link_inertia_kg_m2"), "{e}");
    }

    #[test]
    fn friction_model_section_reads_back() {
        let c = GatewayConfig::from_toml_str(
            "[friction_model]\ncoulomb_nm = 2.5\nviscous_nm_s_per_rad = 1.0\n",
            "f",
        )
        .unwrap();
        let fm = c.friction_model.unwrap();
        assert_eq!((fm.coulomb_nm, fm.viscous_nm_s_per_rad), (2.5, 1.0));
    }
}
