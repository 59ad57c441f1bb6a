//! RobStride and CyberGear operation-control and feedback frames against robstride-dynamics
//! (PyPI 0.0.1) and CyberGearDriver (PyPI 0.2.0), in the venv that scripts/test.sh makes
//! (`$CANJOINT_PYTHON`), through tests/python/robstride_reference.py.
//!
//! 100 000 seeded random cases each, through one Python process: control frames for every
//! RobStride model the SDK knows (rs-00 … rs-06) with robstride-dynamics, CyberGear control
//! frames with CyberGearDriver, and feedback frames decoded by both. The packages' range tables
//! are replaced with ours, so the packing is compared; the tables themselves are checked
//! against the documented disagreements (docs/drives-fd.md).
//!
//! Allowed difference: one code per field. We map `[-R, R]` onto 0–65535 as the manuals'
//! sample code does, in f32; robstride-dynamics computes `(x/R + 1)·32767` in f64 (0xFFFE at
//! +R where the manual gives 0xFFFF) and CyberGearDriver scales in f64. Decoded values must
//! agree within one code's width (2R/65535, with 1 % slack for f32 rounding): the SDK decodes
//! with `(u/32767 − 1)·R`, which reaches R·(1 + 1/32767) at 0xFFFF, one code above ours. The id (type, torque field, motor) must be identical apart
//! from that torque code.
//!
//! Not covered by an oracle, and pinned by golden vectors in the protocol crate instead:
//! parameter read/write, get-id, enable, stop, zero, save and the type-21 fault report
//! (robstride-dynamics only prints faults; CyberGearDriver 0.2.0 reads the feedback's fault
//! and mode bits from bytes of a 16-byte integer that are always zero). EL05 is not in the
//! SDK's table.

use canjoint_protocol::mit::MitRanges;
use canjoint_protocol::robstride::{self, Control, Model, RsId};
use canjoint_protocol::{CanId, Frame};
use canjoint_system_tests::python_reference;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};

const CASES: usize = 100_000;

const SDK_MODELS: [Model; 7] = [
    Model::Rs00,
    Model::Rs01,
    Model::Rs02,
    Model::Rs03,
    Model::Rs04,
    Model::Rs05,
    Model::Rs06,
];

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn words(id: u32, hex_text: &str) -> [i64; 5] {
    let b: Vec<i64> = (0..8)
        .map(|i| i64::from_str_radix(&hex_text[2 * i..2 * i + 2], 16).unwrap())
        .collect();
    [
        i64::from(id >> 8 & 0xFFFF),
        b[0] << 8 | b[1],
        b[2] << 8 | b[3],
        b[4] << 8 | b[5],
        b[6] << 8 | b[7],
    ]
}

fn random_control(rng: &mut ChaCha8Rng, r: &MitRanges) -> Control {
    Control {
        pos_rad: rng.random_range(-r.p_max_rad..=r.p_max_rad),
        vel_rad_s: rng.random_range(-r.v_max_rad_s..=r.v_max_rad_s),
        kp: rng.random_range(0.0..=r.kp_max),
        kd: rng.random_range(0.0..=r.kd_max),
        torque_ff_nm: rng.random_range(-r.t_max_nm..=r.t_max_nm),
    }
}

/// Ours against theirs: each field within one code; returns whether identical.
fn compare_control(ours: &Frame, theirs: &Value) -> bool {
    let their_id = theirs[0].as_u64().unwrap() as u32;
    let their_hex = theirs[1].as_str().unwrap();
    assert_eq!(
        ours.id().raw() & 0xFF00_00FF,
        their_id & 0xFF00_00FF,
        "{theirs}"
    );
    let a = words(ours.id().raw(), &hex(ours.payload()));
    let b = words(their_id, their_hex);
    for (x, y) in a.iter().zip(b) {
        assert!((x - y).abs() <= 1, "ours {a:?} theirs {b:?}");
    }
    a == b
}

fn within_a_code(ours: f32, theirs: &Value, span: f32, what: &str) {
    let theirs = theirs.as_f64().unwrap();
    let code = f64::from(span) / 65535.0;
    assert!(
        (f64::from(ours) - theirs).abs() <= code * 1.01,
        "{what}: ours {ours} theirs {theirs}"
    );
}

#[test]
fn robstride_and_cybergear_frames_match_their_packages() {
    let Some(python) = std::env::var_os("CANJOINT_PYTHON") else {
        eprintln!("skipped: CANJOINT_PYTHON not set (scripts/test.sh sets it)");
        return;
    };
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let ranges: serde_json::Map<String, Value> = SDK_MODELS
        .iter()
        .map(|m| {
            let r = m.ranges();
            (
                m.name().to_owned(),
                json!([r.p_max_rad, r.v_max_rad_s, r.t_max_nm, r.kp_max, r.kd_max]),
            )
        })
        .collect();
    let mut control = Vec::new();
    let mut control_frames = Vec::new();
    let mut feedback = Vec::new();
    let mut feedback_frames = Vec::new();
    for _ in 0..CASES {
        let model = SDK_MODELS[rng.random_range(0..SDK_MODELS.len())];
        let motor = rng.random_range(1..=0x7F);
        let c = random_control(&mut rng, &model.ranges());
        control_frames.push(robstride::encode_control(motor, &c, &model.ranges()).unwrap());
        control.push(json!([
            model.name(),
            motor,
            c.pos_rad,
            c.vel_rad_s,
            c.kp,
            c.kd,
            c.torque_ff_nm
        ]));
        let id = RsId {
            kind: 2,
            data: rng.random_range(0..=0x3F) << 8 | u16::from(motor),
            target: 0xFF,
        };
        let frame = Frame::data(id.can_id().unwrap(), &rng.random::<[u8; 8]>()).unwrap();
        feedback.push(json!([
            model.name(),
            frame.id().raw(),
            hex(frame.payload())
        ]));
        feedback_frames.push((model, frame));
    }
    let cyber = Model::CyberGear.ranges();
    let mut cyber_control = Vec::new();
    let mut cyber_frames = Vec::new();
    let mut cyber_feedback = Vec::new();
    let mut cyber_feedback_frames = Vec::new();
    for _ in 0..CASES {
        let c = random_control(&mut rng, &cyber);
        cyber_frames.push(robstride::encode_control(127, &c, &cyber).unwrap());
        cyber_control.push(json!([c.pos_rad, c.vel_rad_s, c.torque_ff_nm, c.kp, c.kd]));
        let raw = 2 << 24 | 127 << 8;
        let frame = Frame::data(CanId::extended(raw).unwrap(), &rng.random::<[u8; 8]>()).unwrap();
        cyber_feedback.push(json!([raw, hex(frame.payload())]));
        cyber_feedback_frames.push(frame);
    }
    let reference = python_reference::run(
        &python,
        "robstride_reference.py",
        json!({
            "ranges": ranges, "control": control, "feedback": feedback,
            "cyber_p": cyber.p_max_rad, "cyber_control": cyber_control, "cyber_feedback": cyber_feedback,
        }),
    );

    // The SDK's own table differs from the 2026 manuals exactly where the docs say.
    let own = &reference["own_tables"];
    let mut differing = Vec::new();
    for model in SDK_MODELS {
        let r = model.ranges();
        let theirs: Vec<f64> = own[model.name()]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert!((theirs[0] - f64::from(r.p_max_rad)).abs() < 1e-6, "{model}");
        if theirs[1] != f64::from(r.v_max_rad_s) || theirs[2] != f64::from(r.t_max_nm) {
            differing.push(model.name());
        }
        assert_eq!(
            (theirs[3], theirs[4]),
            (f64::from(r.kp_max), f64::from(r.kd_max)),
            "{model}"
        );
    }
    assert_eq!(differing, ["rs-00", "rs-03", "rs-05", "rs-06"]);

    let mut identical = 0;
    for (ours, theirs) in control_frames
        .iter()
        .zip(reference["control"].as_array().unwrap())
    {
        identical += usize::from(compare_control(ours, theirs));
    }
    eprintln!(
        "robstride-dynamics control: {identical} of {CASES} identical, the rest within one code"
    );
    for ((model, frame), theirs) in feedback_frames
        .iter()
        .zip(reference["feedback"].as_array().unwrap())
    {
        let r = model.ranges();
        let ours = robstride::decode_feedback(frame, &r).unwrap();
        within_a_code(ours.pos_rad, &theirs[0], 2.0 * r.p_max_rad, "position");
        within_a_code(ours.vel_rad_s, &theirs[1], 2.0 * r.v_max_rad_s, "velocity");
        within_a_code(ours.torque_nm, &theirs[2], 2.0 * r.t_max_nm, "torque");
        assert!((f64::from(ours.temperature_c) - theirs[3].as_f64().unwrap()).abs() < 1e-3);
    }
    let mut identical = 0;
    for (ours, theirs) in cyber_frames
        .iter()
        .zip(reference["cyber_control"].as_array().unwrap())
    {
        identical += usize::from(compare_control(ours, theirs));
    }
    eprintln!(
        "CyberGearDriver control: {identical} of {CASES} identical, the rest within one code"
    );
    for (frame, theirs) in cyber_feedback_frames
        .iter()
        .zip(reference["cyber_feedback"].as_array().unwrap())
    {
        let ours = robstride::decode_feedback(frame, &cyber).unwrap();
        within_a_code(ours.pos_rad, &theirs[0], 2.0 * cyber.p_max_rad, "position");
        within_a_code(
            ours.vel_rad_s,
            &theirs[1],
            2.0 * cyber.v_max_rad_s,
            "velocity",
        );
        within_a_code(ours.torque_nm, &theirs[2], 2.0 * cyber.t_max_nm, "torque");
        let temperature = theirs[3].as_f64().unwrap();
        assert!((f64::from(ours.temperature_c) - temperature).abs() < 1e-3);
    }
}
