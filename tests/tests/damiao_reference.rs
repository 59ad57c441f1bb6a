//! Damiao's MIT frames against an independent implementation: the damiao-motor package
//! (PyPI 1.0.6, in the venv that scripts/test.sh makes; `$CANJOINT_PYTHON`), through
//! tests/python/damiao_reference.py. The command packing, the reply layout (id nibble, state
//! nibble, MOS and rotor temperature), the special frames and the motor limit table must agree.
//!
//! The packing agrees to the code: damiao-motor scales in f64, the gateway in f32 as Ben Katz's
//! and Damiao's own firmware do, so a value within rounding of a code boundary may land one
//! code apart. The test allows that one code and requires 99 % of the frames to be identical.

use canjoint_protocol::mit::{
    self, DamiaoReply, DamiaoState, MitCommand, MitRanges, decode_damiao_reply, encode_damiao_reply,
};
use canjoint_system_tests::python_reference;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;

/// Our presets and the damiao-motor motor types they stand for.
const MODELS: [(&str, &str); 8] = [
    ("damiao-j3507", "3507"),
    ("damiao-j4310", "4310"),
    ("damiao-j4310p", "4310P"),
    ("damiao-j4340", "4340"),
    ("damiao-j6006", "6006"),
    ("damiao-j8006", "8006"),
    ("damiao-j8009", "8009"),
    ("damiao-j10010", "10010"),
];

/// The five fields of a command frame: p16, v12, kp12, kd12, t12.
fn fields(payload: &[u8]) -> [i32; 5] {
    let b: Vec<i32> = payload.iter().map(|&x| i32::from(x)).collect();
    [
        b[0] << 8 | b[1],
        b[2] << 4 | b[3] >> 4,
        (b[3] & 0xF) << 8 | b[4],
        b[5] << 4 | b[6] >> 4,
        (b[6] & 0xF) << 8 | b[7],
    ]
}

fn hex(payload: &[u8]) -> String {
    payload.iter().map(|b| format!("{b:02X}")).collect()
}

#[test]
fn damiao_frames_match_the_damiao_motor_package() {
    let Some(python) = std::env::var_os("CANJOINT_PYTHON") else {
        eprintln!("skipped: CANJOINT_PYTHON not set (scripts/test.sh sets it)");
        return;
    };
    let ranges = MitRanges::preset("damiao-j4310").unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    // Beyond the ranges too: both sides clamp.
    let mut commands: Vec<[f32; 5]> = (0..2000)
        .map(|_| {
            [
                rng.random_range(-14.0..14.0),
                rng.random_range(-33.0..33.0),
                rng.random_range(0.0..520.0),
                rng.random_range(0.0..5.2),
                rng.random_range(-11.0..11.0),
            ]
        })
        .collect();
    commands.extend([
        [0.0; 5],
        [12.5, 30.0, 500.0, 5.0, 10.0],
        [-12.5, -30.0, 0.0, 0.0, -10.0],
    ]);
    let states = [0u8, 1, 8, 9, 0xA, 0xB, 0xC, 0xD, 0xE];
    let replies: Vec<DamiaoReply> = (0..500)
        .map(|i| DamiaoReply {
            motor_id: rng.random_range(0..16),
            state: DamiaoState::from_code(states[i % states.len()]),
            pos_rad: rng.random_range(-12.5..12.5),
            vel_rad_s: rng.random_range(-30.0..30.0),
            torque_nm: rng.random_range(-10.0..10.0),
            mos_temperature_c: f32::from(rng.random_range(0u8..=255)),
            rotor_temperature_c: f32::from(rng.random_range(0u8..=255)),
        })
        .collect();
    let reply_frames: Vec<_> = replies
        .iter()
        .map(|r| encode_damiao_reply(r, &ranges, 0x11).unwrap())
        .collect();
    let request = json!({
        "motor_type": "4310",
        "commands": commands,
        "replies": reply_frames.iter().map(|f| hex(f.payload())).collect::<Vec<_>>(),
    });
    let reference = python_reference::run(&python, "damiao_reference.py", request);

    // Commands: each field within one code, nearly every frame identical.
    let theirs = reference["commands"].as_array().unwrap();
    let mut identical = 0;
    for (command, their_hex) in commands.iter().zip(theirs) {
        let [pos_rad, vel_rad_s, kp, kd, torque_ff_nm] = *command;
        let ours = mit::encode_command(
            1,
            &MitCommand {
                pos_rad,
                vel_rad_s,
                kp,
                kd,
                torque_ff_nm,
            },
            &ranges,
        )
        .unwrap();
        let their_hex = their_hex.as_str().unwrap();
        let their_bytes: Vec<u8> = (0..8)
            .map(|i| u8::from_str_radix(&their_hex[2 * i..2 * i + 2], 16).unwrap())
            .collect();
        for (a, b) in fields(ours.payload()).iter().zip(fields(&their_bytes)) {
            assert!(
                (a - b).abs() <= 1,
                "{command:?}: ours {} theirs {their_hex}",
                hex(ours.payload())
            );
        }
        identical += usize::from(hex(ours.payload()) == their_hex);
    }
    assert!(
        identical * 100 >= commands.len() * 99,
        "{identical} of {} command frames identical",
        commands.len()
    );
    eprintln!("{identical} of {} command frames identical", commands.len());

    // Replies: what we packed, they read back; and what we read, they read.
    for ((sent, frame), theirs) in replies
        .iter()
        .zip(&reply_frames)
        .zip(reference["replies"].as_array().unwrap())
    {
        let ours = decode_damiao_reply(frame, &ranges).unwrap();
        assert_eq!(theirs["can_id"], u64::from(sent.motor_id), "{theirs}");
        assert_eq!(
            theirs["status_code"],
            u64::from(sent.state.code()),
            "{theirs}"
        );
        for (key, value) in [
            ("pos", ours.pos_rad),
            ("vel", ours.vel_rad_s),
            ("torq", ours.torque_nm),
        ] {
            let theirs = theirs[key].as_f64().unwrap();
            assert!(
                (theirs - f64::from(value)).abs() < 1e-4,
                "{key}: ours {value} theirs {theirs}"
            );
        }
        assert_eq!(
            theirs["t_mos"].as_f64(),
            Some(f64::from(sent.mos_temperature_c))
        );
        assert_eq!(
            theirs["t_rotor"].as_f64(),
            Some(f64::from(sent.rotor_temperature_c))
        );
    }

    // Enable, disable, zero and clear-error.
    let special = &reference["special"];
    for (key, frame) in [
        ("enable", mit::enter(1)),
        ("disable", mit::exit(1)),
        ("zero", mit::zero(1)),
        ("clear_error", mit::clear_error(1)),
    ] {
        assert_eq!(special[key], hex(frame.unwrap().payload()), "{key}");
    }

    // The motor limit table.
    for (ours, theirs) in MODELS {
        let r = MitRanges::preset(ours).unwrap();
        let limits = &reference["presets"][theirs];
        let p_v_t = [r.p_max_rad, r.v_max_rad_s, r.t_max_nm].map(f64::from);
        for (i, value) in p_v_t.iter().enumerate() {
            let theirs = limits[i]
                .as_f64()
                .unwrap_or_else(|| panic!("{theirs}: {limits}"));
            assert!(
                (theirs - value).abs() < 1e-4,
                "{ours}: {p_v_t:?} vs {limits}"
            );
        }
    }
}
