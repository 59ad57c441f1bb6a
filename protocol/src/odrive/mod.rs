//! ODrive CANSimple: fw 0.6 (profile [`Profile::Fw06`]) and fw 0.5 ([`Profile::Fw05`]).
//!
//! 11-bit id = `node_id << 5 | cmd_id`, little-endian payloads. Get_* messages are requested
//! with a remote frame (fw 0.5 also answers an empty data frame) and answered with data under
//! the same id. Host commands are encoded with their natural length (`Set_Input_Torque` is
//! 4 bytes, `Clear_Errors` 1); drive replies are padded to 8 bytes as the firmware sends them.
//! The decoder accepts any payload at least as long as the fields it reads.

mod cmd;
mod codec;
mod enums;
mod errors;
mod message;
mod profile;
mod wire;

pub use cmd::CmdId;
pub use enums::{AxisState, ControlMode, InputMode, ProcedureResult, RebootAction};
pub use errors::{
    AxisErrorV05, AxisErrorV06, MotorErrorV05, axis_error_names, motor_error_names_v05,
    unknown_axis_error_bits,
};
pub use message::{Body, Decoded, Heartbeat, Message, Version};
pub use profile::Profile;

use crate::error::ProtocolError;
use crate::frame::{CanId, Frame};

/// The fw 0.6 broadcast node id (also the largest node id).
pub const UNADDRESSED_NODE: u8 = 0x3F;

/// The 11-bit id `node_id << 5 | cmd`; fails for a node id above 0x3F.
pub fn frame_id(node_id: u8, cmd: CmdId) -> Result<CanId, ProtocolError> {
    if node_id > UNADDRESSED_NODE {
        return Err(ProtocolError::NodeIdOutOfRange { node_id });
    }
    CanId::standard(u16::from(node_id) << 5 | u16::from(cmd.raw()))
}

/// The data frame carrying `msg` to or from `node_id`; fails if `profile` lacks the message
/// or a field does not fit its wire format (NaN, out-of-range feed-forward, ...).
pub fn encode(profile: Profile, node_id: u8, msg: &Message) -> Result<Frame, ProtocolError> {
    let id = frame_id(node_id, msg.cmd())?;
    let payload = codec::encode_payload(profile, msg)?;
    Frame::data(id, payload.as_slice())
}

/// The remote (RTR, DLC 0) frame asking `node_id` for a Get_* message.
pub fn request(profile: Profile, node_id: u8, cmd: CmdId) -> Result<Frame, ProtocolError> {
    check_requestable(profile, cmd)?;
    Frame::remote(frame_id(node_id, cmd)?, 0)
}

/// A request as an empty data frame, for transports without remote frames (socketcand):
/// fw 0.5 takes one for any Get_* message, fw 0.6 for `Get_Version` only.
pub fn request_empty_data(
    profile: Profile,
    node_id: u8,
    cmd: CmdId,
) -> Result<Frame, ProtocolError> {
    check_requestable(profile, cmd)?;
    if !empty_data_requests(profile, cmd) {
        return Err(ProtocolError::Unsupported {
            what: "a Get_* request as an empty data frame (fw 0.6 takes one for Get_Version only; ask with a remote frame)",
            profile,
        });
    }
    Frame::data(frame_id(node_id, cmd)?, &[])
}

/// Whether an empty data frame under `cmd` asks for the message (see [`request_empty_data`]).
pub fn empty_data_requests(profile: Profile, cmd: CmdId) -> bool {
    match profile {
        Profile::Fw06 => cmd == CmdId::GetVersion,
        Profile::Fw05 => cmd.is_requestable(profile),
    }
}

fn check_requestable(profile: Profile, cmd: CmdId) -> Result<(), ProtocolError> {
    if cmd.is_requestable(profile) {
        Ok(())
    } else {
        Err(ProtocolError::NotRequestable {
            message: cmd.name(profile),
            profile,
        })
    }
}

/// Decodes any frame seen on a CANSimple bus. Never panics.
///
/// A remote frame is a [`Body::Request`]; so is an empty data frame for a Get_* command in
/// fw 0.5, and for `Get_Version` in fw 0.6. Extended ids, command ids the profile lacks and short payloads are errors.
pub fn decode(profile: Profile, frame: &Frame) -> Result<Decoded, ProtocolError> {
    let raw = frame.id().as_standard().ok_or(ProtocolError::ExtendedId {
        id: frame.id().raw(),
    })?;
    let node_id = (raw >> 5) as u8;
    let cmd_raw = (raw & 0x1F) as u8;
    let cmd = CmdId::from_u8(cmd_raw)
        .filter(|cmd| cmd.exists_in(profile))
        .ok_or(ProtocolError::UnknownCommand {
            cmd: cmd_raw,
            profile,
        })?;
    let requested =
        frame.is_remote() || (frame.payload().is_empty() && empty_data_requests(profile, cmd));
    let body = if requested {
        Body::Request
    } else {
        Body::Message(codec::decode_payload(profile, cmd, frame.payload())?)
    };
    Ok(Decoded { node_id, cmd, body })
}
