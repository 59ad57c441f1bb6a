//! CAN FD lengths and flags: a [`Frame`](crate::Frame) of the FD kind carries up to 64 data
//! bytes, with the bit-rate-switch (BRS) and error-state (ESI) flags.
//!
//! An FD frame's payload length is one a DLC can code: 0–8, 12, 16, 20, 24, 32, 48 or 64
//! bytes ([`FD_LENGTHS`]). A sender with a payload between two of them pads it up to the next
//! ([`Frame::fd_padded`](crate::Frame::fd_padded)). FD frames have no remote (RTR) form.
//!
//! ```
//! use canjoint_protocol::{CanId, FdFlags, Frame};
//!
//! let id = CanId::extended(0x8001)?;
//! let frame = Frame::fd_padded(id, &[0x01, 0x00, 0x00], FdFlags::BRS, 0x50)?;
//! assert_eq!(frame.payload(), [0x01, 0x00, 0x00]);
//! let long = Frame::fd_padded(id, &[0x11; 9], FdFlags::BRS, 0x50)?;
//! assert_eq!(long.dlc(), 12);
//! assert_eq!(&long.payload()[9..], [0x50; 3]);
//! assert!(long.is_fd() && long.to_classic().is_err());
//! # Ok::<(), canjoint_protocol::ProtocolError>(())
//! ```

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ProtocolError;
    use crate::frame::{CanId, Frame};

    fn id() -> CanId {
        CanId::standard(0x123).unwrap()
    }

    #[test]
    fn only_fd_lengths_are_accepted() {
        for len in 0..=70usize {
            let data = vec![0xAB; len];
            let ok = Frame::fd(id(), &data, FdFlags::empty()).is_ok();
            assert_eq!(ok, FD_LENGTHS.contains(&(len as u8)) && len <= 64, "{len}");
        }
        assert_eq!(
            Frame::fd(id(), &[0; 9], FdFlags::BRS),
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
        let frame = Frame::fd_padded(id(), &[1; 22], FdFlags::BRS, 0x50).unwrap();
        assert_eq!(frame.dlc(), 24);
        assert_eq!(fd_dlc(frame.payload().len()), Some(12));
        assert_eq!(&frame.payload()[20..], [1, 1, 0x50, 0x50]);
        assert_eq!(frame.fd_flags(), Some(FdFlags::BRS));
        assert!(Frame::fd_padded(id(), &[0; 65], FdFlags::BRS, 0).is_err());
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
        let fd = Frame::fd(id(), &[1, 2, 3], FdFlags::ESI).unwrap();
        assert!(fd.is_fd() && !classic.is_fd());
        assert_ne!(fd, classic, "the kind is part of the frame");
        assert_eq!(fd.to_classic().unwrap(), classic);
        let long = Frame::fd(id(), &[0; 12], FdFlags::empty()).unwrap();
        assert!(long.to_classic().is_err());
        assert_eq!(classic.fd_flags(), None);
    }
}
