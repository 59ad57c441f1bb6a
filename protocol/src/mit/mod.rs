//! MIT mode (Mini Cheetah protocol; CubeMars AK, T-Motor, Damiao, MyActuator), with Damiao's
//! own replies in [`DamiaoReply`].
//!
//! Standard id = motor id. Host → motor: 8-byte frames, either the special
//! `FF FF FF FF FF FF FF FC/FD/FE` (enter / exit / zero) or a command with position (16 bits),
//! velocity, kp, kd and feed-forward torque (12 bits each) packed big-endian and scaled to the
//! motor's [`MitRanges`]. Motor → host: a 6-, 7- or 8-byte reply starting with the motor id,
//! under the master id or the motor's own ([`ReplyId`]; [`heading`] tells a frame's direction).

mod command;
mod damiao;
mod direction;
mod quantize;
mod ranges;
mod reply;

pub use command::{
    MitCommand, MitFrame, clear_error, decode_host_frame, encode_command, enter, exit, zero,
};
pub use damiao::{
    DamiaoReply, DamiaoState, decode_damiao_reply, encode_damiao_reply, is_damiao_reply_from,
};
pub use direction::{Direction, Heading, ReplyId, ToldBy, heading};
pub use quantize::{float_to_uint, uint_to_float};
pub use ranges::MitRanges;
pub use reply::{MitReply, ReplyVariant, decode_reply, encode_reply, is_reply_from};

use crate::frame::CanId;

/// The 11-bit id of a motor (every u8 fits).
fn standard_id(motor_id: u8) -> CanId {
    CanId::standard(u16::from(motor_id)).expect("a u8 fits 11 bits")
}
