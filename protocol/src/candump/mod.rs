//! candump `-L` log lines: `(1436509052.249713) can0 029#0000A03F000060C0`.
//!
//! The format of can-utils' `candump -L` (also read and written by python-can, cantools and
//! SavvyCAN): seconds zero-padded to 10 digits, 6 fractional digits, the interface, and the
//! cansend frame part (see [`frame_text`]). Error frames carry `CAN_ERR_FLAG` (0x20000000) in an
//! 8-digit id. Parsing accepts lowercase hex and shorter second fields too; formatting writes the
//! canonical form, so `format(parse(line)) == line` for every line candump writes. CAN FD
//! lines (`##<flags><data>`) are [`Entry::Frame`]s of the FD kind; their FDF flag bit is not
//! written back.

mod frame_text;

use std::fmt;

pub use crate::socketcand::Timestamp;
pub use frame_text::{CAN_ERR_FLAG, FrameText, frame_text, parse_frame_text};

use crate::error::ProtocolError;
use crate::frame::{CanId, Frame};
use frame_text::{Part, parse_part, write_hex};

/// One log line, borrowing the interface name from the text.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LogLine<'a> {
    /// The `(secs.micros)` timestamp.
    pub timestamp: Timestamp,
    /// The interface name, e.g. `can0`.
    pub interface: &'a str,
    /// The frame the line records.
    pub entry: Entry,
}

/// What a log line records.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Entry {
    /// A data frame, a remote frame written `#R` (DLC 0) or `#R<dlc>` (DLC 1–8), or a CAN FD
    /// frame, `##<flags><data>`.
    Frame(Frame),
    /// A remote frame with DLC 0 written with its length, `#R0`.
    RemoteExplicitZero(CanId),
    /// An error frame: the error class bits (id without `CAN_ERR_FLAG`) and its data.
    Error {
        /// The error class bits (the id without `CAN_ERR_FLAG`).
        class: u32,
        /// The data bytes, zero-padded to 8.
        data: [u8; 8],
        /// The number of data bytes in the line (0–8).
        len: u8,
    },
}

impl Entry {
    /// The data, remote or FD frame, if this is not an error frame.
    pub fn frame(&self) -> Option<Frame> {
        match *self {
            Entry::Frame(frame) => Some(frame),
            Entry::RemoteExplicitZero(id) => Frame::remote(id, 0).ok(),
            Entry::Error { .. } => None,
        }
    }
}

fn bad(reason: &'static str, column: usize) -> ProtocolError {
    ProtocolError::BadLogLine { reason, column }
}

/// Parses one line (without its line terminator). Does not allocate.
pub fn parse_line(line: &str) -> Result<LogLine<'_>, ProtocolError> {
    let rest = line
        .strip_prefix('(')
        .ok_or(bad("expected '(' opening the timestamp", 1))?;
    let close = rest
        .find(')')
        .ok_or(bad("missing ')' closing the timestamp", line.len() + 1))?;
    let timestamp = parse_timestamp(&rest[..close])?;
    let after = &rest[close + 1..];
    let after_column = close + 3;
    let after = after
        .strip_prefix(' ')
        .ok_or(bad("expected one space after the timestamp", after_column))?;
    let space = after.find(' ').ok_or(bad(
        "missing the frame after the interface name",
        line.len() + 1,
    ))?;
    let interface = &after[..space];
    if interface.is_empty()
        || interface
            .bytes()
            .any(|b| b.is_ascii_whitespace() || b.is_ascii_control())
    {
        return Err(bad("bad interface name", after_column + 1));
    }
    let part_column = after_column + 1 + space + 1;
    let entry = match parse_part(&after[space + 1..], part_column)? {
        Part::Frame(frame) => Entry::Frame(frame),
        Part::RemoteExplicitZero(id) => Entry::RemoteExplicitZero(id),
        Part::Error { class, data, len } => Entry::Error { class, data, len },
    };
    Ok(LogLine {
        timestamp,
        interface,
        entry,
    })
}

fn parse_timestamp(text: &str) -> Result<Timestamp, ProtocolError> {
    let (secs, micros) = text
        .split_once('.')
        .ok_or(bad("timestamp needs a '.'", 2))?;
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    if !digits(secs) || secs.len() > 20 {
        return Err(bad("timestamp seconds are not a number", 2));
    }
    if !digits(micros) || micros.len() != 6 {
        return Err(bad(
            "timestamp needs exactly 6 fractional digits",
            secs.len() + 3,
        ));
    }
    let secs = secs
        .parse()
        .map_err(|_| bad("timestamp seconds out of range", 2))?;
    let micros = micros
        .parse()
        .map_err(|_| bad("bad timestamp fraction", 2))?;
    Ok(Timestamp { secs, micros })
}

impl fmt::Display for LogLine<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "({:010}.{:06}) {} ",
            self.timestamp.secs, self.timestamp.micros, self.interface
        )?;
        match self.entry {
            Entry::Frame(frame) => write!(f, "{}", frame_text(&frame)),
            Entry::RemoteExplicitZero(id) => {
                write!(f, "{id}")?;
                f.write_str("#R0")
            }
            Entry::Error { class, data, len } => {
                write!(f, "{:08X}#", CAN_ERR_FLAG | class)?;
                write_hex(f, &data[..usize::from(len.min(8))])
            }
        }
    }
}
