//! The frame part of a candump line, which is also cansend's syntax: `02E#0000803F`,
//! `12345678#DEAD`, `029#R`, `029#R8`, error frames `20000004#0000000000000000`, and CAN FD
//! frames `00008001##1<data>`: two `#`, one hex digit of flags (1 = BRS, 2 = ESI; 4 = FDF,
//! which newer kernels set on every FD frame, is accepted and not written back), then 0–64
//! data bytes of an FD length.

use std::fmt;

use crate::error::ProtocolError;
use crate::fd::{FD_MAX_LEN, FdFlags, fd_dlc};
use crate::frame::{CanId, Frame, FrameKind};

/// The FD flag bit that marks the FD format itself (`CANFD_FDF` of `<linux/can.h>`).
const FDF_FLAG: u8 = 0x04;

/// `CAN_ERR_FLAG` of `<linux/can.h>`: set in the 8-digit id of an error frame.
pub const CAN_ERR_FLAG: u32 = 0x2000_0000;

/// A parsed frame part.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Part {
    /// A data frame, a remote frame in its canonical form (`#R` for DLC 0, `#R<d>` otherwise),
    /// or a CAN FD frame.
    Frame(Frame),
    /// A remote frame with DLC 0 written `#R0`.
    RemoteExplicitZero(CanId),
    /// An error frame: class bits and data.
    Error { class: u32, data: [u8; 8], len: u8 },
}

fn bad(reason: &'static str, column: usize) -> ProtocolError {
    ProtocolError::BadLogLine { reason, column }
}

fn nibble(byte: u8) -> Option<u8> {
    match byte {
        b'0'..=b'9' => Some(byte - b'0'),
        b'A'..=b'F' => Some(byte - b'A' + 10),
        b'a'..=b'f' => Some(byte - b'a' + 10),
        _ => None,
    }
}

/// Parses `text`; `column` is the 1-based column of its first character (for error reports).
pub(super) fn parse_part(text: &str, column: usize) -> Result<Part, ProtocolError> {
    let bytes = text.as_bytes();
    let hash = bytes
        .iter()
        .position(|b| *b == b'#')
        .ok_or(bad("missing '#' after the CAN id", column))?;
    let mut id = 0u32;
    for (i, byte) in bytes[..hash].iter().enumerate() {
        let digit = nibble(*byte).ok_or(bad("CAN id is not hexadecimal", column + i))?;
        id = id << 4 | u32::from(digit);
    }
    let rest = &bytes[hash + 1..];
    let rest_column = column + hash + 1;
    let fd = rest.first() == Some(&b'#');
    match hash {
        3 => {
            let id = CanId::standard(id as u16)
                .map_err(|_| bad("3-digit CAN id above 0x7FF", column))?;
            if fd {
                return parse_fd(id, &rest[1..], rest_column + 1);
            }
            parse_body(id, rest, rest_column)
        }
        8 if fd && id & CAN_ERR_FLAG != 0 => Err(bad(
            "an error frame cannot be a CAN FD frame ('##')",
            rest_column,
        )),
        8 if id & CAN_ERR_FLAG != 0 => {
            if id > (CAN_ERR_FLAG | crate::frame::EXTENDED_ID_MAX) {
                return Err(bad(
                    "8-digit CAN id has flag bits above the error flag",
                    column,
                ));
            }
            let (data, len) = parse_data(rest, rest_column)?;
            Ok(Part::Error {
                class: id & !CAN_ERR_FLAG,
                data,
                len,
            })
        }
        8 => {
            let id =
                CanId::extended(id).map_err(|_| bad("8-digit CAN id above 0x1FFFFFFF", column))?;
            if fd {
                return parse_fd(id, &rest[1..], rest_column + 1);
            }
            parse_body(id, rest, rest_column)
        }
        _ => Err(bad(
            "CAN id must have 3 (standard) or 8 (extended) hex digits",
            column,
        )),
    }
}

fn parse_body(id: CanId, rest: &[u8], column: usize) -> Result<Part, ProtocolError> {
    match rest {
        [b'R' | b'r'] => Frame::remote(id, 0).map(Part::Frame),
        [b'R' | b'r', b'0'] => Ok(Part::RemoteExplicitZero(id)),
        [b'R' | b'r', dlc] => {
            let dlc = nibble(*dlc)
                .filter(|d| *d <= 8)
                .ok_or(bad("remote frame DLC must be 0..=8", column + 1))?;
            Frame::remote(id, dlc).map(Part::Frame)
        }
        [b'R' | b'r', ..] => Err(bad(
            "unexpected text after the remote frame DLC",
            column + 2,
        )),
        _ => {
            let (data, len) = parse_data(rest, column)?;
            Frame::data(id, &data[..usize::from(len)]).map(Part::Frame)
        }
    }
}

/// The flags digit and data of an FD frame (after `##`); `column` is the flags digit's.
fn parse_fd(id: CanId, rest: &[u8], column: usize) -> Result<Part, ProtocolError> {
    let (&digit, data) = rest
        .split_first()
        .ok_or(bad("missing the CAN FD flags digit after '##'", column))?;
    let flags = nibble(digit)
        .filter(|f| f & !(FdFlags::all().bits() | FDF_FLAG) == 0)
        .ok_or_else(|| ProtocolError::BadLogField {
            reason: "CAN FD flags must be a hex digit of BRS (1), ESI (2) and FDF (4)",
            value: char::from(digit).to_string(),
            column,
        })?;
    let (bytes, len) = parse_hex::<FD_MAX_LEN>(data, column + 1, "more than 64 data bytes")?;
    if fd_dlc(len).is_none() {
        return Err(ProtocolError::BadLogField {
            reason: "CAN FD data length must be 0-8, 12, 16, 20, 24, 32, 48 or 64 bytes",
            value: format!("{len} bytes"),
            column: column + 1,
        });
    }
    Frame::fd(id, &bytes[..len], FdFlags::from_bits_truncate(flags)).map(Part::Frame)
}

fn parse_data(rest: &[u8], column: usize) -> Result<([u8; 8], u8), ProtocolError> {
    let (data, len) = parse_hex::<8>(rest, column, "more than 8 data bytes")?;
    Ok((data, len as u8))
}

/// Pairs of hex digits into at most `N` bytes; `too_long` is the error for more.
fn parse_hex<const N: usize>(
    rest: &[u8],
    column: usize,
    too_long: &'static str,
) -> Result<([u8; N], usize), ProtocolError> {
    if rest.len() % 2 != 0 {
        return Err(bad(
            "odd number of hex digits in the data",
            column + rest.len() - 1,
        ));
    }
    if rest.len() > 2 * N {
        return Err(bad(too_long, column + 2 * N));
    }
    let mut data = [0u8; N];
    for (i, pair) in rest.chunks_exact(2).enumerate() {
        let high = nibble(pair[0]).ok_or(bad("data is not hexadecimal", column + 2 * i))?;
        let low = nibble(pair[1]).ok_or(bad("data is not hexadecimal", column + 2 * i + 1))?;
        data[i] = high << 4 | low;
    }
    Ok((data, rest.len() / 2))
}

/// Parses cansend frame text: classic (`02E#0000803F`, `029#R`) or FD (`00008001##1010000`).
pub fn parse_frame_text(text: &str) -> Result<Frame, ProtocolError> {
    match parse_part(text, 1)? {
        Part::Frame(frame) => Ok(frame),
        Part::RemoteExplicitZero(id) => Frame::remote(id, 0),
        Part::Error { .. } => Err(bad("an error frame cannot be sent", 1)),
    }
}

/// The frame as cansend / candump write it: uppercase hex, id `%03X` or `%08X`,
/// remote frames `#R` (DLC 0) or `#R<dlc>`, FD frames `##` with the flags digit (BRS 1, ESI 2)
/// before the data.
pub fn frame_text(frame: &Frame) -> FrameText {
    FrameText(*frame)
}

/// [`frame_text`]'s `Display` value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameText(Frame);

pub(super) fn write_hex(f: &mut fmt::Formatter<'_>, data: &[u8]) -> fmt::Result {
    data.iter().try_for_each(|byte| write!(f, "{byte:02X}"))
}

impl fmt::Display for FrameText {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0.id())?;
        match (self.0.kind(), self.0.dlc()) {
            (FrameKind::Remote, 0) => f.write_str("#R"),
            (FrameKind::Remote, dlc) => write!(f, "#R{dlc}"),
            (FrameKind::Data, _) => {
                f.write_str("#")?;
                write_hex(f, self.0.payload())
            }
            (FrameKind::Fd(flags), _) => {
                write!(f, "##{:X}", flags.bits())?;
                write_hex(f, self.0.payload())
            }
        }
    }
}
