//! CAN FD frames: up to 64 data bytes, with the bit-rate-switch (BRS) and error-state (ESI)
//! flags, beside the classic [`Frame`].
//!
//! An FD frame's payload length is one a DLC can code: 0–8, 12, 16, 20, 24, 32, 48 or 64
//! bytes ([`FD_LENGTHS`]). A sender with a payload between two of them pads it up to the next
//! ([`FdFrame::padded`]). FD frames have no remote (RTR) form. [`AnyFrame`] holds either kind,
//! for a bus that carries both.
//!
//! ```
//! use canjoint_protocol::{AnyFrame, CanId, FdFlags, FdFrame};
//!
//! let id = CanId::extended(0x8001)?;
//! let frame = FdFrame::padded(id, &[0x01, 0x00, 0x00], FdFlags::BRS, 0x50)?;
//! assert_eq!(frame.payload(), [0x01, 0x00, 0x00]);
//! let long = FdFrame::padded(id, &[0x11; 9], FdFlags::BRS, 0x50)?;
//! assert_eq!(long.len(), 12);
//! assert_eq!(&long.payload()[9..], [0x50; 3]);
//! assert!(AnyFrame::from(long).is_fd());
//! # Ok::<(), canjoint_protocol::ProtocolError>(())
//! ```

use crate::error::ProtocolError;
use crate::frame::{CanId, Frame};

/// The payload lengths an FD frame can have, in increasing order.
pub const FD_LENGTHS: [u8; 16] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64];

/// Largest FD payload.
pub const FD_MAX_LEN: usize = 64;

/// The smallest FD length that holds `len` bytes, `None` above 64.
pub fn fd_len_for(len: usize) -> Option<u8> {
    FD_LENGTHS.iter().copied().find(|l| usize::from(*l) >= len)
}

/// The DLC (0–15) that codes an FD payload length, `None` if `len` is not an FD length.
pub fn fd_dlc(len: usize) -> Option<u8> {
    FD_LENGTHS
        .iter()
        .position(|l| usize::from(*l) == len)
        .map(|dlc| dlc as u8)
}

bitflags::bitflags! {
    /// The flags of an FD frame, with the bit values SocketCAN and candump use.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
    pub struct FdFlags: u8 {
        /// Bit rate switch: the data phase goes at the data bit rate.
        const BRS = 0x01;
        /// Error state indicator: the sender is error-passive.
        const ESI = 0x02;
    }
}

/// A CAN FD data frame: 0–64 bytes of one of the [`FD_LENGTHS`], with its [`FdFlags`].
///
/// Stored inline (no heap). Construct with [`FdFrame::new`] or [`FdFrame::padded`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct FdFrame {
    id: CanId,
    flags: FdFlags,
    len: u8,
    bytes: [u8; FD_MAX_LEN],
}

impl FdFrame {
    /// A frame carrying exactly `data`; fails unless its length is an FD length.
    pub fn new(id: CanId, data: &[u8], flags: FdFlags) -> Result<Self, ProtocolError> {
        let len = fd_dlc(data.len())
            .map(|_| data.len() as u8)
            .ok_or(ProtocolError::FdLength { len: data.len() })?;
        let mut bytes = [0u8; FD_MAX_LEN];
        bytes[..data.len()].copy_from_slice(data);
        Ok(FdFrame {
            id,
            flags,
            len,
            bytes,
        })
    }

    /// A frame carrying `data` followed by `pad` bytes up to the next FD length; fails above
    /// 64 bytes.
    pub fn padded(id: CanId, data: &[u8], flags: FdFlags, pad: u8) -> Result<Self, ProtocolError> {
        let len = fd_len_for(data.len()).ok_or(ProtocolError::FdLength { len: data.len() })?;
        let mut bytes = [pad; FD_MAX_LEN];
        bytes[..data.len()].copy_from_slice(data);
        Ok(FdFrame {
            id,
            flags,
            len,
            bytes,
        })
    }

    /// The identifier.
    pub fn id(&self) -> CanId {
        self.id
    }

    /// The BRS and ESI flags.
    pub fn flags(&self) -> FdFlags {
        self.flags
    }

    /// True if the data phase switches to the data bit rate.
    pub fn brs(&self) -> bool {
        self.flags.contains(FdFlags::BRS)
    }

    /// True if the sender was error-passive.
    pub fn esi(&self) -> bool {
        self.flags.contains(FdFlags::ESI)
    }

    /// The payload length in bytes (one of [`FD_LENGTHS`]).
    pub fn len(&self) -> usize {
        usize::from(self.len)
    }

    /// True for a frame without data.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The DLC (0–15) that codes the length.
    pub fn dlc(&self) -> u8 {
        fd_dlc(self.len()).unwrap_or(0)
    }

    /// The payload, padding included.
    pub fn payload(&self) -> &[u8] {
        &self.bytes[..self.len()]
    }

    /// The same id and payload as a classic data frame, for a drive that answers classic
    /// requests classically; fails above 8 bytes. The FD flags have no classic meaning and
    /// are dropped.
    pub fn to_classic(&self) -> Result<Frame, ProtocolError> {
        Frame::data(self.id, self.payload())
    }

    /// A classic data frame's id and payload as an FD frame with `flags`; fails for a remote
    /// frame (FD has none).
    pub fn from_classic(frame: &Frame, flags: FdFlags) -> Result<Self, ProtocolError> {
        if frame.is_remote() {
            return Err(ProtocolError::UnexpectedRemote {
                message: "an FD frame",
            });
        }
        FdFrame::new(frame.id(), frame.payload(), flags)
    }
}

/// A frame on a bus that carries classic and FD frames alike.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum AnyFrame {
    /// A classic CAN 2.0 frame (data or remote).
    Classic(Frame),
    /// A CAN FD frame.
    Fd(FdFrame),
}

impl AnyFrame {
    /// The identifier.
    pub fn id(&self) -> CanId {
        match self {
            AnyFrame::Classic(frame) => frame.id(),
            AnyFrame::Fd(frame) => frame.id(),
        }
    }

    /// The payload; empty for a remote frame.
    pub fn payload(&self) -> &[u8] {
        match self {
            AnyFrame::Classic(frame) => frame.payload(),
            AnyFrame::Fd(frame) => frame.payload(),
        }
    }

    /// True for an FD frame.
    pub fn is_fd(&self) -> bool {
        matches!(self, AnyFrame::Fd(_))
    }
}

impl From<Frame> for AnyFrame {
    fn from(frame: Frame) -> Self {
        AnyFrame::Classic(frame)
    }
}

impl From<FdFrame> for AnyFrame {
    fn from(frame: FdFrame) -> Self {
        AnyFrame::Fd(frame)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id() -> CanId {
        CanId::standard(0x123).unwrap()
    }

    #[test]
    fn only_fd_lengths_are_accepted() {
        for len in 0..=70usize {
            let data = vec![0xAB; len];
            let ok = FdFrame::new(id(), &data, FdFlags::empty()).is_ok();
            assert_eq!(ok, FD_LENGTHS.contains(&(len as u8)) && len <= 64, "{len}");
        }
        assert_eq!(
            FdFrame::new(id(), &[0; 9], FdFlags::BRS),
            Err(ProtocolError::FdLength { len: 9 })
        );
    }

    #[test]
    fn padding_rounds_up_to_the_next_length() {
        assert_eq!(fd_len_for(0), Some(0));
        assert_eq!(fd_len_for(8), Some(8));
        assert_eq!(fd_len_for(9), Some(12));
        assert_eq!(fd_len_for(22), Some(24));
        assert_eq!(fd_len_for(33), Some(48));
        assert_eq!(fd_len_for(64), Some(64));
        assert_eq!(fd_len_for(65), None);
        let frame = FdFrame::padded(id(), &[1; 22], FdFlags::BRS, 0x50).unwrap();
        assert_eq!(frame.len(), 24);
        assert_eq!(frame.dlc(), 12);
        assert_eq!(&frame.payload()[20..], [1, 1, 0x50, 0x50]);
        assert!(frame.brs() && !frame.esi());
        assert!(FdFrame::padded(id(), &[0; 65], FdFlags::BRS, 0).is_err());
    }

    #[test]
    fn dlc_codes() {
        assert_eq!(fd_dlc(8), Some(8));
        assert_eq!(fd_dlc(12), Some(9));
        assert_eq!(fd_dlc(64), Some(15));
        assert_eq!(fd_dlc(13), None);
    }

    #[test]
    fn classic_conversions() {
        let classic = Frame::data(id(), &[1, 2, 3]).unwrap();
        let fd = FdFrame::from_classic(&classic, FdFlags::ESI).unwrap();
        assert_eq!(fd.payload(), [1, 2, 3]);
        assert!(fd.esi());
        assert_eq!(fd.to_classic().unwrap(), classic);
        let long = FdFrame::new(id(), &[0; 12], FdFlags::empty()).unwrap();
        assert!(long.to_classic().is_err());
        let remote = Frame::remote(id(), 2).unwrap();
        assert!(FdFrame::from_classic(&remote, FdFlags::empty()).is_err());
        let any = AnyFrame::from(classic);
        assert!(!any.is_fd());
        assert_eq!(any.payload(), [1, 2, 3]);
        assert_eq!(AnyFrame::from(long).payload().len(), 12);
    }
}
