//! canjoint-protocol: pure CAN codec (no I/O, no allocation per frame).
pub mod error;
mod finite;
pub mod frame;
pub mod mit;
pub mod odrive;
pub mod socketcand;

pub use error::ProtocolError;
pub use frame::{CanId, Frame};
