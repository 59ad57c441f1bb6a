//! The CAN frame value shared by every codec, bus and node.

use crate::error::ProtocolError;
use crate::fd::{FD_MAX_LEN, FdFlags, fd_dlc, fd_len_for};

/// Largest standard (11-bit) identifier.
pub const STANDARD_ID_MAX: u16 = 0x7FF;
/// Largest extended (29-bit) identifier.
pub const EXTENDED_ID_MAX: u32 = 0x1FFF_FFFF;

/// An 11-bit (standard) or 29-bit (extended) CAN identifier.
///
/// The only ways to build one are the checked constructors [`CanId::standard`] and
/// [`CanId::extended`], so an identifier outside its range cannot exist.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct CanId(Repr);

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
enum Repr {
    Standard(u16),
    Extended(u32),
}

impl CanId {
    /// A standard id, checked against the 11-bit range.
    pub fn standard(id: u16) -> Result<Self, ProtocolError> {
        if id > STANDARD_ID_MAX {
            return Err(ProtocolError::IdOutOfRange {
                id: u32::from(id),
                extended: false,
            });
        }
        Ok(CanId(Repr::Standard(id)))
    }

    /// An extended id, checked against the 29-bit range.
    pub fn extended(id: u32) -> Result<Self, ProtocolError> {
        if id > EXTENDED_ID_MAX {
            return Err(ProtocolError::IdOutOfRange { id, extended: true });
        }
        Ok(CanId(Repr::Extended(id)))
    }

    /// The raw identifier value.
    pub fn raw(self) -> u32 {
        match self.0 {
            Repr::Standard(id) => u32::from(id),
            Repr::Extended(id) => id,
        }
    }

    /// True for a 29-bit identifier.
    pub fn is_extended(self) -> bool {
        matches!(self.0, Repr::Extended(_))
    }

    /// The 11-bit value of a standard identifier, `None` for an extended one.
    pub fn as_standard(self) -> Option<u16> {
        match self.0 {
            Repr::Standard(id) => Some(id),
            Repr::Extended(_) => None,
        }
    }
}

/// The id as candump, cansend and socketcand write it: 3 hex digits (standard) or 8
/// (extended), upper case.
impl std::fmt::Display for CanId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.0 {
            Repr::Standard(id) => write!(f, "{id:03X}"),
            Repr::Extended(id) => write!(f, "{id:08X}"),
        }
    }
}

#[cfg(feature = "serde")]
impl serde::Serialize for CanId {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_u32(self.raw())
    }
}

/// What kind of frame a [`Frame`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FrameKind {
    /// A classic CAN 2.0 data frame, 0–8 bytes.
    Data,
    /// A classic remote (RTR) frame, asking for `dlc` bytes.
    Remote,
    /// A CAN FD frame, 0–64 bytes of an FD length, with its flags.
    Fd(FdFlags),
}

/// A CAN frame: a classic data frame with 0–8 bytes, a classic remote (RTR) frame with a DLC,
/// or a CAN FD frame with 0–64 bytes of one of the [`FD_LENGTHS`](crate::fd::FD_LENGTHS) and
/// its BRS / ESI flags. One type serves every bus, codec and node: a classic bus refuses the FD
/// kind where it sends.
///
/// Stored inline (no heap). Construct with [`Frame::data`], [`Frame::remote`], [`Frame::fd`]
/// or [`Frame::fd_padded`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Frame {
    id: CanId,
    kind: FrameKind,
    len: u8,
    bytes: [u8; FD_MAX_LEN],
}

impl Frame {
    /// A classic data frame; fails if `data` is longer than 8 bytes.
    pub fn data(id: CanId, data: &[u8]) -> Result<Self, ProtocolError> {
        if data.len() > 8 {
            return Err(ProtocolError::DataTooLong { len: data.len() });
        }
        Ok(Self::filled(id, FrameKind::Data, data, 0))
    }

    /// A classic remote (RTR) frame; fails if `dlc` is above 8.
    pub fn remote(id: CanId, dlc: u8) -> Result<Self, ProtocolError> {
        if dlc > 8 {
            return Err(ProtocolError::DataTooLong {
                len: usize::from(dlc),
            });
        }
        Ok(Frame {
            id,
            kind: FrameKind::Remote,
            len: dlc,
            bytes: [0; FD_MAX_LEN],
        })
    }

    /// A CAN FD frame carrying exactly `data`; fails unless its length is an FD length.
    pub fn fd(id: CanId, data: &[u8], flags: FdFlags) -> Result<Self, ProtocolError> {
        fd_dlc(data.len()).ok_or(ProtocolError::FdLength { len: data.len() })?;
        Ok(Self::filled(id, FrameKind::Fd(flags), data, 0))
    }

    /// A CAN FD frame carrying `data` followed by `pad` bytes up to the next FD length; fails
    /// above 64 bytes.
    pub fn fd_padded(
        id: CanId,
        data: &[u8],
        flags: FdFlags,
        pad: u8,
    ) -> Result<Self, ProtocolError> {
        let len = fd_len_for(data.len()).ok_or(ProtocolError::FdLength { len: data.len() })?;
        let mut frame = Self::filled(id, FrameKind::Fd(flags), data, pad);
        frame.len = len;
        Ok(frame)
    }

    /// `data` (at most 64 bytes, checked by the callers) with the rest of the buffer `pad`.
    fn filled(id: CanId, kind: FrameKind, data: &[u8], pad: u8) -> Self {
        let mut bytes = [pad; FD_MAX_LEN];
        bytes[..data.len()].copy_from_slice(data);
        Frame {
            id,
            kind,
            len: data.len() as u8,
            bytes,
        }
    }

    /// The identifier.
    pub fn id(&self) -> CanId {
        self.id
    }

    /// The frame's kind.
    pub fn kind(&self) -> FrameKind {
        self.kind
    }

    /// True for a remote (RTR) frame.
    pub fn is_remote(&self) -> bool {
        self.kind == FrameKind::Remote
    }

    /// True for a CAN FD frame.
    pub fn is_fd(&self) -> bool {
        matches!(self.kind, FrameKind::Fd(_))
    }

    /// An FD frame's flags, `None` for a classic frame.
    pub fn fd_flags(&self) -> Option<FdFlags> {
        match self.kind {
            FrameKind::Fd(flags) => Some(flags),
            _ => None,
        }
    }

    /// The payload length of a data or FD frame (padding included), the requested length of a
    /// remote frame.
    pub fn dlc(&self) -> u8 {
        self.len
    }

    /// The payload; empty for a remote frame.
    pub fn payload(&self) -> &[u8] {
        if self.is_remote() {
            &[]
        } else {
            &self.bytes[..usize::from(self.len)]
        }
    }

    /// The same id and payload as a classic data frame (a drive answers a classic request
    /// classically); fails above 8 bytes. FD flags have no classic meaning and are dropped; a
    /// remote frame comes back as it is.
    pub fn to_classic(&self) -> Result<Self, ProtocolError> {
        match self.kind {
            FrameKind::Remote => Ok(*self),
            _ => Frame::data(self.id, self.payload()),
        }
    }
}

/// A frame with its times, in seconds on the receiver's bus clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimedFrame {
    /// When the frame was on the bus: the transport's own timestamp where it has one (the
    /// socketcand server's, the kernel's), else the receive time.
    pub t_s: f64,
    /// When this process received it.
    pub rx_s: f64,
    /// Which of the receiver's buses it came on (0 where there is one bus): two buses may
    /// carry drives whose frames look alike.
    pub bus: u8,
    /// The frame.
    pub frame: Frame,
}

impl TimedFrame {
    /// A frame on bus 0 whose bus time is its receive time.
    pub fn received(t_s: f64, frame: Frame) -> Self {
        TimedFrame {
            t_s,
            rx_s: t_s,
            bus: 0,
            frame,
        }
    }
}
