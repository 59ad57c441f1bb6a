//! ODrive CANSimple conformance of the emulated axis, driven only with frames that the
//! protocol crate builds and read only through its decoder.

use canjoint_protocol::odrive::{
    self, AxisErrorV05, AxisErrorV06, AxisState, Body, CmdId, ControlMode, Decoded, Heartbeat,
    InputMode, Message, ProcedureResult, Profile, RebootAction,
};
use canjoint_protocol::{CanId, Frame};
use canjoint_sim::faults::{DriveErrorKind, FaultSpec};
use canjoint_sim::node::Node;
use canjoint_sim::node_config::{CyclicConfig, NodeConfig};
use canjoint_sim::plant::PlantConfig;
use canjoint_sim::virtual_bus::VirtualBus;
use proptest::prelude::*;
use std::f64::consts::TAU;

const NODE: u8 = 1;

struct Rig {
    bus: VirtualBus,
    profile: Profile,
}

impl Rig {
    fn new(profile: Profile, config: NodeConfig) -> Self {
        let mut bus = VirtualBus::new(42);
        bus.add_node(
            canjoint_protocol::DriveProtocol::Odrive(profile),
            NODE,
            PlantConfig::default(),
            config,
        )
        .unwrap();
        Rig { bus, profile }
    }

    fn send_to(&mut self, node: u8, message: Message) {
        self.bus
            .send(odrive::encode(self.profile, node, &message).unwrap());
    }

    fn send(&mut self, message: Message) {
        self.send_to(NODE, message);
    }

    /// Steps `duration_s` and returns the decoded frames with their times.
    fn run(&mut self, duration_s: f64) -> Vec<(f64, Decoded)> {
        self.bus.step(duration_s);
        let mut frames = Vec::new();
        while let Some(timed) = self.bus.recv() {
            frames.push((
                timed.t_s,
                odrive::decode(self.profile, &timed.frame).expect("the node sends valid frames"),
            ));
        }
        frames
    }

    fn closed_loop_torque_mode(&mut self) {
        self.send(Message::SetControllerMode {
            control_mode: ControlMode::TorqueControl,
            input_mode: InputMode::Passthrough,
        });
        self.send(Message::SetAxisState(AxisState::ClosedLoopControl));
    }

    fn bad_frames(&self) -> u64 {
        self.bus.node(NODE).unwrap().bad_frames()
    }
}

fn heartbeats(frames: &[(f64, Decoded)], node: u8) -> Vec<(f64, Heartbeat)> {
    frames
        .iter()
        .filter_map(|(t, d)| match d.body {
            Body::Message(Message::Heartbeat(hb)) if d.node_id == node => Some((*t, hb)),
            _ => None,
        })
        .collect()
}

fn last_heartbeat(frames: &[(f64, Decoded)]) -> Heartbeat {
    heartbeats(frames, NODE).last().expect("a heartbeat").1
}

fn encoder_velocities(frames: &[(f64, Decoded)]) -> Vec<f32> {
    frames
        .iter()
        .filter_map(|(_, d)| match d.body {
            Body::Message(Message::EncoderEstimates { vel_turn_s, .. }) => Some(vel_turn_s),
            _ => None,
        })
        .collect()
}

fn last_encoder(frames: &[(f64, Decoded)]) -> (f32, f32) {
    frames
        .iter()
        .rev()
        .find_map(|(_, d)| match d.body {
            Body::Message(Message::EncoderEstimates {
                pos_turn,
                vel_turn_s,
            }) => Some((pos_turn, vel_turn_s)),
            _ => None,
        })
        .expect("encoder estimates")
}

fn no_cyclic() -> NodeConfig {
    let off = Some(0.0);
    NodeConfig {
        cyclic: CyclicConfig {
            heartbeat_s: off,
            encoder_s: off,
            iq_s: off,
            torques_s: off,
            error_s: off,
            temperature_s: off,
            bus_voltage_s: off,
        },
        ..NodeConfig::default()
    }
}

#[test]
fn heartbeat_period_and_layout_in_both_profiles() {
    for profile in Profile::ALL {
        let mut rig = Rig::new(profile, NodeConfig::default());
        // One more millisecond: the heartbeat sent at 1.0 s is on the wire for 123 µs.
        rig.bus.step(1.001);
        let mut times = Vec::new();
        while let Some(timed) = rig.bus.recv() {
            let id = odrive::frame_id(NODE, CmdId::Heartbeat).unwrap();
            if timed.frame.id() == id {
                // Golden layout: u32 error, u8 state (IDLE = 1), then the profile's flag bytes
                // (fw 0.6: procedure result, trajectory done in bit 0; fw 0.5: motor, encoder and
                // controller error flags, trajectory done in bit 7 of the last byte).
                let golden: [u8; 8] = match profile {
                    Profile::Fw06 => [0, 0, 0, 0, 1, 0, 1, 0],
                    Profile::Fw05 => [0, 0, 0, 0, 1, 0, 0, 0x80],
                };
                assert_eq!(timed.frame.payload(), golden, "{profile}");
                times.push(timed.t_s);
            }
        }
        // At t = 0 (sent after the first 50 µs sub-step), 0.1, …, 1.0 s.
        assert_eq!(times.len(), 11, "{profile}: {times:?}");
        for pair in times.windows(2) {
            assert!(
                (pair[1] - pair[0] - 0.1).abs() < 60e-6,
                "{profile}: {pair:?}"
            );
        }
    }
}

#[test]
fn heartbeat_confirms_closed_loop_and_idle() {
    for profile in Profile::ALL {
        let mut rig = Rig::new(profile, NodeConfig::default());
        assert_eq!(last_heartbeat(&rig.run(0.05)).axis_state, AxisState::Idle);
        rig.send(Message::SetAxisState(AxisState::ClosedLoopControl));
        let hb = last_heartbeat(&rig.run(0.11));
        assert_eq!(
            (hb.axis_state, hb.axis_error),
            (AxisState::ClosedLoopControl, 0),
            "{profile}"
        );
        rig.send(Message::SetAxisState(AxisState::Idle));
        assert_eq!(last_heartbeat(&rig.run(0.11)).axis_state, AxisState::Idle);
    }
}

#[test]
fn torque_both_ways_moves_the_joint_both_ways() {
    for profile in Profile::ALL {
        let mut rig = Rig::new(profile, NodeConfig::default());
        rig.closed_loop_torque_mode();
        rig.send(Message::SetInputTorque { torque_nm: 0.4 });
        let frames = rig.run(0.5);
        let (pos_turn, vel_turn_s) = last_encoder(&frames);
        assert!(
            vel_turn_s > 5.0 && pos_turn > 1.0,
            "{profile}: {pos_turn} {vel_turn_s}"
        );
        assert!(rig.bus.truth(NODE).unwrap().qd_rad_s > 0.5);
        rig.send(Message::SetInputTorque { torque_nm: -0.4 });
        let (_, vel_turn_s) = last_encoder(&rig.run(1.0));
        assert!(vel_turn_s < -5.0, "{profile}: {vel_turn_s}");
        assert!(rig.bus.truth(NODE).unwrap().qd_rad_s < -0.5);
    }
}

#[test]
fn idle_axis_applies_no_current() {
    let mut rig = Rig::new(Profile::Fw06, NodeConfig::default());
    rig.send(Message::SetInputTorque { torque_nm: 1.0 });
    rig.run(0.2);
    let truth = rig.bus.truth(NODE).unwrap();
    assert!(truth.iq_a.abs() < 1e-9 && truth.qd_rad_s.abs() < 1e-9);
}

#[test]
fn answers_every_get_request_with_data() {
    for profile in Profile::ALL {
        let mut rig = Rig::new(profile, no_cyclic());
        for &cmd in CmdId::ALL.iter().filter(|c| c.is_requestable(profile)) {
            let mut requests = vec![odrive::request(profile, NODE, cmd).unwrap()];
            if let Ok(empty) = odrive::request_empty_data(profile, NODE, cmd) {
                requests.push(empty);
            }
            for request in requests {
                rig.bus.send(request);
                rig.bus.step(0.001);
                let reply = rig
                    .bus
                    .recv()
                    .unwrap_or_else(|| panic!("{profile}: no answer to {cmd:?}"));
                assert!(rig.bus.recv().is_none());
                assert_eq!(reply.frame.id(), request.id());
                assert!(!reply.frame.is_remote());
                let decoded = odrive::decode(profile, &reply.frame).unwrap();
                assert!(
                    matches!(decoded.body, Body::Message(m) if m.cmd() == cmd),
                    "{profile} {cmd:?}: {decoded:?}"
                );
            }
        }
        assert_eq!(rig.bad_frames(), 0);
    }
}

#[test]
fn frames_to_other_nodes_are_ignored() {
    let mut rig = Rig::new(Profile::Fw06, NodeConfig::default());
    rig.send_to(2, Message::SetAxisState(AxisState::ClosedLoopControl));
    rig.bus
        .send(odrive::request(Profile::Fw06, 2, CmdId::GetIq).unwrap());
    let frames = rig.run(0.25);
    assert!(frames.iter().all(|(_, d)| d.node_id == NODE));
    assert_eq!(last_heartbeat(&frames).axis_state, AxisState::Idle);
    assert_eq!(rig.bad_frames(), 0);
}

#[test]
fn watchdog_expiry_sets_the_error_bit_and_idles() {
    let expected = [
        (Profile::Fw06, AxisErrorV06::WATCHDOG_TIMER_EXPIRED.bits()),
        (Profile::Fw05, AxisErrorV05::WATCHDOG_TIMER_EXPIRED.bits()),
    ];
    for (profile, bit) in expected {
        let mut rig = Rig::new(
            profile,
            NodeConfig {
                watchdog_timeout_s: 0.1,
                ..NodeConfig::default()
            },
        );
        rig.closed_loop_torque_mode();
        for _ in 0..30 {
            rig.send(Message::SetInputTorque { torque_nm: 0.05 });
            rig.bus.step(0.02);
        }
        let hb = last_heartbeat(&rig.run(0.05));
        assert_eq!(
            (hb.axis_state, hb.axis_error),
            (AxisState::ClosedLoopControl, 0),
            "{profile}: fed watchdog"
        );
        let hb = last_heartbeat(&rig.run(0.3));
        assert_eq!(
            (hb.axis_state, hb.axis_error),
            (AxisState::Idle, bit),
            "{profile}"
        );
        assert!(rig.bus.truth(NODE).unwrap().iq_a.abs() < 1e-3);
    }
}

#[test]
fn estop_latches_until_clear_errors() {
    let expected = [
        (Profile::Fw06, AxisErrorV06::ESTOP_REQUESTED.bits()),
        (Profile::Fw05, AxisErrorV05::ESTOP_REQUESTED.bits()),
    ];
    for (profile, bit) in expected {
        let mut rig = Rig::new(profile, NodeConfig::default());
        rig.closed_loop_torque_mode();
        rig.send(Message::SetInputTorque { torque_nm: 0.3 });
        rig.run(0.2);
        rig.send(Message::Estop);
        let hb = last_heartbeat(&rig.run(0.15));
        assert_eq!(
            (hb.axis_state, hb.axis_error),
            (AxisState::Idle, bit),
            "{profile}"
        );
        // Closed loop is refused while the error is latched.
        rig.send(Message::SetAxisState(AxisState::ClosedLoopControl));
        let hb = last_heartbeat(&rig.run(0.15));
        assert_eq!(
            (hb.axis_state, hb.axis_error),
            (AxisState::Idle, bit),
            "{profile}"
        );
        rig.send(Message::ClearErrors { identify: false });
        assert_eq!(last_heartbeat(&rig.run(0.15)).axis_error, 0);
        rig.send(Message::SetAxisState(AxisState::ClosedLoopControl));
        assert_eq!(
            last_heartbeat(&rig.run(0.15)).axis_state,
            AxisState::ClosedLoopControl
        );
    }
}

#[test]
fn get_error_reports_active_errors_and_disarm_reason() {
    let mut rig = Rig::new(Profile::Fw06, no_cyclic());
    rig.send(Message::Estop);
    rig.bus
        .send(odrive::request(Profile::Fw06, NODE, CmdId::GetError).unwrap());
    let frames = rig.run(0.001);
    let Body::Message(Message::Error {
        active_errors,
        disarm_reason,
    }) = frames[0].1.body
    else {
        panic!("{frames:?}")
    };
    assert_eq!(active_errors, AxisErrorV06::ESTOP_REQUESTED);
    assert_eq!(disarm_reason, AxisErrorV06::ESTOP_REQUESTED);
}

#[test]
fn reboot_goes_silent_then_comes_back_idle() {
    for profile in Profile::ALL {
        let mut rig = Rig::new(profile, NodeConfig::default());
        rig.closed_loop_torque_mode();
        rig.run(0.05);
        rig.send(Message::Reboot(RebootAction::Reboot));
        let frames = rig.run(0.19);
        assert!(
            frames.iter().all(|(t, _)| *t < 0.051),
            "{profile}: frames while rebooting"
        );
        let frames = rig.run(0.02);
        let (t, hb) = heartbeats(&frames, NODE)[0];
        // 0.05 s + the reboot request's and the heartbeat's wire time (123 µs each) + 0.2 s.
        assert!((0.2502..0.2506).contains(&t), "{profile}: back at {t}");
        assert_eq!((hb.axis_state, hb.axis_error), (AxisState::Idle, 0));
    }
}

fn iq_setpoints(frames: &[(f64, Decoded)]) -> Vec<f32> {
    frames
        .iter()
        .filter_map(|(_, d)| match d.body {
            Body::Message(Message::Iq { setpoint_a, .. }) => Some(setpoint_a),
            _ => None,
        })
        .collect()
}

#[test]
fn set_limits_clamps_the_current() {
    let mut rig = Rig::new(Profile::Fw06, NodeConfig::default());
    rig.closed_loop_torque_mode();
    rig.send(Message::SetLimits {
        vel_limit_turn_s: 50.0,
        current_limit_a: 2.0,
    });
    rig.send(Message::SetInputTorque { torque_nm: 1.0 }); // 10 A at K_t = 0.1
    let iq = iq_setpoints(&rig.run(0.1));
    assert!(iq.iter().all(|i| *i <= 2.0 + 1e-6), "{iq:?}");
    assert!((iq.last().unwrap() - 2.0).abs() < 1e-6);
    rig.send(Message::SetLimits {
        vel_limit_turn_s: 50.0,
        current_limit_a: 20.0,
    });
    rig.send(Message::SetInputTorque { torque_nm: -0.5 });
    let iq = iq_setpoints(&rig.run(0.01));
    assert!((iq.last().unwrap() + 5.0).abs() < 1e-4, "{iq:?}");
}

#[test]
fn torque_mode_velocity_limit_caps_the_speed() {
    let mut rig = Rig::new(Profile::Fw06, NodeConfig::default());
    rig.closed_loop_torque_mode();
    rig.send(Message::SetLimits {
        vel_limit_turn_s: 5.0,
        current_limit_a: 20.0,
    });
    rig.send(Message::SetInputTorque { torque_nm: 0.5 });
    let frames = rig.run(1.5);
    let vel = encoder_velocities(&frames);
    assert!(
        vel.iter().all(|v| *v < 5.5),
        "max {:?}",
        vel.iter().cloned().fold(f32::MIN, f32::max)
    );
    assert!((vel.last().unwrap() - 5.0).abs() < 0.5, "{:?}", vel.last());
    assert_eq!(
        last_heartbeat(&frames).axis_state,
        AxisState::ClosedLoopControl
    );
}

#[test]
fn overspeed_raises_velocity_limit_violation_without_the_torque_mode_limit() {
    let mut config = NodeConfig::default();
    config.controller.enable_torque_mode_vel_limit = false;
    let mut rig = Rig::new(Profile::Fw06, config);
    rig.closed_loop_torque_mode();
    rig.send(Message::SetLimits {
        vel_limit_turn_s: 5.0,
        current_limit_a: 20.0,
    });
    rig.send(Message::SetInputTorque { torque_nm: 0.5 });
    let hb = last_heartbeat(&rig.run(1.0));
    assert_eq!(
        (hb.axis_state, hb.errors_v06()),
        (AxisState::Idle, AxisErrorV06::VELOCITY_LIMIT_VIOLATION)
    );
}

#[test]
fn velocity_mode_converges() {
    for profile in Profile::ALL {
        let mut rig = Rig::new(profile, NodeConfig::default());
        rig.send(Message::SetControllerMode {
            control_mode: ControlMode::VelocityControl,
            input_mode: InputMode::Passthrough,
        });
        rig.send(Message::SetAxisState(AxisState::ClosedLoopControl));
        rig.send(Message::SetInputVel {
            vel_turn_s: 10.0,
            torque_ff_nm: 0.0,
        });
        let vel = encoder_velocities(&rig.run(1.5));
        let tail = &vel[vel.len() - 200..];
        let mean = tail.iter().sum::<f32>() / tail.len() as f32;
        assert!((mean - 10.0).abs() < 0.2, "{profile}: {mean}");
        rig.send(Message::SetInputVel {
            vel_turn_s: -4.0,
            torque_ff_nm: 0.0,
        });
        let vel = encoder_velocities(&rig.run(1.5));
        let tail = &vel[vel.len() - 200..];
        let mean = tail.iter().sum::<f32>() / tail.len() as f32;
        assert!((mean + 4.0).abs() < 0.2, "{profile}: {mean}");
    }
}

#[test]
fn position_mode_converges_and_gains_matter() {
    let mut rig = Rig::new(Profile::Fw06, NodeConfig::default());
    rig.send(Message::SetAxisState(AxisState::ClosedLoopControl)); // POSITION is the firmware default
    rig.send(Message::SetInputPos {
        pos_turn: 2.0,
        vel_ff_turn_s: 0.0,
        torque_ff_nm: 0.0,
    });
    let (pos_turn, vel_turn_s) = last_encoder(&rig.run(2.0));
    assert!(
        (pos_turn - 2.0).abs() < 0.01 && vel_turn_s.abs() < 0.2,
        "{pos_turn} {vel_turn_s}"
    );
    // Zero gains: the axis no longer follows a new position.
    rig.send(Message::SetPosGain {
        pos_gain_turn_s_per_turn: 0.0,
    });
    rig.send(Message::SetVelGains {
        vel_gain_nm_s_per_turn: 0.0,
        vel_integrator_gain_nm_per_turn: 0.0,
    });
    rig.send(Message::SetInputPos {
        pos_turn: -3.0,
        vel_ff_turn_s: 0.0,
        torque_ff_nm: 0.0,
    });
    let (pos_turn, _) = last_encoder(&rig.run(1.0));
    assert!(pos_turn > 1.5, "{pos_turn}");
}

#[test]
fn injected_drive_error_shows_in_both_profiles() {
    for profile in Profile::ALL {
        let mut rig = Rig::new(profile, NodeConfig::default());
        rig.bus.inject(FaultSpec::DriveError {
            kind: DriveErrorKind::MotorOverTemp,
            at_s: 0.05,
        });
        rig.send(Message::SetAxisState(AxisState::ClosedLoopControl));
        let hb = last_heartbeat(&rig.run(0.15));
        assert_eq!(hb.axis_state, AxisState::Idle);
        match profile {
            Profile::Fw06 => assert_eq!(hb.errors_v06(), AxisErrorV06::MOTOR_OVER_TEMP),
            Profile::Fw05 => {
                assert_eq!(hb.errors_v05(), AxisErrorV05::MOTOR_FAILED);
                assert!(hb.motor_error_flag);
            }
        }
    }
}

#[test]
fn two_nodes_share_one_bus() {
    let mut bus = VirtualBus::new(3);
    for id in [1, 2] {
        bus.add_node(
            canjoint_protocol::DriveProtocol::Odrive(Profile::Fw06),
            id,
            PlantConfig::default(),
            NodeConfig::default(),
        )
        .unwrap();
    }
    assert!(
        bus.add_node(
            canjoint_protocol::DriveProtocol::Odrive(Profile::Fw06),
            2,
            PlantConfig::default(),
            NodeConfig::default()
        )
        .is_err()
    );
    let mut rig = Rig {
        bus,
        profile: Profile::Fw06,
    };
    rig.send_to(
        2,
        Message::SetControllerMode {
            control_mode: ControlMode::TorqueControl,
            input_mode: InputMode::Passthrough,
        },
    );
    rig.send_to(2, Message::SetAxisState(AxisState::ClosedLoopControl));
    rig.send_to(2, Message::SetInputTorque { torque_nm: 0.4 });
    let frames = rig.run(0.35);
    assert_eq!(
        heartbeats(&frames, 1).last().unwrap().1.axis_state,
        AxisState::Idle
    );
    assert_eq!(
        heartbeats(&frames, 2).last().unwrap().1.axis_state,
        AxisState::ClosedLoopControl
    );
    assert_eq!(heartbeats(&frames, 1).len(), heartbeats(&frames, 2).len());
    assert!(rig.bus.truth(1).unwrap().qd_rad_s.abs() < 1e-9);
    assert!(rig.bus.truth(2).unwrap().qd_rad_s > 0.5);
}

#[test]
fn a_full_calibration_takes_its_time_in_two_phases_and_fails_on_request() {
    let config = NodeConfig::default();
    let (motor_s, encoder_s) = (config.motor_calibration_s, config.encoder_calibration_s);
    for profile in [Profile::Fw06, Profile::Fw05] {
        let mut rig = Rig::new(profile, config.clone());
        rig.send(Message::SetAxisState(AxisState::FullCalibrationSequence));
        let frames = rig.run(motor_s + encoder_s + 0.15);
        let states: Vec<(f64, AxisState)> = heartbeats(&frames, NODE)
            .into_iter()
            .map(|(t, hb)| (t, hb.axis_state))
            .collect();
        let first = |state| states.iter().find(|(_, s)| *s == state).map(|(t, _)| *t);
        let encoder = first(AxisState::EncoderOffsetCalibration).expect("the encoder phase");
        assert!(
            first(AxisState::MotorCalibration).unwrap() < motor_s,
            "{states:?}"
        );
        assert!((motor_s..motor_s + 0.11).contains(&encoder), "{states:?}");
        let end = last_heartbeat(&frames);
        assert_eq!(
            (end.axis_state, end.axis_error),
            (AxisState::Idle, 0),
            "{profile:?}"
        );
        if profile == Profile::Fw06 {
            assert_eq!(end.procedure_result, ProcedureResult::Success);
        }

        rig.bus.inject(FaultSpec::CalibrationFails);
        rig.send(Message::SetAxisState(AxisState::MotorCalibration));
        let during = rig.run(motor_s - 0.15);
        assert_eq!(
            last_heartbeat(&during).axis_state,
            AxisState::MotorCalibration
        );
        let end = last_heartbeat(&rig.run(0.3));
        assert_eq!(end.axis_state, AxisState::Idle);
        match profile {
            Profile::Fw06 => {
                assert_eq!(end.axis_error, AxisErrorV06::CALIBRATION_ERROR.bits());
                assert_eq!(
                    end.procedure_result,
                    ProcedureResult::PhaseResistanceOutOfRange
                );
            }
            Profile::Fw05 => {
                assert_eq!(end.axis_error, AxisErrorV05::MOTOR_FAILED.bits());
                rig.bus
                    .send(odrive::request(profile, NODE, CmdId::GetError).unwrap());
                let reply = rig.run(0.01).into_iter().find_map(|(_, d)| match d.body {
                    Body::Message(Message::MotorError(raw)) => Some(raw),
                    _ => None,
                });
                assert_eq!(reply, Some(0x1), "PHASE_RESISTANCE_OUT_OF_RANGE");
            }
        }
    }
}

#[test]
fn idle_requested_during_a_calibration_cancels_it() {
    let mut rig = Rig::new(Profile::Fw06, NodeConfig::default());
    rig.send(Message::SetAxisState(AxisState::FullCalibrationSequence));
    rig.run(0.5);
    rig.send(Message::SetAxisState(AxisState::Idle));
    let end = last_heartbeat(&rig.run(0.25));
    assert_eq!(
        (end.axis_state, end.procedure_result),
        (AxisState::Idle, ProcedureResult::Cancelled)
    );
}

#[test]
fn short_payloads_count_as_bad_frames() {
    let mut rig = Rig::new(Profile::Fw06, NodeConfig::default());
    let id = odrive::frame_id(NODE, CmdId::SetInputTorque).unwrap();
    rig.bus.send(Frame::data(id, &[0x00, 0x00]).unwrap());
    rig.bus.send(
        Frame::data(
            CanId::standard(u16::from(NODE) << 5 | 0x1E).unwrap(),
            &[1, 2, 3],
        )
        .unwrap(),
    );
    rig.run(0.01);
    assert_eq!(rig.bad_frames(), 2);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn garbage_frames_never_crash_the_node(
        frames in proptest::collection::vec((0u16..0x800, proptest::collection::vec(any::<u8>(), 0..=8), any::<bool>()), 1..40),
        v3 in any::<bool>(),
    ) {
        let profile = if v3 { Profile::Fw05 } else { Profile::Fw06 };
        let mut rig = Rig::new(profile, NodeConfig::default());
        for (id, data, remote) in frames {
            let id = CanId::standard(id).unwrap();
            let frame = if remote { Frame::remote(id, data.len() as u8).unwrap() } else { Frame::data(id, &data).unwrap() };
            rig.bus.send(frame);
            rig.bus.step(0.0005);
        }
        rig.run(0.01);
        let Some(Node::Odrive(node)) = rig.bus.node(NODE) else { panic!() };
        prop_assert!(node.bad_frames() <= 40);
    }
}

/// A rig on a plant without dry friction, so that the cascade alone holds the joint.
fn frictionless(profile: Profile, config: NodeConfig) -> Rig {
    let mut plant = PlantConfig::default();
    plant.friction.motor.coulomb_nm = 0.0;
    plant.friction.motor.stiction_nm = 0.0;
    plant.friction.link.coulomb_nm = 0.0;
    plant.friction.link.stiction_nm = 0.0;
    let mut bus = VirtualBus::new(42);
    bus.add_node(
        canjoint_protocol::DriveProtocol::Odrive(profile),
        NODE,
        plant,
        config,
    )
    .unwrap();
    Rig { bus, profile }
}

/// The torque target the axis reports now (fw 0.6 Get_Torques), motor-side N·m.
fn torque_target_nm(rig: &mut Rig) -> f64 {
    rig.bus
        .send(odrive::request(Profile::Fw06, NODE, CmdId::GetTorques).unwrap());
    rig.run(0.0005)
        .into_iter()
        .find_map(|(_, d)| match d.body {
            Body::Message(Message::Torques { target_nm, .. }) => Some(f64::from(target_nm)),
            _ => None,
        })
        .expect("Get_Torques is answered")
}

#[test]
fn position_gains_set_over_can_change_the_holding_stiffness_at_once() {
    let config = NodeConfig {
        controller: canjoint_sim::node_config::ControllerConfig {
            vel_integrator_gain_nm_per_turn: 0.0,
            ..Default::default()
        },
        ..no_cyclic()
    };
    let mut rig = frictionless(Profile::Fw06, config);
    rig.send(Message::SetAxisState(AxisState::ClosedLoopControl));
    rig.bus
        .plant_mut(NODE)
        .unwrap()
        .set_external_torque_nm(30.0);
    // Without an integrator the cascade holds with k = η·N·K_vel·K_pos·N/(2π) N·m/rad at the
    // link: vel_gain·pos_gain N·m per motor turn of error.
    let stiffness = |pos_gain: f64, vel_gain: f64| 0.9 * 50.0 * vel_gain * pos_gain * 50.0 / TAU;
    let mut held = Vec::new();
    for (pos_gain, vel_gain) in [
        (20.0f32, 1.0f32 / 6.0),
        (40.0, 1.0 / 6.0),
        (40.0, 1.0 / 3.0),
    ] {
        rig.send(Message::SetPosGain {
            pos_gain_turn_s_per_turn: pos_gain,
        });
        rig.send(Message::SetVelGains {
            vel_gain_nm_s_per_turn: vel_gain,
            vel_integrator_gain_nm_per_turn: 0.0,
        });
        rig.run(1.5);
        let deflection_rad = rig.bus.truth(NODE).unwrap().q_rad;
        let measured = 30.0 / deflection_rad;
        let expected = stiffness(f64::from(pos_gain), f64::from(vel_gain));
        assert!(
            (measured / expected - 1.0).abs() < 0.02,
            "pos_gain {pos_gain}, vel_gain {vel_gain}: {measured} N·m/rad, expected {expected}"
        );
        held.push(deflection_rad);
    }
    assert!(
        held[0] > 1.9 * held[1] && held[1] > 1.9 * held[2],
        "{held:?}"
    );
}

#[test]
fn set_input_pos_feeds_its_velocity_and_torque_forward_in_position_control() {
    let mut rig = Rig::new(Profile::Fw06, no_cyclic());
    // Only the feed-forwards: no position gain, no integrator, no velocity gain yet.
    rig.send(Message::SetPosGain {
        pos_gain_turn_s_per_turn: 0.0,
    });
    rig.send(Message::SetVelGains {
        vel_gain_nm_s_per_turn: 0.0,
        vel_integrator_gain_nm_per_turn: 0.0,
    });
    rig.send(Message::SetAxisState(AxisState::ClosedLoopControl));
    rig.run(0.01);
    // 0.0304 N·m travels as 30 mN·m (×0.001 in an i16), 1.0304 turn/s as 1.030 turn/s.
    rig.send(Message::SetInputPos {
        pos_turn: 5.0,
        vel_ff_turn_s: 1.0304,
        torque_ff_nm: 0.0304,
    });
    rig.run(0.01);
    let torque_only = torque_target_nm(&mut rig);
    assert!((torque_only - 0.030).abs() < 1e-6, "{torque_only}");
    rig.send(Message::SetVelGains {
        vel_gain_nm_s_per_turn: 0.04,
        vel_integrator_gain_nm_per_turn: 0.0,
    });
    // A hand holds the joint against what the feed-forwards will ask (η·N = 45 times the
    // motor's torque at the link), so that it stays at rest.
    let expected_nm = 0.030 + 0.04 * 1.030;
    rig.bus
        .plant_mut(NODE)
        .unwrap()
        .set_external_torque_nm(-45.0 * expected_nm);
    rig.run(0.01);
    // vel_gain·(vel_ff − 0) adds to the torque feed-forward, give or take the PLL's
    // quantisation noise, averaged out.
    let both = (0..20).map(|_| torque_target_nm(&mut rig)).sum::<f64>() / 20.0;
    assert!((both - expected_nm).abs() < 1e-3, "{both}");
    assert!(rig.bus.truth(NODE).unwrap().qd_rad_s.abs() < 1e-3);
}

#[test]
fn pos_filter_follows_a_step_along_the_filters_response_and_passthrough_does_not() {
    let bandwidth_per_s = 8.0;
    let config = NodeConfig {
        controller: canjoint_sim::node_config::ControllerConfig {
            input_filter_bandwidth_per_s: bandwidth_per_s,
            ..Default::default()
        },
        ..NodeConfig::default()
    };
    let mut errors = Vec::new();
    for input_mode in [InputMode::PosFilter, InputMode::Passthrough] {
        let mut rig = frictionless(Profile::Fw06, config.clone());
        rig.send(Message::SetControllerMode {
            control_mode: ControlMode::PositionControl,
            input_mode,
        });
        rig.send(Message::SetAxisState(AxisState::ClosedLoopControl));
        rig.run(0.01);
        rig.send(Message::SetInputPos {
            pos_turn: 1.0,
            vel_ff_turn_s: 0.0,
            torque_ff_nm: 0.0,
        });
        let start_s = rig.bus.now_s();
        let frames = rig.run(1.5);
        let (mut worst, mut peak) = (0.0f64, 0.0f64);
        for (t_s, d) in &frames {
            if let Body::Message(Message::EncoderEstimates { pos_turn, .. }) = d.body {
                let wt = bandwidth_per_s * (t_s - start_s);
                let filtered = 1.0 - (1.0 + wt) * (-wt).exp();
                worst = worst.max((f64::from(pos_turn) - filtered).abs());
                peak = peak.max(f64::from(pos_turn));
            }
        }
        errors.push((worst, peak));
    }
    let ((filtered_error, filtered_peak), (passthrough_error, passthrough_peak)) =
        (errors[0], errors[1]);
    assert!(
        filtered_error < 0.03 && filtered_peak < 1.01,
        "POS_FILTER: {filtered_error} turn from the filter's response, peak {filtered_peak}"
    );
    // The cascade alone reaches the step far sooner than the filter lets it.
    assert!(
        passthrough_error > 0.2 && passthrough_peak > 0.99,
        "PASSTHROUGH: {passthrough_error}, peak {passthrough_peak}"
    );
}

#[test]
fn an_input_mode_not_emulated_disarms_the_axis_with_the_firmwares_error() {
    for profile in Profile::ALL {
        let mut rig = Rig::new(profile, NodeConfig::default());
        rig.send(Message::SetControllerMode {
            control_mode: ControlMode::PositionControl,
            input_mode: InputMode::TrapTraj,
        });
        rig.send(Message::SetAxisState(AxisState::ClosedLoopControl));
        let hb = last_heartbeat(&rig.run(0.25));
        assert_eq!(hb.axis_state, AxisState::Idle, "{profile}");
        let expected = match profile {
            Profile::Fw06 => AxisErrorV06::BAD_CONFIG.bits(),
            Profile::Fw05 => AxisErrorV05::CONTROLLER_FAILED.bits(),
        };
        assert_eq!(hb.axis_error, expected, "{profile}");
        assert!(rig.bus.truth(NODE).unwrap().iq_a.abs() < 1e-6);
        // VEL_RAMP is emulated: after Clear_Errors the axis arms with it and stays armed.
        let mut rig = frictionless(profile, NodeConfig::default());
        rig.send(Message::SetControllerMode {
            control_mode: ControlMode::VelocityControl,
            input_mode: InputMode::VelRamp,
        });
        rig.send(Message::SetAxisState(AxisState::ClosedLoopControl));
        rig.send(Message::SetInputVel {
            vel_turn_s: 10.0,
            torque_ff_nm: 0.0,
        });
        let frames = rig.run(0.5);
        let hb = last_heartbeat(&frames);
        assert_eq!(
            (hb.axis_state, hb.axis_error),
            (AxisState::ClosedLoopControl, 0),
            "{profile}"
        );
        // The default ramp of 1 turn/s² has reached 0.5 turn/s, far from the input's 10.
        let (_, vel_turn_s) = last_encoder(&frames);
        assert!((vel_turn_s - 0.5).abs() < 0.03, "{profile}: {vel_turn_s}");
    }
}

/// `axis0.config.encoder_bandwidth` in the sim's endpoint table.
const ENCODER_BANDWIDTH: u16 = 243;

/// An SDO access (0 read, 1 write) and the value the axis answers with.
fn sdo(rig: &mut Rig, opcode: u8, endpoint_id: u16, value: f32) -> f32 {
    rig.send(Message::RxSdo {
        opcode,
        endpoint_id,
        value: value.to_bits(),
    });
    rig.run(0.001)
        .into_iter()
        .find_map(|(_, d)| match d.body {
            Body::Message(Message::TxSdo {
                endpoint_id: id,
                value,
            }) if id == endpoint_id => Some(f32::from_bits(value)),
            _ => None,
        })
        .expect("the SDO access is answered")
}

#[test]
fn the_encoder_bandwidth_written_over_sdo_retunes_the_velocity_estimate_live() {
    // How far the reported velocity is behind the true one, at most, while a torque step
    // accelerates the joint, rad/s at the motor.
    let lag = |rig: &mut Rig| {
        rig.send(Message::SetInputTorque { torque_nm: 0.1 });
        let mut worst = 0.0f64;
        for _ in 0..100 {
            let frames = rig.run(0.001);
            let truth = rig.bus.truth(NODE).unwrap();
            let (_, vel_turn_s) = last_encoder(&frames);
            worst = worst.max((TAU * f64::from(vel_turn_s) - 50.0 * truth.theta_dot_rad_s).abs());
        }
        rig.send(Message::SetInputTorque { torque_nm: 0.0 });
        rig.run(0.5);
        worst
    };
    let mut rig = frictionless(Profile::Fw06, NodeConfig::default());
    rig.closed_loop_torque_mode();
    rig.run(0.01);
    let boot = sdo(&mut rig, 0, ENCODER_BANDWIDTH, 0.0);
    assert!((f64::from(boot) - TAU * 160.0).abs() < 1e-3, "{boot}");
    let fast_lag = lag(&mut rig);
    assert_eq!(sdo(&mut rig, 1, ENCODER_BANDWIDTH, 40.0), 40.0);
    assert_eq!(sdo(&mut rig, 0, ENCODER_BANDWIDTH, 0.0), 40.0);
    let slow_lag = lag(&mut rig);
    // A 25 times slower estimate: the joint in closed loop all along, the lag ≈ 25 times longer.
    assert!(
        slow_lag > 10.0 * fast_lag,
        "lag {slow_lag} rad/s at 40 rad/s, {fast_lag} at 1005"
    );
    let hb = last_heartbeat(&rig.run(0.2));
    assert_eq!(
        (hb.axis_state, hb.axis_error),
        (AxisState::ClosedLoopControl, 0)
    );
    assert_eq!(rig.bad_frames(), 0);
    // A reboot returns to the configured bandwidth; saved, the written one survives it.
    rig.send(Message::Reboot(RebootAction::Reboot));
    rig.run(0.5);
    assert_eq!(sdo(&mut rig, 0, ENCODER_BANDWIDTH, 0.0), boot);
    assert_eq!(sdo(&mut rig, 1, ENCODER_BANDWIDTH, 300.0), 300.0);
    rig.send(Message::Reboot(RebootAction::SaveConfiguration));
    rig.run(0.5);
    assert_eq!(sdo(&mut rig, 0, ENCODER_BANDWIDTH, 0.0), 300.0);
}

#[test]
fn the_test_endpoint_file_names_the_emulated_axis_endpoints() {
    // The gateway's tests arm the watchdog, read K_t and retune the estimate on the sim with
    // this file: where the sim serves one of its paths, it serves it under the file's id.
    let file: serde_json::Value =
        serde_json::from_str(include_str!("../../tests/data/flat_endpoints.json")).unwrap();
    let endpoints = file["endpoints"].as_object().unwrap();
    let mut served = Vec::new();
    for (path, entry) in endpoints {
        let table = canjoint_sim::node::odrive::sdo::TABLE.iter();
        if let Some(def) = table.into_iter().find(|e| e.path == path) {
            assert_eq!(entry["id"], def.id, "{path}");
            assert_eq!(entry["type"], def.kind, "{path}");
            served.push(path.as_str());
        }
    }
    for path in [
        "axis0.config.watchdog_timeout",
        "axis0.config.motor.torque_constant",
        "axis0.config.encoder_bandwidth",
    ] {
        assert!(served.contains(&path), "{path}: {served:?}");
    }
}
