//! The control loop: one dedicated thread, deadline-driven, the same code on every bus.
//!
//! [`run_session`] brings the drive up, runs cycles until the experiment says it is done or a
//! fault happens, and always ends with the safe stop (zero torque, then IDLE / motor-mode exit).
//! Each cycle waits for the drive's feedback (streamed, or polled at the cycle's deadline),
//! hands it to the experiment's cycle function, and sends the torque it returns at once.

pub mod rt;
pub mod timing;

use std::sync::atomic::{AtomicBool, Ordering};

use canjoint_protocol::Frame;

use crate::bus::{Bus, ClockKind};
use crate::session::{DriveCommand, DriveSession, Fault, JointFeedback, safe_stop, startup};
pub use timing::{Percentiles, TimingRecorder, TimingReport};

/// Fraction of a feedback's early/late error that moves the expected arrival of the next one.
/// Small, so that one late delivery hardly moves the schedule; non-zero, so that the schedule
/// follows the drive's clock drift (50 ppm is 50 ns a cycle: a steady error of under 1 µs).
const PHASE_GAIN: f64 = 1.0 / 16.0;

/// How the loop runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopConfig {
    /// Control rate in Hz (1 kHz by default).
    pub rate_hz: f64,
    /// Consecutive cycles without feedback before the node counts as silent.
    pub max_missed_cycles: u32,
    /// Bus bitrate for the load figure.
    pub bitrate_bit_s: f64,
}

impl Default for LoopConfig {
    fn default() -> Self {
        LoopConfig {
            rate_hz: 1000.0,
            max_missed_cycles: 20,
            bitrate_bit_s: 1e6,
        }
    }
}

/// What a cycle function asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CycleCommand {
    /// Send this command and go on.
    Drive(DriveCommand),
    /// The experiment is complete: stop safely.
    Done,
}

/// How a run ended.
#[derive(Debug)]
pub struct LoopOutcome {
    /// Timing statistics of the cycles that ran.
    pub timing: TimingReport,
    /// `None` when the experiment completed, otherwise the fault that stopped it.
    pub fault: Option<Fault>,
    /// Bus time from the first cycle to the stop, in s.
    pub elapsed_s: f64,
}

/// Bring the drive up, run cycles, stop safely. `cycle` gets each fresh feedback and the bus
/// (read-only, e.g. for the simulated plant's ground truth).
pub fn run_session(
    bus: &mut dyn Bus,
    session: &mut dyn DriveSession,
    config: &LoopConfig,
    interrupted: &AtomicBool,
    cycle: &mut dyn FnMut(&JointFeedback, &dyn Bus) -> Result<CycleCommand, Fault>,
) -> LoopOutcome {
    let period_s = 1.0 / config.rate_hz;
    let mut timing = TimingRecorder::new(config.rate_hz, 1 << 14);
    let start_s = bus.now_s();
    let fault = startup(bus, session).err().or_else(|| {
        run_cycles(
            bus,
            session,
            config,
            period_s,
            interrupted,
            &mut timing,
            cycle,
        )
        .err()
    });
    if let Some(f) = &fault {
        tracing::error!("stopping: {f}");
    }
    let stop_error = safe_stop(bus, session).err();
    if let Some(e) = &stop_error {
        tracing::error!("safe stop could not be sent completely: {e}");
    }
    let elapsed_s = bus.now_s() - start_s;
    let clock = match bus.clock() {
        ClockKind::Virtual => "virtual",
        ClockKind::Wall => "wall",
    };
    let timing = timing.report(clock, elapsed_s, config.bitrate_bit_s);
    LoopOutcome {
        timing,
        fault: fault.or(stop_error),
        elapsed_s,
    }
}

fn run_cycles(
    bus: &mut dyn Bus,
    session: &mut dyn DriveSession,
    config: &LoopConfig,
    period_s: f64,
    interrupted: &AtomicBool,
    timing: &mut TimingRecorder,
    cycle: &mut dyn FnMut(&JointFeedback, &dyn Bus) -> Result<CycleCommand, Fault>,
) -> Result<(), Fault> {
    let mut poll = Vec::new();
    let mut next_cycle_s = bus.now_s();
    let mut missed_in_row = 0u32;
    let mut polled_for = f64::NEG_INFINITY;
    let mut locked = false;
    loop {
        if interrupted.load(Ordering::Relaxed) {
            return Err(Fault::Interrupted);
        }
        if session.needs_polling() && polled_for < next_cycle_s {
            // Wait for the deadline, taking whatever arrives meanwhile, then request feedback.
            while let Some(frame) = bus.recv_until(next_cycle_s)? {
                timing.frame_on_bus(frame.frame.dlc());
                session.on_frame(&frame)?;
            }
            poll.clear();
            session.poll_frames(&mut poll);
            send_all(bus, &poll, timing)?;
            polled_for = next_cycle_s;
        }
        let late_s = next_cycle_s + 0.5 * period_s;
        match bus.recv_until(late_s)? {
            Some(frame) => {
                timing.frame_on_bus(frame.frame.dlc());
                let Some(feedback) = session.on_frame(&frame)? else {
                    continue;
                };
                let early_late_s = feedback.t_s - next_cycle_s;
                if early_late_s < -0.5 * period_s {
                    continue; // the drive streams faster than the loop: keep the cycle's rate
                }
                check_finite(&feedback)?;
                match cycle(&feedback, &*bus)? {
                    CycleCommand::Done => return Ok(()),
                    CycleCommand::Drive(command) => {
                        if !command.is_finite() {
                            return Err(Fault::NonFinite {
                                what: "drive command",
                                value: f64::NAN,
                            });
                        }
                        let frame = session.command_frame(&command)?;
                        bus.send(&frame)?;
                        timing.frame_on_bus(frame.dlc());
                        timing.command_sent(feedback.t_s, bus.now_s());
                    }
                }
                missed_in_row = 0;
                // The drive's feedback paces the loop: the next cycle is due one period on, at
                // the stream's phase. The first feedback sets that phase; later ones only nudge
                // it, so that a late delivery (scheduling delay, a stalled batch) does not drag
                // the schedule behind the stream and make the next on-time feedback look early.
                let gain = if locked { PHASE_GAIN } else { 1.0 };
                locked = true;
                next_cycle_s += period_s + gain * early_late_s;
                if session.needs_polling() {
                    next_cycle_s = polled_for + period_s;
                }
            }
            None => {
                timing.deadline_missed();
                missed_in_row += 1;
                next_cycle_s += period_s;
                if missed_in_row > config.max_missed_cycles {
                    return Err(Fault::NodeSilent {
                        node_id: session.node_id(),
                        what: "feedback",
                        silent_for_ms: f64::from(missed_in_row) * period_s * 1e3,
                        limit_ms: f64::from(config.max_missed_cycles) * period_s * 1e3,
                    });
                }
            }
        }
        session.check(bus.now_s())?;
    }
}

fn send_all(bus: &mut dyn Bus, frames: &[Frame], timing: &mut TimingRecorder) -> Result<(), Fault> {
    for frame in frames {
        bus.send(frame)?;
        timing.frame_on_bus(frame.dlc());
    }
    Ok(())
}

fn check_finite(feedback: &JointFeedback) -> Result<(), Fault> {
    for (what, value) in [
        ("feedback position", feedback.q_rad),
        ("feedback velocity", feedback.qd_rad_s),
        ("feedback torque", feedback.tau_m_nm),
    ] {
        if !value.is_finite() {
            return Err(Fault::NonFinite { what, value });
        }
    }
    Ok(())
}
