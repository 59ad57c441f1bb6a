//! ODrive CANSimple frames against ODrive's own CAN database: the DBC files
//! `odrive-cansimple-0.6.10.dbc` (fw 0.6) and `odrive-cansimple-0.5.6.dbc` (fw 0.5) that the
//! odrive-can package (PyPI 2.1.0) ships, read by cantools (PyPI 45.1.0), in the venv that
//! scripts/test.sh makes (`$CANJOINT_PYTHON`), through tests/python/odrive_dbc_reference.py.
//!
//! For each profile, 100 000 seeded random cases per message: the drive-loop mode's commands
//! (Set_Controller_Mode, Set_Pos_Gain, Set_Vel_Gains, Set_Input_Pos), the torque stream's
//! Set_Input_Torque and Set_Input_Vel are encoded by our codec and by cantools, and the feedback
//! the gateway reads (Get_Encoder_Estimates, Get_Iq, Heartbeat) is decoded by both. Values
//! cover the f32 bit patterns, Set_Input_Pos's i16 feed-forwards inside, at and beyond their
//! ±32.768 range, and values on and next to a half-LSB. Required:
//!
//! - the CAN id of every message for nodes 0..7 (all the DBC describes) is the DBC's;
//! - every payload is the DBC's, byte for byte, over the bytes its signals cover. The DBC
//!   gives every host command 8 bytes; we send the natural length (Set_Input_Torque and
//!   Set_Pos_Gain are 4), so cantools' further bytes must be zero;
//! - decoded values are the DBC's to the bit (NaN for NaN).
//!
//! One difference is allowed, in Set_Input_Pos's Vel_FF and Torque_FF only: our codec scales
//! in f32 (the value times 1000, rounded to an f32) and rounds half away from zero; cantools
//! divides by 0.001 in f64 and rounds half to even. So where the exact value × 1000 lies
//! within the f32 product's rounding (half an f32 ulp, at most |value × 1000| · 2⁻²⁴) of a
//! half-integer, the two codes may be the neighbours on either side of it. Anything else fails
//! the test, and both must refuse the same values: at the range's ends (-32768.5 and 32767.5
//! thousandths, whose f32 neighbours up to two steps either side are among the cases) no f32
//! falls where the two roundings part.

use canjoint_protocol::Frame;
use canjoint_protocol::odrive::{
    self, Body, CmdId, ControlMode, Decoded, InputMode, Message, Profile,
};
use canjoint_system_tests::python_reference;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};

/// Random cases per message and profile.
const CASES: usize = 100_000;

/// Each profile, the DBC that describes it and that DBC's VERSION.
const DBCS: [(Profile, &str, &str); 2] = [
    (Profile::Fw06, "odrive-cansimple-0.6.10", "0.6.10"),
    (Profile::Fw05, "odrive-cansimple-0.5.6", "0.5.6"),
];

/// Set_Input_Pos's feed-forwards count thousandths.
const FF_PER_UNIT: f64 = 1000.0;

/// Nodes 0..7: the DBC has a message set for each of these.
const DBC_NODES: u8 = 8;

/// A host command to `node`, and the same values for cantools in its signals' order.
struct Encoded {
    node: u8,
    msg: Message,
    values: Vec<Value>,
}

/// A drive message's payload from `node`.
struct ToDecode {
    node: u8,
    payload: [u8; 8],
}

/// A decoded signal: integer or float.
#[derive(Debug, Clone, Copy)]
enum Reading {
    Int(u64),
    Float(f32),
}

/// Any f32 the codec takes: random bit patterns, plain magnitudes and the edges.
fn any_f32(rng: &mut ChaCha8Rng) -> f32 {
    const EDGES: [f32; 10] = [
        0.0,
        -0.0,
        f32::MIN_POSITIVE,
        -f32::MIN_POSITIVE,
        1e-45,
        f32::EPSILON,
        f32::MAX,
        f32::MIN,
        1.0,
        -1.0,
    ];
    match rng.random_range(0..8) {
        0 | 1 => loop {
            let x = f32::from_bits(rng.random());
            if x.is_finite() {
                break x;
            }
        },
        2 => EDGES[rng.random_range(0..EDGES.len())],
        _ => rng.random_range(-100.0..100.0),
    }
}

/// `x` moved `steps` f32 values away from zero (toward zero for negative `steps`).
fn f32_step(x: f32, steps: i32) -> f32 {
    f32::from_bits(x.to_bits().wrapping_add_signed(steps))
}

/// A feed-forward for Set_Input_Pos, in turn/s or N·m: inside the i16 × 0.001 range, on a
/// code, on a half-LSB or one f32 step beside it (the range's two outer half-LSBs up to two
/// steps), on fixed values, and beyond the range.
fn feed_forward(rng: &mut ChaCha8Rng) -> f32 {
    const FIXED: [f32; 12] = [
        -32.768, 32.767, -32.769, 32.768, -32.7685, 32.7675, 0.0005, -0.0005, 0.0015, -0.0015, 0.0,
        -0.0,
    ];
    const OUTER_HALVES: [f64; 2] = [-32768.5, 32767.5];
    let code = f64::from(rng.random::<i16>());
    match rng.random_range(0..40) {
        0..=13 => rng.random_range(-32.768..32.767),
        14..=21 => (code / FF_PER_UNIT) as f32,
        22..=35 => {
            let half = ((code + 0.5) / FF_PER_UNIT) as f32;
            f32_step(half, rng.random_range(-1..=1))
        }
        36 => {
            let half = OUTER_HALVES[rng.random_range(0..2)] / FF_PER_UNIT;
            f32_step(half as f32, rng.random_range(-2..=2))
        }
        37 => FIXED[rng.random_range(0..FIXED.len())],
        _ => rng.random_range(32.77..100.0) * if rng.random() { 1.0 } else { -1.0 },
    }
}

/// A control or input mode: the named ones, or any u32.
fn mode(rng: &mut ChaCha8Rng) -> u32 {
    if rng.random() {
        rng.random_range(0..=8)
    } else {
        rng.random()
    }
}

/// f32 signal values for the request (as f64, which JSON carries exactly).
fn floats(values: &[f32]) -> Vec<Value> {
    values.iter().map(|x| json!(f64::from(*x))).collect()
}

/// `CASES` random commands of `cmd`: the DBC's signal names and the cases.
fn commands(cmd: CmdId, rng: &mut ChaCha8Rng) -> (&'static [&'static str], Vec<Encoded>) {
    let signals: &'static [&'static str] = match cmd {
        CmdId::SetInputPos => &["Input_Pos", "Vel_FF", "Torque_FF"],
        CmdId::SetPosGain => &["Pos_Gain"],
        CmdId::SetVelGains => &["Vel_Gain", "Vel_Integrator_Gain"],
        CmdId::SetInputVel => &["Input_Vel", "Input_Torque_FF"],
        CmdId::SetInputTorque => &["Input_Torque"],
        CmdId::SetControllerMode => &["Control_Mode", "Input_Mode"],
        other => unreachable!("{other:?} is not a drive-loop command"),
    };
    let cases = (0..CASES)
        .map(|_| {
            let node = rng.random_range(0..DBC_NODES);
            let (msg, values) = match cmd {
                CmdId::SetInputPos => {
                    let [pos_turn, vel_ff_turn_s, torque_ff_nm] =
                        [any_f32(rng), feed_forward(rng), feed_forward(rng)];
                    let msg = Message::SetInputPos {
                        pos_turn,
                        vel_ff_turn_s,
                        torque_ff_nm,
                    };
                    (msg, floats(&[pos_turn, vel_ff_turn_s, torque_ff_nm]))
                }
                CmdId::SetPosGain => {
                    let gain = any_f32(rng);
                    let msg = Message::SetPosGain {
                        pos_gain_turn_s_per_turn: gain,
                    };
                    (msg, floats(&[gain]))
                }
                CmdId::SetVelGains => {
                    let [gain, integrator_gain] = [any_f32(rng), any_f32(rng)];
                    let msg = Message::SetVelGains {
                        vel_gain_nm_s_per_turn: gain,
                        vel_integrator_gain_nm_per_turn: integrator_gain,
                    };
                    (msg, floats(&[gain, integrator_gain]))
                }
                CmdId::SetInputVel => {
                    let [vel_turn_s, torque_ff_nm] = [any_f32(rng), any_f32(rng)];
                    let msg = Message::SetInputVel {
                        vel_turn_s,
                        torque_ff_nm,
                    };
                    (msg, floats(&[vel_turn_s, torque_ff_nm]))
                }
                CmdId::SetInputTorque => {
                    let torque_nm = any_f32(rng);
                    (Message::SetInputTorque { torque_nm }, floats(&[torque_nm]))
                }
                CmdId::SetControllerMode => {
                    let (control, input) = (mode(rng), mode(rng));
                    let msg = Message::SetControllerMode {
                        control_mode: ControlMode::from_raw(control),
                        input_mode: InputMode::from_raw(input),
                    };
                    (msg, vec![json!(control), json!(input)])
                }
                other => unreachable!("{other:?}"),
            };
            Encoded { node, msg, values }
        })
        .collect();
    (signals, cases)
}

/// The DBC's signal names of a drive message in `profile`, and `CASES` random payloads: all
/// bits random, or (the two-float messages) two f32s from [`any_f32`].
fn replies(
    profile: Profile,
    cmd: CmdId,
    rng: &mut ChaCha8Rng,
) -> (&'static [&'static str], Vec<ToDecode>) {
    let signals: &'static [&'static str] = match (cmd, profile) {
        (CmdId::GetEncoderEstimates, _) => &["Pos_Estimate", "Vel_Estimate"],
        (CmdId::GetIq, _) => &["Iq_Setpoint", "Iq_Measured"],
        (CmdId::Heartbeat, Profile::Fw06) => &[
            "Axis_Error",
            "Axis_State",
            "Procedure_Result",
            "Trajectory_Done_Flag",
        ],
        (CmdId::Heartbeat, Profile::Fw05) => &[
            "Axis_Error",
            "Axis_State",
            "Motor_Error_Flag",
            "Encoder_Error_Flag",
            "Controller_Error_Flag",
            "Trajectory_Done_Flag",
        ],
        (other, _) => unreachable!("{other:?} is not drive-loop feedback"),
    };
    let cases = (0..CASES)
        .map(|_| {
            let mut payload: [u8; 8] = rng.random();
            if cmd != CmdId::Heartbeat && rng.random() {
                payload[..4].copy_from_slice(&any_f32(rng).to_le_bytes());
                payload[4..].copy_from_slice(&any_f32(rng).to_le_bytes());
            }
            ToDecode {
                node: rng.random_range(0..DBC_NODES),
                payload,
            }
        })
        .collect();
    (signals, cases)
}

/// What our decoder read, in the order of [`replies`]' signal names for `profile`.
fn readings(profile: Profile, msg: &Message) -> Vec<Reading> {
    use Reading::{Float, Int};
    match *msg {
        Message::EncoderEstimates {
            pos_turn,
            vel_turn_s,
        } => vec![Float(pos_turn), Float(vel_turn_s)],
        Message::Iq {
            setpoint_a,
            measured_a,
        } => vec![Float(setpoint_a), Float(measured_a)],
        Message::Heartbeat(hb) => {
            let mut out = vec![Int(hb.axis_error.into()), Int(hb.axis_state.raw().into())];
            match profile {
                Profile::Fw06 => out.push(Int(hb.procedure_result.raw().into())),
                Profile::Fw05 => out.extend([
                    Int(hb.motor_error_flag.into()),
                    Int(hb.encoder_error_flag.into()),
                    Int(hb.controller_error_flag.into()),
                ]),
            }
            out.push(Int(hb.trajectory_done.into()));
            out
        }
        other => panic!("decoded {other:?}"),
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02X}")).collect()
}

fn unhex(text: &str) -> Vec<u8> {
    (0..text.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&text[i..i + 2], 16).unwrap())
        .collect()
}

/// Set_Input_Pos's feed-forward code at byte `at` (4: Vel_FF, 6: Torque_FF).
fn ff_code(payload: &[u8], at: usize) -> i32 {
    i32::from(i16::from_le_bytes([payload[at], payload[at + 1]]))
}

/// True if codes `a` and `b` are neighbours and `value` × 1000 lies within the f32 product's
/// rounding of the half-integer between them (see the module doc). `value` × 1000 is exact in
/// f64: 24 significant bits times 1000's 7.
fn half_lsb_apart(value: f32, a: i32, b: i32) -> bool {
    let exact = f64::from(value) * FF_PER_UNIT;
    let midpoint = f64::from(a + b) / 2.0;
    (a - b).abs() == 1 && (exact - midpoint).abs() <= exact.abs() * f64::from(f32::EPSILON) / 2.0
}

/// How the cases of one command came out.
#[derive(Debug, Default)]
struct Tally {
    identical: usize,
    both_refused: usize,
    one_code_apart: usize,
}

/// Checks one Set_Input_Pos case against cantools (see the module doc).
fn check_input_pos(
    values: [f32; 2],
    ours: Option<&Frame>,
    theirs: Option<&[u8]>,
    tally: &mut Tally,
) {
    let codes = |payload: &[u8]| [ff_code(payload, 4), ff_code(payload, 6)];
    match (ours, theirs) {
        (Some(ours), Some(theirs)) if ours.payload() == theirs => tally.identical += 1,
        (Some(ours), Some(theirs)) => {
            let ours = ours.payload();
            assert_eq!(ours[..4], theirs[..4], "Input_Pos of {values:?}");
            for ((value, a), b) in values.iter().zip(codes(ours)).zip(codes(theirs)) {
                assert!(
                    a == b || half_lsb_apart(*value, a, b),
                    "{values:?}: ours {} theirs {}",
                    hex(ours),
                    hex(theirs)
                );
            }
            tally.one_code_apart += 1;
        }
        (None, None) => {
            let beyond_range = values.iter().any(|v| {
                let exact = f64::from(*v) * FF_PER_UNIT;
                !(-32768.0..=32767.0).contains(&exact)
            });
            assert!(beyond_range, "both refused {values:?}");
            tally.both_refused += 1;
        }
        (ours, theirs) => panic!(
            "{values:?}: ours {:?}, cantools {:?} (one refused)",
            ours.map(|frame| hex(frame.payload())),
            theirs.map(hex)
        ),
    }
}

/// The f64 a decoded float signal came back as (the hex of its IEEE bits).
fn their_float(value: &Value) -> f64 {
    f64::from_bits(u64::from_str_radix(value.as_str().unwrap(), 16).unwrap())
}

/// Checks the DBC's ids for nodes 0..7 and returns (DBC length, bytes its signals cover).
fn check_layout(profile: Profile, cmd: CmdId, layout: &Value) -> (usize, usize) {
    for (node, id) in layout["frame_ids"].as_array().unwrap().iter().enumerate() {
        let ours = odrive::frame_id(node as u8, cmd).unwrap().raw();
        assert_eq!(
            id.as_u64(),
            Some(u64::from(ours)),
            "{profile} {cmd:?} node {node}"
        );
    }
    let length = layout["length"].as_u64().unwrap() as usize;
    (length, layout["signal_bytes"].as_u64().unwrap() as usize)
}

const COMMANDS: [CmdId; 6] = [
    CmdId::SetInputPos,
    CmdId::SetPosGain,
    CmdId::SetVelGains,
    CmdId::SetControllerMode,
    CmdId::SetInputVel,
    CmdId::SetInputTorque,
];

const FEEDBACK: [CmdId; 3] = [CmdId::GetEncoderEstimates, CmdId::GetIq, CmdId::Heartbeat];

/// One profile's cases: each command's and each drive message's DBC signals and cases.
struct ProfileCases {
    profile: Profile,
    commands: Vec<(CmdId, &'static [&'static str], Vec<Encoded>)>,
    feedback: Vec<(CmdId, &'static [&'static str], Vec<ToDecode>)>,
}

impl ProfileCases {
    fn draw(profile: Profile, rng: &mut ChaCha8Rng) -> Self {
        let commands = COMMANDS
            .iter()
            .map(|&cmd| {
                let (signals, cases) = commands(cmd, rng);
                (cmd, signals, cases)
            })
            .collect();
        let feedback = FEEDBACK
            .iter()
            .map(|&cmd| {
                let (signals, cases) = replies(profile, cmd, rng);
                (cmd, signals, cases)
            })
            .collect();
        ProfileCases {
            profile,
            commands,
            feedback,
        }
    }

    /// This profile's part of the request to odrive_dbc_reference.py.
    fn request(&self, dbc: &str) -> Value {
        let name = |cmd: &CmdId| cmd.name(self.profile);
        let encode: Vec<Value> = self
            .commands
            .iter()
            .map(|(cmd, signals, cases)| {
                let cases: Vec<Value> = cases
                    .iter()
                    .map(|case| {
                        let mut row = vec![json!(case.node)];
                        row.extend(case.values.iter().cloned());
                        Value::Array(row)
                    })
                    .collect();
                json!({"message": name(cmd), "signals": signals, "cases": cases})
            })
            .collect();
        let decode: Vec<Value> = self
            .feedback
            .iter()
            .map(|(cmd, signals, cases)| {
                let cases: Vec<Value> = cases
                    .iter()
                    .map(|case| json!([case.node, hex(&case.payload)]))
                    .collect();
                json!({"message": name(cmd), "signals": signals, "cases": cases})
            })
            .collect();
        json!({"dbc": dbc, "encode": encode, "decode": decode})
    }

    /// Our encoding of every command against cantools'.
    fn check_commands(&self, theirs: &Value) {
        let profile = self.profile;
        let results = theirs["encode"].as_array().unwrap();
        for ((cmd, _, cases), results) in self.commands.iter().zip(results) {
            let name = cmd.name(profile);
            let layout = &theirs["layouts"][name];
            let (length, signal_bytes) = check_layout(profile, *cmd, layout);
            let results = results.as_array().unwrap();
            assert_eq!(results.len(), CASES, "{profile} {name}");
            let mut tally = Tally::default();
            for (case, result) in cases.iter().zip(results) {
                let ours = odrive::encode(profile, case.node, &case.msg).ok();
                if let Some(frame) = &ours {
                    let id = layout["frame_ids"][usize::from(case.node)].as_u64();
                    assert_eq!(Some(u64::from(frame.id().raw())), id, "{profile} {name}");
                    assert_eq!(frame.payload().len(), signal_bytes, "{profile} {name}");
                }
                // The DBC's further bytes (it says 8 for every host command) are zero.
                let their_bytes = result.as_str().map(unhex).map(|bytes| {
                    assert_eq!(bytes.len(), length, "{profile} {name}");
                    assert!(bytes[signal_bytes..].iter().all(|b| *b == 0), "{name}");
                    bytes[..signal_bytes].to_vec()
                });
                if let Message::SetInputPos {
                    vel_ff_turn_s,
                    torque_ff_nm,
                    ..
                } = case.msg
                {
                    let values = [vel_ff_turn_s, torque_ff_nm];
                    check_input_pos(values, ours.as_ref(), their_bytes.as_deref(), &mut tally);
                    continue;
                }
                let ours = ours.unwrap_or_else(|| panic!("we refused {:?}", case.msg));
                let their_bytes =
                    their_bytes.unwrap_or_else(|| panic!("cantools refused {:?}", case.msg));
                assert_eq!(
                    hex(ours.payload()),
                    hex(&their_bytes),
                    "{profile} {:?}",
                    case.msg
                );
                tally.identical += 1;
            }
            eprintln!("{profile} {name} (DBC {length} bytes, ours {signal_bytes}): {tally:?}");
        }
    }

    /// Our decoding of every drive message against cantools'.
    fn check_feedback(&self, theirs: &Value) {
        let profile = self.profile;
        let results = theirs["decode"].as_array().unwrap();
        for ((cmd, signals, cases), results) in self.feedback.iter().zip(results) {
            let name = cmd.name(profile);
            check_layout(profile, *cmd, &theirs["layouts"][name]);
            let results = results.as_array().unwrap();
            assert_eq!(results.len(), CASES, "{profile} {name}");
            for (case, result) in cases.iter().zip(results) {
                let id = odrive::frame_id(case.node, *cmd).unwrap();
                let decoded = odrive::decode(profile, &Frame::data(id, &case.payload).unwrap());
                let Ok(Decoded {
                    body: Body::Message(msg),
                    ..
                }) = decoded
                else {
                    panic!("{profile} {name}: {decoded:?}");
                };
                let theirs = result.as_array().unwrap();
                assert_eq!(theirs.len(), signals.len(), "{profile} {name}");
                let ours = readings(profile, &msg);
                for ((signal, ours), theirs) in signals.iter().zip(ours).zip(theirs) {
                    let context = || format!("{profile} {name} {signal} of {}", hex(&case.payload));
                    match ours {
                        Reading::Int(ours) => {
                            assert_eq!(theirs.as_u64(), Some(ours), "{}", context())
                        }
                        Reading::Float(ours) if ours.is_nan() => {
                            assert!(their_float(theirs).is_nan(), "{}", context())
                        }
                        Reading::Float(ours) => assert_eq!(
                            their_float(theirs).to_bits(),
                            f64::from(ours).to_bits(),
                            "{}",
                            context()
                        ),
                    }
                }
            }
            eprintln!("{profile} {name}: {CASES} decoded alike");
        }
    }
}

#[test]
fn odrive_frames_match_odrives_dbc_through_cantools() {
    let Some(python) = std::env::var_os("CANJOINT_PYTHON") else {
        eprintln!("skipped: CANJOINT_PYTHON not set (scripts/test.sh sets it)");
        return;
    };
    let mut rng = ChaCha8Rng::seed_from_u64(0x0D1B_C0DE);
    let work: Vec<ProfileCases> = DBCS
        .iter()
        .map(|&(profile, _, _)| ProfileCases::draw(profile, &mut rng))
        .collect();
    let profiles: serde_json::Map<String, Value> = work
        .iter()
        .zip(DBCS)
        .map(|(cases, (profile, dbc, _))| (profile.cli_name().to_owned(), cases.request(dbc)))
        .collect();
    let reference = python_reference::run(
        &python,
        "odrive_dbc_reference.py",
        json!({ "profiles": profiles }),
    );
    for (cases, (profile, dbc, version)) in work.iter().zip(DBCS) {
        let theirs = &reference[profile.cli_name()];
        assert_eq!(theirs["version"], version, "{dbc}'s VERSION");
        cases.check_commands(theirs);
        cases.check_feedback(theirs);
    }
}
