//! MIT mode: hand-assembled frames from the bit layout, quantisation round trips.

use canjoint_protocol::candump::frame_text;
use canjoint_protocol::mit::{
    self, MitCommand, MitFrame, MitRanges, MitReply, ReplyId, ReplyVariant,
};
use canjoint_protocol::{CanId, Frame, ProtocolError};
use proptest::prelude::*;

fn ak80_6() -> MitRanges {
    MitRanges::preset("ak80-6-v2").unwrap()
}

fn hex(frame: &Frame) -> String {
    frame_text(frame).to_string()
}

fn cmd(pos_rad: f32, vel_rad_s: f32, kp: f32, kd: f32, torque_ff_nm: f32) -> MitCommand {
    MitCommand {
        pos_rad,
        vel_rad_s,
        kp,
        kd,
        torque_ff_nm,
    }
}

#[test]
fn special_frames() {
    assert_eq!(hex(&mit::enter(1).unwrap()), "001#FFFFFFFFFFFFFFFC");
    assert_eq!(hex(&mit::exit(2).unwrap()), "002#FFFFFFFFFFFFFFFD");
    assert_eq!(hex(&mit::zero(0x7F).unwrap()), "07F#FFFFFFFFFFFFFFFE");
    let r = ak80_6();
    assert_eq!(
        mit::decode_host_frame(&mit::enter(1).unwrap(), &r),
        Ok(MitFrame::Enter)
    );
    assert_eq!(
        mit::decode_host_frame(&mit::exit(1).unwrap(), &r),
        Ok(MitFrame::Exit)
    );
    assert_eq!(
        mit::decode_host_frame(&mit::zero(1).unwrap(), &r),
        Ok(MitFrame::Zero)
    );
}

#[test]
fn presets_match_the_datasheets() {
    let r = ak80_6();
    assert_eq!(
        (r.p_max_rad, r.v_max_rad_s, r.t_max_nm, r.kp_max, r.kd_max),
        (12.5, 76.0, 12.0, 500.0, 5.0)
    );
    let r = MitRanges::preset("AK80-9").unwrap();
    assert_eq!((r.v_max_rad_s, r.t_max_nm), (50.0, 18.0));
    for name in MitRanges::PRESET_NAMES {
        assert!(MitRanges::preset(name).is_ok(), "{name}");
    }
    let err = MitRanges::preset("ak99").unwrap_err().to_string();
    assert!(err.contains("ak99") && err.contains("ak80-6-v2"), "{err}");
    assert!(matches!(
        MitRanges::custom(12.5, 0.0, 1.0, 1.0, 1.0),
        Err(ProtocolError::ValueOutOfRange {
            field: "v_max_rad_s",
            ..
        })
    ));
    assert!(matches!(
        MitRanges::custom(f32::NAN, 1.0, 1.0, 1.0, 1.0),
        Err(ProtocolError::NotFinite {
            field: "p_max_rad",
            ..
        })
    ));
}

#[test]
fn command_bit_layout() {
    let r = ak80_6();
    // Zero everything: p = 32767.5 → 0x7FFF, v = 2047.5 → 0x7FF, kp = kd = 0, t = 0x7FF (truncation).
    // [7F FF] [7F] [F|0] [00] [00] [0|7] [FF]
    assert_eq!(
        hex(&mit::encode_command(1, &cmd(0.0, 0.0, 0.0, 0.0, 0.0), &r).unwrap()),
        "001#7FFF7FF0000007FF"
    );
    // p max (FFFF), v min (000), kp max (FFF), kd min (000), t max (FFF).
    assert_eq!(
        hex(&mit::encode_command(1, &cmd(12.5, -76.0, 500.0, 0.0, 12.0), &r).unwrap()),
        "001#FFFF000FFF000FFF"
    );
    // Out of range values are clamped: the same frame.
    assert_eq!(
        hex(&mit::encode_command(1, &cmd(100.0, -1e6, 1e4, -3.0, 50.0), &r).unwrap()),
        "001#FFFF000FFF000FFF"
    );
    // p min, v max, kp min, kd max, t min.
    assert_eq!(
        hex(&mit::encode_command(3, &cmd(-12.5, 76.0, 0.0, 5.0, -12.0), &r).unwrap()),
        "003#0000FFF000FFF000"
    );
    assert!(matches!(
        mit::encode_command(1, &cmd(0.0, 0.0, f32::NAN, 0.0, 0.0), &r),
        Err(ProtocolError::NotFinite { field: "kp", .. })
    ));
    assert!(matches!(
        mit::encode_command(1, &cmd(0.0, f32::INFINITY, 0.0, 0.0, 0.0), &r),
        Err(ProtocolError::NotFinite {
            field: "vel_rad_s",
            ..
        })
    ));
}

#[test]
fn reply_bit_layout() {
    let r = ak80_6();
    let reply = MitReply {
        motor_id: 1,
        pos_rad: 0.0,
        vel_rad_s: 0.0,
        torque_nm: 0.0,
        temperature_c: Some(40.0),
        error: Some(0),
    };
    // [id] [7F FF] [v>>4 = 7F] [(v&F)<<4 | t>>8 = F7] [t&FF = FF] [40 °C = 28] [error 00]
    assert_eq!(
        hex(&mit::encode_reply(&reply, &r, ReplyVariant::CubeMars, ReplyId::Motor).unwrap()),
        "001#017FFF7FF7FF2800"
    );
    // Under the master id (0, the default): the same bytes, and a reply by its CAN id.
    let under_master = mit::encode_reply(&reply, &r, ReplyVariant::CubeMars, ReplyId::default());
    assert_eq!(hex(&under_master.unwrap()), "000#017FFF7FF7FF2800");
}

#[test]
fn reply_lengths() {
    let r = ak80_6();
    let id = CanId::standard(0).unwrap();
    let six = Frame::data(id, &[5, 0xFF, 0xFF, 0xFF, 0xF0, 0x00]).unwrap();
    let reply = mit::decode_reply(&six, &r).unwrap();
    assert_eq!(
        (
            reply.motor_id,
            reply.pos_rad,
            reply.vel_rad_s,
            reply.torque_nm
        ),
        (5, 12.5, 76.0, -12.0)
    );
    assert_eq!((reply.temperature_c, reply.error), (None, None));
    let seven = Frame::data(id, &[5, 0, 0, 0, 0, 0, 31]).unwrap();
    assert_eq!(
        mit::decode_reply(&seven, &r).unwrap().temperature_c,
        Some(31.0)
    );
    let eight = Frame::data(id, &[5, 0, 0, 0, 0, 0, 31, 2]).unwrap();
    assert_eq!(mit::decode_reply(&eight, &r).unwrap().error, Some(2));
    let five = Frame::data(id, &[5, 0, 0, 0, 0]).unwrap();
    assert_eq!(
        mit::decode_reply(&five, &r),
        Err(ProtocolError::BadLength {
            message: "MIT reply",
            expected: "6, 7 or 8",
            actual: 5
        })
    );
}

#[test]
fn quantiser_matches_mini_cheetah() {
    assert_eq!(mit::float_to_uint(0.0, -1.0, 1.0, 12), 2047);
    assert_eq!(mit::float_to_uint(1.0, -1.0, 1.0, 12), 4095);
    assert_eq!(mit::float_to_uint(-2.0, -1.0, 1.0, 12), 0);
    assert_eq!(mit::float_to_uint(f32::NAN, -1.0, 1.0, 12), 0);
    assert_eq!(mit::uint_to_float(4095, -1.0, 1.0, 12), 1.0);
    assert_eq!(mit::uint_to_float(0, -1.0, 1.0, 16), -1.0);
}

/// One quantisation step, plus the f32 rounding of encode and decode at the range's
/// magnitude (a few ulps of 12.5 rad are a noticeable part of a 16-bit step).
fn lsb(max: f32, min: f32, bits: u32) -> f32 {
    let step = (max - min) / ((1u32 << bits) - 1) as f32;
    step + 4.0 * f32::EPSILON * max.abs().max(min.abs())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn command_round_trips_within_one_step(
        preset in 0..MitRanges::PRESET_NAMES.len(),
        motor_id in any::<u8>(),
        (p, v, kp, kd, t) in (-1.0f32..=1.0, -1.0f32..=1.0, 0.0f32..=1.0, 0.0f32..=1.0, -1.0f32..=1.0),
    ) {
        let r = MitRanges::preset(MitRanges::PRESET_NAMES[preset]).unwrap();
        let sent = cmd(p * r.p_max_rad, v * r.v_max_rad_s, kp * r.kp_max, kd * r.kd_max, t * r.t_max_nm);
        let frame = mit::encode_command(motor_id, &sent, &r).unwrap();
        prop_assert_eq!(frame.id(), CanId::standard(u16::from(motor_id)).unwrap());
        let got = match mit::decode_host_frame(&frame, &r).unwrap() {
            MitFrame::Command(got) => got,
            // The all-ones corner coincides with a special frame only at p=v=kp=kd=max.
            other => return Err(TestCaseError::fail(format!("{other:?}"))),
        };
        // Truncation: the decoded value is at most one step below the sent one.
        let pairs = [
            (sent.pos_rad, got.pos_rad, lsb(r.p_max_rad, -r.p_max_rad, 16)),
            (sent.vel_rad_s, got.vel_rad_s, lsb(r.v_max_rad_s, -r.v_max_rad_s, 12)),
            (sent.kp, got.kp, lsb(r.kp_max, 0.0, 12)),
            (sent.kd, got.kd, lsb(r.kd_max, 0.0, 12)),
            (sent.torque_ff_nm, got.torque_ff_nm, lsb(r.t_max_nm, -r.t_max_nm, 12)),
        ];
        for (s, g, step) in pairs {
            prop_assert!(g <= s + step * 0.01 && s - g <= step, "sent {} got {} step {}", s, g, step);
        }
    }

    #[test]
    fn reply_round_trips_within_one_step(
        motor_id in any::<u8>(),
        (p, v, t) in (-1.0f32..=1.0, -1.0f32..=1.0, -1.0f32..=1.0),
        temperature in 0u8..=255,
        error in any::<u8>(),
    ) {
        let r = ak80_6();
        let sent = MitReply {
            motor_id,
            pos_rad: p * r.p_max_rad,
            vel_rad_s: v * r.v_max_rad_s,
            torque_nm: t * r.t_max_nm,
            temperature_c: Some(f32::from(temperature)),
            error: Some(error),
        };
        for (variant, len) in [(ReplyVariant::MiniCheetah, 6), (ReplyVariant::WithTemperature, 7), (ReplyVariant::CubeMars, 8)] {
            let frame = mit::encode_reply(&sent, &r, variant, ReplyId::Motor).unwrap();
            prop_assert_eq!(frame.dlc(), len);
            let got = mit::decode_reply(&frame, &r).unwrap();
            prop_assert_eq!(got.motor_id, motor_id);
            prop_assert!((got.pos_rad - sent.pos_rad).abs() <= lsb(r.p_max_rad, -r.p_max_rad, 16));
            prop_assert!((got.vel_rad_s - sent.vel_rad_s).abs() <= lsb(r.v_max_rad_s, -r.v_max_rad_s, 12));
            prop_assert!((got.torque_nm - sent.torque_nm).abs() <= lsb(r.t_max_nm, -r.t_max_nm, 12));
            prop_assert_eq!(got.temperature_c, (len >= 7).then_some(f32::from(temperature)));
            prop_assert_eq!(got.error, (len == 8).then_some(error));
        }
    }
}
