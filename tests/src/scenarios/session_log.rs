//! A gateway's candump log read as a drive session: start-up, streaming, safe stop. The
//! frames are reduced to protocol-independent [`Step`]s, then checked in order.

use canjoint_gateway::config::MitHostConfig;
use canjoint_protocol::mit::{self, MitFrame, MitRanges, ReplyId};
use canjoint_protocol::odrive::{AxisState, CmdId, ControlMode, InputMode, Message, Profile};

use crate::Protocol;
use crate::records::{Logged, odrive_messages};

/// What one frame of the log means to the session.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Step {
    /// ODrive Clear_Errors.
    ClearErrors,
    /// ODrive Set_Controller_Mode TORQUE_CONTROL / PASSTHROUGH.
    TorqueMode,
    /// ODrive Set_Limits.
    Limits,
    /// ODrive Set_Axis_State CLOSED_LOOP_CONTROL.
    RequestClosedLoop,
    /// ODrive heartbeat in CLOSED_LOOP_CONTROL without errors.
    ClosedLoopConfirmed,
    /// ODrive heartbeat carrying axis errors (the raw word), and whether the axis is IDLE.
    ErrorHeartbeat { errors: u32, idle: bool },
    /// ODrive heartbeat in IDLE without errors.
    IdleHeartbeat,
    /// MIT enter motor mode.
    EnterMotorMode,
    /// A torque command (ODrive Set_Input_Torque, MIT command); `zero` for the safe command.
    Torque { zero: bool },
    /// Drive feedback (ODrive encoder estimates, MIT state reply).
    Feedback,
    /// The end of control: ODrive Set_Axis_State IDLE, MIT exit motor mode.
    Release,
    /// Anything else.
    Other,
}

/// A [`Step`] at its log time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Event {
    pub t_s: f64,
    pub step: Step,
    /// Sent by the host (the gateway), not by the drive.
    pub host: bool,
}

/// The log of `node` as session events, in log order.
pub fn events(protocol: Protocol, node: u8, log: &[Logged]) -> Vec<Event> {
    match protocol.odrive_profile() {
        Some(profile) => odrive_events(profile, node, log),
        None => mit_events(protocol, node, log),
    }
}

fn odrive_events(profile: Profile, node: u8, log: &[Logged]) -> Vec<Event> {
    odrive_messages(log, profile, node)
        .into_iter()
        .map(|entry| {
            let raw = log[entry.index].frame.id().raw();
            let host =
                CmdId::from_u8((raw & 0x1F) as u8).is_some_and(|cmd| cmd.sent_by_host(profile));
            let step = match entry.message {
                Message::ClearErrors { .. } => Step::ClearErrors,
                Message::SetControllerMode {
                    control_mode: ControlMode::TorqueControl,
                    input_mode: InputMode::Passthrough,
                } => Step::TorqueMode,
                Message::SetLimits { .. } => Step::Limits,
                Message::SetAxisState(AxisState::ClosedLoopControl) => Step::RequestClosedLoop,
                Message::SetAxisState(AxisState::Idle) => Step::Release,
                Message::Heartbeat(hb) if hb.axis_error != 0 => Step::ErrorHeartbeat {
                    errors: hb.axis_error,
                    idle: hb.axis_state == AxisState::Idle,
                },
                Message::Heartbeat(hb) if hb.axis_state == AxisState::ClosedLoopControl => {
                    Step::ClosedLoopConfirmed
                }
                Message::Heartbeat(hb) if hb.axis_state == AxisState::Idle => Step::IdleHeartbeat,
                Message::SetInputTorque { torque_nm } => Step::Torque {
                    zero: torque_nm == 0.0,
                },
                Message::EncoderEstimates { .. } => Step::Feedback,
                _ => Step::Other,
            };
            Event {
                t_s: entry.t_s,
                step,
                host,
            }
        })
        .collect()
}

/// The ranges the gateway quantises MIT commands with (its `[mit]` defaults).
fn gateway_mit_ranges() -> MitRanges {
    let config = MitHostConfig::default();
    let preset = MitRanges::preset(&config.preset).expect("the default MIT preset exists");
    match config.torque_limit_nm {
        Some(t_nm) => preset
            .with_torque_max(t_nm as f32)
            .expect("the default MIT torque limit is valid"),
        None => preset,
    }
}

fn mit_events(protocol: Protocol, node: u8, log: &[Logged]) -> Vec<Event> {
    let ranges = gateway_mit_ranges();
    // The replies of the gateway's default: under the master id 0.
    let reply_id = MitHostConfig::default().reply_id;
    // One step of the 12-bit torque field: a zero torque quantises to within it.
    let torque_quantum_nm = 2.0 * ranges.t_max_nm / 4095.0;
    log.iter()
        .map(|logged| {
            let reply = match (protocol, reply_id) {
                (Protocol::Damiao, ReplyId::Master(master)) => {
                    mit::is_damiao_reply_from(&logged.frame, node, master)
                }
                _ => mit::is_reply_from(&logged.frame, node, reply_id),
            };
            // Only what is not a reply is the host's.
            let host = !reply && logged.frame.id().raw() == u32::from(node);
            let step = if reply {
                Step::Feedback
            } else if logged.frame.id().raw() != u32::from(node) {
                Step::Other
            } else {
                match mit::decode_host_frame(&logged.frame, &ranges) {
                    Ok(MitFrame::Enter) => Step::EnterMotorMode,
                    Ok(MitFrame::Exit) => Step::Release,
                    Ok(MitFrame::Command(c)) => Step::Torque {
                        zero: c.kp == 0.0
                            && c.kd == 0.0
                            && c.torque_ff_nm.abs() <= torque_quantum_nm,
                    },
                    Ok(MitFrame::Zero | MitFrame::ClearError) | Err(_) => Step::Other,
                }
            };
            Event {
                t_s: logged.t_s,
                step,
                host,
            }
        })
        .collect()
}

fn first(events: &[Event], wanted: Step) -> Option<usize> {
    events.iter().position(|e| e.step == wanted)
}

fn is_torque(step: Step) -> bool {
    matches!(step, Step::Torque { .. })
}

/// Checks the start-up: ODrive Clear_Errors, then TORQUE / PASSTHROUGH, then the
/// CLOSED_LOOP_CONTROL request confirmed by a heartbeat, with Set_Limits, all before the first
/// torque command; MIT: enter motor mode before the first command.
pub fn assert_startup(protocol: Protocol, events: &[Event]) {
    let first_torque = events
        .iter()
        .position(|e| is_torque(e.step))
        .expect("no torque command in the log");
    let at = |step: Step| first(events, step).unwrap_or_else(|| panic!("no {step:?} in the log"));
    if protocol.is_mit_mode() {
        assert!(
            at(Step::EnterMotorMode) < first_torque,
            "commands before entering motor mode"
        );
        return;
    }
    let clear = at(Step::ClearErrors);
    let mode = at(Step::TorqueMode);
    let request = at(Step::RequestClosedLoop);
    let limits = at(Step::Limits);
    let confirmed = events[request..]
        .iter()
        .position(|e| e.step == Step::ClosedLoopConfirmed)
        .map(|i| request + i)
        .expect("no CLOSED_LOOP_CONTROL heartbeat after the request");
    assert!(
        clear < mode && mode < request && confirmed < first_torque && limits < first_torque,
        "start-up order: Clear_Errors {clear}, TORQUE mode {mode}, closed-loop request {request}, \
         confirmed {confirmed}, Set_Limits {limits}, first torque {first_torque} (log positions)"
    );
}

/// Rates of the torque stream and of the feedback over the streaming part of the log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Streaming {
    /// Torque commands per second, from the first to the last one.
    pub torque_per_s: f64,
    /// Feedback frames per second over the same span.
    pub feedback_per_s: f64,
    /// Length of that span, s.
    pub span_s: f64,
}

/// Measures the torque and feedback streams between the first and the last torque command.
pub fn streaming(events: &[Event]) -> Streaming {
    let torques: Vec<f64> = events
        .iter()
        .filter(|e| is_torque(e.step))
        .map(|e| e.t_s)
        .collect();
    let (Some(&t0), Some(&t1)) = (torques.first(), torques.last()) else {
        panic!("no torque commands in the log");
    };
    let span_s = t1 - t0;
    assert!(span_s > 0.0, "one torque command only");
    let feedback = events
        .iter()
        .filter(|e| e.step == Step::Feedback && (t0..=t1).contains(&e.t_s))
        .count();
    Streaming {
        torque_per_s: (torques.len() - 1) as f64 / span_s,
        feedback_per_s: feedback as f64 / span_s,
        span_s,
    }
}

/// Where the safe stop sits in the log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafeStop {
    /// Index and time of the last non-zero torque command.
    pub last_torque: (usize, f64),
    /// Index and time of the first zero torque that follows it.
    pub zero: (usize, f64),
    /// Index and time of the first IDLE request / motor-mode exit after the zero torque.
    pub release: (usize, f64),
    /// Index and time of the drive's confirmation received after the release: ODrive a
    /// heartbeat in IDLE, MIT a reply.
    pub confirmed: Option<(usize, f64)>,
    /// The stop group was sent a second time (no confirmation halfway to the timeout).
    pub repeated: bool,
}

/// The safe stop as the gateway sends it: zero torque twice, then the IDLE request (MIT: the
/// motor-mode exit) twice.
const STOP_GROUP: [Step; 4] = [
    Step::Torque { zero: true },
    Step::Torque { zero: true },
    Step::Release,
    Step::Release,
];

/// Finds the safe stop at the end of the log and checks what the gateway sent, strictly: its
/// frames to the node after the last non-zero torque command are exactly zero torque ×2 then
/// IDLE ×2 (MIT: zero command ×2 then exit ×2), possibly that group once more (sent again
/// when the drive has not confirmed halfway to the stop timeout), then nothing but other
/// host frames (the watchdog's disarming). Does not require the drive's confirmation.
pub fn assert_stop_sent(events: &[Event]) -> SafeStop {
    let last = events
        .iter()
        .rposition(|e| e.step == Step::Torque { zero: false })
        .expect("no non-zero torque command in the log");
    let host: Vec<usize> = (last + 1..events.len())
        .filter(|&i| events[i].host)
        .collect();
    let steps: Vec<Step> = host.iter().map(|&i| events[i].step).collect();
    let shown =
        format!("host frames after the last torque command (log position {last}): {steps:?}");
    assert!(steps.len() >= 4 && steps[..4] == STOP_GROUP, "{shown}");
    let rest = &steps[4..];
    let repeated = rest.len() >= 4 && rest[..4] == STOP_GROUP;
    let tail = if repeated { &rest[4..] } else { rest };
    assert!(
        tail.iter().all(|&s| s == Step::Other),
        "after the stop group: {shown}"
    );
    let (zero, release) = (host[0], host[2]);
    let mit = events.iter().any(|e| e.step == Step::EnterMotorMode);
    let confirmed = (release + 1..events.len()).find(|&i| {
        !events[i].host
            && match events[i].step {
                Step::IdleHeartbeat | Step::ErrorHeartbeat { idle: true, .. } => true,
                Step::Feedback => mit,
                _ => false,
            }
    });
    let at = |i: usize| (i, events[i].t_s);
    SafeStop {
        last_torque: at(last),
        zero: at(zero),
        release: at(release),
        confirmed: confirmed.map(at),
        repeated,
    }
}

/// [`assert_stop_sent`], and the drive confirmed the stop after the first release: ODrive
/// with a heartbeat in IDLE (with or without errors), MIT with a reply.
pub fn assert_safe_stop(events: &[Event]) -> SafeStop {
    let stop = assert_stop_sent(events);
    assert!(
        stop.confirmed.is_some(),
        "no confirmation of the stop after the release at log position {}",
        stop.release.0
    );
    stop
}
