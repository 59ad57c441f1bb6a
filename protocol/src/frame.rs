//! The CAN frame value shared by every codec, bus and node.

use crate::error::ProtocolError;

/// Largest standard (11-bit) identifier.
pub const STANDARD_ID_MAX: u16 = 0x7FF;
/// Largest extended (29-bit) identifier.
pub const EXTENDED_ID_MAX: u32 = 0x1FFF_FFFF;

/// An 11-bit (standard) or 29-bit (extended) CAN identifier.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum CanId {
    /// 11-bit identifier (0..=0x7FF).
    Standard(u16),
    /// 29-bit identifier (0..=0x1FFF_FFFF).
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
        Ok(CanId::Standard(id))
    }

    /// An extended id, checked against the 29-bit range.
    pub fn extended(id: u32) -> Result<Self, ProtocolError> {
        if id > EXTENDED_ID_MAX {
            return Err(ProtocolError::IdOutOfRange { id, extended: true });
        }
        Ok(CanId::Extended(id))
    }

    /// The raw identifier value.
    pub fn raw(self) -> u32 {
        match self {
            CanId::Standard(id) => u32::from(id),
            CanId::Extended(id) => id,
        }
    }

    /// True for a 29-bit identifier.
    pub fn is_extended(self) -> bool {
        matches!(self, CanId::Extended(_))
    }
}

/// A classic CAN frame: a data frame with 0–8 bytes, or a remote (RTR) frame with a DLC.
///
/// Stored inline (no heap). Construct with [`Frame::data`] or [`Frame::remote`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Frame {
    id: CanId,
    remote: bool,
    len: u8,
    bytes: [u8; 8],
}

impl Frame {
    /// A data frame; fails if `data` is longer than 8 bytes.
    pub fn data(id: CanId, data: &[u8]) -> Result<Self, ProtocolError> {
        if data.len() > 8 {
            return Err(ProtocolError::DataTooLong { len: data.len() });
        }
        let mut bytes = [0u8; 8];
        bytes[..data.len()].copy_from_slice(data);
        Ok(Frame {
            id,
            remote: false,
            len: data.len() as u8,
            bytes,
        })
    }

    /// A remote (RTR) frame; fails if `dlc` is above 8.
    pub fn remote(id: CanId, dlc: u8) -> Result<Self, ProtocolError> {
        if dlc > 8 {
            return Err(ProtocolError::DataTooLong {
                len: usize::from(dlc),
            });
        }
        Ok(Frame {
            id,
            remote: true,
            len: dlc,
            bytes: [0; 8],
        })
    }

    /// The identifier.
    pub fn id(&self) -> CanId {
        self.id
    }

    /// True for a remote (RTR) frame.
    pub fn is_remote(&self) -> bool {
        self.remote
    }

    /// The data length code (payload length of a data frame, requested length of a remote frame).
    pub fn dlc(&self) -> u8 {
        self.len
    }

    /// The payload; empty for a remote frame.
    pub fn payload(&self) -> &[u8] {
        if self.remote {
            &[]
        } else {
            &self.bytes[..usize::from(self.len)]
        }
    }
}

/// A frame with the time it was received, in seconds on the receiver's bus clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimedFrame {
    /// Receive time in s.
    pub t_s: f64,
    /// The frame.
    pub frame: Frame,
}
