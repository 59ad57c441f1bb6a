//! Feeds arbitrary bytes to every decoder: as a CAN frame (ODrive both profiles, MIT host
//! frames and replies) and as a candump line. Run with `cargo fuzz run decode` (not in CI).
#![no_main]

use canjoint_protocol::odrive::{self, Profile};
use canjoint_protocol::{CanId, Frame, candump, mit};
use libfuzzer_sys::fuzz_target;

/// Bytes 0..4: id (bit 31 extended, bit 30 remote), byte 4: DLC, then the payload.
fn frame(data: &[u8]) -> Option<Frame> {
    let head: [u8; 5] = data.get(..5)?.try_into().ok()?;
    let word = u32::from_le_bytes([head[0], head[1], head[2], head[3]]);
    let id = if word & 0x8000_0000 != 0 {
        CanId::extended(word & 0x1FFF_FFFF).ok()?
    } else {
        CanId::standard((word & 0x7FF) as u16).ok()?
    };
    let dlc = head[4] % 9;
    if word & 0x4000_0000 != 0 {
        Frame::remote(id, dlc).ok()
    } else {
        let payload = &data[5..];
        Frame::data(id, &payload[..payload.len().min(usize::from(dlc))]).ok()
    }
}

fuzz_target!(|data: &[u8]| {
    if let Some(frame) = frame(data) {
        for profile in Profile::ALL {
            let _ = odrive::decode(profile, &frame);
        }
        for name in mit::MitRanges::PRESET_NAMES {
            if let Ok(ranges) = mit::MitRanges::preset(name) {
                let _ = mit::decode_host_frame(&frame, &ranges);
                let _ = mit::decode_reply(&frame, &ranges);
            }
        }
    }
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(line) = candump::parse_line(text) {
            assert_eq!(candump::parse_line(&line.to_string()), Ok(line));
        }
        let _ = candump::parse_frame_text(text);
    }
});
