//! mjbots moteus: its register protocol over CAN FD.
//!
//! A frame is a sequence of [`multiplex`] subframes that write, read or reply with
//! [`Register`]s, in int8, int16, int32 or f32 ([`Resolution`]), each integer type scaled per
//! [`Quantity`]. The arbitration id ([`MoteusId`]) carries the source, the destination and
//! the reply-request bit; frames are padded with NOP bytes (0x50) to an FD length, and sent
//! with BRS unless [`Addressing::brs`] is off.
//!
//! Every command writes the mode first ([`encode_position`], [`encode_current`],
//! [`encode_stop`], [`encode_brake`]) and may end with a query ([`QueryResolution`], which the
//! gateway can configure); [`encode_query`] asks without commanding. [`decode_reply`] reads
//! the reply, with the [`Mode`] and [`Fault`] by name. The drive's side (what an emulated
//! moteus reads and answers) is in [`node`].
//!
//! ```
//! use canjoint_protocol::moteus::{self, Addressing, PositionCommand, PositionResolution, QueryResolution};
//!
//! let frame = moteus::encode_position(
//!     &Addressing::to(1),
//!     &PositionCommand::torque(0.5, Some(0.05)),
//!     &PositionResolution::default(),
//!     Some(&QueryResolution::default()),
//! )?;
//! assert_eq!(frame.id().raw(), 0x8001);
//! assert_eq!(&frame.payload()[..3], [0x01, 0x00, 0x0A]); // mode = position, first
//! # Ok::<(), canjoint_protocol::ProtocolError>(())
//! ```

mod command;
mod id;
mod mode;
pub mod multiplex;
pub mod node;
mod register;
mod reply;

pub use command::{
    Addressing, PositionCommand, PositionResolution, QueryResolution, encode_brake, encode_current,
    encode_position, encode_query, encode_stop,
};
pub use id::{BROADCAST, MoteusId, REPLY_REQUESTED};
pub use mode::{Fault, Mode};
pub use multiplex::{Raw, Resolution};
pub use register::{Quantity, Register};
pub use reply::{MoteusReply, decode_reply};
