//! The gateway's TOML configuration (`--config FILE`). Every section is optional; missing
//! keys take the defaults of the reference bench joint (a 50:1 geared joint turning in a
//! horizontal plane, see [`crate::model::bench_joint`]). Unknown keys are errors, and every
//! value is checked against a documented range on load, with an error that names its key.
//!
//! ```toml
//! [drive]            # gear_ratio, kt_nm_per_a, efficiency, current_limit_a, vel_limit_rad_s,
//!                    # heartbeat_timeout_s, poll_feedback, endpoints_file, watchdog_timeout_s,
//!                    # encoder_bandwidth_rad_s
//! [control]          # rate_hz, bandwidth_hz, ki_per_s3, k_mu_per_s, k_mu_reversal_per_s,
//!                    # reversal_window_s, dual_encoder, max_missed_cycles, overrun_window_cycles,
//!                    # overrun_max_fraction, bitrate_bit_s, data_bitrate_bit_s (CAN FD),
//!                    # stop_timeout_s, position_loop,
//!                    # setpoint_lead_s
//! [model]            # the controller's rigid-body model (SingleJoint fields)
//! [friction_model]   # coulomb_nm, viscous_nm_s_per_rad (written by `gateway identify`)
//! [external_torque_noise] # rms_nm, peak_nm (written by `gateway identify`), see [`collision`]
//! [collision]        # threshold_nm, min_duration_s, reaction, inertia_margin,
//!                    # stiction_velocity_rad_s
//! [mit]              # preset, torque_limit_nm, zero_on_start, reply_id
//! [limits]           # position_rad, velocity_rad_s, following_error_rad, following_error_rad_s,
//!                    # max_feedback_age_s, max_accel_rad_s2, velocity_noise_rad_s
//! [server]           # idle = "hold" | "zero-torque" | "idle"
//! [arm]              # coupled joints with one model (URDF or planar2), see [`arm`]
//! [sim]              # the embedded simulated joint (builds with the `sim` feature)
//! ```
//!
//! ```
//! use canjoint_gateway::config::GatewayConfig;
//!
//! let config = GatewayConfig::from_toml_str("[control]\nrate_hz = 500\n", "example").unwrap();
//! assert_eq!(config.control.rate_hz, 500.0);
//! let err = GatewayConfig::from_toml_str("[control]\nrate_hz = 1e9\n", "example").unwrap_err();
//! assert!(err.to_string().contains("control.rate_hz"));
//! ```

use std::path::{Path, PathBuf};

use canjoint_protocol::mit::MitRanges;
use canjoint_protocol::{DriveProtocol, ProtocolChoice, Shortest};
use serde::{Deserialize, Serialize};

use crate::collision::{CollisionConfig, ExternalTorqueNoise};
use crate::controller::{Gains, PositionLoop};
use crate::friction_model::CoulombViscous;
use crate::model::{SingleJoint, bench_joint};
use crate::server::{IdleBehaviour, Limits, PacingConfig, ServerConfig};
use crate::session::{DriveReach, DriveUnits};
use canjoint_dynamics::small_file::read_small_file;

pub mod arm;
pub mod collision;
mod mit;
mod moteus;

pub use arm::{ArmFile, ArmJoint, ArmSection, GatewayArm, GatewayArmJoint};
pub use mit::MitHostConfig;
pub use moteus::{MoteusHostConfig, MoteusResolution};

/// Largest configuration file read, bytes.
const MAX_FILE_BYTES: u64 = 1 << 20;

/// Why a configuration could not be used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The file could not be read.
    #[error("config {path}: {reason}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
    /// The TOML is malformed or has an unknown key.
    #[error("config {path}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// The parser's message.
        message: String,
    },
    /// A value is out of range.
    #[error("config {path}: `{key}` = {value}: {reason}")]
    Invalid {
        /// The file (or the command line).
        path: String,
        /// The key, e.g. `control.rate_hz`.
        key: String,
        /// The value.
        value: String,
        /// The allowed range.
        reason: String,
    },
}

/// `[drive]`: the joint's drive.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DriveConfig {
    /// Gear ratio, torque constant, efficiency (ODrive).
    #[serde(flatten)]
    pub units: DriveUnits,
    /// Current limit in A (ODrive Set_Limits; with the units, the controller's torque clamp).
    pub current_limit_a: f64,
    /// Velocity limit at the link in rad/s (ODrive Set_Limits).
    pub vel_limit_rad_s: f64,
    /// Heartbeat (MIT: reply) silence that counts as a lost node, s.
    pub heartbeat_timeout_s: f64,
    /// Request feedback each cycle instead of relying on the drive's cyclic messages.
    pub poll_feedback: bool,
    /// The drive firmware's `flat_endpoints.json` (fw 0.6): with it the watchdog is armed
    /// over CAN for each run.
    pub endpoints_file: Option<PathBuf>,
    /// The watchdog's timeout when it is armed, s.
    pub watchdog_timeout_s: f64,
    /// The drive's velocity-estimate bandwidth, rad/s, written at bring-up (fw 0.6: its
    /// `axis0.config.encoder_bandwidth`, through the endpoint file; fw 0.5 has no endpoint
    /// access over CAN, so it is set with odrivetool there). Absent: the drive's own.
    pub encoder_bandwidth_rad_s: Option<f64>,
}

impl Default for DriveConfig {
    fn default() -> Self {
        DriveConfig {
            units: DriveUnits::default(),
            current_limit_a: 20.0,
            vel_limit_rad_s: 10.0,
            heartbeat_timeout_s: 0.35,
            poll_feedback: false,
            endpoints_file: None,
            watchdog_timeout_s: 0.1,
            encoder_bandwidth_rad_s: None,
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
    /// Total momentum from two encoders, `p = M·q̇ + B·θ̇`, where a probe has a link encoder
    /// (the embedded sim); otherwise the joint is taken as rigid, `p = (M + B)·θ̇`.
    pub dual_encoder: bool,
    /// Periods without feedback before a node counts as silent.
    pub max_missed_cycles: u32,
    /// Cycles over which late and lost cycles are counted.
    pub overrun_window_cycles: u32,
    /// Largest share of late or lost cycles in that window before the run stops.
    pub overrun_max_fraction: f64,
    /// Bus bitrate, bit/s (a CAN FD bus's nominal, arbitration-phase rate).
    pub bitrate_bit_s: f64,
    /// A CAN FD bus's data-phase bitrate, bit/s, for frames that switch to it (BRS).
    pub data_bitrate_bit_s: f64,
    /// How long the drives have to confirm the safe stop, s.
    pub stop_timeout_s: f64,
    /// Who closes the position loop: `gateway` (torque commands) or `drive` (the drive's own
    /// position controller, with the compensation in its torque feed-forward).
    pub position_loop: PositionLoop,
    /// With `position_loop = "drive"`: how far ahead of each sample the setpoint sent is
    /// taken, s (default: half a period, the middle of the period the drive holds it; add the
    /// adapter's round trip where it is known).
    pub setpoint_lead_s: Option<f64>,
}

impl Default for ControlConfig {
    fn default() -> Self {
        let pacing = PacingConfig::default();
        ControlConfig {
            rate_hz: 1000.0,
            bandwidth_hz: 10.0,
            ki_per_s3: 0.0,
            k_mu_per_s: 100.0,
            k_mu_reversal_per_s: None,
            reversal_window_s: 0.05,
            dual_encoder: false,
            max_missed_cycles: pacing.max_missed_cycles,
            overrun_window_cycles: pacing.overrun_window_cycles,
            overrun_max_fraction: pacing.overrun_max_fraction,
            bitrate_bit_s: 1e6,
            data_bitrate_bit_s: 5e6,
            stop_timeout_s: 0.5,
            position_loop: PositionLoop::Gateway,
            setpoint_lead_s: None,
        }
    }
}

/// `[server]`: the joint server.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServerSection {
    /// What joints do when nothing is asked of them.
    pub idle: IdleBehaviour,
}

/// The whole configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GatewayConfig {
    /// `[drive]`.
    pub drive: DriveConfig,
    /// `[control]`.
    pub control: ControlConfig,
    /// The controller's and observer's model; defaults to the bench joint without payload.
    pub model: SingleJoint,
    /// Coulomb + viscous parameters for `--compensation model`.
    pub friction_model: Option<CoulombViscous>,
    /// The external-torque estimate's noise on the joint the model was identified on.
    pub external_torque_noise: Option<ExternalTorqueNoise>,
    /// `[collision]`: the collision detector.
    pub collision: CollisionConfig,
    /// `[mit]`.
    pub mit: MitHostConfig,
    /// `[moteus]`.
    pub moteus: MoteusHostConfig,
    /// `[limits]`: the supervisor's bounds.
    pub limits: Limits,
    /// `[server]`.
    pub server: ServerSection,
    /// `[arm]`: joints that act on each other, with one model.
    pub arm: Option<ArmSection>,
    /// `[sim]`: the embedded simulated joint's settings, read by the simulator's bus.
    pub sim: Option<toml::Table>,
}

impl Default for GatewayConfig {
    fn default() -> Self {
        GatewayConfig {
            drive: DriveConfig::default(),
            control: ControlConfig::default(),
            model: bench_joint(),
            friction_model: None,
            external_torque_noise: None,
            collision: CollisionConfig::default(),
            mit: MitHostConfig::default(),
            moteus: MoteusHostConfig::default(),
            limits: Limits::default(),
            server: ServerSection::default(),
            arm: None,
            sim: None,
        }
    }
}

/// Checks numbers against ranges, naming the key and its origin.
struct Check<'a> {
    origin: &'a str,
}

impl Check<'_> {
    fn invalid(&self, key: &str, value: impl ToString, reason: String) -> ConfigError {
        ConfigError::Invalid {
            path: self.origin.to_owned(),
            key: key.to_owned(),
            value: value.to_string(),
            reason,
        }
    }

    /// `value` in `(lo, hi]` (`open_low`) or `[lo, hi]`.
    fn range(
        &self,
        key: &str,
        value: f64,
        lo: f64,
        hi: f64,
        open_low: bool,
    ) -> Result<(), ConfigError> {
        let above = if open_low { value > lo } else { value >= lo };
        if value.is_finite() && above && value <= hi {
            Ok(())
        } else {
            let (l, r) = if open_low { ("(", "]") } else { ("[", "]") };
            Err(self.invalid(key, value, format!("must be a number in {l}{lo}, {hi}{r}")))
        }
    }

    fn positive(&self, key: &str, value: f64, hi: f64) -> Result<(), ConfigError> {
        self.range(key, value, 0.0, hi, true)
    }

    fn count(&self, key: &str, value: u32, lo: u32, hi: u32) -> Result<(), ConfigError> {
        if (lo..=hi).contains(&value) {
            Ok(())
        } else {
            Err(self.invalid(
                key,
                value,
                format!("must be a whole number in [{lo}, {hi}]"),
            ))
        }
    }
}

impl GatewayConfig {
    /// Reads and checks `path`, which must be a regular file of at most 1 MiB.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let shown = path.display().to_string();
        let text = read_small_file(path, MAX_FILE_BYTES).map_err(|e| ConfigError::Io {
            path: shown.clone(),
            reason: e.to_string(),
        })?;
        Self::parse(&text, &shown, path.parent().unwrap_or(Path::new(".")))
    }

    /// Parses and checks TOML text; `origin` names it in errors, and relative paths in it are
    /// relative to the working directory.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        Self::parse(text, origin, Path::new(""))
    }

    fn parse(text: &str, origin: &str, dir: &Path) -> Result<Self, ConfigError> {
        let mut config: GatewayConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: origin.to_owned(),
            message: e.message().to_owned(),
        })?;
        if let Some(arm) = &mut config.arm {
            arm.resolve_paths(dir);
        }
        config.validate(origin)?;
        Ok(config)
    }

    /// Replaces `[arm]` with the one in the arm file `path` (`--arm FILE`), checked.
    pub fn set_arm_file(&mut self, path: &Path) -> Result<(), ConfigError> {
        let shown = path.display().to_string();
        let text = read_small_file(path, MAX_FILE_BYTES).map_err(|e| ConfigError::Io {
            path: shown.clone(),
            reason: e.to_string(),
        })?;
        let mut file: ArmFile = toml::from_str(&text).map_err(|e| ConfigError::Parse {
            path: shown.clone(),
            message: e.message().to_owned(),
        })?;
        file.arm
            .resolve_paths(path.parent().unwrap_or(Path::new(".")));
        file.arm
            .validate(&shown, &self.drive.units, self.drive.current_limit_a)?;
        self.arm = Some(file.arm);
        Ok(())
    }

    /// Checks every value against its range; the error names the first bad key.
    pub fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        let c = Check { origin };
        let d = &self.drive;
        c.positive("drive.gear_ratio", d.units.gear_ratio, 1e4)?;
        c.positive("drive.kt_nm_per_a", d.units.kt_nm_per_a, 100.0)?;
        c.positive("drive.efficiency", d.units.efficiency, 1.0)?;
        c.positive("drive.current_limit_a", d.current_limit_a, 1000.0)?;
        c.positive("drive.vel_limit_rad_s", d.vel_limit_rad_s, 1e4)?;
        c.range(
            "drive.heartbeat_timeout_s",
            d.heartbeat_timeout_s,
            0.01,
            60.0,
            false,
        )?;
        c.range(
            "drive.watchdog_timeout_s",
            d.watchdog_timeout_s,
            0.01,
            10.0,
            false,
        )?;
        if let Some(bandwidth) = d.encoder_bandwidth_rad_s {
            c.positive("drive.encoder_bandwidth_rad_s", bandwidth, 1e5)?;
        }
        let k = &self.control;
        c.range(
            "control.rate_hz",
            k.rate_hz,
            *ServerConfig::RATE_RANGE_HZ.start(),
            *ServerConfig::RATE_RANGE_HZ.end(),
            false,
        )?;
        c.positive("control.bandwidth_hz", k.bandwidth_hz, 1000.0)?;
        crate::server::supervisor::check_rate(k.rate_hz, k.bandwidth_hz)
            .map_err(|e| c.invalid("control.rate_hz", Shortest(k.rate_hz), e.to_string()))?;
        c.range("control.ki_per_s3", k.ki_per_s3, 0.0, 1e9, false)?;
        c.positive("control.k_mu_per_s", k.k_mu_per_s, 1e6)?;
        if let Some(kr) = k.k_mu_reversal_per_s {
            c.positive("control.k_mu_reversal_per_s", kr, 1e6)?;
        }
        c.positive("control.reversal_window_s", k.reversal_window_s, 10.0)?;
        if let Some(lead_s) = k.setpoint_lead_s {
            c.range("control.setpoint_lead_s", lead_s, 0.0, 0.1, false)?;
        }
        c.count(
            "control.max_missed_cycles",
            k.max_missed_cycles,
            1,
            1_000_000,
        )?;
        c.count(
            "control.overrun_window_cycles",
            k.overrun_window_cycles,
            1,
            1_000_000,
        )?;
        c.positive("control.overrun_max_fraction", k.overrun_max_fraction, 1.0)?;
        c.range("control.bitrate_bit_s", k.bitrate_bit_s, 10e3, 8e6, false)?;
        c.range(
            "control.data_bitrate_bit_s",
            k.data_bitrate_bit_s,
            k.bitrate_bit_s,
            12e6,
            false,
        )?;
        c.range(
            "control.stop_timeout_s",
            k.stop_timeout_s,
            *ServerConfig::STOP_TIMEOUT_RANGE_S.start(),
            *ServerConfig::STOP_TIMEOUT_RANGE_S.end(),
            false,
        )?;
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
            c.range(key, value, 0.0, 1e6, false)?;
        }
        c.positive(
            "model.link_inertia_kg_m2 + model.rotor_inertia_kg_m2",
            m.link_inertia_kg_m2 + m.rotor_inertia_kg_m2,
            1e6,
        )?;
        if let Some(fm) = &self.friction_model {
            fm.validate()
                .map_err(|e| c.invalid("friction_model", "", e.to_string()))?;
        }
        collision::check(&c, self)?;
        if let Some(t) = self.mit.torque_limit_nm {
            c.positive("mit.torque_limit_nm", t, 1e4)?;
        }
        MitRanges::preset(&self.mit.preset)
            .map_err(|e| c.invalid("mit.preset", &self.mit.preset, e.to_string()))?;
        let m = &self.moteus;
        c.count("moteus.source_id", u32::from(m.source_id), 0, 126)?;
        c.count("moteus.can_prefix", u32::from(m.can_prefix), 0, 0x1FFF)?;
        c.positive("moteus.torque_limit_nm", m.torque_limit_nm, 1e4)?;
        c.positive("moteus.kp_nm_per_rev", m.kp_nm_per_rev, 1e6)?;
        c.positive("moteus.kd_nm_s_per_rev", m.kd_nm_s_per_rev, 1e6)?;
        let l = &self.limits;
        if let Some([lo, hi]) = l.position_rad {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(c.invalid(
                    "limits.position_rad",
                    format!("[{lo}, {hi}]"),
                    "must be [min, max] with min < max, in rad".into(),
                ));
            }
        }
        c.positive("limits.velocity_rad_s", l.velocity_rad_s, 1e4)?;
        c.positive("limits.following_error_rad", l.following_error_rad, 1e3)?;
        c.positive("limits.following_error_rad_s", l.following_error_rad_s, 1e4)?;
        if let Some(a) = l.max_feedback_age_s {
            c.positive("limits.max_feedback_age_s", a, 10.0)?;
        }
        if let Some(a) = l.max_accel_rad_s2 {
            c.positive("limits.max_accel_rad_s2", a, 1e9)?;
        }
        c.positive("limits.velocity_noise_rad_s", l.velocity_noise_rad_s, 1e3)?;
        if let Some(arm) = &self.arm {
            arm.validate(origin, &self.drive.units, self.drive.current_limit_a)?;
        }
        if let Some(table) = &self.sim {
            check_sim_section(&c, table)?;
        }
        Ok(())
    }

    /// What node `node_id`'s drive can be asked for: the ODrive current limit through the
    /// gear, or the MIT torque range with the kp and kd ranges.
    pub fn drive_reach(
        &self,
        protocol: DriveProtocol,
        node_id: u8,
    ) -> Result<DriveReach, ConfigError> {
        let drive = self.drive_of(node_id);
        Ok(match protocol {
            DriveProtocol::Mit | DriveProtocol::Damiao => {
                DriveReach::mit(&self.mit_ranges_of(node_id)?)
            }
            _ => DriveReach::odrive(
                drive
                    .units
                    .link_torque_from_current_nm(drive.current_limit_a),
            ),
        })
    }

    /// Node `node_id`'s protocol: for an arm joint its own (`protocol` of its
    /// `[[arm.joints]]` entry) or else the arm's (`[arm] protocol`), else `default`
    /// (`--protocol`).
    pub fn protocol_of(&self, default: DriveProtocol, node_id: u8) -> DriveProtocol {
        self.protocol_choice_of(default.into(), node_id).assumed()
    }

    /// What node `node_id`'s protocol is said to be, as [`GatewayConfig::protocol_of`] finds
    /// it, before its drive has been asked: `odrive` leaves the firmware open.
    pub fn protocol_choice_of(&self, default: ProtocolChoice, node_id: u8) -> ProtocolChoice {
        self.arm
            .as_ref()
            .and_then(|arm| arm.joint_protocol(node_id, default))
            .unwrap_or(default)
    }

    /// Node `node_id`'s drive: `[drive]`, with what its `[[arm.joints]]` entry says instead.
    pub fn drive_of(&self, node_id: u8) -> DriveConfig {
        let mut drive = self.drive.clone();
        if let Some(arm) = &self.arm {
            if let Some(i) = arm.joints.iter().position(|j| j.node == node_id) {
                drive.units = arm.units(i, &self.drive.units);
                drive.current_limit_a = arm.joints[i]
                    .current_limit_a
                    .unwrap_or(drive.current_limit_a);
            }
        }
        drive
    }

    /// Why the watchdog of node `node_id` will not be armed for a run, with how to arm it;
    /// `None` where it will be.
    pub fn watchdog_note(&self, protocol: DriveProtocol, node_id: u8) -> Option<String> {
        let protocol = self.protocol_of(protocol, node_id);
        crate::session::watchdog_unavailable(protocol, node_id, self.drive.endpoints_file.is_some())
            .map(|w| w.to_string())
    }

    /// The PD gains of `[control]`.
    pub fn gains(&self) -> Gains {
        Gains {
            ki_per_s3: self.control.ki_per_s3,
            ..Gains::critically_damped(self.control.bandwidth_hz)
        }
    }
}

#[cfg(feature = "sim")]
fn check_sim_section(c: &Check<'_>, table: &toml::Table) -> Result<(), ConfigError> {
    crate::bus::sim::SimSection::from_table(table)
        .map(|_| ())
        .map_err(|e| c.invalid("sim", "", e.to_string()))
}

#[cfg(not(feature = "sim"))]
fn check_sim_section(c: &Check<'_>, _table: &toml::Table) -> Result<(), ConfigError> {
    Err(c.invalid(
        "sim",
        "",
        "[sim] configures the embedded simulated joint, and this gateway was built without it (the `sim` feature)".into(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_file_is_the_reference_bench_joint() {
        let c = GatewayConfig::from_toml_str("", "test").unwrap();
        assert_eq!(c, GatewayConfig::default());
        assert_eq!(c.control.rate_hz, 1000.0);
        assert!((c.model.rotor_inertia_kg_m2 - 0.25).abs() < 1e-12);
    }

    #[test]
    fn bad_values_name_their_key_and_range() {
        for (text, key) in [
            ("[control]\nrate_hz = -5\n", "control.rate_hz"),
            ("[control]\nrate_hz = 1e9\n", "control.rate_hz"),
            ("[drive]\ncurrent_limit_a = 1e40\n", "drive.current_limit_a"),
            (
                "[control]\nmax_missed_cycles = 0\n",
                "control.max_missed_cycles",
            ),
            (
                "[limits]\nposition_rad = [1.0, -1.0]\n",
                "limits.position_rad",
            ),
            (
                "[limits]\nposition_rad = [-1.0, 1.0, 5.0]\n",
                "position_rad",
            ),
            ("[mit]\npreset = \"ak99\"\n", "mit.preset"),
        ] {
            let e = GatewayConfig::from_toml_str(text, "f.toml")
                .unwrap_err()
                .to_string();
            assert!(e.contains(key) && e.contains("f.toml"), "{text}: {e}");
        }
        let e = GatewayConfig::from_toml_str("[control]\nrate = 5\n", "f.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("rate"), "{e}");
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

    #[test]
    fn only_regular_files_are_read() {
        let err = GatewayConfig::load(Path::new("/")).unwrap_err().to_string();
        assert!(err.contains("not a regular file"), "{err}");
    }
}
