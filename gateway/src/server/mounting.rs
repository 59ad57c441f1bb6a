//! How a drive sits on its joint: the direction its positive turns move the joint, and the
//! joint angle at the drive's zero. The loop works in joint angles (the model's, the limits'),
//! so every sample is turned to the joint side as it arrives and every command to the drive
//! side as it leaves:
//!
//! `q = direction·q_drive + zero_offset_rad`, `q̇ = direction·q̇_drive`, `τ = direction·τ_drive`.

use serde::{Deserialize, Serialize};

use crate::session::{DriveCommand, JointFeedback};

/// A mounting value out of range; the message names the key.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MountingError {
    /// The direction is neither 1 nor -1.
    #[error("direction {0}: must be 1 or -1")]
    Direction(f64),
    /// The zero offset is not a finite angle.
    #[error("zero_offset_rad {0}: must be a finite angle, rad")]
    ZeroOffset(f64),
}

/// A drive's mounting on its joint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Mounting {
    /// `1`: the drive's positive direction is the joint's; `-1`: it is mounted the other way.
    pub direction: f64,
    /// The joint angle when the drive reads zero, rad.
    pub zero_offset_rad: f64,
}

impl Default for Mounting {
    /// Straight: joint angle = drive angle.
    fn default() -> Self {
        Mounting {
            direction: 1.0,
            zero_offset_rad: 0.0,
        }
    }
}

impl Mounting {
    /// Checks the values; the message names the key.
    pub fn validate(&self) -> Result<(), MountingError> {
        if self.direction != 1.0 && self.direction != -1.0 {
            return Err(MountingError::Direction(self.direction));
        }
        if !self.zero_offset_rad.is_finite() {
            return Err(MountingError::ZeroOffset(self.zero_offset_rad));
        }
        Ok(())
    }

    /// A sample in joint angles.
    pub fn joint_side(&self, fb: JointFeedback) -> JointFeedback {
        let d = self.direction;
        JointFeedback {
            q_rad: d * fb.q_rad + self.zero_offset_rad,
            qd_rad_s: d * fb.qd_rad_s,
            iq_measured_a: fb.iq_measured_a.map(|i| d * i),
            tau_m_nm: d * fb.tau_m_nm,
            ..fb
        }
    }

    /// A command in the drive's angles.
    pub fn drive_side(&self, command: &DriveCommand) -> DriveCommand {
        let d = self.direction;
        match *command {
            DriveCommand::Torque { torque_nm } => DriveCommand::Torque {
                torque_nm: d * torque_nm,
            },
            DriveCommand::Position {
                q_rad,
                qd_rad_s,
                torque_ff_nm,
                gains,
            } => DriveCommand::Position {
                q_rad: d * (q_rad - self.zero_offset_rad),
                qd_rad_s: d * qd_rad_s,
                torque_ff_nm: d * torque_ff_nm,
                gains,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> JointFeedback {
        JointFeedback {
            t_s: 1.0,
            rx_s: 1.0,
            q_rad: 0.5,
            qd_rad_s: 2.0,
            iq_measured_a: Some(3.0),
            tau_m_nm: 4.0,
            vel_resolution_rad_s: 0.0,
            samples_since: 1,
            pinned: None,
        }
    }

    #[test]
    fn a_reversed_drive_with_an_offset_reads_and_commands_the_joint() {
        let m = Mounting {
            direction: -1.0,
            zero_offset_rad: 1.5,
        };
        let fb = m.joint_side(sample());
        assert_eq!((fb.q_rad, fb.qd_rad_s, fb.tau_m_nm), (1.0, -2.0, -4.0));
        assert_eq!(fb.iq_measured_a, Some(-3.0));
        assert_eq!(
            m.drive_side(&DriveCommand::Torque { torque_nm: 2.0 }),
            DriveCommand::Torque { torque_nm: -2.0 }
        );
        // The joint angle the sample reported, commanded back, is the drive's own reading.
        let back = m.drive_side(&DriveCommand::Position {
            q_rad: fb.q_rad,
            qd_rad_s: fb.qd_rad_s,
            torque_ff_nm: 1.0,
            gains: None,
        });
        assert_eq!(
            back,
            DriveCommand::Position {
                q_rad: 0.5,
                qd_rad_s: 2.0,
                torque_ff_nm: -1.0,
                gains: None,
            }
        );
        assert!(
            Mounting {
                direction: 0.5,
                ..m
            }
            .validate()
            .is_err()
        );
        assert!(Mounting::default().validate().is_ok());
    }
}
