//! moteus frames against the official moteus Python package (PyPI 1.1.1, in the venv that
//! scripts/test.sh makes; `$CANJOINT_PYTHON`), through tests/python/moteus_reference.py.
//!
//! 100 000 seeded random cases each, all through one Python process:
//! - position commands (`Controller.make_position`): every field in a random resolution
//!   (int8, int16, int32, f32), values anywhere in the type's range and on exact multiples of
//!   its step, NaN positions, with and without maximum torque and watchdog timeout, with a
//!   random query or none, to random destinations, sources and prefixes;
//! - current commands (`make_current`), stop and brake (`make_stop`, `make_brake`), with and
//!   without a query, and queries alone (`make_query` with a random `QueryResolution`);
//! - replies: random reply subframes (runs of each resolution, NaN codes, random f32 bit
//!   patterns) decoded by us and by `moteus.parse_registers`.
//!
//! Required, bit for bit: the arbitration id, its extended flag and BRS; the payload (the
//! library leaves padding to its transport: ours must be its bytes followed by 0x50 up to the
//! next FD length); every decoded value (as the f32 of the library's f64, NaN for NaN). There
//! is no rounding allowance: like the library we scale in f64 and truncate toward zero (the
//! firmware's f32 division can differ by one step, which is the firmware's business).
//! Mode and fault are generated as integers 0–127, as the firmware sends them; values our
//! encoders refuse (beyond a type's range, NaN outside the position) are not sent to the
//! library, which would saturate them.

use canjoint_protocol::fd::fd_len_for;
use canjoint_protocol::moteus::multiplex::{Action, Writer};
use canjoint_protocol::moteus::{
    self, Addressing, PositionCommand, PositionResolution, Quantity, QueryResolution, Raw,
    Resolution,
};
use canjoint_protocol::{Frame, ProtocolError};
use canjoint_system_tests::python_reference;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};

/// Random cases per kind.
const CASES: usize = 100_000;

const RESOLUTIONS: [Resolution; 4] = [
    Resolution::Int8,
    Resolution::Int16,
    Resolution::Int32,
    Resolution::F32,
];

fn code(resolution: Option<Resolution>) -> u8 {
    resolution.map_or(4, Resolution::code)
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn random_resolution(rng: &mut ChaCha8Rng) -> Resolution {
    RESOLUTIONS[rng.random_range(0..4)]
}

fn random_query(rng: &mut ChaCha8Rng) -> QueryResolution {
    let pick = |rng: &mut ChaCha8Rng| rng.random_bool(0.7).then(|| random_resolution(rng));
    QueryResolution {
        mode: pick(rng),
        position: pick(rng),
        velocity: pick(rng),
        torque: pick(rng),
        q_current: pick(rng),
        d_current: pick(rng),
        voltage: pick(rng),
        temperature: pick(rng),
        fault: pick(rng),
    }
}

fn query_codes(q: &QueryResolution) -> Vec<u8> {
    [
        q.mode,
        q.position,
        q.velocity,
        q.torque,
        q.q_current,
        q.d_current,
        q.voltage,
        q.temperature,
        q.fault,
    ]
    .map(code)
    .to_vec()
}

fn random_addressing(rng: &mut ChaCha8Rng) -> Addressing {
    Addressing {
        destination: rng.random_range(1..=0x7F),
        source: rng.random_range(0..=0x7F),
        prefix: if rng.random_bool(0.8) {
            0
        } else {
            rng.random_range(0..=0x1FFF)
        },
        brs: true,
    }
}

/// A value of `quantity` that `resolution` carries: anywhere in range, on a multiple of the
/// step, or at the ends. `low` is 0 for the fields that cannot be negative. f32 values stay
/// within `f32_span`.
fn random_value(
    rng: &mut ChaCha8Rng,
    quantity: Quantity,
    resolution: Resolution,
    f32_span: f64,
    low: f64,
) -> f32 {
    let max = if resolution == Resolution::F32 {
        f32_span
    } else {
        quantity.max(resolution)
    };
    let min = if low == 0.0 { 0.0 } else { -max };
    let value = match rng.random_range(0..10) {
        0 => {
            let step = quantity.step(resolution);
            let steps = rng.random_range((min / step) as i64..=(max / step) as i64);
            steps as f64 * step
        }
        1 => {
            if rng.random_bool(0.5) {
                max
            } else {
                min
            }
        }
        _ => rng.random_range(min..=max),
    };
    // The f32 nearest, kept if the type still carries it.
    let value = value as f32;
    if quantity.encode("v", f64::from(value), resolution).is_ok() && f64::from(value) >= min {
        value
    } else {
        0.0
    }
}

struct Case {
    to: Addressing,
    query: Option<QueryResolution>,
    ours: Frame,
    request: Value,
}

fn request_of(to: &Addressing, query: Option<&QueryResolution>) -> serde_json::Map<String, Value> {
    let mut map = serde_json::Map::new();
    map.insert("to".into(), json!([to.destination, to.source, to.prefix]));
    map.insert(
        "query".into(),
        query.map_or(Value::Null, |q| json!(query_codes(q))),
    );
    map
}

fn position_case(rng: &mut ChaCha8Rng) -> Case {
    let to = random_addressing(rng);
    let query = rng.random_bool(0.6).then(|| random_query(rng));
    let r = PositionResolution {
        position: random_resolution(rng),
        velocity: random_resolution(rng),
        feedforward_torque: random_resolution(rng),
        kp_scale: random_resolution(rng),
        kd_scale: random_resolution(rng),
        maximum_torque: random_resolution(rng),
        watchdog_timeout: random_resolution(rng),
    };
    let command = PositionCommand {
        position_rev: if rng.random_bool(0.1) {
            f32::NAN
        } else {
            random_value(rng, Quantity::Position, r.position, 100.0, -1.0)
        },
        velocity_rev_s: random_value(rng, Quantity::Velocity, r.velocity, 50.0, -1.0),
        feedforward_torque_nm: random_value(
            rng,
            Quantity::Torque,
            r.feedforward_torque,
            100.0,
            -1.0,
        ),
        kp_scale: random_value(rng, Quantity::Scale, r.kp_scale, 2.0, 0.0),
        kd_scale: random_value(rng, Quantity::Scale, r.kd_scale, 2.0, 0.0),
        maximum_torque_nm: rng
            .random_bool(0.5)
            .then(|| random_value(rng, Quantity::Torque, r.maximum_torque, 100.0, 0.0)),
        watchdog_timeout_s: rng
            .random_bool(0.5)
            .then(|| random_value(rng, Quantity::Time, r.watchdog_timeout, 10.0, 0.0)),
    };
    let ours = moteus::encode_position(&to, &command, &r, query.as_ref())
        .unwrap_or_else(|e| panic!("{command:?} {r:?}: {e}"));
    let number = |v: f32| if v.is_nan() { json!("nan") } else { json!(v) };
    let mut request = request_of(&to, query.as_ref());
    request.insert(
        "res".into(),
        json!(
            [
                r.position,
                r.velocity,
                r.feedforward_torque,
                r.kp_scale,
                r.kd_scale,
                r.maximum_torque,
                r.watchdog_timeout
            ]
            .map(Resolution::code)
        ),
    );
    request.insert(
        "values".into(),
        json!([
            number(command.position_rev),
            number(command.velocity_rev_s),
            number(command.feedforward_torque_nm),
            number(command.kp_scale),
            number(command.kd_scale),
            command.maximum_torque_nm.map(number),
            command.watchdog_timeout_s.map(number),
        ]),
    );
    Case {
        to,
        query,
        ours,
        request: Value::Object(request),
    }
}

fn current_case(rng: &mut ChaCha8Rng) -> Case {
    let to = random_addressing(rng);
    let query = rng.random_bool(0.5).then(|| random_query(rng));
    let res = random_resolution(rng);
    let q = random_value(rng, Quantity::Current, res, 100.0, -1.0);
    let d = random_value(rng, Quantity::Current, res, 100.0, -1.0);
    let ours = moteus::encode_current(&to, q, d, res, query.as_ref()).unwrap();
    let mut request = request_of(&to, query.as_ref());
    request.insert("res".into(), json!(res.code()));
    request.insert("values".into(), json!([q, d]));
    Case {
        to,
        query,
        ours,
        request: Value::Object(request),
    }
}

type Encoder = fn(&Addressing, Option<&QueryResolution>) -> Result<Frame, ProtocolError>;

fn mode_only_case(rng: &mut ChaCha8Rng, encode: Encoder) -> Case {
    let to = random_addressing(rng);
    let query = rng.random_bool(0.5).then(|| random_query(rng));
    let ours = encode(&to, query.as_ref()).unwrap();
    Case {
        request: Value::Object(request_of(&to, query.as_ref())),
        to,
        query,
        ours,
    }
}

fn query_case(rng: &mut ChaCha8Rng) -> Case {
    let to = random_addressing(rng);
    let query = random_query(rng);
    let ours = moteus::encode_query(&to, &query).unwrap();
    Case {
        request: Value::Object(request_of(&to, Some(&query))),
        to,
        query: Some(query),
        ours,
    }
}

/// The library's [id, extended, brs, data] against our frame.
fn check_frame(kind: &str, case: &Case, theirs: &Value) {
    let context = || format!("{kind} {:?} query {:?}: {theirs}", case.to, case.query);
    let ours = &case.ours;
    assert_eq!(
        theirs[0].as_u64(),
        Some(u64::from(ours.id().raw())),
        "{}",
        context()
    );
    assert_eq!(
        theirs[1].as_bool(),
        Some(ours.id().is_extended()),
        "{}",
        context()
    );
    assert!(ours.is_fd(), "{}", context());
    assert_eq!(
        theirs[2].as_bool(),
        ours.fd_flags()
            .map(|f| f.contains(canjoint_protocol::FdFlags::BRS)),
        "{}",
        context()
    );
    let data = theirs[3].as_str().unwrap();
    let n = data.len() / 2;
    assert_eq!(
        Some(ours.payload().len()),
        fd_len_for(n).map(usize::from),
        "{}",
        context()
    );
    assert_eq!(hex(&ours.payload()[..n]), data, "{}", context());
    assert!(
        ours.payload()[n..].iter().all(|b| *b == 0x50),
        "{}",
        context()
    );
}

/// Registers 0x000–0x005 and 0x00D–0x00F in random runs of reply subframes.
fn random_reply(rng: &mut ChaCha8Rng) -> Vec<u8> {
    let mut writer = Writer::new();
    for (start, count) in [(0u32, 6u32), (0x0D, 3)] {
        let mut slots: Vec<Option<Resolution>> = (0..count)
            .map(|_| rng.random_bool(0.75).then(|| random_resolution(rng)))
            .collect();
        let mut i = 0;
        while i < slots.len() {
            let Some(res) = slots[i] else {
                i += 1;
                continue;
            };
            let register = start + i as u32;
            let integer = register == 0 || register == 0x0F;
            let res = if integer && res == Resolution::F32 {
                Resolution::Int8
            } else {
                res
            };
            slots[i] = Some(res);
            let run = slots[i..].iter().take_while(|s| **s == Some(res)).count();
            writer
                .header(Action::Reply, res, run as u32, register)
                .unwrap();
            for k in 0..run {
                let integer = matches!(start + (i + k) as u32, 0 | 0x0F);
                let raw = match res {
                    _ if integer => match res {
                        Resolution::Int8 => Raw::I8(rng.random_range(0..=127)),
                        Resolution::Int16 => Raw::I16(rng.random_range(0..=127)),
                        _ => Raw::I32(rng.random_range(0..=127)),
                    },
                    Resolution::Int8 => Raw::I8(rng.random()),
                    Resolution::Int16 => Raw::I16(if rng.random_bool(0.05) {
                        i16::MIN
                    } else {
                        rng.random()
                    }),
                    Resolution::Int32 => Raw::I32(if rng.random_bool(0.05) {
                        i32::MIN
                    } else {
                        rng.random()
                    }),
                    Resolution::F32 => Raw::F32(if rng.random_bool(0.5) {
                        f32::from_bits(rng.random())
                    } else {
                        rng.random_range(-100.0..100.0)
                    }),
                };
                writer.value(raw).unwrap();
            }
            i += run;
        }
    }
    writer.bytes().to_vec()
}

fn check_reply(payload: &[u8], theirs: &Value) {
    let ours = moteus::decode_reply(payload).unwrap_or_else(|e| panic!("{}: {e}", hex(payload)));
    let theirs = theirs.as_object().unwrap();
    let context = || format!("{}: ours {ours:?} theirs {theirs:?}", hex(payload));
    let float = |register: u32, value: Option<f32>| {
        let their = theirs.get(&register.to_string());
        match (value, their) {
            (None, None) => {}
            (Some(v), Some(Value::String(s))) if s == "nan" => assert!(v.is_nan(), "{}", context()),
            (Some(v), Some(t)) => {
                let t = t.as_f64().unwrap() as f32;
                assert_eq!(
                    v.to_bits(),
                    t.to_bits(),
                    "register {register}: {}",
                    context()
                );
            }
            _ => panic!("register {register}: {}", context()),
        }
    };
    float(1, ours.position_rev);
    float(2, ours.velocity_rev_s);
    float(3, ours.torque_nm);
    float(4, ours.q_current_a);
    float(5, ours.d_current_a);
    float(0x0D, ours.voltage_v);
    float(0x0E, ours.temperature_c);
    let integer = |register: u32, value: Option<u8>| {
        assert_eq!(
            theirs.get(&register.to_string()).and_then(Value::as_u64),
            value.map(u64::from),
            "register {register}: {}",
            context()
        );
    };
    integer(0, ours.mode.map(|m| m.code()));
    integer(0x0F, ours.fault.map(|f| f.code()));
}

#[test]
fn moteus_frames_match_the_moteus_package() {
    let Some(python) = std::env::var_os("CANJOINT_PYTHON") else {
        eprintln!("skipped: CANJOINT_PYTHON not set (scripts/test.sh sets it)");
        return;
    };
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let position: Vec<Case> = (0..CASES).map(|_| position_case(&mut rng)).collect();
    let current: Vec<Case> = (0..CASES).map(|_| current_case(&mut rng)).collect();
    let stop: Vec<Case> = (0..CASES)
        .map(|_| mode_only_case(&mut rng, moteus::encode_stop))
        .collect();
    let brake: Vec<Case> = (0..CASES)
        .map(|_| mode_only_case(&mut rng, moteus::encode_brake))
        .collect();
    let query: Vec<Case> = (0..CASES).map(|_| query_case(&mut rng)).collect();
    let replies: Vec<Vec<u8>> = (0..CASES).map(|_| random_reply(&mut rng)).collect();
    let requests = |cases: &[Case]| cases.iter().map(|c| c.request.clone()).collect::<Vec<_>>();
    let request = json!({
        "position": requests(&position),
        "current": requests(&current),
        "stop": requests(&stop),
        "brake": requests(&brake),
        "query": requests(&query),
        "replies": replies.iter().map(|r| hex(r)).collect::<Vec<_>>(),
    });
    let reference = python_reference::run(&python, "moteus_reference.py", request);
    for (kind, cases) in [
        ("position", &position),
        ("current", &current),
        ("stop", &stop),
        ("brake", &brake),
        ("query", &query),
    ] {
        let theirs = reference[kind].as_array().unwrap();
        assert_eq!(theirs.len(), cases.len(), "{kind}");
        for (case, theirs) in cases.iter().zip(theirs) {
            check_frame(kind, case, theirs);
        }
        eprintln!("{kind}: {} frames identical", cases.len());
    }
    let theirs = reference["replies"].as_array().unwrap();
    assert_eq!(theirs.len(), replies.len());
    for (payload, theirs) in replies.iter().zip(theirs) {
        check_reply(payload, theirs);
    }
    eprintln!("replies: {} decoded identically", replies.len());
}
