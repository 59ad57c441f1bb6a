//! How long a classic or FD CAN frame occupies the wire.
//!
//! A standard (11-bit id) data frame with `dlc` data bytes has 44 + 8·dlc bits from start of
//! frame to end of frame, plus 3 bits of interframe space: 47 + 8·dlc. The transmitter inserts
//! a stuff bit after five equal bits in the 34 + 8·dlc bits from start of frame to the end of
//! the CRC: at most one per four of them after the first, `⌊(33 + 8·dlc)/4⌋`. An 8-byte frame
//! is 111 bits unstuffed and 135 at worst; random data stuffs about half the worst case, 123.
//!
//! ```
//! use canjoint_protocol::wire::{Stuffing, frame_bits};
//!
//! assert_eq!(frame_bits(8, Stuffing::None), 111.0);
//! assert_eq!(frame_bits(8, Stuffing::Worst), 135.0);
//! assert_eq!(frame_bits(8, Stuffing::Typical), 123.0);
//! // 123 µs at 1 Mbit/s.
//! assert_eq!(frame_bits(8, Stuffing::Typical) / 1e6, 123e-6);
//! ```

/// Which stuff bits to count.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stuffing {
    /// None: the least a frame can take.
    None,
    /// Half the worst case, about what random data needs.
    Typical,
    /// The most a frame can take.
    Worst,
}

/// Bits a standard data frame with `dlc` data bytes (8 at most counted) occupies on the wire,
/// interframe space included.
pub fn frame_bits(dlc: u8, stuffing: Stuffing) -> f64 {
    let data_bits = 8.0 * f64::from(dlc.min(8));
    let worst_stuff_bits = ((33.0 + data_bits) / 4.0).floor();
    let stuff_bits = match stuffing {
        Stuffing::None => 0.0,
        Stuffing::Typical => (0.5 * worst_stuff_bits).floor(),
        Stuffing::Worst => worst_stuff_bits,
    };
    47.0 + data_bits + stuff_bits
}

/// The bits of a CAN FD data frame in its two phases: the arbitration phase (and the end of
/// the frame) always at the nominal bit rate, the data phase at the data bit rate if the frame
/// switches (BRS).
///
/// Arbitration phase: SOF, the id (11 bits, or 11 + SRR + IDE + 18), RRS, IDE (standard), FDF,
/// res and BRS: 17 bits standard, 36 extended. Data phase: ESI, 4 DLC bits, the data, the
/// 4-bit stuff count, the CRC (17 bits up to 16 data bytes, 21 above) and its fixed stuff bits
/// (one before the stuff count and one after every 4 further bits: 6, or 7 with the longer
/// CRC). Back at the nominal rate: the CRC delimiter, ACK slot and delimiter, 7 bits of end of
/// frame and 3 of interframe space (13). Dynamic stuff bits are counted from SOF to the end of
/// the data, as for a classic frame (at most one per four bits after the first), each phase
/// charged with the ones in its bits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FdBits {
    /// Bits sent at the nominal bit rate.
    pub nominal: f64,
    /// Bits sent at the data bit rate (with BRS), else at the nominal one too.
    pub data: f64,
}

impl FdBits {
    /// Seconds on the wire at `nominal_bps` and `data_bps`; with `brs` false every bit goes at
    /// the nominal rate.
    pub fn duration_s(&self, nominal_bps: f64, data_bps: f64, brs: bool) -> f64 {
        if brs {
            self.nominal / nominal_bps + self.data / data_bps
        } else {
            (self.nominal + self.data) / nominal_bps
        }
    }
}

/// The bits of an FD data frame with `len` payload bytes (rounded up to an FD length, 64 at
/// most) and a standard or `extended` id.
pub fn fd_frame_bits(len: usize, extended: bool, stuffing: Stuffing) -> FdBits {
    let len = crate::fd::fd_len_for(len.min(crate::fd::FD_MAX_LEN)).map_or(64.0, f64::from);
    let arbitration = if extended { 36.0 } else { 17.0 };
    let (crc, fixed_stuff) = if len > 16.0 { (21.0, 7.0) } else { (17.0, 6.0) };
    let stuffed_data = 5.0 + 8.0 * len;
    let worst_total = ((arbitration + stuffed_data - 1.0) / 4.0).floor();
    let worst_arbitration = ((arbitration - 1.0) / 4.0).floor();
    let share = |worst: f64| match stuffing {
        Stuffing::None => 0.0,
        Stuffing::Typical => (0.5 * worst).floor(),
        Stuffing::Worst => worst,
    };
    let arbitration_stuff = share(worst_arbitration);
    let data_stuff = share(worst_total) - arbitration_stuff;
    FdBits {
        nominal: arbitration + arbitration_stuff + 13.0,
        data: stuffed_data + data_stuff + 4.0 + crc + fixed_stuff,
    }
}

/// Bits a classic data frame with `dlc` data bytes (8 at most counted) and a standard or
/// `extended` id occupies on the wire, interframe space included: an extended id adds 20 bits
/// (18 id bits, SRR and IDE), and its stuff bits.
pub fn classic_frame_bits(dlc: u8, extended: bool, stuffing: Stuffing) -> f64 {
    if !extended {
        return frame_bits(dlc, stuffing);
    }
    let data_bits = 8.0 * f64::from(dlc.min(8));
    let worst_stuff_bits = ((53.0 + data_bits) / 4.0).floor();
    let stuff_bits = match stuffing {
        Stuffing::None => 0.0,
        Stuffing::Typical => (0.5 * worst_stuff_bits).floor(),
        Stuffing::Worst => worst_stuff_bits,
    };
    67.0 + data_bits + stuff_bits
}

/// What a bus budget needs to know of a frame: its payload length, its id's width, and
/// whether it is CAN FD with bit-rate switching.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WireFrame {
    /// Payload bytes (an FD frame's padding included; a remote frame's 0).
    pub len: u8,
    /// A 29-bit id.
    pub extended: bool,
    /// `None` for a classic frame; for an FD frame, whether its data phase switches to the
    /// data bit rate (BRS).
    pub fd_brs: Option<bool>,
}

impl WireFrame {
    /// A classic frame with a standard id and `len` bytes.
    pub const fn classic(len: u8) -> Self {
        WireFrame {
            len,
            extended: false,
            fd_brs: None,
        }
    }

    /// What `frame` puts on the wire.
    pub fn of(frame: &crate::Frame) -> Self {
        WireFrame {
            len: if frame.is_remote() { 0 } else { frame.dlc() },
            extended: frame.id().is_extended(),
            fd_brs: frame
                .fd_flags()
                .map(|flags| flags.contains(crate::FdFlags::BRS)),
        }
    }

    /// Seconds on the wire at `nominal_bps`, and for an FD frame's switched data phase
    /// `data_bps`.
    pub fn duration_s(&self, stuffing: Stuffing, nominal_bps: f64, data_bps: f64) -> f64 {
        match self.fd_brs {
            None => classic_frame_bits(self.len, self.extended, stuffing) / nominal_bps,
            Some(brs) => fd_frame_bits(usize::from(self.len), self.extended, stuffing).duration_s(
                nominal_bps,
                data_bps,
                brs,
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_and_full_frames() {
        assert_eq!(frame_bits(0, Stuffing::None), 47.0);
        assert_eq!(frame_bits(0, Stuffing::Worst), 55.0);
        assert_eq!(frame_bits(12, Stuffing::Worst), 135.0);
        for dlc in 0..=8 {
            let (none, typical, worst) = (
                frame_bits(dlc, Stuffing::None),
                frame_bits(dlc, Stuffing::Typical),
                frame_bits(dlc, Stuffing::Worst),
            );
            assert!(none < typical && typical < worst, "{dlc}");
        }
    }

    #[test]
    fn extended_classic_frames_and_wire_frames() {
        // 8 bytes, extended, no stuffing: 67 + 64 = 131 bits; worst (53 + 64) / 4 = 29 more.
        assert_eq!(classic_frame_bits(8, true, Stuffing::None), 131.0);
        assert_eq!(classic_frame_bits(8, true, Stuffing::Worst), 160.0);
        assert_eq!(classic_frame_bits(8, false, Stuffing::Worst), 135.0);
        let id = crate::CanId::extended(0x8001).unwrap();
        let fd = crate::Frame::fd(id, &[0; 64], crate::FdFlags::BRS).unwrap();
        let wire = WireFrame::of(&fd);
        assert_eq!(
            wire,
            WireFrame {
                len: 64,
                extended: true,
                fd_brs: Some(true)
            }
        );
        let bits = fd_frame_bits(64, true, Stuffing::None);
        assert_eq!(
            wire.duration_s(Stuffing::None, 1e6, 5e6),
            bits.nominal / 1e6 + bits.data / 5e6
        );
        let classic = WireFrame::classic(8);
        assert_eq!(classic.duration_s(Stuffing::Worst, 1e6, 5e6), 135e-6);
    }

    #[test]
    fn fd_frame_by_hand() {
        // 64 bytes, standard id, no stuffing: 17 + 13 = 30 nominal bits; 1 + 4 + 512 + 4 + 21
        // + 7 = 549 data bits. At 1 Mbit/s and 5 Mbit/s: 30 µs + 109.8 µs.
        let bits = fd_frame_bits(64, false, Stuffing::None);
        assert_eq!(
            bits,
            FdBits {
                nominal: 30.0,
                data: 549.0
            }
        );
        assert!((bits.duration_s(1e6, 5e6, true) - 139.8e-6).abs() < 1e-12);
        assert!((bits.duration_s(1e6, 5e6, false) - 579e-6).abs() < 1e-12);
        // 8 bytes, extended id: 36 + 13 nominal; 1 + 4 + 64 + 4 + 17 + 6 = 96 data bits.
        let bits = fd_frame_bits(8, true, Stuffing::None);
        assert_eq!(
            bits,
            FdBits {
                nominal: 49.0,
                data: 96.0
            }
        );
        // 22 bytes are sent as 24. Worst stuffing: (17 + 5 + 192 - 1) / 4 = 53 bits, 4 of
        // them in the arbitration phase: 17 + 4 + 13 nominal bits; 197 + 49 + 4 + 21 + 7 data bits.
        let bits = fd_frame_bits(22, false, Stuffing::Worst);
        assert_eq!(
            bits,
            FdBits {
                nominal: 34.0,
                data: 278.0
            }
        );
        let typical = fd_frame_bits(22, false, Stuffing::Typical);
        assert!(
            typical.data < bits.data
                && typical.data > fd_frame_bits(22, false, Stuffing::None).data
        );
    }
}
