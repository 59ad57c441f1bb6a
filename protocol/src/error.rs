//! The one error type of the protocol crate.

use crate::odrive::Profile;

/// Everything that can go wrong while encoding or decoding a frame or a log line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProtocolError {
    /// An identifier outside its 11- or 29-bit range.
    #[error("CAN id 0x{id:X} is out of range for a {} identifier", if *extended { "29-bit" } else { "11-bit" })]
    IdOutOfRange { id: u32, extended: bool },
    /// More than 8 data bytes.
    #[error("CAN payload of {len} bytes is longer than 8")]
    DataTooLong { len: usize },
    /// An ODrive node id above 0x3F (6 bits).
    #[error("ODrive node id {node_id} (0x{node_id:X}) is out of range 0..=0x3F")]
    NodeIdOutOfRange { node_id: u8 },
    /// A 29-bit frame given to a codec that only uses 11-bit identifiers.
    #[error("extended CAN id 0x{id:08X}: this protocol uses 11-bit identifiers")]
    ExtendedId { id: u32 },
    /// A command id with no meaning in the chosen ODrive profile.
    #[error("command id 0x{cmd:02X} is not a message of ODrive profile {profile}")]
    UnknownCommand { cmd: u8, profile: Profile },
    /// A message that exists only in the other ODrive profile.
    #[error("message {message} does not exist in ODrive profile {profile}")]
    MessageNotInProfile {
        message: &'static str,
        profile: Profile,
    },
    /// A field value that the chosen profile's wire format cannot carry.
    #[error("{what} cannot be sent in ODrive profile {profile}")]
    Unsupported {
        what: &'static str,
        profile: Profile,
    },
    /// A command that cannot be requested (it is not a Get_* message).
    #[error("{message} cannot be requested: it is not a Get_* message in ODrive profile {profile}")]
    NotRequestable {
        message: &'static str,
        profile: Profile,
    },
    /// A payload shorter than the message needs.
    #[error("{message} needs {expected} payload bytes, got {actual}")]
    PayloadTooShort {
        message: &'static str,
        expected: usize,
        actual: usize,
    },
    /// A frame whose length is not one the message allows.
    #[error("{message} must be {expected} bytes long, got {actual}")]
    BadLength {
        message: &'static str,
        expected: &'static str,
        actual: usize,
    },
    /// A remote (RTR) frame where a data frame is needed.
    #[error("{message}: unexpected remote (RTR) frame")]
    UnexpectedRemote { message: &'static str },
    /// NaN or infinity in a field that is sent on the wire.
    #[error("{field} is not a finite number ({value})")]
    NotFinite { field: &'static str, value: f32 },
    /// A value that does not fit its wire field.
    #[error("{field} = {value} does not fit its wire field ({range})")]
    ValueOutOfRange {
        field: &'static str,
        value: f64,
        range: &'static str,
    },
    /// A text that names no known value (profile, enum member, preset).
    #[error("unknown {kind} '{value}' (expected one of: {expected})")]
    UnknownName {
        kind: &'static str,
        value: String,
        expected: String,
    },
    /// A malformed candump `-L` line or cansend frame text.
    #[error("bad candump line at column {column}: {reason}")]
    BadLogLine { reason: &'static str, column: usize },
}
