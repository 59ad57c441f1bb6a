//! The control loop: one dedicated thread, deadline-driven, the same code on every bus.
//!
//! [`run_session`] brings the drives up, runs cycles until the experiment says it is done or a
//! fault happens, and always ends with the safe stop of every drive (zero torque, then IDLE /
//! motor-mode exit). Each cycle waits until every joint's feedback of the cycle is in (streamed,
//! or polled at the cycle's deadline), hands them to the experiment's cycle function, and sends
//! the commands it returns at once. Several joints (node ids) share one bus.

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

/// Cycles over which the share of missed deadlines is judged (the bits of a `u64`).
const MISS_WINDOW: u32 = u64::BITS;
/// More missed deadlines than this within [`MISS_WINDOW`] cycles stop the run: the loop is not
/// keeping up (an overloaded host, a bus near saturation), even if no single gap is long.
const MAX_MISSED_IN_WINDOW: u32 = MISS_WINDOW / 2;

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
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CycleStatus {
    /// Send the commands written and go on.
    Continue,
    /// The experiment is complete: stop safely.
    Done,
}

/// The experiment's per-cycle function: every joint's feedback (in session order), the bus
/// (read-only, e.g. for the simulated plant's ground truth), and one command slot per joint.
pub type CycleFn<'a> =
    dyn FnMut(&[JointFeedback], &dyn Bus, &mut [DriveCommand]) -> Result<CycleStatus, Fault> + 'a;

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

/// Bring every drive up, run cycles, stop every drive safely.
pub fn run_session(
    bus: &mut dyn Bus,
    sessions: &mut [Box<dyn DriveSession>],
    config: &LoopConfig,
    interrupted: &AtomicBool,
    cycle: &mut CycleFn<'_>,
) -> LoopOutcome {
    let period_s = 1.0 / config.rate_hz;
    let mut timing = TimingRecorder::new(config.rate_hz, 1 << 14);
    let start_s = bus.now_s();
    let fault = sessions
        .iter_mut()
        .find_map(|session| startup(bus, session.as_mut()).err())
        .or_else(|| {
            run_cycles(
                bus,
                sessions,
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
    let mut stop_error = None;
    for session in sessions.iter() {
        if let Err(e) = safe_stop(bus, session.as_ref()) {
            tracing::error!(
                "safe stop of node {} could not be sent completely: {e}",
                session.node_id()
            );
            stop_error.get_or_insert(e);
        }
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
    sessions: &mut [Box<dyn DriveSession>],
    config: &LoopConfig,
    period_s: f64,
    interrupted: &AtomicBool,
    timing: &mut TimingRecorder,
    cycle: &mut CycleFn<'_>,
) -> Result<(), Fault> {
    let polling = sessions.iter().any(|s| s.needs_polling());
    let mut poll = Vec::new();
    let mut pending: Vec<Option<JointFeedback>> = vec![None; sessions.len()];
    let mut feedback = vec![JointFeedback::default(); sessions.len()];
    let mut commands = vec![DriveCommand::ZERO_TORQUE; sessions.len()];
    let mut next_cycle_s = bus.now_s();
    let mut missed_in_row = 0u32;
    // Bit i set = the i-th most recent cycle missed its deadline.
    let mut miss_history = 0u64;
    let mut polled_for = f64::NEG_INFINITY;
    let mut locked = false;
    loop {
        if interrupted.load(Ordering::Relaxed) {
            return Err(Fault::Interrupted);
        }
        if polling && polled_for < next_cycle_s {
            // Wait for the deadline, taking whatever arrives meanwhile, then request feedback.
            while let Some(frame) = bus.recv_until(next_cycle_s)? {
                timing.frame_on_bus(frame.frame.dlc());
                for session in sessions.iter_mut() {
                    session.on_frame(&frame)?;
                }
            }
            poll.clear();
            sessions.iter().for_each(|s| s.poll_frames(&mut poll));
            send_all(bus, &poll, timing)?;
            polled_for = next_cycle_s;
            pending.iter_mut().for_each(|p| *p = None);
        }
        let late_s = next_cycle_s + 0.5 * period_s;
        match bus.recv_until(late_s)? {
            Some(frame) => {
                timing.frame_on_bus(frame.frame.dlc());
                for (session, slot) in sessions.iter_mut().zip(pending.iter_mut()) {
                    if let Some(fresh) = session.on_frame(&frame)? {
                        // A feedback more than half a period early belongs to a drive that
                        // streams faster than the loop: keep the loop's rate.
                        if fresh.t_s - next_cycle_s >= -0.5 * period_s {
                            check_finite(&fresh)?;
                            *slot = Some(fresh);
                        }
                    }
                }
                if pending.iter().any(Option::is_none) {
                    continue;
                }
                for (out, slot) in feedback.iter_mut().zip(pending.iter_mut()) {
                    *out = slot.take().expect("all slots are filled");
                }
                let last_s = feedback
                    .iter()
                    .map(|f| f.t_s)
                    .fold(f64::NEG_INFINITY, f64::max);
                let early_late_s = last_s - next_cycle_s;
                if cycle(&feedback, &*bus, &mut commands)? == CycleStatus::Done {
                    return Ok(());
                }
                for (session, command) in sessions.iter_mut().zip(&commands) {
                    if !command.is_finite() {
                        return Err(Fault::NonFinite {
                            what: "drive command",
                            value: f64::NAN,
                        });
                    }
                    let frame = session.command_frame(command)?;
                    bus.send(&frame)?;
                    timing.frame_on_bus(frame.dlc());
                }
                timing.command_sent(last_s, bus.now_s());
                missed_in_row = 0;
                miss_history <<= 1;
                // The drives' feedback paces the loop: the next cycle is due one period on, at
                // the stream's phase. The first feedback sets that phase; later ones only nudge
                // it, so that a late delivery (scheduling delay, a stalled batch) does not drag
                // the schedule behind the stream and make the next on-time feedback look early.
                let gain = if locked { PHASE_GAIN } else { 1.0 };
                locked = true;
                next_cycle_s += period_s + gain * early_late_s;
                if polling {
                    next_cycle_s = polled_for + period_s;
                }
            }
            None => {
                timing.deadline_missed();
                missed_in_row += 1;
                miss_history = miss_history << 1 | 1;
                let recent = miss_history.count_ones();
                // Misses all in a row are a silent node, judged by `max_missed_cycles` below.
                if recent > MAX_MISSED_IN_WINDOW && missed_in_row < recent {
                    return Err(Fault::LoopOverrun {
                        missed: recent,
                        window: MISS_WINDOW,
                    });
                }
                next_cycle_s += period_s;
                if missed_in_row > config.max_missed_cycles {
                    let silent = sessions
                        .iter()
                        .zip(&pending)
                        .find(|(_, p)| p.is_none())
                        .map_or(sessions[0].node_id(), |(s, _)| s.node_id());
                    return Err(Fault::NodeSilent {
                        node_id: silent,
                        what: "feedback",
                        silent_for_ms: f64::from(missed_in_row) * period_s * 1e3,
                        limit_ms: f64::from(config.max_missed_cycles) * period_s * 1e3,
                    });
                }
                // Feedback of one cycle is never mixed with another's.
                pending.iter_mut().for_each(|p| *p = None);
            }
        }
        let now_s = bus.now_s();
        for session in sessions.iter() {
            session.check(now_s)?;
        }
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
