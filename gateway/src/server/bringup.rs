//! Bringing the drives up, and the safe stop, over the bus.
//!
//! Every session's start-up plan runs at once: frames received meanwhile go to every session
//! (a drive's heartbeat is heard while another drive's step waits), steps that wait for
//! readiness or for a checked answer are re-sent, and every wait is bounded and honours the
//! stop flag.
//!
//! The safe stop sends zero torque, then the idle request (each twice), and waits for every
//! drive to confirm it (ODrive: a heartbeat in IDLE received after the request; MIT: the
//! reply to the motor-mode exit), re-sending once halfway; then it disarms the drives'
//! watchdogs. A stop that is not confirmed is a fault. When the server ends, it closes the bus
//! so that everything sent reaches it ([`Bus::close`]).

use canjoint_protocol::Frame;

use crate::Interrupt;
use crate::bus::Bus;
use crate::session::{DriveSession, Fault, Step, Wait};

/// While waiting for readiness or a checked answer, the step's frames are sent again this
/// often, s.
const RESEND_S: f64 = 0.25;

/// How long closing the bus may take, s.
pub(crate) const CLOSE_TIMEOUT_S: f64 = 1.0;

/// Sends `frame` for `session` and tells the session.
pub(crate) fn send(
    bus: &mut dyn Bus,
    session: &mut dyn DriveSession,
    frame: &Frame,
) -> Result<(), Fault> {
    bus.send(frame)?;
    session.sent(frame, bus.now_s());
    Ok(())
}

/// Where one session is in its plan.
struct Progress {
    plan: Vec<Step>,
    step: usize,
    /// The current step's frames are out: until when to wait, and when to re-send.
    waiting: Option<(f64, f64)>,
    heard: bool,
}

/// Runs every session's start-up plan at once.
pub(crate) fn bring_up(
    bus: &mut dyn Bus,
    sessions: &mut [Box<dyn DriveSession>],
    interrupt: &Interrupt,
) -> Result<(), Fault> {
    let mut progress: Vec<Progress> = sessions
        .iter()
        .map(|s| Progress {
            plan: s.startup_plan(),
            step: 0,
            waiting: None,
            heard: false,
        })
        .collect();
    loop {
        if let Some(signal) = interrupt.raised() {
            return Err(Fault::Interrupted { signal });
        }
        let now_s = bus.now_s();
        let mut wake_s = f64::INFINITY;
        for (session, p) in sessions.iter_mut().zip(progress.iter_mut()) {
            while let Some(step) = p.plan.get(p.step) {
                let Some((until_s, resend_s)) = p.waiting else {
                    tracing::info!(node = session.node_id(), step = step.name, "start-up");
                    for frame in &step.frames {
                        send(bus, session.as_mut(), frame)?;
                    }
                    let wait_s = match step.wait {
                        Wait::Nothing => 0.0,
                        Wait::Alive { timeout_s }
                        | Wait::Ready { timeout_s }
                        | Wait::Checked { timeout_s }
                        | Wait::Pause {
                            duration_s: timeout_s,
                        } => timeout_s,
                    };
                    p.waiting = Some((now_s + wait_s, now_s + RESEND_S));
                    p.heard = false;
                    continue;
                };
                let done = match step.wait {
                    Wait::Nothing => true,
                    Wait::Alive { .. } => p.heard,
                    Wait::Ready { .. } => session.is_ready(),
                    Wait::Checked { .. } => session.startup_checked(),
                    Wait::Pause { .. } => now_s >= until_s - 1e-9,
                };
                if done {
                    p.step += 1;
                    p.waiting = None;
                    continue;
                }
                if now_s >= until_s - 1e-9 {
                    return Err(Fault::StartupFailed {
                        node_id: session.node_id(),
                        step: step.name,
                        reason: match step.wait {
                            Wait::Ready { .. } => session.not_ready_reason(),
                            Wait::Checked { .. } => format!(
                                "no answer from the node within {:.0} ms",
                                step_wait_ms(step)
                            ),
                            _ => format!(
                                "no frame from the node within {:.0} ms",
                                step_wait_ms(step)
                            ),
                        },
                    });
                }
                let resends = matches!(step.wait, Wait::Ready { .. } | Wait::Checked { .. });
                if resends && now_s >= resend_s {
                    // A lost frame must not fail the start-up: the step's commands are idempotent.
                    for frame in &step.frames {
                        send(bus, session.as_mut(), frame)?;
                    }
                    p.waiting = Some((until_s, resend_s + RESEND_S));
                }
                let (until_s, resend_s) = p.waiting.expect("waiting");
                wake_s = wake_s.min(until_s);
                if resends {
                    wake_s = wake_s.min(resend_s);
                }
                break;
            }
        }
        if progress.iter().all(|p| p.step >= p.plan.len()) {
            return Ok(());
        }
        let wake_s = wake_s.min(now_s + Interrupt::SLICE_S);
        if let Some(frame) = bus.recv_until(wake_s)? {
            for (session, p) in sessions.iter_mut().zip(progress.iter_mut()) {
                p.heard |= session.accepts(&frame);
                match session.on_frame(&frame) {
                    Ok(_) => {}
                    // Errors reported before the clear-errors step took effect are expected.
                    Err(Fault::DriveError { .. }) if !session.is_ready() => {}
                    Err(fault) => return Err(fault),
                }
            }
        }
    }
}

fn step_wait_ms(step: &Step) -> f64 {
    match step.wait {
        Wait::Alive { timeout_s } | Wait::Ready { timeout_s } | Wait::Checked { timeout_s } => {
            timeout_s * 1e3
        }
        Wait::Pause { duration_s } => duration_s * 1e3,
        Wait::Nothing => 0.0,
    }
}

/// Arms (or disarms) every drive's watchdog where it can be armed, and says where not.
pub(crate) fn watchdogs(
    bus: &mut dyn Bus,
    sessions: &mut [Box<dyn DriveSession>],
    arm: bool,
) -> Result<(), Fault> {
    for session in sessions.iter_mut() {
        if let Ok(frames) = session.watchdog_frames(arm) {
            for frame in &frames {
                send(bus, session.as_mut(), frame)?;
            }
        }
    }
    Ok(())
}

/// How a safe stop went.
#[derive(Debug)]
pub(crate) struct StopOutcome {
    /// The first problem with the stop itself (a send failed, a drive did not confirm).
    pub result: Result<(), Fault>,
    /// The first error a drive reported while stopping: often the cause of a fault that was
    /// seen first as its symptom (a drive that disarmed shows zero current before its next
    /// heartbeat names the error).
    pub reported: Option<Fault>,
}

/// The safe stop of every session: zero torque and idle, each sent twice, confirmed by the
/// drives within `timeout_s`; then what the bring-up changed goes back to the drives that
/// confirmed ([`DriveSession::after_stop_frames`]) and the watchdogs are disarmed. Frames received meanwhile go
/// through the sessions; of their faults only the drives' own error reports are kept.
pub(crate) fn safe_stop(
    bus: &mut dyn Bus,
    sessions: &mut [Box<dyn DriveSession>],
    timeout_s: f64,
) -> StopOutcome {
    let mut first_error: Option<Fault> = None;
    let mut reported: Option<Fault> = None;
    let mut send_stop = |bus: &mut dyn Bus, sessions: &mut [Box<dyn DriveSession>]| {
        for session in sessions.iter_mut() {
            for frame in session.stop_frames() {
                for _ in 0..2 {
                    if let Err(e) = send(bus, session.as_mut(), &frame) {
                        first_error.get_or_insert(e);
                    }
                }
            }
        }
    };
    send_stop(bus, sessions);
    let start_s = bus.now_s();
    let deadline_s = start_s + timeout_s;
    let mut resent = false;
    while !sessions.iter().all(|s| s.stop_confirmed()) {
        let now_s = bus.now_s();
        if now_s >= deadline_s {
            break;
        }
        if !resent && now_s >= start_s + 0.5 * timeout_s {
            send_stop(bus, sessions);
            resent = true;
        }
        let wake_s = if resent {
            deadline_s
        } else {
            deadline_s.min(start_s + 0.5 * timeout_s)
        };
        match bus.recv_until(wake_s) {
            Ok(Some(frame)) => {
                for session in sessions.iter_mut() {
                    if let Err(e @ Fault::DriveError { .. }) = session.on_frame(&frame) {
                        reported.get_or_insert(e);
                    }
                }
            }
            Ok(None) => {}
            Err(e) => {
                first_error.get_or_insert(Fault::Bus(e));
                break;
            }
        }
    }
    // Only an idle drive gets back what the bring-up changed: restored gains on an axis still
    // in closed loop would hold it.
    for session in sessions.iter_mut().filter(|s| s.stop_confirmed()) {
        for frame in session.after_stop_frames() {
            if let Err(e) = send(bus, session.as_mut(), &frame) {
                first_error.get_or_insert(e);
            }
        }
    }
    let unconfirmed = sessions.iter().find(|s| !s.stop_confirmed());
    if let (Some(session), None) = (unconfirmed, &first_error) {
        first_error = Some(Fault::StopUnconfirmed {
            node_id: session.node_id(),
            reason: format!(
                "no confirmation from the drive within {:.0} ms of the request (ODrive: a heartbeat in IDLE; MIT: the reply to the motor-mode exit)",
                timeout_s * 1e3
            ),
        });
    }
    if let Err(e) = watchdogs(bus, sessions, false) {
        first_error.get_or_insert(e);
    }
    StopOutcome {
        result: first_error.map_or(Ok(()), Err),
        reported,
    }
}
