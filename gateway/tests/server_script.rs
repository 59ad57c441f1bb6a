//! The joint server on a scripted bus, without a simulator: bring-up, the loop's pacing and
//! the safe stop, against frame sequences with timestamps (fw 0.6 ODrive, node 3).

mod support;

use std::ops::RangeInclusive;
use std::sync::Arc;

use canjoint_gateway::Interrupt;
use canjoint_gateway::config::GatewayConfig;
use canjoint_gateway::server::{Command, JointServer, Outcome, Snapshot, Subscription, Then};
use canjoint_gateway::session::Fault;
use canjoint_gateway::trajectory::Trajectory;
use canjoint_protocol::odrive::{AxisState, Message, Profile};
use canjoint_protocol::{DriveProtocol, Frame};
use support::{Arrival, ScriptBus, heartbeat, messages, stream, stream_moving};

const NODE: u8 = 3;
const ODRIVE: DriveProtocol = DriveProtocol::Odrive(Profile::Fw06);

/// Runs a server on `bus` with `config`, the commands queued for its first cycle.
fn serve(
    bus: &ScriptBus,
    config: &GatewayConfig,
    commands: Vec<Command>,
) -> (Outcome, Vec<Arc<Snapshot>>) {
    let sessions = canjoint_gateway::rig::sessions(config, ODRIVE, &[NODE], bus, false).unwrap();
    let mut builder =
        JointServer::builder(canjoint_gateway::rig::server_config(config, &[NODE], false));
    for command in commands {
        builder = builder.queue(command);
    }
    let states = builder.subscribe(Subscription::record());
    let server = builder
        .start(Box::new(bus.clone()), None, sessions, Interrupt::new())
        .unwrap();
    let outcome = server.join();
    (outcome, states.try_iter().collect())
}

/// Runs a server with the default configuration that holds for `duration_s`, then shuts down.
fn hold(bus: &ScriptBus, duration_s: f64) -> (Outcome, Vec<Arc<Snapshot>>) {
    serve(
        bus,
        &GatewayConfig::default(),
        vec![hold_then_shutdown(duration_s)],
    )
}

/// Hold for `duration_s`, then shut down.
fn hold_then_shutdown(duration_s: f64) -> Command {
    Command::Run {
        joint: None,
        trajectory: Trajectory::Hold,
        duration_s,
        then: Then::Shutdown,
    }
}

/// A drive that takes every request, streaming encoder and Iq every `period_s` with the
/// receive delay `delay(k)` of sample `k` (`None`: lost).
fn drive(period_s: f64, delay: impl FnMut(usize) -> Option<f64>) -> ScriptBus {
    drive_accepting(|_, _| true, period_s, delay)
}

/// `drive`, taking the requests `accepts` says it takes (as `ScriptBus::odrive_heartbeats`).
fn drive_accepting(
    accepts: impl FnMut(usize, AxisState) -> bool + Send + 'static,
    period_s: f64,
    delay: impl FnMut(usize) -> Option<f64>,
) -> ScriptBus {
    let bus = ScriptBus::new();
    bus.odrive_heartbeats(NODE, accepts);
    bus.arrive_all(stream(NODE, 0.0005, 3.0, period_s, delay));
    bus
}

/// The snapshots of the loop's cycles (those with a fresh sample), in order.
fn cycle_states(states: &[Arc<Snapshot>]) -> impl DoubleEndedIterator<Item = &Arc<Snapshot>> {
    states.iter().filter(|s| s.joints.iter().any(|j| j.fresh))
}

fn cycles(states: &[Arc<Snapshot>]) -> usize {
    cycle_states(states).count()
}

fn assert_cycles(states: &[Arc<Snapshot>], expected: RangeInclusive<usize>, what: &str) {
    let n = cycles(states);
    assert!(expected.contains(&n), "{what}: {n} cycles");
}

/// The times at which `message` was sent.
fn sent_times(bus: &ScriptBus, message: Message) -> Vec<f64> {
    messages(&bus.sent())
        .into_iter()
        .filter(|(_, m)| *m == message)
        .map(|(t, _)| t)
        .collect()
}

/// The safe stop: zero torque and IDLE, each sent twice.
const STOP: [Message; 4] = [
    Message::SetInputTorque { torque_nm: 0.0 },
    Message::SetInputTorque { torque_nm: 0.0 },
    Message::SetAxisState(AxisState::Idle),
    Message::SetAxisState(AxisState::Idle),
];

fn stop_tail(bus: &ScriptBus) -> Vec<Message> {
    let sent = messages(&bus.sent());
    let first_zero = sent
        .iter()
        .rposition(|(_, m)| {
            !matches!(m, Message::SetInputTorque { torque_nm } if *torque_nm == 0.0)
                && !matches!(m, Message::SetAxisState(AxisState::Idle))
        })
        .map_or(0, |i| i + 1);
    sent[first_zero..].iter().map(|(_, m)| *m).collect()
}

#[test]
fn the_closed_loop_request_is_re_sent_until_a_later_heartbeat_confirms_it() {
    // The first request is lost; the re-sent one is taken.
    let bus = drive_accepting(
        |n, state| state != AxisState::ClosedLoopControl || n >= 1,
        1e-3,
        |_| Some(20e-6),
    );
    let (outcome, states) = hold(&bus, 0.2);
    assert!(outcome.fault.is_none(), "{:?}", outcome.fault);
    let requests = sent_times(&bus, Message::SetAxisState(AxisState::ClosedLoopControl));
    assert_eq!(
        requests.len(),
        2,
        "one lost request, one re-sent: {requests:?}"
    );
    assert!(
        (requests[1] - requests[0] - 0.25).abs() < 0.01,
        "{requests:?}"
    );
    let first_cycle = cycle_states(&states).next().unwrap();
    assert!(
        first_cycle.t_s > requests[1],
        "no cycle before the confirmation"
    );
    assert_cycles(&states, 190..=201, "0.2 s held");
}

#[test]
fn a_heartbeat_that_never_confirms_fails_the_start_up_naming_the_step() {
    let bus = ScriptBus::new();
    bus.odrive_heartbeats(NODE, |_, state| state != AxisState::ClosedLoopControl);
    let (outcome, _) = hold(&bus, 0.2);
    let fault = outcome.fault.expect("the start-up must fail");
    let text = fault.to_string();
    assert!(
        matches!(
            fault,
            Fault::StartupFailed {
                node_id: NODE,
                step: "request CLOSED_LOOP_CONTROL",
                ..
            }
        ) && text.contains("IDLE instead of CLOSED_LOOP_CONTROL"),
        "{text}"
    );
    let requests = sent_times(&bus, Message::SetAxisState(AxisState::ClosedLoopControl)).len();
    assert_eq!(
        requests, 4,
        "sent, then re-sent every 250 ms for the 1 s the step waits"
    );
    assert_eq!(
        stop_tail(&bus),
        STOP,
        "the safe stop after a failed start-up"
    );
}

#[test]
fn an_error_bit_mid_run_stops_in_that_cycle_with_the_exact_stop_frames() {
    let bus = drive(1e-3, |_| Some(20e-6));
    // CURRENT_LIMIT_VIOLATION (0x1000) in a closed-loop heartbeat at 0.6 s.
    bus.at(0.6, heartbeat(NODE, AxisState::ClosedLoopControl, 0x1000));
    let (outcome, _) = hold(&bus, 2.0);
    let fault = outcome.fault.expect("the error stops the run");
    assert!(
        matches!(&fault, Fault::DriveError { node_id: NODE, errors, .. } if errors.contains("CURRENT_LIMIT_VIOLATION")),
        "{fault}"
    );
    let sent = messages(&bus.sent());
    let after: Vec<Message> = sent
        .iter()
        .filter(|(t, _)| *t >= 0.6)
        .map(|(_, m)| *m)
        .collect();
    assert_eq!(
        after, STOP,
        "nothing but the stop after the error heartbeat"
    );
}

#[test]
fn a_late_sample_is_used_late_and_not_lost() {
    // Sample 400 reaches the loop 0.8 ms late (its bus stamp is on time).
    let bus = drive(1e-3, |k| Some(if k == 400 { 0.8e-3 } else { 20e-6 }));
    let (on_time, states) = hold(&bus, 0.5);
    assert!(on_time.fault.is_none(), "{:?}", on_time.fault);
    assert_eq!(on_time.timing.lost_cycles, 0);
    assert_eq!(on_time.timing.late_cycles, 1, "{:?}", on_time.timing);
    assert_cycles(&states, 499..=501, "0.5 s held");
}

#[test]
fn a_faster_stream_keeps_the_loop_rate_and_a_repeated_frame_is_no_new_sample() {
    // The drive streams at 2 kHz: every other sample is early for the 1 kHz loop.
    let fast = drive(0.5e-3, |_| Some(20e-6));
    let (outcome, states) = hold(&fast, 0.5);
    assert!(outcome.fault.is_none(), "{:?}", outcome.fault);
    assert_cycles(&states, 499..=501, "2 kHz feedback");
    // Every frame twice: as many cycles as once.
    let bus = drive(1e-3, |_| Some(20e-6));
    bus.arrive_all(
        stream(NODE, 0.0005, 3.0, 1e-3, |_| Some(20e-6))
            .into_iter()
            .map(|arrival| Arrival {
                rx_s: arrival.rx_s + 10e-6,
                ..arrival
            }),
    );
    let (outcome, states) = hold(&bus, 0.5);
    assert!(outcome.fault.is_none(), "{:?}", outcome.fault);
    assert_cycles(&states, 499..=501, "doubled frames");
}

#[test]
fn feedback_for_another_node_leaves_ours_silent() {
    // Ours streams until 0.5 s; node 4's feedback goes on.
    let bus = ScriptBus::new();
    bus.odrive_heartbeats(NODE, |_, _| true);
    bus.arrive_all(stream(NODE, 0.0005, 0.5, 1e-3, |_| Some(20e-6)));
    bus.arrive_all(stream(4, 0.5005, 3.0, 1e-3, |_| Some(20e-6)));
    let (outcome, states) = hold(&bus, 2.0);
    let fault = outcome.fault.expect("our node is silent");
    assert!(
        matches!(
            fault,
            Fault::NodeSilent {
                node_id: NODE,
                what: "feedback",
                ..
            }
        ),
        "{fault}"
    );
    let last = cycle_states(&states).next_back().unwrap();
    assert!(
        last.t_s < 0.501,
        "no cycle on node 4's feedback: last at {}",
        last.t_s
    );
}

#[test]
fn an_unconfirmed_stop_is_a_fault() {
    // Closed loop is taken; IDLE never shows in a heartbeat.
    let bus = drive_accepting(|_, state| state != AxisState::Idle, 1e-3, |_| Some(20e-6));
    let (outcome, _) = hold(&bus, 0.4);
    let fault = outcome.fault.expect("an unconfirmed stop must not pass");
    assert!(
        matches!(fault, Fault::StopUnconfirmed { node_id: NODE, .. }),
        "{fault}"
    );
    let idle_requests = sent_times(&bus, Message::SetAxisState(AxisState::Idle)).len();
    assert_eq!(
        idle_requests, 4,
        "twice, then twice again halfway through the wait"
    );
}

#[test]
fn sustained_lateness_stops_on_an_overrun() {
    // From 0.5 s on every sample reaches the loop 0.8 ms late although the bus stamps are on
    // time: the host does not keep up.
    let bus = drive(1e-3, |k| Some(if k >= 500 { 0.8e-3 } else { 20e-6 }));
    let config = GatewayConfig::from_toml_str(
        "[control]\noverrun_window_cycles = 100\n[limits]\nmax_feedback_age_s = 0.01\n",
        "test",
    )
    .unwrap();
    let (outcome, states) = serve(&bus, &config, vec![hold_then_shutdown(2.0)]);
    let fault = outcome.fault.expect("an overrun");
    assert!(
        matches!(
            fault,
            Fault::LoopOverrun {
                bad: 51,
                window: 100,
                limit: 50
            }
        ),
        "{fault}"
    );
    let last = cycle_states(&states).next_back().unwrap();
    assert!((0.54..0.56).contains(&last.t_s), "stopped at {}", last.t_s);
}

/// The torque commands of a run, without its closing stop.
fn torque_commands(bus: &ScriptBus) -> Vec<f64> {
    let sent = messages(&bus.sent());
    let stop = sent.len() - stop_tail(bus).len();
    sent[..stop]
        .iter()
        .filter_map(|(_, m)| match m {
            Message::SetInputTorque { torque_nm } => Some(f64::from(*torque_nm)),
            _ => None,
        })
        .collect()
}

#[test]
fn no_single_bit_flip_in_the_feedback_commands_a_wrong_torque() {
    // A joint moving at 1 motor turn/s, tracked by a velocity setpoint. Every bit of the
    // encoder frame and of the Iq frame of one sample is flipped in turn. A flip that changes
    // the sample more than the joint can move stops the run before a command is computed from
    // it; no flip changes a command by more than 0.1 N·m (without the physical bound on the
    // velocity change, flips of the velocity's sign and exponent reach 0.37 N·m).
    const SAMPLE: usize = 300; // 0.3 s, in the motion: the bring-up ends at about 0.16 s
    const VEL_TURN_S: f32 = 1.0;
    let config = GatewayConfig::default();
    let vel_rad_s = config
        .drive
        .units
        .motor_turns_per_s_to_link_rad_s(f64::from(VEL_TURN_S));
    let script = |flip: Option<(usize, usize)>| {
        let mut arrivals: Vec<Arrival> =
            stream_moving(NODE, 0.0005, 3.0, 1e-3, VEL_TURN_S, |_| Some(20e-6)).into();
        if let Some((frame_index, bit)) = flip {
            let a = &mut arrivals[2 * SAMPLE + frame_index];
            let mut data = a.frame.payload().to_vec();
            data[bit / 8] ^= 1 << (bit % 8);
            a.frame = Frame::data(a.frame.id(), &data).unwrap();
        }
        let bus = ScriptBus::new();
        bus.odrive_heartbeats(NODE, |_, _| true);
        bus.arrive_all(arrivals);
        let commands = vec![Command::Run {
            joint: None,
            trajectory: Trajectory::VelocityStep {
                vel_rad_s,
                ramp_s: 0.0,
                start_s: 0.0,
            },
            duration_s: 0.4,
            then: Then::Shutdown,
        }];
        let (outcome, _) = serve(&bus, &config, commands);
        (outcome, torque_commands(&bus))
    };
    let (clean, clean_torques) = script(None);
    assert!(clean.fault.is_none(), "{:?}", clean.fault);
    let (mut seen, mut changed) = (0, 0);
    for frame_index in 0..2 {
        for bit in 0..64 {
            let (outcome, torques) = script(Some((frame_index, bit)));
            seen += usize::from(outcome.fault.is_some());
            let off: Vec<f64> = torques
                .iter()
                .zip(&clean_torques)
                .map(|(a, b)| (a - b).abs())
                .collect();
            changed += usize::from(off.iter().any(|d| *d > 1e-6));
            let worst = off.iter().copied().fold(0.0, f64::max);
            assert!(
                worst <= 0.1,
                "frame {frame_index} bit {bit}: a command {worst:.2} N·m off ({:?})",
                outcome.fault
            );
        }
    }
    assert!(seen > 20, "only {seen} flips seen");
    assert!(changed > 10, "only {changed} flips reached a command");
}
