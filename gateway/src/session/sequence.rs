//! The transport-facing parts of a session: running its start-up plan and the safe stop.

use canjoint_protocol::Frame;

use super::{DriveSession, Fault};
use crate::bus::Bus;

/// While waiting for readiness, the step's frames are sent again this often, s.
const RESEND_S: f64 = 0.25;

/// What to wait for after sending a start-up step's frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Wait {
    /// Nothing: go on at once.
    Nothing,
    /// Until any frame from the node arrives (it is alive), at most `timeout_s`.
    Alive { timeout_s: f64 },
    /// Until the session reports ready (e.g. the heartbeat confirms CLOSED_LOOP_CONTROL).
    Ready { timeout_s: f64 },
    /// A fixed pause, e.g. for a drive that clears errors asynchronously.
    Pause { duration_s: f64 },
}

/// One start-up step: frames to send and what to wait for.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// Name used in errors and logs, e.g. `clear errors`.
    pub name: &'static str,
    /// Frames sent in order.
    pub frames: Vec<Frame>,
    /// What to wait for afterwards.
    pub wait: Wait,
}

/// Run the session's start-up plan on `bus`. Frames received meanwhile go through the session.
pub fn startup(bus: &mut dyn Bus, session: &mut dyn DriveSession) -> Result<(), Fault> {
    for step in session.startup_plan() {
        tracing::info!(node = session.node_id(), step = step.name, "start-up");
        for frame in &step.frames {
            bus.send(frame)?;
        }
        let (wait_s, want) = match step.wait {
            Wait::Nothing => continue,
            Wait::Alive { timeout_s } => (timeout_s, Some(false)),
            Wait::Ready { timeout_s } => (timeout_s, Some(true)),
            Wait::Pause { duration_s } => (duration_s, None),
        };
        let deadline_s = bus.now_s() + wait_s;
        let mut resend_s = bus.now_s() + RESEND_S;
        let mut heard = false;
        loop {
            if want == Some(true) && session.is_ready() || want == Some(false) && heard {
                break;
            }
            if want == Some(true) && bus.now_s() >= resend_s {
                // A lost frame must not fail the start-up: the step's commands are idempotent.
                for frame in &step.frames {
                    bus.send(frame)?;
                }
                resend_s += RESEND_S;
            }
            let wake_s = if want == Some(true) {
                deadline_s.min(resend_s)
            } else {
                deadline_s
            };
            match bus.recv_until(wake_s)? {
                Some(frame) => {
                    heard |= session.accepts(&frame.frame);
                    match session.on_frame(&frame) {
                        Ok(_) => {}
                        // Errors reported before the clear-errors step took effect are expected.
                        Err(Fault::DriveError { .. }) if !session.is_ready() => {}
                        Err(fault) => return Err(fault),
                    }
                }
                None if bus.now_s() < deadline_s - 1e-9 => {}
                None if want.is_none() => break,
                None => {
                    return Err(Fault::StartupFailed {
                        node_id: session.node_id(),
                        step: step.name,
                        reason: if want == Some(true) {
                            session.not_ready_reason()
                        } else {
                            format!("no frame from the node within {:.0} ms", wait_s * 1e3)
                        },
                    });
                }
            }
        }
    }
    Ok(())
}

/// Zero torque, then the idle request, each sent twice (a lost frame must not leave the joint
/// under torque). Bus errors are returned after every frame was tried.
pub fn safe_stop(bus: &mut dyn Bus, session: &dyn DriveSession) -> Result<(), Fault> {
    let mut first_error = None;
    for frame in session.stop_frames() {
        for _ in 0..2 {
            if let Err(e) = bus.send(&frame) {
                first_error.get_or_insert(e);
            }
        }
    }
    match first_error {
        Some(e) => Err(Fault::Bus(e)),
        None => Ok(()),
    }
}
