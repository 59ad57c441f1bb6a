//! The motor → host state reply.

use super::direction::{Direction, ReplyId, heading};
use super::quantize::{float_to_uint, uint_to_float};
use super::{MitRanges, standard_id};
use crate::error::ProtocolError;
use crate::finite::finite;
use crate::frame::{CanId, Frame};

/// A motor's state reply.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct MitReply {
    /// Byte 0: the replying motor's id.
    pub motor_id: u8,
    /// Position, rad.
    pub pos_rad: f32,
    /// Velocity, rad/s.
    pub vel_rad_s: f32,
    /// The motor's torque estimate (the 12-bit "current" field, scaled to ±t_max).
    pub torque_nm: f32,
    /// Byte 6 of the 7- and 8-byte forms, whole °C (0–255).
    pub temperature_c: Option<f32>,
    /// Byte 7 of the 8-byte CubeMars form (0 no fault, 1 over-temperature, 2 over-current,
    /// 3 over-voltage, 4 under-voltage, 5 encoder, 6 phase current unbalance).
    pub error: Option<u8>,
}

/// Which reply layout a motor sends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplyVariant {
    /// 6 bytes: id, p16, v12, t12 (Ben Katz's Mini Cheetah firmware).
    MiniCheetah,
    /// 7 bytes: the 6 above plus byte 6 = temperature in whole °C (the CubeMars layout without
    /// the error byte). Some clones put the bus voltage there; this crate reads it as temperature.
    WithTemperature,
    /// 8 bytes: temperature and error code (CubeMars AK firmware).
    CubeMars,
}

/// The reply frame, sent under `reply_id`: the master id, or the motor's own id
/// ([`decode_reply`] ignores the CAN id and reads byte 0). Values are clamped into the ranges;
/// missing temperature/error are sent as 0.
pub fn encode_reply(
    reply: &MitReply,
    ranges: &MitRanges,
    variant: ReplyVariant,
    reply_id: ReplyId,
) -> Result<Frame, ProtocolError> {
    let state = pack_state(reply.pos_rad, reply.vel_rad_s, reply.torque_nm, ranges)?;
    let temperature = match reply.temperature_c {
        Some(temperature_c) => whole_celsius("temperature_c", temperature_c)?,
        None => 0,
    };
    let mut data = [0u8; 8];
    data[0] = reply.motor_id;
    data[1..6].copy_from_slice(&state);
    data[6] = temperature;
    data[7] = reply.error.unwrap_or(0);
    let len = match variant {
        ReplyVariant::MiniCheetah => 6,
        ReplyVariant::WithTemperature => 7,
        ReplyVariant::CubeMars => 8,
    };
    Frame::data(reply_can_id(reply_id, reply.motor_id)?, &data[..len])
}

/// The CAN id a reply of `motor_id` goes out under.
pub(super) fn reply_can_id(reply_id: ReplyId, motor_id: u8) -> Result<CanId, ProtocolError> {
    match reply_id {
        ReplyId::Master(id) => CanId::standard(id),
        ReplyId::Motor => Ok(standard_id(motor_id)),
    }
}

/// Bytes 1..=5 of a reply: position (16 bits), velocity and torque (12 bits each), packed
/// big-endian into the ranges (values clamped).
pub(super) fn pack_state(
    pos_rad: f32,
    vel_rad_s: f32,
    torque_nm: f32,
    ranges: &MitRanges,
) -> Result<[u8; 5], ProtocolError> {
    let p = float_to_uint(
        finite("pos_rad", pos_rad)?,
        -ranges.p_max_rad,
        ranges.p_max_rad,
        16,
    );
    let v = float_to_uint(
        finite("vel_rad_s", vel_rad_s)?,
        -ranges.v_max_rad_s,
        ranges.v_max_rad_s,
        12,
    );
    let t = float_to_uint(
        finite("torque_nm", torque_nm)?,
        -ranges.t_max_nm,
        ranges.t_max_nm,
        12,
    );
    Ok([
        (p >> 8) as u8,
        p as u8,
        (v >> 4) as u8,
        ((v & 0xF) << 4 | t >> 8) as u8,
        t as u8,
    ])
}

/// Position, velocity and torque from bytes 1..=5 of a reply (`b` holds at least 6 bytes).
pub(super) fn unpack_state(b: &[u8], ranges: &MitRanges) -> (f32, f32, f32) {
    let p = u16::from(b[1]) << 8 | u16::from(b[2]);
    let v = u16::from(b[3]) << 4 | u16::from(b[4] >> 4);
    let t = u16::from(b[4] & 0xF) << 8 | u16::from(b[5]);
    (
        uint_to_float(p, -ranges.p_max_rad, ranges.p_max_rad, 16),
        uint_to_float(v, -ranges.v_max_rad_s, ranges.v_max_rad_s, 12),
        uint_to_float(t, -ranges.t_max_nm, ranges.t_max_nm, 12),
    )
}

/// A temperature as the whole °C byte replies carry (0–255).
pub(super) fn whole_celsius(field: &'static str, temperature_c: f32) -> Result<u8, ProtocolError> {
    Ok(finite(field, temperature_c)?.round().clamp(0.0, 255.0) as u8)
}

/// Whether `frame` is a state reply from `motor_id` on a bus whose motors reply under
/// `reply_id`: a 6–8 byte data frame that went motor → host ([`heading`]) and whose byte 0 is
/// the motor id.
pub fn is_reply_from(frame: &Frame, motor_id: u8, reply_id: ReplyId) -> bool {
    !frame.is_remote()
        && frame.dlc() >= 6
        && frame.payload().first() == Some(&motor_id)
        && heading(frame, reply_id).direction == Direction::FromMotor
}

/// Decodes a 6-, 7- or 8-byte reply. Never panics.
pub fn decode_reply(frame: &Frame, ranges: &MitRanges) -> Result<MitReply, ProtocolError> {
    if frame.id().is_extended() {
        return Err(ProtocolError::ExtendedId {
            id: frame.id().raw(),
        });
    }
    if frame.is_remote() {
        return Err(ProtocolError::UnexpectedRemote {
            message: "MIT reply",
        });
    }
    let b = frame.payload();
    if !(6..=8).contains(&b.len()) {
        return Err(ProtocolError::BadLength {
            message: "MIT reply",
            expected: "6, 7 or 8",
            actual: b.len(),
        });
    }
    let (pos_rad, vel_rad_s, torque_nm) = unpack_state(b, ranges);
    Ok(MitReply {
        motor_id: b[0],
        pos_rad,
        vel_rad_s,
        torque_nm,
        temperature_c: b.get(6).map(|c| f32::from(*c)),
        error: b.get(7).copied(),
    })
}
