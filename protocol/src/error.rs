//! The one error type of the protocol crate.

use crate::odrive::Profile;

/// Everything that can go wrong while encoding or decoding a frame or a log line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProtocolError {
    /// An identifier outside its 11- or 29-bit range.
    #[error("CAN id 0x{id:X} is out of range for a {} identifier", if *extended { "29-bit" } else { "11-bit" })]
    IdOutOfRange {
        /// The rejected identifier value.
        id: u32,
        /// True if it was meant as a 29-bit identifier.
        extended: bool,
    },
    /// More than 8 data bytes.
    #[error("CAN payload of {len} bytes is longer than 8")]
    DataTooLong {
        /// The payload length, or the DLC of a remote frame.
        len: usize,
    },
    /// An ODrive node id above 0x3F (6 bits).
    #[error("ODrive node id {node_id} (0x{node_id:X}) is out of range 0..=0x3F")]
    NodeIdOutOfRange {
        /// The rejected node id.
        node_id: u8,
    },
    /// A 29-bit frame given to a codec that only uses 11-bit identifiers.
    #[error("extended CAN id 0x{id:08X}: this protocol uses 11-bit identifiers")]
    ExtendedId {
        /// The 29-bit identifier.
        id: u32,
    },
    /// A command id with no meaning in the chosen ODrive profile.
    #[error("command id 0x{cmd:02X} is not a message of ODrive profile {profile}")]
    UnknownCommand {
        /// The 5-bit command id.
        cmd: u8,
        /// The profile it was decoded with.
        profile: Profile,
    },
    /// A message that exists only in the other ODrive profile.
    #[error("message {message} does not exist in ODrive profile {profile}")]
    MessageNotInProfile {
        /// The message's name in the profile that defines it.
        message: &'static str,
        /// The profile that lacks it.
        profile: Profile,
    },
    /// A field value that the chosen profile's wire format cannot carry.
    #[error("{what} cannot be sent in ODrive profile {profile}")]
    Unsupported {
        /// What cannot be sent.
        what: &'static str,
        /// The profile whose wire format cannot carry it.
        profile: Profile,
    },
    /// A command that cannot be requested (it is not a Get_* message).
    #[error("{message} cannot be requested: it is not a Get_* message in ODrive profile {profile}")]
    NotRequestable {
        /// The command's name in `profile`.
        message: &'static str,
        /// The profile the request was built for.
        profile: Profile,
    },
    /// A payload shorter than the message needs.
    #[error("{message} needs {expected} payload bytes, got {actual}")]
    PayloadTooShort {
        /// The name of the message being decoded.
        message: &'static str,
        /// The number of payload bytes the message needs.
        expected: usize,
        /// The number of payload bytes the frame has.
        actual: usize,
    },
    /// A frame whose length is not one the message allows.
    #[error("{message} must be {expected} bytes long, got {actual}")]
    BadLength {
        /// The name of the message being decoded.
        message: &'static str,
        /// The allowed length(s), as text (e.g. `"6, 7 or 8"`).
        expected: &'static str,
        /// The frame's payload length.
        actual: usize,
    },
    /// A remote (RTR) frame where a data frame is needed.
    #[error("{message}: unexpected remote (RTR) frame")]
    UnexpectedRemote {
        /// The name of the message being decoded.
        message: &'static str,
    },
    /// NaN or infinity in a field that is sent on the wire.
    #[error("{field} is not a finite number ({value})")]
    NotFinite {
        /// The name of the field.
        field: &'static str,
        /// The NaN or infinite value.
        value: f32,
    },
    /// A value that does not fit its wire field.
    #[error("{field} = {value} does not fit its wire field ({range})")]
    ValueOutOfRange {
        /// The name of the field.
        field: &'static str,
        /// The rejected value (widened to f64).
        value: f64,
        /// The accepted range, as text.
        range: &'static str,
    },
    /// A text that names no known value (profile, enum member, preset).
    #[error("unknown {kind} '{value}' (expected one of: {expected})")]
    UnknownName {
        /// What kind of name was looked up (e.g. `"axis state"`).
        kind: &'static str,
        /// The text given.
        value: String,
        /// The accepted names, comma-separated.
        expected: String,
    },
    /// A CAN error frame where a data or remote frame is needed.
    #[error("a CAN error frame carries no data frame")]
    ErrorFrame,
    /// A malformed candump `-L` line or cansend frame text.
    #[error("bad candump line at column {column}: {reason}")]
    BadLogLine {
        /// What is wrong.
        reason: &'static str,
        /// The 1-based column where the problem was found.
        column: usize,
    },
    /// A payload length that no CAN FD DLC codes (or one above 64 bytes).
    #[error(
        "CAN FD payload of {len} bytes is not an FD length (0-8, 12, 16, 20, 24, 32, 48 or 64)"
    )]
    FdLength {
        /// The payload length.
        len: usize,
    },
    /// A CAN FD frame where only classic frames can go (a classic socket or bus).
    #[error("a CAN FD frame of {len} bytes cannot go on a classic CAN bus")]
    FdOnClassicBus {
        /// The payload length.
        len: usize,
    },
    /// A malformed field of a candump `-L` line, with the text that is wrong.
    #[error("bad candump line at column {column}: {reason} ('{value}')")]
    BadLogField {
        /// What is wrong.
        reason: &'static str,
        /// The offending text.
        value: String,
        /// The 1-based column where it starts.
        column: usize,
    },
    /// A moteus multiplex frame that cannot be parsed.
    #[error("moteus frame: {reason} at byte {offset}")]
    BadMultiplex {
        /// What is wrong.
        reason: &'static str,
        /// The offset into the payload where it was found.
        offset: usize,
    },
    /// A RobStride / CyberGear frame of another communication type than the decoder's.
    #[error("{message} needs communication type {expected}, got {actual}")]
    WrongFrameType {
        /// The name of the message being decoded.
        message: &'static str,
        /// The type it needs.
        expected: u8,
        /// The frame's type (id bits 24-28).
        actual: u8,
    },
    /// A parameter value of another type than the parameter's.
    #[error("parameter {name} holds {expected}, not {actual}")]
    ParameterType {
        /// The parameter's name.
        name: &'static str,
        /// Its type.
        expected: &'static str,
        /// The type of the value given.
        actual: &'static str,
    },
    /// A value outside the range its field can carry.
    #[error("{field} = {value} is outside {min}..={max}")]
    ValueOutOfBounds {
        /// The name of the field.
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// The smallest accepted value.
        min: f64,
        /// The largest accepted value.
        max: f64,
    },
    /// A frame or parameter the drive model does not have.
    #[error("{what} does not exist on the {model}")]
    NotOnModel {
        /// What was asked for.
        what: &'static str,
        /// The model's name.
        model: &'static str,
    },
}
