//! What clients ask the joint server to do. Commands are values; the CLI's experiments, the
//! `serve` command's JSON lines and any embedding program send the same ones.
//!
//! In JSON (one object per line for `gateway serve`), `cmd` names the command and the other
//! keys are its fields, link-side SI units in their names:
//!
//! ```
//! use canjoint_gateway::server::Command;
//!
//! let step: Command = serde_json::from_str(r#"{"cmd":"step","vel_rad_s":0.2,"duration_s":2}"#).unwrap();
//! assert!(matches!(step, Command::Step { vel_rad_s, .. } if vel_rad_s == 0.2));
//! let bad = serde_json::from_str::<Command>(r#"{"cmd":"step","velocity":0.2}"#);
//! assert!(bad.unwrap_err().to_string().contains("unknown field `velocity`"));
//! ```

use serde::{Deserialize, Serialize};

use crate::controller::Compensation;
use crate::trajectory::Trajectory;

/// What a joint does when a motion ends or nothing is asked of it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[non_exhaustive]
pub enum IdleBehaviour {
    /// Hold the position with friction compensation (the default).
    #[default]
    Hold,
    /// Stay in closed loop with zero torque: the joint is free to move.
    ZeroTorque,
    /// The safe stop: zero torque, then the drive IDLE; the next motion brings it up again.
    Idle,
}

/// A name that is not an [`IdleBehaviour`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown idle behaviour `{0}` (expected hold, zero-torque or idle)")]
pub struct UnknownIdleBehaviour(pub String);

impl std::str::FromStr for IdleBehaviour {
    type Err = UnknownIdleBehaviour;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "hold" => Ok(IdleBehaviour::Hold),
            "zero-torque" => Ok(IdleBehaviour::ZeroTorque),
            "idle" => Ok(IdleBehaviour::Idle),
            other => Err(UnknownIdleBehaviour(other.to_owned())),
        }
    }
}

/// What follows a motion that ends by itself (a step, ramp, sine or trajectory).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[non_exhaustive]
pub enum Then {
    /// The idle behaviour (the default).
    #[default]
    Idle,
    /// Shut the server down: the safe stop of every joint, then the server ends.
    Shutdown,
}

/// One point of a streamed trajectory, on the server's clock (the `t_s` of its snapshots).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Point {
    /// When the joint should be there, server clock, s.
    pub t_s: f64,
    /// Position, rad.
    pub q_rad: f64,
    /// Velocity, rad/s (default: the slope to the next point).
    #[serde(default)]
    pub qd_rad_s: Option<f64>,
}

/// A request to the joint server. `joint` picks one joint by its node id; without it the
/// command is for every joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "cmd", rename_all = "snake_case", deny_unknown_fields)]
#[non_exhaustive]
pub enum Command {
    /// Hold the present position with friction compensation.
    Hold {
        /// The joint (node id), or all.
        #[serde(default)]
        joint: Option<u8>,
    },
    /// Command a link torque, sent as is (no friction compensation).
    Torque {
        /// The joint (node id), or all.
        #[serde(default)]
        joint: Option<u8>,
        /// Link torque, N·m.
        torque_nm: f64,
    },
    /// Turn at a constant velocity (tracked as a position ramp from the present reference).
    Velocity {
        /// The joint (node id), or all.
        #[serde(default)]
        joint: Option<u8>,
        /// Velocity, rad/s.
        vel_rad_s: f64,
    },
    /// Hold this position; it must be within the following-error bound of the present one
    /// (use `ramp` to go further).
    Position {
        /// The joint (node id), or all.
        #[serde(default)]
        joint: Option<u8>,
        /// Position, rad.
        q_rad: f64,
    },
    /// A velocity step from rest (`ramp_s` > 0 ramps the velocity up linearly).
    Step {
        /// The joint (node id), or all.
        #[serde(default)]
        joint: Option<u8>,
        /// Final velocity, rad/s.
        vel_rad_s: f64,
        /// Velocity ramp, s (0 = an ideal step).
        #[serde(default)]
        ramp_s: f64,
        /// Length, s.
        duration_s: f64,
        /// What follows.
        #[serde(default)]
        then: Then,
    },
    /// Move to a position in a given time, with smooth starts and stops.
    Ramp {
        /// The joint (node id), or all.
        #[serde(default)]
        joint: Option<u8>,
        /// Target position, rad.
        to_rad: f64,
        /// Length of the move, s.
        duration_s: f64,
        /// What follows.
        #[serde(default)]
        then: Then,
    },
    /// The position sinusoid `q₀ + A·sin 2πft`.
    Sine {
        /// The joint (node id), or all.
        #[serde(default)]
        joint: Option<u8>,
        /// Amplitude, rad.
        amplitude_rad: f64,
        /// Frequency, Hz.
        frequency_hz: f64,
        /// Length, s.
        duration_s: f64,
        /// What follows.
        #[serde(default)]
        then: Then,
    },
    /// Follow a trajectory, relative to the position at its start.
    Run {
        /// The joint (node id), or all.
        #[serde(default)]
        joint: Option<u8>,
        /// The trajectory.
        trajectory: Trajectory,
        /// Length, s.
        duration_s: f64,
        /// What follows.
        #[serde(default)]
        then: Then,
    },
    /// Append points to the joint's streamed trajectory (interpolated between points; at the
    /// last point the joint holds).
    Points {
        /// The joint (node id), or all.
        #[serde(default)]
        joint: Option<u8>,
        /// The points, in time order.
        points: Vec<Point>,
    },
    /// Hold a virtual spring–damper around the present position, with the friction
    /// compensation at the measured velocity (`none` or `model`: the raw observer estimate
    /// would hold the push too).
    Impedance {
        /// The joint (node id), or all.
        #[serde(default)]
        joint: Option<u8>,
        /// Stiffness, N·m/rad.
        stiffness_nm_per_rad: f64,
        /// Damping, N·m·s/rad.
        damping_nm_s_per_rad: f64,
        /// Length, s.
        duration_s: f64,
        /// What follows.
        #[serde(default)]
        then: Then,
    },
    /// Change the friction compensation and/or K_μ while running.
    Compensation {
        /// The joint (node id), or all.
        #[serde(default)]
        joint: Option<u8>,
        /// `none`, `observer` or `model`.
        #[serde(default)]
        mode: Option<Compensation>,
        /// Observer gain, 1/s.
        #[serde(default)]
        k_mu_per_s: Option<f64>,
    },
    /// End the motion: the joint (or every joint) goes to the idle behaviour.
    Stop {
        /// The joint (node id), or all.
        #[serde(default)]
        joint: Option<u8>,
    },
    /// The safe stop of every joint; the server ends.
    Shutdown,
}

impl Command {
    /// The command's name, as `cmd` spells it.
    pub fn name(&self) -> &'static str {
        match self {
            Command::Hold { .. } => "hold",
            Command::Torque { .. } => "torque",
            Command::Velocity { .. } => "velocity",
            Command::Position { .. } => "position",
            Command::Step { .. } => "step",
            Command::Ramp { .. } => "ramp",
            Command::Sine { .. } => "sine",
            Command::Run { .. } => "run",
            Command::Points { .. } => "points",
            Command::Impedance { .. } => "impedance",
            Command::Compensation { .. } => "compensation",
            Command::Stop { .. } => "stop",
            Command::Shutdown => "shutdown",
        }
    }

    /// The joint the command is for; `None` for all (and for the server-wide ones).
    pub fn joint(&self) -> Option<u8> {
        match self {
            Command::Hold { joint }
            | Command::Torque { joint, .. }
            | Command::Velocity { joint, .. }
            | Command::Position { joint, .. }
            | Command::Step { joint, .. }
            | Command::Ramp { joint, .. }
            | Command::Sine { joint, .. }
            | Command::Run { joint, .. }
            | Command::Points { joint, .. }
            | Command::Impedance { joint, .. }
            | Command::Compensation { joint, .. }
            | Command::Stop { joint } => *joint,
            Command::Shutdown => None,
        }
    }
}

/// The server's answer to a command.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Reply {
    /// Accepted; a motion gets an id that its snapshots carry.
    Ok {
        /// `true`.
        ok: bool,
        /// The command's name.
        cmd: &'static str,
        /// The motion's id, for motions.
        #[serde(skip_serializing_if = "Option::is_none")]
        motion: Option<u64>,
    },
    /// Refused, with no motion.
    Error {
        /// `false`.
        ok: bool,
        /// The command's name, where it could be read.
        cmd: &'static str,
        /// Why, naming the value.
        error: String,
    },
}

impl Reply {
    /// An acceptance.
    pub fn ok(cmd: &'static str, motion: Option<u64>) -> Self {
        Reply::Ok {
            ok: true,
            cmd,
            motion,
        }
    }

    /// A refusal.
    pub fn error(cmd: &'static str, error: impl Into<String>) -> Self {
        Reply::Error {
            ok: false,
            cmd,
            error: error.into(),
        }
    }

    /// Whether the command was accepted.
    pub fn is_ok(&self) -> bool {
        matches!(self, Reply::Ok { .. })
    }
}
