//! Damiao's MIT mode (DM-J4310, J4340, J6006, J8006, J8009, J10010 …). Commands are MIT's, to
//! the motor's own id (its slave id, `CAN_ID`); the special frames are MIT's too, with one
//! more: `FF…FC` enables, `FD` disables, `FE` saves the present position as zero, `FB` clears
//! an error. The replies differ from CubeMars and T-Motor:
//! - they go out under the master id (`MST_ID`, default 0), not the motor's;
//! - byte 0 holds the motor id in its low 4 bits and the motor's state in its high 4
//!   ([`DamiaoState`]);
//! - bytes 6 and 7 are the MOS (power stage) and rotor (winding) temperatures, whole °C.
//!
//! The motor answers every frame it is sent with one reply. Without a command for its
//! timeout (register TIMEOUT) it leaves the enabled state and reports COMMUNICATION_LOST.
//!
//! ```
//! use canjoint_protocol::mit::{DamiaoReply, DamiaoState, MitRanges, decode_damiao_reply};
//! use canjoint_protocol::{CanId, Frame};
//!
//! let ranges = MitRanges::preset("damiao-j4310").unwrap();
//! let frame = Frame::data(CanId::standard(0x11).unwrap(), &[0x11, 0x80, 0x00, 0x80, 0x07, 0xFF, 30, 35]).unwrap();
//! let reply = decode_damiao_reply(&frame, &ranges).unwrap();
//! assert_eq!((reply.motor_id, reply.state), (1, DamiaoState::Enabled));
//! assert_eq!((reply.mos_temperature_c, reply.rotor_temperature_c), (30.0, 35.0));
//! ```

use super::direction::ReplyId;
use super::reply::{pack_state, reply_can_id, unpack_state, whole_celsius};
use super::{MitRanges, MitReply};
use crate::error::ProtocolError;
use crate::frame::Frame;

/// The state in the high nibble of a Damiao reply's byte 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DamiaoState {
    /// 0: disabled (no torque).
    Disabled,
    /// 1: enabled, following commands.
    Enabled,
    /// 8: DC bus over-voltage.
    OverVoltage,
    /// 9: DC bus under-voltage.
    UnderVoltage,
    /// 0xA: over-current.
    OverCurrent,
    /// 0xB: MOS (power stage) over-temperature.
    MosOverTemperature,
    /// 0xC: rotor (winding) over-temperature.
    RotorOverTemperature,
    /// 0xD: no command within the motor's timeout.
    CommunicationLost,
    /// 0xE: overload.
    Overload,
    /// A code the manual does not name (2–7, 0xF).
    Unknown(u8),
}

impl DamiaoState {
    /// The state of a nibble.
    pub const fn from_code(code: u8) -> Self {
        match code & 0xF {
            0 => DamiaoState::Disabled,
            1 => DamiaoState::Enabled,
            8 => DamiaoState::OverVoltage,
            9 => DamiaoState::UnderVoltage,
            0xA => DamiaoState::OverCurrent,
            0xB => DamiaoState::MosOverTemperature,
            0xC => DamiaoState::RotorOverTemperature,
            0xD => DamiaoState::CommunicationLost,
            0xE => DamiaoState::Overload,
            other => DamiaoState::Unknown(other),
        }
    }

    /// Its nibble.
    pub const fn code(self) -> u8 {
        match self {
            DamiaoState::Disabled => 0,
            DamiaoState::Enabled => 1,
            DamiaoState::OverVoltage => 8,
            DamiaoState::UnderVoltage => 9,
            DamiaoState::OverCurrent => 0xA,
            DamiaoState::MosOverTemperature => 0xB,
            DamiaoState::RotorOverTemperature => 0xC,
            DamiaoState::CommunicationLost => 0xD,
            DamiaoState::Overload => 0xE,
            DamiaoState::Unknown(code) => code & 0xF,
        }
    }

    /// Its name, e.g. `OVER_CURRENT`.
    pub const fn name(self) -> &'static str {
        match self {
            DamiaoState::Disabled => "DISABLED",
            DamiaoState::Enabled => "ENABLED",
            DamiaoState::OverVoltage => "OVER_VOLTAGE",
            DamiaoState::UnderVoltage => "UNDER_VOLTAGE",
            DamiaoState::OverCurrent => "OVER_CURRENT",
            DamiaoState::MosOverTemperature => "MOS_OVER_TEMPERATURE",
            DamiaoState::RotorOverTemperature => "ROTOR_OVER_TEMPERATURE",
            DamiaoState::CommunicationLost => "COMMUNICATION_LOST",
            DamiaoState::Overload => "OVERLOAD",
            DamiaoState::Unknown(_) => "UNKNOWN",
        }
    }

    /// Whether it is an error (anything but disabled and enabled).
    pub const fn is_error(self) -> bool {
        !matches!(self, DamiaoState::Disabled | DamiaoState::Enabled)
    }
}

impl std::fmt::Display for DamiaoState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DamiaoState::Unknown(code) => write!(f, "UNKNOWN_0x{code:X}"),
            other => f.write_str(other.name()),
        }
    }
}

#[cfg(feature = "serde")]
impl serde::Serialize for DamiaoState {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

/// A Damiao motor's state reply.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct DamiaoReply {
    /// The low 4 bits of the replying motor's id.
    pub motor_id: u8,
    /// Its state.
    pub state: DamiaoState,
    /// Position, rad.
    pub pos_rad: f32,
    /// Velocity, rad/s.
    pub vel_rad_s: f32,
    /// Torque, N·m.
    pub torque_nm: f32,
    /// MOS (power stage) temperature, °C.
    pub mos_temperature_c: f32,
    /// Rotor (winding) temperature, °C.
    pub rotor_temperature_c: f32,
}

impl DamiaoReply {
    /// The reply as the MIT fields every MIT motor reports (the MOS temperature as its
    /// temperature, the state code as its error, 0 when it is none).
    pub fn as_mit(&self) -> MitReply {
        MitReply {
            motor_id: self.motor_id,
            pos_rad: self.pos_rad,
            vel_rad_s: self.vel_rad_s,
            torque_nm: self.torque_nm,
            temperature_c: Some(self.mos_temperature_c),
            error: Some(if self.state.is_error() {
                self.state.code()
            } else {
                0
            }),
        }
    }
}

/// Whether `frame` is a Damiao reply from motor `motor_id` whose master id is `master_id`:
/// 8 data bytes under the master id, byte 0's low nibble the motor id's.
pub fn is_damiao_reply_from(frame: &Frame, motor_id: u8, master_id: u16) -> bool {
    !frame.is_remote()
        && frame.dlc() == 8
        && frame.id().raw() == u32::from(master_id)
        && frame.payload()[0] & 0xF == motor_id & 0xF
}

/// The reply frame of `reply`, under `master_id`. Values are clamped into the ranges.
pub fn encode_damiao_reply(
    reply: &DamiaoReply,
    ranges: &MitRanges,
    master_id: u16,
) -> Result<Frame, ProtocolError> {
    let state = pack_state(reply.pos_rad, reply.vel_rad_s, reply.torque_nm, ranges)?;
    let mut data = [0u8; 8];
    data[0] = reply.motor_id & 0xF | reply.state.code() << 4;
    data[1..6].copy_from_slice(&state);
    data[6] = whole_celsius("mos_temperature_c", reply.mos_temperature_c)?;
    data[7] = whole_celsius("rotor_temperature_c", reply.rotor_temperature_c)?;
    Frame::data(
        reply_can_id(ReplyId::Master(master_id), reply.motor_id)?,
        &data,
    )
}

/// Decodes an 8-byte Damiao reply. Never panics.
pub fn decode_damiao_reply(
    frame: &Frame,
    ranges: &MitRanges,
) -> Result<DamiaoReply, ProtocolError> {
    if frame.id().is_extended() {
        return Err(ProtocolError::ExtendedId {
            id: frame.id().raw(),
        });
    }
    if frame.is_remote() {
        return Err(ProtocolError::UnexpectedRemote {
            message: "Damiao reply",
        });
    }
    let b = frame.payload();
    if b.len() != 8 {
        return Err(ProtocolError::BadLength {
            message: "Damiao reply",
            expected: "8",
            actual: b.len(),
        });
    }
    let (pos_rad, vel_rad_s, torque_nm) = unpack_state(b, ranges);
    Ok(DamiaoReply {
        motor_id: b[0] & 0xF,
        state: DamiaoState::from_code(b[0] >> 4),
        pos_rad,
        vel_rad_s,
        torque_nm,
        mos_temperature_c: f32::from(b[6]),
        rotor_temperature_c: f32::from(b[7]),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn states_round_trip_through_their_nibble_with_names() {
        for code in 0..16u8 {
            let state = DamiaoState::from_code(code);
            assert_eq!(state.code(), code);
        }
        assert_eq!(DamiaoState::from_code(0xA).to_string(), "OVER_CURRENT");
        assert_eq!(DamiaoState::from_code(3).to_string(), "UNKNOWN_0x3");
        assert!(!DamiaoState::Enabled.is_error() && DamiaoState::CommunicationLost.is_error());
    }

    #[test]
    fn a_reply_goes_out_under_the_master_id_with_state_and_temperatures() {
        let ranges = MitRanges::preset("damiao-j4310").unwrap();
        let reply = DamiaoReply {
            motor_id: 3,
            state: DamiaoState::OverCurrent,
            pos_rad: 0.0,
            vel_rad_s: 0.0,
            torque_nm: 0.0,
            mos_temperature_c: 41.4,
            rotor_temperature_c: 52.6,
        };
        let frame = encode_damiao_reply(&reply, &ranges, 0x13).unwrap();
        assert_eq!(frame.id().raw(), 0x13);
        assert_eq!(frame.payload()[0], 0xA3);
        assert_eq!(&frame.payload()[6..], &[41, 53]);
        assert!(is_damiao_reply_from(&frame, 3, 0x13));
        assert!(!is_damiao_reply_from(&frame, 4, 0x13));
        assert!(!is_damiao_reply_from(&frame, 3, 0x14));
        let back = decode_damiao_reply(&frame, &ranges).unwrap();
        assert_eq!((back.motor_id, back.state), (3, DamiaoState::OverCurrent));
        assert_eq!(back.as_mit().error, Some(0xA));
    }
}
