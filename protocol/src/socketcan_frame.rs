//! Conversion between [`Frame`] and the `socketcan` crate's frame types (feature `socketcan`):
//! the one place where a frame crosses into a Linux SocketCAN socket and back. A classic
//! socket takes [`CanFrame`], which has no FD kind; an FD socket takes [`CanAnyFrame`].
//!
//! ```
//! use canjoint_protocol::{CanId, Frame};
//!
//! let frame = Frame::data(CanId::standard(0x02E)?, &[0, 0, 0x80, 0x3F])?;
//! let on_the_socket = socketcan::CanFrame::try_from(&frame)?;
//! assert_eq!(Frame::try_from(&on_the_socket)?, frame);
//! # Ok::<(), canjoint_protocol::ProtocolError>(())
//! ```

use socketcan::{CanAnyFrame, CanFdFrame, CanFrame, EmbeddedFrame, ExtendedId, Id, StandardId};

use crate::{CanId, FdFlags, Frame, ProtocolError};

/// The socketcan crate's id of `frame`. Our ids are range-checked when built, so this fails
/// only where the two crates' limits could disagree.
fn socketcan_id(frame: &Frame) -> Result<Id, ProtocolError> {
    let out_of_range = || ProtocolError::IdOutOfRange {
        id: frame.id().raw(),
        extended: frame.id().is_extended(),
    };
    Ok(match frame.id().as_standard() {
        Some(raw) => StandardId::new(raw).ok_or_else(out_of_range)?.into(),
        None => ExtendedId::new(frame.id().raw())
            .ok_or_else(out_of_range)?
            .into(),
    })
}

fn our_id(id: Id) -> Result<CanId, ProtocolError> {
    match id {
        Id::Standard(id) => CanId::standard(id.as_raw()),
        Id::Extended(id) => CanId::extended(id.as_raw()),
    }
}

impl TryFrom<&Frame> for CanFrame {
    type Error = ProtocolError;

    /// A classic frame; an FD frame is [`ProtocolError::FdOnClassicBus`].
    fn try_from(frame: &Frame) -> Result<Self, ProtocolError> {
        if frame.is_fd() {
            return Err(ProtocolError::FdOnClassicBus {
                len: frame.payload().len(),
            });
        }
        let id = socketcan_id(frame)?;
        let converted = if frame.is_remote() {
            CanFrame::new_remote(id, usize::from(frame.dlc()))
        } else {
            CanFrame::new(id, frame.payload())
        };
        converted.ok_or(ProtocolError::DataTooLong {
            len: usize::from(frame.dlc()),
        })
    }
}

impl TryFrom<&CanFrame> for Frame {
    type Error = ProtocolError;

    /// A data or remote frame; an error frame is [`ProtocolError::ErrorFrame`] (decode it
    /// with the socketcan crate's error types instead).
    fn try_from(frame: &CanFrame) -> Result<Self, ProtocolError> {
        let id = our_id(frame.id())?;
        match frame {
            CanFrame::Data(_) => Frame::data(id, frame.data()),
            CanFrame::Remote(_) => Frame::remote(
                id,
                u8::try_from(frame.dlc())
                    .map_err(|_| ProtocolError::DataTooLong { len: frame.dlc() })?,
            ),
            CanFrame::Error(_) => Err(ProtocolError::ErrorFrame),
        }
    }
}

impl TryFrom<&Frame> for CanAnyFrame {
    type Error = ProtocolError;

    /// Any frame, for an FD socket: classic frames stay classic.
    fn try_from(frame: &Frame) -> Result<Self, ProtocolError> {
        let Some(flags) = frame.fd_flags() else {
            return CanFrame::try_from(frame).map(CanAnyFrame::from);
        };
        let mut kernel_flags = socketcan::id::FdFlags::empty();
        kernel_flags.set(socketcan::id::FdFlags::BRS, flags.contains(FdFlags::BRS));
        kernel_flags.set(socketcan::id::FdFlags::ESI, flags.contains(FdFlags::ESI));
        CanFdFrame::with_flags(socketcan_id(frame)?, frame.payload(), kernel_flags)
            .map(CanAnyFrame::Fd)
            .ok_or(ProtocolError::FdLength {
                len: frame.payload().len(),
            })
    }
}

impl TryFrom<&CanAnyFrame> for Frame {
    type Error = ProtocolError;

    /// A classic, remote or FD frame; an error frame is [`ProtocolError::ErrorFrame`].
    fn try_from(frame: &CanAnyFrame) -> Result<Self, ProtocolError> {
        match frame {
            CanAnyFrame::Normal(f) => Frame::try_from(&CanFrame::Data(*f)),
            CanAnyFrame::Remote(f) => Frame::try_from(&CanFrame::Remote(*f)),
            CanAnyFrame::Error(_) => Err(ProtocolError::ErrorFrame),
            CanAnyFrame::Fd(f) => {
                let mut flags = FdFlags::empty();
                flags.set(FdFlags::BRS, f.is_brs());
                flags.set(FdFlags::ESI, f.is_esi());
                Frame::fd(our_id(f.id())?, f.data(), flags)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames() -> Vec<Frame> {
        let ids = [
            CanId::standard(0).unwrap(),
            CanId::standard(0x7FF).unwrap(),
            CanId::standard(0x029).unwrap(),
            CanId::extended(0x1FFF_FFFF).unwrap(),
            CanId::extended(0).unwrap(),
        ];
        let mut frames = Vec::new();
        for id in ids {
            for len in 0..=8u8 {
                let payload: Vec<u8> = (0..len).map(|i| 0xA0 | i).collect();
                frames.push(Frame::data(id, &payload).unwrap());
                frames.push(Frame::remote(id, len).unwrap());
            }
        }
        frames
    }

    #[test]
    fn every_kind_of_frame_round_trips() {
        for frame in frames() {
            let can_frame = CanFrame::try_from(&frame).unwrap();
            assert_eq!(can_frame.is_remote_frame(), frame.is_remote(), "{frame:?}");
            assert_eq!(
                can_frame.is_extended(),
                frame.id().is_extended(),
                "{frame:?}"
            );
            assert_eq!(can_frame.dlc(), usize::from(frame.dlc()), "{frame:?}");
            assert_eq!(Frame::try_from(&can_frame).unwrap(), frame);
        }
    }

    #[test]
    fn fd_frames_cross_an_fd_socket_and_are_refused_by_a_classic_one() {
        let id = CanId::extended(0x8001).unwrap();
        for flags in [FdFlags::empty(), FdFlags::BRS, FdFlags::BRS | FdFlags::ESI] {
            for len in crate::fd::FD_LENGTHS {
                let payload: Vec<u8> = (0..len).collect();
                let frame = Frame::fd(id, &payload, flags).unwrap();
                let any = CanAnyFrame::try_from(&frame).unwrap();
                assert!(matches!(any, CanAnyFrame::Fd(_)), "{frame:?}");
                assert_eq!(Frame::try_from(&any).unwrap(), frame);
                assert!(matches!(
                    CanFrame::try_from(&frame),
                    Err(ProtocolError::FdOnClassicBus { .. })
                ));
            }
        }
        for frame in frames() {
            let any = CanAnyFrame::try_from(&frame).unwrap();
            assert!(!matches!(any, CanAnyFrame::Fd(_)), "classic stays classic");
            assert_eq!(Frame::try_from(&any).unwrap(), frame);
        }
    }

    #[test]
    fn the_id_word_carries_the_kernel_flags() {
        use socketcan::Frame as _;
        let ext = CanFrame::try_from(&Frame::data(CanId::extended(0x123).unwrap(), &[1]).unwrap())
            .unwrap();
        assert_eq!(ext.id_word(), 0x123 | 0x8000_0000);
        let rtr = CanFrame::try_from(&Frame::remote(CanId::standard(0x029).unwrap(), 8).unwrap())
            .unwrap();
        assert_eq!(rtr.id_word(), 0x029 | 0x4000_0000);
    }
}
