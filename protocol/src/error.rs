//! The one error type of the protocol crate.

/// Everything that can go wrong while encoding or decoding a frame or a log line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProtocolError {
    /// An identifier outside its 11- or 29-bit range.
    #[error("CAN id 0x{id:X} is out of range for a {} identifier", if *extended { "29-bit" } else { "11-bit" })]
    IdOutOfRange { id: u32, extended: bool },
    /// More than 8 data bytes.
    #[error("CAN payload of {len} bytes is longer than 8")]
    DataTooLong { len: usize },
}
