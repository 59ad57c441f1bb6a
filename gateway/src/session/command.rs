//! What a cycle asks the drive to do.

/// A command for one joint, link side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DriveCommand {
    /// Torque passthrough: the gateway closes the loop.
    Torque {
        /// Link-side torque in N·m.
        torque_nm: f64,
    },
    /// The drive's own position controller with feed-forwards (ODrive POSITION mode,
    /// MIT kp/kd): what a user does without the gateway's controller.
    Position {
        /// Desired position in rad.
        q_rad: f64,
        /// Velocity feed-forward in rad/s.
        qd_rad_s: f64,
        /// Torque feed-forward in N·m (link side).
        torque_ff_nm: f64,
        /// The drive's PD gains for this command (a spring–damper the drive holds); `None`:
        /// the gains the session set its drive up with.
        gains: Option<PdGains>,
    },
}

/// A drive's position-loop gains, link side: `τ = kp·(q_d − q) + kd·(q̇_d − q̇) + τ_ff`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PdGains {
    /// Stiffness kp, N·m/rad.
    pub kp_nm_per_rad: f64,
    /// Damping kd, N·m·s/rad.
    pub kd_nm_s_per_rad: f64,
}

impl PdGains {
    /// Zero gains: the drive adds nothing to the feed-forward.
    pub const ZERO: PdGains = PdGains {
        kp_nm_per_rad: 0.0,
        kd_nm_s_per_rad: 0.0,
    };
}

impl DriveCommand {
    /// Zero torque.
    pub const ZERO_TORQUE: DriveCommand = DriveCommand::Torque { torque_nm: 0.0 };

    /// Every value finite?
    pub fn is_finite(&self) -> bool {
        match *self {
            DriveCommand::Torque { torque_nm } => torque_nm.is_finite(),
            DriveCommand::Position {
                q_rad,
                qd_rad_s,
                torque_ff_nm,
                gains,
            } => {
                q_rad.is_finite()
                    && qd_rad_s.is_finite()
                    && torque_ff_nm.is_finite()
                    && gains.is_none_or(|g| {
                        g.kp_nm_per_rad.is_finite() && g.kd_nm_s_per_rad.is_finite()
                    })
            }
        }
    }
}

/// What a drive can be asked for: the controller's clamp, and the PD gains it takes with
/// each command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveReach {
    /// The largest link torque the drive is set up to deliver, N·m.
    pub torque_limit_nm: f64,
    /// The largest gains a command may carry: a MIT motor's kp and kd ranges, unbounded for
    /// an ODrive's float gains.
    pub max_gains: PdGains,
    /// The drive's stiffness acts through its velocity gain (ODrive's position → velocity
    /// cascade), so a spring needs damping.
    pub stiffness_needs_damping: bool,
    /// How late the drive applies a torque command, s, beyond its current loop: a MIT
    /// motor's firmware filters its τ_ff (`0.9·old + 0.1·new` each 25 µs cycle, 237 µs).
    pub torque_lag_s: f64,
}

/// The time constant of the MIT firmware's feed-forward filter, s: a 25 µs cycle over
/// `−ln 0.9`.
pub const MIT_TORQUE_FILTER_S: f64 = 237.3e-6;

impl DriveReach {
    /// An ODrive delivering up to `torque_limit_nm`: its position and velocity gains are
    /// floats, changed with their own messages.
    pub fn odrive(torque_limit_nm: f64) -> Self {
        DriveReach {
            torque_limit_nm,
            max_gains: PdGains {
                kp_nm_per_rad: f64::INFINITY,
                kd_nm_s_per_rad: f64::INFINITY,
            },
            stiffness_needs_damping: true,
            torque_lag_s: 0.0,
        }
    }

    /// A MIT motor with wire `ranges`: its torque, kp and kd ranges.
    pub fn mit(ranges: &canjoint_protocol::mit::MitRanges) -> Self {
        DriveReach {
            torque_limit_nm: f64::from(ranges.t_max_nm),
            max_gains: PdGains {
                kp_nm_per_rad: f64::from(ranges.kp_max),
                kd_nm_s_per_rad: f64::from(ranges.kd_max),
            },
            stiffness_needs_damping: false,
            torque_lag_s: MIT_TORQUE_FILTER_S,
        }
    }
}
