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
    },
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
            } => q_rad.is_finite() && qd_rad_s.is_finite() && torque_ff_nm.is_finite(),
        }
    }
}
