//! The host → motor frames: enter, exit, zero and the 8-byte impedance command.

use super::quantize::{float_to_uint, uint_to_float};
use super::{MitRanges, standard_id};
use crate::error::ProtocolError;
use crate::finite::finite;
use crate::frame::Frame;

/// Last byte of the special frames (`FF FF FF FF FF FF FF xx`).
const ENTER: u8 = 0xFC;
const EXIT: u8 = 0xFD;
const ZERO: u8 = 0xFE;
const CLEAR_ERROR: u8 = 0xFB;

/// One impedance command; the motor applies τ = kp·(pos − θ) + kd·(vel − ω) + torque_ff.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct MitCommand {
    /// Position setpoint, rad.
    pub pos_rad: f32,
    /// Velocity setpoint, rad/s.
    pub vel_rad_s: f32,
    /// Position (stiffness) gain, N·m/rad.
    pub kp: f32,
    /// Velocity (damping) gain, N·m·s/rad.
    pub kd: f32,
    /// Feed-forward torque, N·m.
    pub torque_ff_nm: f32,
}

impl MitCommand {
    /// All zero: no torque, no stiffness, no damping (the safe command).
    pub const ZERO: MitCommand = MitCommand {
        pos_rad: 0.0,
        vel_rad_s: 0.0,
        kp: 0.0,
        kd: 0.0,
        torque_ff_nm: 0.0,
    };
}

/// What a motor can receive.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub enum MitFrame {
    /// Enter motor mode (`…FC`).
    Enter,
    /// Exit motor mode (`…FD`).
    Exit,
    /// Set the current position as zero (`…FE`).
    Zero,
    /// Clear the motor's error (`…FB`; Damiao).
    ClearError,
    /// An impedance command.
    Command(MitCommand),
}

fn special(motor_id: u8, last: u8) -> Result<Frame, ProtocolError> {
    Frame::data(
        standard_id(motor_id),
        &[0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, last],
    )
}

/// The enter-motor-mode frame `FF FF FF FF FF FF FF FC`.
pub fn enter(motor_id: u8) -> Result<Frame, ProtocolError> {
    special(motor_id, ENTER)
}

/// The exit-motor-mode frame `FF FF FF FF FF FF FF FD`.
pub fn exit(motor_id: u8) -> Result<Frame, ProtocolError> {
    special(motor_id, EXIT)
}

/// The set-zero frame `FF FF FF FF FF FF FF FE`.
pub fn zero(motor_id: u8) -> Result<Frame, ProtocolError> {
    special(motor_id, ZERO)
}

/// The clear-error frame `FF FF FF FF FF FF FF FB` (Damiao).
pub fn clear_error(motor_id: u8) -> Result<Frame, ProtocolError> {
    special(motor_id, CLEAR_ERROR)
}

/// The command frame: p 16 bits, v/kp/kd/t 12 bits, big-endian packed; each value is
/// clamped into its range first. NaN or infinity is an error naming the field.
pub fn encode_command(
    motor_id: u8,
    cmd: &MitCommand,
    ranges: &MitRanges,
) -> Result<Frame, ProtocolError> {
    let p = float_to_uint(
        finite("pos_rad", cmd.pos_rad)?,
        -ranges.p_max_rad,
        ranges.p_max_rad,
        16,
    );
    let v = float_to_uint(
        finite("vel_rad_s", cmd.vel_rad_s)?,
        -ranges.v_max_rad_s,
        ranges.v_max_rad_s,
        12,
    );
    let kp = float_to_uint(finite("kp", cmd.kp)?, 0.0, ranges.kp_max, 12);
    let kd = float_to_uint(finite("kd", cmd.kd)?, 0.0, ranges.kd_max, 12);
    let t = float_to_uint(
        finite("torque_ff_nm", cmd.torque_ff_nm)?,
        -ranges.t_max_nm,
        ranges.t_max_nm,
        12,
    );
    let data = [
        (p >> 8) as u8,
        p as u8,
        (v >> 4) as u8,
        ((v & 0xF) << 4 | kp >> 8) as u8,
        kp as u8,
        (kd >> 4) as u8,
        ((kd & 0xF) << 4 | t >> 8) as u8,
        t as u8,
    ];
    Frame::data(standard_id(motor_id), &data)
}

/// Decodes what a motor receives: an 8-byte standard data frame. Never panics.
pub fn decode_host_frame(frame: &Frame, ranges: &MitRanges) -> Result<MitFrame, ProtocolError> {
    if frame.id().is_extended() {
        return Err(ProtocolError::ExtendedId {
            id: frame.id().raw(),
        });
    }
    if frame.is_remote() {
        return Err(ProtocolError::UnexpectedRemote {
            message: "MIT host frame",
        });
    }
    let b: [u8; 8] = frame
        .payload()
        .try_into()
        .map_err(|_| ProtocolError::BadLength {
            message: "MIT host frame",
            expected: "8",
            actual: frame.payload().len(),
        })?;
    if b[..7].iter().all(|byte| *byte == 0xFF) {
        match b[7] {
            ENTER => return Ok(MitFrame::Enter),
            EXIT => return Ok(MitFrame::Exit),
            ZERO => return Ok(MitFrame::Zero),
            CLEAR_ERROR => return Ok(MitFrame::ClearError),
            _ => {}
        }
    }
    let p = u16::from(b[0]) << 8 | u16::from(b[1]);
    let v = u16::from(b[2]) << 4 | u16::from(b[3] >> 4);
    let kp = u16::from(b[3] & 0xF) << 8 | u16::from(b[4]);
    let kd = u16::from(b[5]) << 4 | u16::from(b[6] >> 4);
    let t = u16::from(b[6] & 0xF) << 8 | u16::from(b[7]);
    Ok(MitFrame::Command(MitCommand {
        pos_rad: uint_to_float(p, -ranges.p_max_rad, ranges.p_max_rad, 16),
        vel_rad_s: uint_to_float(v, -ranges.v_max_rad_s, ranges.v_max_rad_s, 12),
        kp: uint_to_float(kp, 0.0, ranges.kp_max, 12),
        kd: uint_to_float(kd, 0.0, ranges.kd_max, 12),
        torque_ff_nm: uint_to_float(t, -ranges.t_max_nm, ranges.t_max_nm, 12),
    }))
}
