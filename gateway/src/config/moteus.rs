//! `[moteus]`: the host's side of mjbots moteus drives: how it addresses them, the resolution
//! of what it sends and asks for, and the drive's own position gains that its commands scale.
//!
//! ```toml
//! [moteus]
//! source_id = 0              # the host's id in the arbitration id (0–126)
//! can_prefix = 0             # the drives' can.prefix (0–8191)
//! brs = true                 # data phase at [control] data_bitrate_bit_s
//! query_resolution = "f32"   # position, velocity, torque, q current: "int16", "int32" or "f32"
//! command_resolution = "f32" # a command's fields
//! torque_limit_nm = 100.0    # the largest torque a command allows, at the output
//! kp_nm_per_rev = 4.0        # the drive's servo.pid_position.kp
//! kd_nm_s_per_rev = 0.05     # and kd: the drive's loop scales them
//! ```

use canjoint_protocol::moteus::{PositionResolution, QueryResolution, Resolution};
use serde::{Deserialize, Serialize};

/// A register type the configuration may choose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MoteusResolution {
    /// 2-byte integers (position 0.1 mrev, velocity 0.25 mrev/s, torque 0.01 N·m).
    Int16,
    /// 4-byte integers.
    Int32,
    /// 4-byte floats, unscaled.
    F32,
}

impl From<MoteusResolution> for Resolution {
    fn from(r: MoteusResolution) -> Self {
        match r {
            MoteusResolution::Int16 => Resolution::Int16,
            MoteusResolution::Int32 => Resolution::Int32,
            MoteusResolution::F32 => Resolution::F32,
        }
    }
}

/// `[moteus]`: host-side moteus settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MoteusHostConfig {
    /// The host's source id in the arbitration id (0–126).
    pub source_id: u8,
    /// The drives' `can.prefix` (0–8191).
    pub can_prefix: u16,
    /// Frames switch to the data bitrate (BRS).
    pub brs: bool,
    /// The resolution of position, velocity, torque and q current in each query.
    pub query_resolution: MoteusResolution,
    /// The resolution of a command's fields.
    pub command_resolution: MoteusResolution,
    /// The largest torque a command allows (its maximum-torque field), N·m at the output.
    pub torque_limit_nm: f64,
    /// The drive's configured `servo.pid_position.kp`, N·m/rev: a command's kp_scale is of it.
    pub kp_nm_per_rev: f64,
    /// The drive's configured `servo.pid_position.kd`, N·m·s/rev.
    pub kd_nm_s_per_rev: f64,
}

impl Default for MoteusHostConfig {
    /// Host 0, no prefix, BRS on, f32 throughout, the firmware's default gains, and 100 N·m,
    /// which covers the reference bench joint's 90 N·m (as `[mit]`'s default does): set it to
    /// the drive's own limit.
    fn default() -> Self {
        MoteusHostConfig {
            source_id: 0,
            can_prefix: 0,
            brs: true,
            query_resolution: MoteusResolution::F32,
            command_resolution: MoteusResolution::F32,
            torque_limit_nm: 100.0,
            kp_nm_per_rev: 4.0,
            kd_nm_s_per_rev: 0.05,
        }
    }
}

impl MoteusHostConfig {
    /// What each poll asks for: mode, position, velocity, torque and q current at
    /// `query_resolution`, voltage, temperature and fault as int8.
    pub fn query(&self) -> QueryResolution {
        let r = Some(Resolution::from(self.query_resolution));
        QueryResolution {
            position: r,
            velocity: r,
            torque: r,
            q_current: r,
            ..QueryResolution::default()
        }
    }

    /// The resolution of every field a command writes.
    pub fn command(&self) -> PositionResolution {
        PositionResolution::all(self.command_resolution.into())
    }
}
