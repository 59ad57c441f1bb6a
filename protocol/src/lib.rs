//! canjoint-protocol: the pure CAN codec of canjoint (no I/O, no allocation per frame).
//!
//! - [`frame`]: the CAN [`Frame`] (classic data or remote, or CAN FD) and [`CanId`] every
//!   codec, bus and node shares.
//! - [`fd`]: CAN FD's lengths (up to 64 bytes) and flags ([`FdFlags`]: BRS and ESI).
//! - [`wire`]: how many bits a classic or FD frame takes on the wire, for a bus budget.
//! - [`drive`]: [`DriveProtocol`], which protocol a bus speaks.
//! - [`odrive`]: ODrive CANSimple, fw 0.6 ([`odrive::Profile::Fw06`]) and fw 0.5
//!   ([`odrive::Profile::Fw05`]), typed messages in the drive's units.
//! - [`mit`]: MIT mode (Mini Cheetah protocol: CubeMars AK, T-Motor, Damiao), with range presets.
//! - [`moteus`]: mjbots moteus's register protocol over CAN FD: ids, multiplex subframes,
//!   register scalings, position / torque / current / stop / brake commands, queries, replies.
//! - [`robstride`]: the RobStride (RS00–RS06, EL05) and Xiaomi CyberGear private protocol:
//!   29-bit ids, operation control, feedback, parameters by name and fault reports, per model.
//! - [`candump`]: candump `-L` log lines and cansend frame text, classic and FD (`##`).
//! - [`socketcand`]: the socketcand raw-mode ASCII protocol.
//! - with the `socketcan` feature, `TryFrom` conversions to and from the socketcan crate's
//!   frames.
//!
//! Decoders take any frame from the bus and return a typed error instead of panicking.
//!
//! ```
//! use canjoint_protocol::{candump, odrive};
//! use odrive::{Body, Message, Profile};
//!
//! // Node 1 asks for 1 N·m.
//! let frame = odrive::encode(Profile::Fw06, 1, &Message::SetInputTorque { torque_nm: 1.0 })?;
//! assert_eq!(candump::frame_text(&frame).to_string(), "02E#0000803F");
//!
//! // A logged encoder reply.
//! let line = candump::parse_line("(1436509052.249713) can0 029#0000A03F000060C0")?;
//! let decoded = odrive::decode(Profile::Fw06, &line.entry.frame().unwrap())?;
//! assert_eq!(decoded.node_id, 1);
//! assert_eq!(decoded.body, Body::Message(Message::EncoderEstimates { pos_turn: 1.25, vel_turn_s: -3.5 }));
//! # Ok::<(), canjoint_protocol::ProtocolError>(())
//! ```

#![deny(missing_docs)]

pub mod candump;
pub mod drive;
pub mod error;
pub mod fd;
mod finite;
pub mod frame;
pub mod mit;
pub mod moteus;
mod number;
pub mod odrive;
pub mod robstride;
#[cfg(feature = "socketcan")]
mod socketcan_frame;
pub mod socketcand;
pub mod wire;

pub use drive::{DriveProtocol, ProtocolChoice};
pub use error::ProtocolError;
pub use fd::FdFlags;
pub use frame::{CanId, Frame, FrameKind, TimedFrame};
pub use number::Shortest;
