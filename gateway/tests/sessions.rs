//! The drive sessions on their own (sans-IO, no bus, no simulator): the exact frames of the
//! bring-up and of the safe stop, what confirms a state change, which frames make a sample,
//! and what a session refuses to trust. The expected frames are written out as cansend text.

use canjoint_gateway::session::{
    DriveCommand, DriveSession, DriveUnits, Fault, FeedbackMode, GainEndpoints, MitDialect,
    MitSession, MitSessionConfig, OdriveSession, OdriveSessionConfig, PdGains, PositionGains,
};
use canjoint_protocol::candump::{frame_text, parse_frame_text};
use canjoint_protocol::mit::{self, MitRanges, MitReply, ReplyId, ReplyVariant};
use canjoint_protocol::odrive::{self, AxisState, Heartbeat, Message, Profile};
use canjoint_protocol::{Frame, TimedFrame};

const NODE: u8 = 3;

fn odrive_config(profile: Profile) -> OdriveSessionConfig {
    OdriveSessionConfig {
        profile,
        node_id: NODE,
        bus: 0,
        units: DriveUnits::default(),
        current_limit_a: 20.0,
        vel_limit_rad_s: 10.0,
        heartbeat_timeout_s: 0.35,
        feedback: FeedbackMode::Cyclic,
        position_gains: None,
        watchdog: None,
        kt_endpoint_id: None,
        pair_window_s: 0.5e-3,
        encoder_bandwidth: None,
        gain_endpoints: None,
    }
}

fn odrive_session(profile: Profile) -> OdriveSession {
    OdriveSession::new(odrive_config(profile)).unwrap()
}

fn texts(frames: &[Frame]) -> Vec<String> {
    frames.iter().map(|f| frame_text(f).to_string()).collect()
}

fn at(t_s: f64, frame: Frame) -> TimedFrame {
    TimedFrame::received(t_s, frame)
}

fn heartbeat(profile: Profile, state: AxisState, axis_error: u32) -> Frame {
    let hb = Heartbeat {
        axis_error,
        ..Heartbeat::new(state)
    };
    odrive::encode(profile, NODE, &Message::Heartbeat(hb)).unwrap()
}

fn encoder(profile: Profile, pos_turn: f32) -> Frame {
    odrive::encode(
        profile,
        NODE,
        &Message::EncoderEstimates {
            pos_turn,
            vel_turn_s: 0.0,
        },
    )
    .unwrap()
}

fn iq(profile: Profile, node: u8, measured_a: f32) -> Frame {
    odrive::encode(
        profile,
        node,
        &Message::Iq {
            setpoint_a: measured_a,
            measured_a,
        },
    )
    .unwrap()
}

#[test]
fn odrive_bring_up_frames_are_exact_in_both_profiles() {
    for (profile, clear_errors) in [(Profile::Fw06, "078#00"), (Profile::Fw05, "078#")] {
        let plan = odrive_session(profile).startup_plan();
        let names: Vec<&str> = plan.iter().map(|s| s.name).collect();
        assert_eq!(
            names,
            [
                "wait for the heartbeat",
                "clear errors",
                "set controller mode",
                "apply limits",
                "request CLOSED_LOOP_CONTROL"
            ],
            "{profile}: no watchdog step without an endpoint file"
        );
        let frames: Vec<Frame> = plan.iter().flat_map(|s| s.frames.clone()).collect();
        // TORQUE_CONTROL/PASSTHROUGH; limits 10 rad/s = 79.577 motor turn/s, 20 A; closed loop.
        assert_eq!(
            texts(&frames),
            [
                clear_errors,
                "06B#0100000001000000",
                "06F#AA279F420000A041",
                "067#08000000"
            ],
            "{profile}"
        );
    }
}

/// A fw 0.6 session that reads the drive's torque constant back from endpoint 262.
fn kt_checking_session(kt_nm_per_a: f64) -> OdriveSession {
    let mut config = odrive_config(Profile::Fw06);
    config.units.kt_nm_per_a = kt_nm_per_a;
    config.kt_endpoint_id = Some(262);
    OdriveSession::new(config).unwrap()
}

fn tx_sdo(endpoint_id: u16, value: f32) -> TimedFrame {
    let reply = Message::TxSdo {
        endpoint_id,
        value: value.to_bits(),
    };
    at(0.1, odrive::encode(Profile::Fw06, NODE, &reply).unwrap())
}

#[test]
fn odrive_bring_up_reads_the_drive_torque_constant_and_refuses_one_that_disagrees() {
    let s = kt_checking_session(0.0827);
    let plan = s.startup_plan();
    let step = plan
        .iter()
        .position(|s| s.name == "check the drive's torque constant")
        .expect("a K_t step");
    assert_eq!(plan[step + 1].name, "request CLOSED_LOOP_CONTROL");
    // RxSdo (0x004) of node 3: opcode 0 (read), endpoint 262 = 0x0106, reserved, value 0.
    assert_eq!(texts(&plan[step].frames), ["064#0006010000000000"]);
    assert!(!s.startup_checked());

    // The drive's 0.0827 N·m/A agrees (an f32 of it); another endpoint's answer is ignored.
    let mut s = kt_checking_session(0.0827);
    s.on_frame(&tx_sdo(233, 0.0827)).unwrap();
    assert!(!s.startup_checked());
    s.on_frame(&tx_sdo(262, 0.0827)).unwrap();
    assert!(s.startup_checked());

    // 0.1 against 0.0827 is 20.9 % apart: the start-up fails, naming both.
    let mut s = kt_checking_session(0.1);
    let fault = s.on_frame(&tx_sdo(262, 0.0827)).unwrap_err();
    assert!(
        matches!(fault, Fault::StartupFailed { node_id: NODE, .. }),
        "{fault}"
    );
    let text = fault.to_string();
    for part in [
        "axis0.config.motor.torque_constant = 0.0827",
        "K_t = 0.1 N·m/A",
        "20.9 % from the drive's",
    ] {
        assert!(text.contains(part), "{part:?} in {text}");
    }
    assert!(!s.startup_checked());
    // A value that is no torque constant is refused too.
    let mut s = kt_checking_session(0.1);
    assert!(s.on_frame(&tx_sdo(262, f32::NAN)).is_err());
}

/// The messages of `frames`, decoded as fw 0.6.
fn decoded(frames: &[Frame]) -> Vec<Message> {
    frames
        .iter()
        .map(|f| match odrive::decode(Profile::Fw06, f).unwrap().body {
            odrive::Body::Message(m) => m,
            other => panic!("{other:?}"),
        })
        .collect()
}

#[test]
fn an_odrive_gets_a_commands_own_gains_once_and_its_bring_up_gains_back_after() {
    let omega = std::f64::consts::TAU * 10.0;
    let mut s = OdriveSession::new(OdriveSessionConfig {
        position_gains: Some(PositionGains {
            kp_per_s2: omega * omega,
            kd_per_s: 2.0 * omega,
            inertia_kg_m2: 0.1,
            bandwidth_hz: 10.0,
        }),
        ..odrive_config(Profile::Fw06)
    })
    .unwrap();
    let spring = DriveCommand::Position {
        q_rad: 0.0,
        qd_rad_s: 0.0,
        torque_ff_nm: 0.0,
        gains: Some(PdGains {
            kp_nm_per_rad: 20.0,
            kd_nm_s_per_rad: 2.0,
        }),
    };
    let mut out = Vec::new();
    s.gain_frames(&spring, &mut out);
    // Stiffness = velocity gain × position gain, damping = velocity gain (motor side: 2 N·m·s/rad
    // at the link through 50:1 at 90 % and 2π rad per turn), no integrator.
    let vel_gain = (2.0 / (50.0 * 0.9) * std::f64::consts::TAU / 50.0) as f32;
    assert_eq!(
        decoded(&out),
        [
            Message::SetPosGain {
                pos_gain_turn_s_per_turn: 10.0
            },
            Message::SetVelGains {
                vel_gain_nm_s_per_turn: vel_gain,
                vel_integrator_gain_nm_per_turn: 0.0
            }
        ]
    );
    out.clear();
    s.gain_frames(&spring, &mut out);
    assert!(out.is_empty(), "the same gains are not sent again");
    let track = DriveCommand::Position {
        q_rad: 0.0,
        qd_rad_s: 0.0,
        torque_ff_nm: 0.0,
        gains: None,
    };
    s.gain_frames(&track, &mut out);
    let Message::SetPosGain {
        pos_gain_turn_s_per_turn,
    } = decoded(&out)[0]
    else {
        panic!("{out:?}");
    };
    // The bring-up's critically damped PD: K_P / K_D = ω / 2.
    assert!((f64::from(pos_gain_turn_s_per_turn) - omega / 2.0).abs() < 1e-4);
    out.clear();
    s.gain_frames(&DriveCommand::Torque { torque_nm: 1.0 }, &mut out);
    assert!(out.is_empty());
}

/// A fw 0.6 session for the drive's own position loop (K_P = 100 s⁻², K_D = 20 s⁻¹).
fn position_loop_config() -> OdriveSessionConfig {
    OdriveSessionConfig {
        position_gains: Some(PositionGains {
            kp_per_s2: 100.0,
            kd_per_s: 20.0,
            inertia_kg_m2: 0.1,
            bandwidth_hz: 10.0,
        }),
        ..odrive_config(Profile::Fw06)
    }
}

#[test]
fn odrive_safe_stop_frames_are_zero_torque_then_idle() {
    let s = odrive_session(Profile::Fw06);
    assert_eq!(texts(&s.stop_frames()), ["06E#00000000", "067#01000000"]);
    // With the drive's position loop: the feed-forward and the gains zero, then IDLE.
    let s = OdriveSession::new(position_loop_config()).unwrap();
    assert_eq!(
        texts(&s.stop_frames()),
        [
            "06E#00000000",
            "07A#00000000",
            "07B#0000000000000000",
            "067#01000000"
        ]
    );
}

#[test]
fn the_drive_loop_reads_the_drives_gains_before_setting_its_own_and_restores_them_idle() {
    let s = OdriveSession::new(OdriveSessionConfig {
        gain_endpoints: Some(GainEndpoints {
            pos_gain_id: 300,
            vel_gain_id: 301,
            vel_integrator_gain_id: 302,
        }),
        ..position_loop_config()
    })
    .unwrap();
    let plan = s.startup_plan();
    let names: Vec<&str> = plan.iter().map(|s| s.name).collect();
    let read = names.iter().position(|n| *n == "read the drive's gains");
    let set = names.iter().position(|n| *n == "set the position gains");
    assert!(read.is_some() && read < set, "{names:?}");
    // RxSdo reads (opcode 0) of endpoints 300, 301 and 302 = 0x012C, 0x012D, 0x012E.
    assert_eq!(
        texts(&plan[read.unwrap()].frames),
        [
            "064#002C010000000000",
            "064#002D010000000000",
            "064#002E010000000000"
        ]
    );
    let mut s = s;
    assert!(!s.startup_checked());
    assert!(
        s.after_stop_frames().is_empty(),
        "nothing read, nothing restored"
    );
    for (id, value) in [(300, 31.5), (301, 0.1875)] {
        s.on_frame(&tx_sdo(id, value)).unwrap();
    }
    assert!(!s.startup_checked(), "one gain is still unread");
    s.on_frame(&tx_sdo(302, 0.4375)).unwrap();
    assert!(s.startup_checked());
    assert_eq!(
        decoded(&s.after_stop_frames()),
        [
            Message::SetPosGain {
                pos_gain_turn_s_per_turn: 31.5
            },
            Message::SetVelGains {
                vel_gain_nm_s_per_turn: 0.1875,
                vel_integrator_gain_nm_per_turn: 0.4375
            }
        ]
    );
    // The stop itself still zeroes them: the restore waits for the drive to be idle.
    assert_eq!(
        texts(&s.stop_frames())[1..3],
        ["07A#00000000", "07B#0000000000000000"]
    );
}

#[test]
fn closed_loop_is_confirmed_only_by_a_heartbeat_after_the_request() {
    let mut s = odrive_session(Profile::Fw06);
    // A heartbeat from before the request (an axis left in closed loop) confirms nothing.
    s.on_frame(&at(
        0.05,
        heartbeat(Profile::Fw06, AxisState::ClosedLoopControl, 0),
    ))
    .unwrap();
    assert!(!s.is_ready());
    let request = parse_frame_text("067#08000000").unwrap();
    s.sent(&request, 0.1);
    // One still on its way when the request went out (5 ms later): not yet.
    s.on_frame(&at(
        0.105,
        heartbeat(Profile::Fw06, AxisState::ClosedLoopControl, 0),
    ))
    .unwrap();
    assert!(!s.is_ready());
    s.on_frame(&at(
        0.2,
        heartbeat(Profile::Fw06, AxisState::ClosedLoopControl, 0),
    ))
    .unwrap();
    assert!(s.is_ready());
    // IDLE after the stop request, again only from a later heartbeat.
    s.sent(&parse_frame_text("067#01000000").unwrap(), 1.0);
    s.on_frame(&at(1.005, heartbeat(Profile::Fw06, AxisState::Idle, 0)))
        .unwrap();
    assert!(!s.stop_confirmed());
    s.on_frame(&at(1.1, heartbeat(Profile::Fw06, AxisState::Idle, 0)))
        .unwrap();
    assert!(s.stop_confirmed());
}

fn running_session(profile: Profile) -> OdriveSession {
    let mut s = odrive_session(profile);
    s.sent(&parse_frame_text("067#08000000").unwrap(), 0.0);
    s.on_frame(&at(
        0.1,
        heartbeat(profile, AxisState::ClosedLoopControl, 0),
    ))
    .unwrap();
    assert!(s.is_ready());
    s
}

#[test]
fn an_error_bit_mid_run_is_a_drive_error_by_name() {
    let mut s = running_session(Profile::Fw06);
    let err = s
        .on_frame(&at(
            0.5,
            heartbeat(Profile::Fw06, AxisState::ClosedLoopControl, 0x1000),
        ))
        .unwrap_err();
    assert!(
        matches!(&err, Fault::DriveError { node_id: NODE, errors, .. } if errors == "CURRENT_LIMIT_VIOLATION"),
        "{err}"
    );
    let mut s = running_session(Profile::Fw05);
    let err = s
        .on_frame(&at(0.5, heartbeat(Profile::Fw05, AxisState::Idle, 0)))
        .unwrap_err();
    assert!(
        matches!(err, Fault::LeftClosedLoop { node_id: NODE, .. }),
        "{err}"
    );
}

#[test]
fn a_sample_needs_a_new_encoder_and_a_new_current_of_our_node() {
    let p = Profile::Fw06;
    let mut s = running_session(p);
    assert_eq!(s.on_frame(&at(1.000, encoder(p, 0.5))).unwrap(), None);
    // Another node's current does not complete ours.
    assert_eq!(s.on_frame(&at(1.0001, iq(p, 4, 1.0))).unwrap(), None);
    let fb = s
        .on_frame(&at(1.0002, iq(p, NODE, 1.0)))
        .unwrap()
        .expect("a sample");
    assert_eq!(fb.t_s, 1.000, "the sample is the encoder's");
    assert!(
        (fb.tau_m_nm - 4.5).abs() < 1e-6,
        "η·N·K_t·i_q = 0.9·50·0.1·1"
    );
    assert!((fb.q_rad - 0.5 * std::f64::consts::TAU / 50.0).abs() < 1e-6);
    // The same frames again (delivered twice) are no new sample.
    assert_eq!(s.on_frame(&at(1.0003, iq(p, NODE, 1.0))).unwrap(), None);
    assert_eq!(s.on_frame(&at(1.0001, encoder(p, 0.5))).unwrap(), None);
    // The Iq of 1.002 is lost: the next encoder does not pair with the current of a cycle
    // before (1.7 ms apart, more than the pair window), but with its own partner.
    assert_eq!(s.on_frame(&at(1.002, encoder(p, 0.6))).unwrap(), None);
    assert_eq!(s.on_frame(&at(1.003, encoder(p, 0.7))).unwrap(), None);
    let fb = s
        .on_frame(&at(1.0031, iq(p, NODE, 2.0)))
        .unwrap()
        .expect("a sample");
    assert_eq!(fb.t_s, 1.003);
    assert!((fb.tau_m_nm - 9.0).abs() < 1e-6, "the current of 1.003");
    // A current alone after it is no sample.
    assert_eq!(s.on_frame(&at(1.0032, iq(p, NODE, 1.0))).unwrap(), None);
}

#[test]
fn a_command_to_our_drive_from_someone_else_is_a_second_master() {
    let mut s = running_session(Profile::Fw06);
    // Someone asking for a value is no master.
    let request = odrive::request(Profile::Fw06, NODE, odrive::CmdId::GetIq).unwrap();
    assert_eq!(s.on_frame(&at(0.5, request)).unwrap(), None);
    let torque = parse_frame_text("06E#0000803F").unwrap();
    let err = s.on_frame(&at(0.6, torque)).unwrap_err();
    assert!(
        matches!(&err, Fault::SecondMaster { node_id: NODE, message } if message == "Set_Input_Torque"),
        "{err}"
    );
    // Another node's commands are not ours to judge.
    let mut s = running_session(Profile::Fw06);
    assert_eq!(
        s.on_frame(&at(0.6, parse_frame_text("08E#0000803F").unwrap()))
            .unwrap(),
        None
    );
}

fn mit_session() -> MitSession {
    MitSession::new(MitSessionConfig {
        motor_id: NODE,
        bus: 0,
        ranges: MitRanges::preset("ak80-6-v2").unwrap(),
        position_gains: (0.0, 0.0),
        zero_on_start: false,
        reply_timeout_s: 0.35,
        dialect: MitDialect::Standard {
            reply_id: ReplyId::default(),
        },
    })
    .unwrap()
}

fn mit_reply(vel_rad_s: f32, error: u8) -> Frame {
    mit::encode_reply(
        &MitReply {
            motor_id: NODE,
            pos_rad: 0.1,
            vel_rad_s,
            torque_nm: 0.5,
            temperature_c: Some(30.0),
            error: Some(error),
        },
        &MitRanges::preset("ak80-6-v2").unwrap(),
        ReplyVariant::CubeMars,
        ReplyId::default(),
    )
    .unwrap()
}

#[test]
fn mit_stop_is_a_zero_command_then_exit_confirmed_by_its_reply() {
    let mut s = mit_session();
    assert_eq!(
        texts(&s.stop_frames()),
        ["003#7FFF7FF0000007FF", "003#FFFFFFFFFFFFFFFD"],
        "kp = kd = t_ff = 0 at mid-range position and velocity, then exit"
    );
    for frame in s.stop_frames() {
        s.sent(&frame, 1.0);
    }
    assert!(!s.stop_confirmed());
    // The motor answers in order: the first reply is the zero command's, the second the
    // exit's.
    s.on_frame(&at(1.001, mit_reply(0.0, 0))).unwrap();
    assert!(!s.stop_confirmed(), "a reply to the zero command only");
    s.on_frame(&at(1.002, mit_reply(0.0, 0))).unwrap();
    assert!(s.stop_confirmed());
}

#[test]
fn a_late_reply_to_a_command_before_the_exit_does_not_confirm_the_stop() {
    // Replies lag two frames behind: the one read after the exit went out answers the last
    // command, not the exit, and a motor that ignores the exit never confirms the stop.
    let mut s = mit_session();
    let cmd = s
        .command_frame(&DriveCommand::Torque { torque_nm: 1.0 })
        .unwrap();
    s.sent(&cmd, 1.000);
    s.sent(&cmd, 1.001);
    s.on_frame(&at(1.0015, mit_reply(0.0, 0))).unwrap();
    let stop = s.stop_frames();
    s.sent(&stop[0], 1.002);
    s.sent(&stop[1], 1.002);
    // The second command's and the zero command's replies; the exit is ignored.
    s.on_frame(&at(1.0025, mit_reply(0.0, 0))).unwrap();
    s.on_frame(&at(1.003, mit_reply(0.0, 0))).unwrap();
    assert!(!s.stop_confirmed(), "no reply answered the exit");
    s.on_frame(&at(1.0035, mit_reply(0.0, 0))).unwrap();
    assert!(s.stop_confirmed(), "the exit's reply");
}

#[test]
fn a_reply_lost_during_the_run_leaves_the_stop_unconfirmed() {
    // Counting alone cannot tell a lost reply from one that lags: the safe side is to count
    // the frame as unanswered, so the stop of that run is not confirmed.
    let mut s = mit_session();
    let cmd = s
        .command_frame(&DriveCommand::Torque { torque_nm: 1.0 })
        .unwrap();
    s.sent(&cmd, 1.0);
    for k in 1..500 {
        let t_s = 1.0 + 1e-3 * f64::from(k);
        s.sent(&cmd, t_s);
        s.on_frame(&at(t_s + 2e-4, mit_reply(0.0, 0))).unwrap();
    }
    for frame in s.stop_frames() {
        s.sent(&frame, 1.5);
    }
    s.on_frame(&at(1.5002, mit_reply(0.0, 0))).unwrap();
    s.on_frame(&at(1.5004, mit_reply(0.0, 0))).unwrap();
    assert!(!s.stop_confirmed());
    // The next run starts counting afresh.
    s.reset();
    for frame in s.stop_frames() {
        s.sent(&frame, 2.0);
    }
    s.on_frame(&at(2.0002, mit_reply(0.0, 0))).unwrap();
    s.on_frame(&at(2.0004, mit_reply(0.0, 0))).unwrap();
    assert!(s.stop_confirmed());
}

#[test]
fn a_session_hears_its_own_bus_only() {
    // An ODrive on bus 0 and a MIT motor on bus 1 of one server: the MIT motor's reply with
    // an error code, and even the ODrive's own heartbeat, are not the other bus's session's.
    let mut mit = mit_session();
    let cmd = mit
        .command_frame(&DriveCommand::Torque { torque_nm: 1.0 })
        .unwrap();
    mit.sent(&cmd, 0.1);
    let on_bus = |bus: u8, frame: Frame| TimedFrame {
        bus,
        ..TimedFrame::received(0.101, frame)
    };
    let reply = mit_reply(0.0, 2);
    assert!(!mit.accepts(&on_bus(1, reply)));
    assert_eq!(mit.on_frame(&on_bus(1, reply)).unwrap(), None);
    assert!(mit.accepts(&on_bus(0, reply)));
    assert!(
        mit.on_frame(&on_bus(0, reply)).is_err(),
        "its own bus: a drive error"
    );

    let mut odrive = odrive_session(Profile::Fw06);
    let beat = heartbeat(Profile::Fw06, AxisState::ClosedLoopControl, 0x40);
    assert!(!odrive.accepts(&on_bus(1, beat)));
    assert_eq!(odrive.on_frame(&on_bus(1, beat)).unwrap(), None);
    assert!(odrive.accepts(&on_bus(0, beat)));
}

#[test]
fn a_mit_reply_with_an_error_code_is_a_drive_error() {
    let mut s = mit_session();
    let cmd = s
        .command_frame(&DriveCommand::Torque { torque_nm: 1.0 })
        .unwrap();
    s.sent(&cmd, 0.1);
    let err = s.on_frame(&at(0.101, mit_reply(0.0, 2))).unwrap_err();
    assert!(
        matches!(&err, Fault::DriveError { node_id: NODE, errors, .. } if errors == "MIT error code 2"),
        "{err}"
    );
}

#[test]
fn a_mit_velocity_at_the_range_end_is_pinned_not_measured() {
    let mut s = mit_session();
    s.sent(
        &s.clone().command_frame(&DriveCommand::ZERO_TORQUE).unwrap(),
        0.1,
    );
    let fb = s.on_frame(&at(0.101, mit_reply(76.0, 0))).unwrap().unwrap();
    assert_eq!(fb.pinned, Some("velocity"));
    s.sent(
        &s.clone().command_frame(&DriveCommand::ZERO_TORQUE).unwrap(),
        0.2,
    );
    let fb = s.on_frame(&at(0.201, mit_reply(10.0, 0))).unwrap().unwrap();
    assert_eq!(fb.pinned, None);
}

#[test]
fn more_mit_replies_than_frames_sent_is_a_second_master() {
    let mut s = mit_session();
    let mut result = Ok(None);
    for k in 0..20 {
        result = s.on_frame(&at(0.1 + 1e-3 * f64::from(k), mit_reply(0.0, 0)));
        if result.is_err() {
            break;
        }
    }
    let err = result.unwrap_err();
    assert!(
        matches!(err, Fault::SecondMaster { node_id: NODE, .. }),
        "{err}"
    );
}
