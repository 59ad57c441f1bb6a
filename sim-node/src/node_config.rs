//! The emulated drive's settings (`[node]` of the sim-node TOML file) and the combined file
//! (`[plant]` = [`PlantConfig`], `[node]` = [`NodeConfig`], `[bus]` = [`BusConfig`]).
//!
//! ```toml
//! [plant.joint]
//! payload_kg = 1.0
//!
//! [bus]
//! latency_s = 0.001             # one way, each direction (a USB-CAN adapter's); default 0
//!
//! [node]
//! watchdog_timeout_s = 0.2      # 0 = off (the firmware's default)
//! reboot_delay_s = 0.2
//! motor_calibration_s = 1.0     # MOTOR_CALIBRATION's duration
//! encoder_calibration_s = 2.0   # ENCODER_OFFSET_CALIBRATION's (and the other encoder ones')
//! model = "rs-03"               # a RobStride's model: rs-00 … rs-06, el-05
//!
//! [node.cyclic]                 # periods in s, 0 = off; absent = the profile's sim default
//! heartbeat_s = 0.1
//! encoder_s = 0.001
//!
//! [node.controller]             # ODrive units: turns, turn/s, motor-side N·m
//! vel_limit_turn_s = 50.0
//!
//! [node.mit]
//! preset = "ak80-6-v2"
//! torque_limit_nm = 100.0
//! reply_id = 0                  # the master id replies go under, or "motor"
//!
//! [node.moteus]                 # output shaft: rev, rev/s, N·m
//! control_rate_hz = 30000.0     # the position loop's rate
//! kp_nm_per_rev = 4.0           # servo.pid_position.kp (the firmware's default)
//! kd_nm_s_per_rev = 0.05        # servo.pid_position.kd
//! default_timeout_s = 0.1       # servo.default_timeout_s
//! timeout_mode = "zero-velocity" # or "stop"
//!
//! [node.robstride]              # RobStride and CyberGear
//! can_timeout_s = 0.0           # the CAN timeout at power-up, 0 = off
//! host_id = 0xFD                # where operation-control feedback goes until a host names itself
//! ```
//!
//! Sim defaults of the cyclic messages (they differ from the firmware's on purpose, so that a
//! 1 kHz loop gets feedback every cycle over socketcand, where there are no remote frames):
//!
//! | message | `odrive-0.6` | `odrive-0.5` |
//! |---|---|---|
//! | heartbeat | 100 ms | 100 ms |
//! | encoder estimates, Iq | 1 ms | 1 ms (firmware: encoder 10 ms, Iq off) |
//! | torques | off (the gateway does not use them; at 1 ms they would take 12 % of 1 Mbit/s) | — (0x1C is Get_ADC_Voltage) |
//! | temperature, bus voltage/current | 100 ms | off (0x15 is sensorless estimates) |
//! | error | off | — |

use std::path::Path;

use serde::{Deserialize, Serialize};

use canjoint_dynamics::small_file::SmallFileError;
use canjoint_protocol::mit::{MitRanges, ReplyId, ReplyVariant};
use canjoint_protocol::odrive::Profile;
use canjoint_protocol::robstride::Model;

use crate::bus_config::BusConfig;
use crate::config_file::read_config_file;
use crate::plant::{ConfigError, PlantConfig};

/// A sim-node configuration that cannot be used; the message names the key and the value.
#[derive(Debug, thiserror::Error)]
pub enum SimConfigError {
    /// A node setting out of range; `key` is its TOML path, e.g. `node.cyclic.heartbeat_s`.
    #[error("invalid {key} = {value}: {reason}")]
    Invalid {
        /// The TOML path of the setting, e.g. `node.cyclic.heartbeat_s`.
        key: String,
        /// The offending value as text.
        value: String,
        /// What the value must be instead, e.g. `must be a finite number ≥ 0`.
        reason: String,
    },
    /// The plant section is invalid.
    #[error(transparent)]
    Plant(#[from] ConfigError),
    /// The TOML text is malformed or has an unknown key.
    #[error("cannot parse sim-node configuration {origin}: {source}")]
    Parse {
        /// Where the text came from (a file path, or the caller's label).
        origin: String,
        /// The TOML parser's error, with line and column.
        source: Box<toml::de::Error>,
    },
    /// The file cannot be read.
    #[error("cannot read sim-node configuration {path}: {source}")]
    Io {
        /// The path as given.
        path: String,
        /// The error from reading it (or why it was not read: not a regular file, too large).
        source: SmallFileError,
    },
}

fn invalid(key: &str, value: impl ToString, reason: &str) -> SimConfigError {
    SimConfigError::Invalid {
        key: key.to_owned(),
        value: value.to_string(),
        reason: reason.to_owned(),
    }
}

/// Cyclic message periods in s (0 = off); `None` takes the profile's sim default (module docs).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CyclicConfig {
    /// Heartbeat (0x01: axis state and error), s, ≥ 0. Sim default 0.1.
    pub heartbeat_s: Option<f64>,
    /// Encoder estimates (0x09: position, velocity), s, ≥ 0. Sim default 0.001.
    pub encoder_s: Option<f64>,
    /// Iq setpoint and measurement (0x14), s, ≥ 0. Sim default 0.001.
    pub iq_s: Option<f64>,
    /// Torque target and estimate (0x1C), s, ≥ 0; fw 0.6 only. Sim default 0 (off).
    pub torques_s: Option<f64>,
    /// Active errors and disarm reason (0x03), s, ≥ 0; fw 0.6 only. Sim default 0 (off).
    pub error_s: Option<f64>,
    /// FET and motor temperature (0x15), s, ≥ 0; fw 0.6 only. Sim default 0.1.
    pub temperature_s: Option<f64>,
    /// DC bus voltage and current (0x17), s, ≥ 0. Sim default 0.1 for fw 0.6, 0 (off) for fw 0.5.
    pub bus_voltage_s: Option<f64>,
}

/// Resolved cyclic periods in s; 0 = off.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct CyclicPeriods {
    pub heartbeat_s: f64,
    pub encoder_s: f64,
    pub iq_s: f64,
    pub torques_s: f64,
    pub error_s: f64,
    pub temperature_s: f64,
    pub bus_voltage_s: f64,
}

impl CyclicConfig {
    /// The periods for `profile`, defaults filled in; messages `profile` lacks are off.
    pub(crate) fn periods(&self, profile: Profile) -> CyclicPeriods {
        let v06 = profile == Profile::Fw06;
        let only_v06 =
            |value: Option<f64>, default_s: f64| if v06 { value.unwrap_or(default_s) } else { 0.0 };
        CyclicPeriods {
            heartbeat_s: self.heartbeat_s.unwrap_or(0.1),
            encoder_s: self.encoder_s.unwrap_or(0.001),
            iq_s: self.iq_s.unwrap_or(0.001),
            torques_s: only_v06(self.torques_s, 0.0),
            error_s: only_v06(self.error_s, 0.0),
            temperature_s: only_v06(self.temperature_s, 0.1),
            bus_voltage_s: self.bus_voltage_s.unwrap_or(if v06 { 0.1 } else { 0.0 }),
        }
    }

    fn validate(&self) -> Result<(), SimConfigError> {
        let fields = [
            ("heartbeat_s", self.heartbeat_s),
            ("encoder_s", self.encoder_s),
            ("iq_s", self.iq_s),
            ("torques_s", self.torques_s),
            ("error_s", self.error_s),
            ("temperature_s", self.temperature_s),
            ("bus_voltage_s", self.bus_voltage_s),
        ];
        for (name, value) in fields {
            if let Some(period_s) = value {
                non_negative(&format!("node.cyclic.{name}"), period_s)?;
            }
        }
        Ok(())
    }
}

/// The ODrive controller's settings, in ODrive units (motor side).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// Position gain, (turn/s)/turn. Default 20 (ODrive's).
    pub pos_gain_turn_s_per_turn: f64,
    /// Velocity gain, N·m/(turn/s). Default 1/6 (ODrive's).
    pub vel_gain_nm_s_per_turn: f64,
    /// Velocity integrator gain, N·m/turn. Default 1/3 (ODrive's).
    pub vel_integrator_gain_nm_per_turn: f64,
    /// Velocity limit, turn/s (motor). Default 50 (≈ 6.3 rad/s at the link with N = 50).
    pub vel_limit_turn_s: f64,
    /// Overspeed error when |vel| > tolerance · vel_limit. Default 1.2 (ODrive's).
    pub vel_limit_tolerance: f64,
    /// Current limit, A; absent = the plant's `motor.current_max_a`.
    pub current_limit_a: Option<f64>,
    /// Torque mode limits the torque so that |vel| stays under vel_limit. Default true.
    pub enable_torque_mode_vel_limit: bool,
    /// Raise VELOCITY_LIMIT_VIOLATION (fw 0.5: CONTROLLER_FAILED/OVERSPEED) above the tolerance. Default true.
    pub enable_overspeed_error: bool,
    /// Bandwidth of the POS_FILTER input mode's second-order filter, 1/s, ≥ 0. Default 2
    /// (ODrive's `input_filter_bandwidth`).
    pub input_filter_bandwidth_per_s: f64,
    /// Rate of the VEL_RAMP input mode, turn/s², ≥ 0. Default 1 (ODrive's `vel_ramp_rate`).
    pub vel_ramp_rate_turn_s2: f64,
    /// Load inertia behind the input modes' torque feed-forward, N·m/(turn/s²), ≥ 0
    /// (Set_Traj_Inertia sets it). Default 0 (ODrive's `inertia`).
    pub inertia_nm_per_turn_s2: f64,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        ControllerConfig {
            pos_gain_turn_s_per_turn: 20.0,
            vel_gain_nm_s_per_turn: 1.0 / 6.0,
            vel_integrator_gain_nm_per_turn: 1.0 / 3.0,
            vel_limit_turn_s: 50.0,
            vel_limit_tolerance: 1.2,
            current_limit_a: None,
            enable_torque_mode_vel_limit: true,
            enable_overspeed_error: true,
            input_filter_bandwidth_per_s: 2.0,
            vel_ramp_rate_turn_s2: 1.0,
            inertia_nm_per_turn_s2: 0.0,
        }
    }
}

impl ControllerConfig {
    fn validate(&self) -> Result<(), SimConfigError> {
        non_negative(
            "node.controller.pos_gain_turn_s_per_turn",
            self.pos_gain_turn_s_per_turn,
        )?;
        non_negative(
            "node.controller.vel_gain_nm_s_per_turn",
            self.vel_gain_nm_s_per_turn,
        )?;
        non_negative(
            "node.controller.vel_integrator_gain_nm_per_turn",
            self.vel_integrator_gain_nm_per_turn,
        )?;
        positive("node.controller.vel_limit_turn_s", self.vel_limit_turn_s)?;
        if !(self.vel_limit_tolerance >= 1.0 && self.vel_limit_tolerance.is_finite()) {
            return Err(invalid(
                "node.controller.vel_limit_tolerance",
                self.vel_limit_tolerance,
                "must be ≥ 1",
            ));
        }
        if let Some(current_a) = self.current_limit_a {
            positive("node.controller.current_limit_a", current_a)?;
        }
        non_negative(
            "node.controller.input_filter_bandwidth_per_s",
            self.input_filter_bandwidth_per_s,
        )?;
        non_negative(
            "node.controller.vel_ramp_rate_turn_s2",
            self.vel_ramp_rate_turn_s2,
        )?;
        non_negative(
            "node.controller.inertia_nm_per_turn_s2",
            self.inertia_nm_per_turn_s2,
        )
    }
}

/// MIT motor settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MitConfig {
    /// Range preset of the packed fields (`canjoint_protocol::mit::MitRanges::preset`). Default `ak80-6-v2`.
    pub preset: String,
    /// Overrides the preset's torque range ±T, N·m (link side). Default 100: the default plant
    /// reaches η·N·K_t·I_max = 90 N·m, beyond the AK80-6's ±12 N·m.
    pub torque_limit_nm: Option<f64>,
    /// Reply layout: `cubemars` (8 bytes, with temperature and error; default),
    /// `with-temperature` (7 bytes) or `mini-cheetah` (6 bytes).
    pub reply: String,
    /// Without a command for this long the motor zeroes kp, kd and t_ff, s; 0 = never. Default
    /// 0.5. A Damiao motor disables itself instead and reports COMMUNICATION_LOST.
    pub command_timeout_s: f64,
    /// The CAN id the replies go out under: a master id (default 0; a Damiao motor's MST_ID),
    /// or `"motor"` for the motor's own id.
    pub reply_id: ReplyId,
}

impl MitConfig {
    /// The field ranges: the preset, with the torque range overridden if configured.
    pub fn ranges(&self) -> Result<MitRanges, SimConfigError> {
        let preset = MitRanges::preset(&self.preset)
            .map_err(|e| invalid("node.mit.preset", &self.preset, &e.to_string()))?;
        let Some(torque_nm) = self.torque_limit_nm else {
            return Ok(preset);
        };
        MitRanges::custom(
            preset.p_max_rad,
            preset.v_max_rad_s,
            torque_nm as f32,
            preset.kp_max,
            preset.kd_max,
        )
        .map_err(|e| invalid("node.mit.torque_limit_nm", torque_nm, &e.to_string()))
    }

    /// The reply layout named by `reply`.
    pub fn reply_variant(&self) -> Result<ReplyVariant, SimConfigError> {
        match self.reply.as_str() {
            "cubemars" => Ok(ReplyVariant::CubeMars),
            "with-temperature" => Ok(ReplyVariant::WithTemperature),
            "mini-cheetah" => Ok(ReplyVariant::MiniCheetah),
            other => Err(invalid(
                "node.mit.reply",
                other,
                "expected cubemars, with-temperature or mini-cheetah",
            )),
        }
    }
}

impl Default for MitConfig {
    fn default() -> Self {
        MitConfig {
            preset: "ak80-6-v2".into(),
            torque_limit_nm: Some(100.0),
            reply: "cubemars".into(),
            command_timeout_s: 0.5,
            reply_id: ReplyId::default(),
        }
    }
}

/// What an emulated moteus does when its watchdog expires (`servo.timeout_mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum MoteusTimeoutMode {
    /// Damp toward zero velocity with the configured kd, the torque capped at
    /// `timeout_max_torque_nm` (the firmware's default, mode 12).
    #[default]
    ZeroVelocity,
    /// No torque (mode 0's behaviour).
    Stop,
}

/// moteus settings (`[node.moteus]`), in the drive's units at its output shaft: rev, rev/s,
/// N·m.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MoteusConfig {
    /// Rate of the position loop, Hz, in 1 000–100 000. Default 30 000 (the firmware runs it
    /// at 15–30 kHz, its PWM rate capped at 30 kHz). The plant integrates at least as fast.
    pub control_rate_hz: f64,
    /// Position gain `servo.pid_position.kp`, N·m/rev, ≥ 0. Default 4 (the firmware's).
    pub kp_nm_per_rev: f64,
    /// Velocity gain `servo.pid_position.kd`, N·m/(rev/s), ≥ 0. Default 0.05 (the firmware's).
    pub kd_nm_s_per_rev: f64,
    /// Torque limit, N·m, > 0; absent: the plant's current limit times its torque per amp.
    pub max_torque_nm: Option<f64>,
    /// Watchdog timeout of a position command that does not set one (`servo.default_timeout_s`),
    /// s, > 0. Default 0.1.
    pub default_timeout_s: f64,
    /// What the drive does once the watchdog expired (`zero-velocity` or `stop`).
    pub timeout_mode: MoteusTimeoutMode,
    /// Torque cap of the zero-velocity damping after a timeout, N·m, ≥ 0. Default 5.
    pub timeout_max_torque_nm: f64,
    /// Phase resistance the shorted windings of brake mode carry the back-EMF current
    /// through, Ω, > 0. Default 0.05 (the default plant's).
    pub phase_resistance_ohm: f64,
    /// The 13-bit `can.prefix`, 0–8191. Default 0.
    pub can_prefix: u16,
}

impl Default for MoteusConfig {
    fn default() -> Self {
        MoteusConfig {
            control_rate_hz: 30_000.0,
            kp_nm_per_rev: 4.0,
            kd_nm_s_per_rev: 0.05,
            max_torque_nm: None,
            default_timeout_s: 0.1,
            timeout_mode: MoteusTimeoutMode::default(),
            timeout_max_torque_nm: 5.0,
            phase_resistance_ohm: 0.05,
            can_prefix: 0,
        }
    }
}

impl MoteusConfig {
    fn validate(&self) -> Result<(), SimConfigError> {
        if !(1e3..=1e5).contains(&self.control_rate_hz) {
            return Err(invalid(
                "node.moteus.control_rate_hz",
                self.control_rate_hz,
                "must be in 1000..=100000 Hz",
            ));
        }
        non_negative("node.moteus.kp_nm_per_rev", self.kp_nm_per_rev)?;
        non_negative("node.moteus.kd_nm_s_per_rev", self.kd_nm_s_per_rev)?;
        if let Some(torque_nm) = self.max_torque_nm {
            positive("node.moteus.max_torque_nm", torque_nm)?;
        }
        positive("node.moteus.default_timeout_s", self.default_timeout_s)?;
        non_negative(
            "node.moteus.timeout_max_torque_nm",
            self.timeout_max_torque_nm,
        )?;
        positive(
            "node.moteus.phase_resistance_ohm",
            self.phase_resistance_ohm,
        )?;
        if self.can_prefix > 0x1FFF {
            return Err(invalid(
                "node.moteus.can_prefix",
                self.can_prefix,
                "must be in 0..=8191 (13 bits)",
            ));
        }
        Ok(())
    }
}

/// RobStride / CyberGear settings (`[node.robstride]`); the model is `[node] model`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobstrideConfig {
    /// The CAN timeout the motor powers up with, s, ≥ 0 (0: off, the factory default): a
    /// RobStride's saved `canTimeout` (0x7028, which the host may change), a CyberGear's
    /// `CAN_TIMEOUT` (set with the vendor's tool; not a type-17/18 parameter). At most
    /// 100 000 steps of 50 µs (5 s).
    pub can_timeout_s: f64,
    /// The host id feedback to operation control goes to until a request that names one
    /// (any other type) has arrived. Default 0xFD.
    pub host_id: u8,
}

impl Default for RobstrideConfig {
    fn default() -> Self {
        RobstrideConfig {
            can_timeout_s: 0.0,
            host_id: 0xFD,
        }
    }
}

impl RobstrideConfig {
    /// Longest CAN timeout, s (100 000 steps of 50 µs).
    pub const MAX_CAN_TIMEOUT_S: f64 = 5.0;

    fn validate(&self) -> Result<(), SimConfigError> {
        if !(0.0..=Self::MAX_CAN_TIMEOUT_S).contains(&self.can_timeout_s) {
            return Err(invalid(
                "node.robstride.can_timeout_s",
                self.can_timeout_s,
                "must be in 0..=5 s (0: off)",
            ));
        }
        Ok(())
    }
}

/// The emulated drive's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NodeConfig {
    /// ODrive watchdog timeout in s; 0 = off (the firmware's default). Runs in closed loop only.
    pub watchdog_timeout_s: f64,
    /// Time a rebooting drive stays silent, s, ≥ 0. Default 0.2.
    pub reboot_delay_s: f64,
    /// Time the motor calibration takes, s, ≥ 0. Default 1.0 (a real drive takes a few
    /// seconds; shorter here, so tests are quick).
    pub motor_calibration_s: f64,
    /// Time an encoder calibration (offset, index search, direction, hall) or anticogging
    /// calibration takes, s, ≥ 0. Default 2.0.
    pub encoder_calibration_s: f64,
    /// Periods of the ODrive's cyclic messages (`[node.cyclic]`).
    pub cyclic: CyclicConfig,
    /// The ODrive controller's gains and limits (`[node.controller]`).
    pub controller: ControllerConfig,
    /// The MIT motor's settings (`[node.mit]`); ignored by ODrive nodes.
    pub mit: MitConfig,
    /// The moteus's settings (`[node.moteus]`); ignored by other nodes.
    pub moteus: MoteusConfig,
    /// The RobStride model (`rs-00` … `rs-06`, `el-05`), which fixes the operation-control
    /// ranges. Default `rs-03`. A CyberGear node is a CyberGear whatever this says.
    pub model: String,
    /// The RobStride / CyberGear settings (`[node.robstride]`).
    pub robstride: RobstrideConfig,
}

impl Default for NodeConfig {
    fn default() -> Self {
        NodeConfig {
            watchdog_timeout_s: 0.0,
            reboot_delay_s: 0.2,
            motor_calibration_s: 1.0,
            encoder_calibration_s: 2.0,
            cyclic: CyclicConfig::default(),
            controller: ControllerConfig::default(),
            mit: MitConfig::default(),
            moteus: MoteusConfig::default(),
            model: "rs-03".into(),
            robstride: RobstrideConfig::default(),
        }
    }
}

impl NodeConfig {
    /// Checks every value; the error names the first offending key.
    pub fn validate(&self) -> Result<(), SimConfigError> {
        non_negative("node.watchdog_timeout_s", self.watchdog_timeout_s)?;
        non_negative("node.reboot_delay_s", self.reboot_delay_s)?;
        non_negative("node.motor_calibration_s", self.motor_calibration_s)?;
        non_negative("node.encoder_calibration_s", self.encoder_calibration_s)?;
        non_negative("node.mit.command_timeout_s", self.mit.command_timeout_s)?;
        if let Some(torque_nm) = self.mit.torque_limit_nm {
            positive("node.mit.torque_limit_nm", torque_nm)?;
        }
        self.mit.ranges()?;
        self.mit.reply_variant()?;
        self.cyclic.validate()?;
        self.moteus.validate()?;
        self.robstride.validate()?;
        self.robstride_model()?;
        self.controller.validate()
    }

    /// The RobStride model `model` names; the CyberGear is refused here (it is a protocol of
    /// its own, `cybergear`).
    pub fn robstride_model(&self) -> Result<Model, SimConfigError> {
        match Model::from_name(&self.model) {
            Ok(model) if !model.is_cybergear() => Ok(model),
            Ok(_) => Err(invalid(
                "node.model",
                &self.model,
                "is a protocol of its own: run the node as cybergear",
            )),
            Err(err) => Err(invalid("node.model", &self.model, &err.to_string())),
        }
    }
}

fn non_negative(key: &str, value: f64) -> Result<(), SimConfigError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(invalid(key, value, "must be a finite number ≥ 0"))
    }
}

fn positive(key: &str, value: f64) -> Result<(), SimConfigError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(invalid(key, value, "must be a finite number > 0"))
    }
}

/// The whole sim-node file: `[plant]`, `[node]` and `[bus]`, each optional.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// The physical plant (`[plant]`); absent = [`PlantConfig::default`].
    pub plant: PlantConfig,
    /// The emulated drive (`[node]`); absent = [`NodeConfig::default`].
    pub node: NodeConfig,
    /// The simulated bus (`[bus]`); absent = [`BusConfig::default`] (no latency).
    pub bus: BusConfig,
}

impl SimConfig {
    /// Parses and validates a TOML document (`origin` names it in errors).
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, SimConfigError> {
        let config: SimConfig = toml::from_str(text).map_err(|source| SimConfigError::Parse {
            origin: origin.to_owned(),
            source: Box::new(source),
        })?;
        config.plant.validate()?;
        config.node.validate()?;
        config.bus.validate()?;
        Ok(config)
    }

    /// Reads (a regular file of at most
    /// [`MAX_CONFIG_FILE_BYTES`](crate::config_file::MAX_CONFIG_FILE_BYTES)), parses and
    /// validates a file.
    pub fn load(path: &Path) -> Result<Self, SimConfigError> {
        let text = read_config_file(path).map_err(|source| SimConfigError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_file_gives_defaults() {
        let config = SimConfig::from_toml_str("", "test").unwrap();
        assert_eq!(config, SimConfig::default());
        let periods = config.node.cyclic.periods(Profile::Fw06);
        assert_eq!(periods.heartbeat_s, 0.1);
        assert_eq!(periods.encoder_s, 0.001);
        assert_eq!(periods.torques_s, 0.0);
        let v05 = config.node.cyclic.periods(Profile::Fw05);
        assert_eq!(
            (v05.iq_s, v05.torques_s, v05.temperature_s),
            (0.001, 0.0, 0.0)
        );
    }

    #[test]
    fn reads_both_sections() {
        let text = "[plant.joint]\npayload_kg = 1.5\n[node]\nwatchdog_timeout_s = 0.2\n[node.cyclic]\nheartbeat_s = 0.05\n";
        let config = SimConfig::from_toml_str(text, "test").unwrap();
        assert_eq!(config.plant.joint.payload_kg, 1.5);
        assert_eq!(config.node.watchdog_timeout_s, 0.2);
        assert_eq!(config.node.cyclic.periods(Profile::Fw06).heartbeat_s, 0.05);
    }

    #[test]
    fn the_bus_latency_is_read_and_checked() {
        let config = SimConfig::from_toml_str("[bus]\nlatency_s = 0.001\n", "test").unwrap();
        assert_eq!(config.bus.latency_s, 0.001);
        for (text, value) in [
            ("[bus]\nlatency_s = 0.25\n", "0.25"),
            ("[bus]\nlatency_s = -0.001\n", "-0.001"),
        ] {
            let err = SimConfig::from_toml_str(text, "test")
                .unwrap_err()
                .to_string();
            assert!(
                err.contains("bus.latency_s") && err.contains(value),
                "{err}"
            );
        }
        let unknown = SimConfig::from_toml_str("[bus]\nlatency_ms = 1\n", "test").unwrap_err();
        assert!(unknown.to_string().contains("latency_ms"), "{unknown}");
    }

    #[test]
    fn errors_name_the_key() {
        for (text, key) in [
            (
                "[node]\nwatchdog_timeout_s = -1.0\n",
                "node.watchdog_timeout_s",
            ),
            ("[node.cyclic]\nencoder_s = nan\n", "node.cyclic.encoder_s"),
            (
                "[node.controller]\nvel_limit_turn_s = 0.0\n",
                "node.controller.vel_limit_turn_s",
            ),
            (
                "[node.controller]\nvel_limit_tolerance = 0.5\n",
                "node.controller.vel_limit_tolerance",
            ),
            ("[node]\nwatchdog = 1.0\n", "watchdog"),
            ("[plant.joint]\ngear_ratio = 0.0\n", "joint.gear_ratio"),
            ("[node.mit]\npreset = \"ak99\"\n", "node.mit.preset"),
            ("[node.mit]\nreply = \"long\"\n", "node.mit.reply"),
        ] {
            let err = SimConfig::from_toml_str(text, "test")
                .unwrap_err()
                .to_string();
            assert!(err.contains(key), "{err}");
        }
    }
}
