//! The control thread: bring-up, the cycle loop, requests from clients, and the safe stop on
//! every way out (a guard catches a panic in a cycle too).

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::mpsc::{Receiver, TryRecvError};

use canjoint_protocol::wire::{Stuffing, WireFrame};
use canjoint_protocol::{Frame, TimedFrame};

use super::arm::Arm;
use super::bringup::{self, CLOSE_TIMEOUT_S};
use super::bus_load::{self, BusLoad};
use super::command::IdleBehaviour;
use super::joint::{JointController, JointState};
use super::pacing::Pacer;
use super::publisher::Publisher;
use super::requests::RequestHandler;
use super::rt::{self, Realtime};
use super::samples::CycleSamples;
use super::snapshot::{CycleTiming, Phase, Snapshot};
use super::timing::TimingRecorder;
use super::traffic::Traffic;
use super::{Outcome, Request, ServerConfig, ServerError};
use crate::Interrupt;
use crate::bus::{Bus, ClockKind, set_fine_timer_slack};
use crate::probe::Probe;
use crate::record::Health;
use crate::session::{DriveSession, Fault};

/// Requests handled between two cycles at most (a flood of commands cannot stall a cycle).
const MAX_REQUESTS_PER_CYCLE: usize = 16;

/// Frames read at most, without waiting, before a cycle acts (about 10 ms of a full 1 Mbit/s bus).
const MAX_DRAINED_FRAMES: usize = 100;

/// What the loop drives and watches.
pub(crate) struct LoopIo {
    /// The bus (all of the server's buses).
    pub bus: Box<dyn Bus>,
    /// The independent measurements, where there are any (the simulator's truth).
    pub probe: Option<Box<dyn Probe>>,
    /// One session per joint, in the order of the configuration's joints.
    pub sessions: Vec<Box<dyn DriveSession>>,
    /// The records whose write failure stops the run.
    pub records: Vec<Health>,
    /// The signals that stop the run.
    pub interrupt: Interrupt,
}

/// The control thread's state: what it drives, the joints, and the loop's parts (the cycle's
/// samples, the clients' commands, the buses' health, the publishing), each sans-IO.
pub(crate) struct Loop {
    config: ServerConfig,
    io: LoopIo,
    joints: Vec<JointController>,
    arm: Arm,
    node_ids: Vec<u8>,
    timing: TimingRecorder,
    samples: CycleSamples,
    requests: RequestHandler,
    traffic: Traffic,
    publisher: Publisher,
    phase: Phase,
    /// Per joint, its state after its last cycle (for the snapshots).
    states: Vec<Option<JointState>>,
    /// The polled sessions' request frames of a cycle (kept to reuse its allocation).
    frames: Vec<Frame>,
    /// When the loop started, bus time, s.
    start_s: f64,
    /// Whether the thread runs under SCHED_FIFO.
    realtime: bool,
}

/// Checks that `sessions` are one per joint of `config`, each for its joint's node, and no
/// node twice.
fn check_sessions(
    config: &ServerConfig,
    sessions: &[Box<dyn DriveSession>],
) -> Result<(), ServerError> {
    if sessions.len() != config.joints.len() || sessions.is_empty() {
        return Err(ServerError::SessionCount {
            sessions: sessions.len(),
            joints: config.joints.len(),
        });
    }
    for (index, (session, joint)) in sessions.iter().zip(&config.joints).enumerate() {
        if session.node_id() != joint.node_id {
            return Err(ServerError::SessionNode {
                index,
                session_node: session.node_id(),
                joint_node: joint.node_id,
            });
        }
        if config.joints[..index]
            .iter()
            .any(|j| j.node_id == joint.node_id)
        {
            return Err(ServerError::NodeTwice {
                node_id: joint.node_id,
            });
        }
    }
    Ok(())
}

impl Loop {
    pub(crate) fn new(config: ServerConfig, io: LoopIo) -> Result<Self, ServerError> {
        config.check()?;
        check_sessions(&config, &io.sessions)?;
        // Each bus carries its own joints' frames.
        let bus_loads = bus_load::plan(
            io.bus.as_ref(),
            &io.sessions,
            config.rate_hz,
            config.bandwidth_hz,
            config.bitrate_bit_s,
            config.data_bitrate_bit_s,
        )
        .into_iter()
        .collect::<Result<Vec<BusLoad>, _>>()?;
        let node_ids: Vec<u8> = io.sessions.iter().map(|s| s.node_id()).collect();
        let joints = io
            .sessions
            .iter()
            .zip(&config.joints)
            .map(|(session, joint)| {
                JointController::new(
                    *joint,
                    session.reach(),
                    config.rate_hz,
                    config.bandwidth_hz,
                    config.idle,
                )
                .map_err(|source| ServerError::Joint {
                    node_id: joint.node_id,
                    source,
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let arm = Arm::new(config.arm.as_ref(), &config.joints)?;
        let polling = io.sessions.iter().any(|s| s.needs_polling());
        let now_s = io.bus.now_s();
        let n = joints.len();
        let pacer = Pacer::new(config.rate_hz, n, polling, config.pacing, now_s);
        Ok(Loop {
            publisher: Publisher::new(io.bus.clock() == ClockKind::Virtual, config.rate_hz),
            timing: TimingRecorder::new(config.rate_hz),
            samples: CycleSamples::new(pacer, n),
            requests: RequestHandler::new(),
            traffic: Traffic::new(bus_loads, config.bitrate_bit_s, now_s, &io.bus.stats()),
            phase: Phase::Starting,
            states: vec![None; n],
            frames: Vec::new(),
            start_s: now_s,
            realtime: false,
            config,
            io,
            joints,
            arm,
            node_ids,
        })
    }

    /// Each bus's planned load, as checked.
    pub(crate) fn bus_loads(&self) -> &[BusLoad] {
        self.traffic.bus_loads()
    }

    /// The thread's body: the server's whole life, always ending in the safe stop.
    pub(crate) fn run(mut self, requests: Receiver<Request>, realtime: Realtime) -> Outcome {
        set_fine_timer_slack();
        let life = match rt::setup(realtime, self.io.bus.as_ref()) {
            Err(e) => Err(Fault::Control {
                reason: e.to_string(),
            }),
            Ok(active) => {
                self.realtime = active;
                catch_unwind(AssertUnwindSafe(|| self.life(&requests))).unwrap_or_else(|panic| {
                    let message = panic
                        .downcast_ref::<&str>()
                        .map(|s| (*s).to_owned())
                        .or_else(|| panic.downcast_ref::<String>().cloned())
                        .unwrap_or_else(|| "(no message)".into());
                    Err(Fault::Panic { message })
                })
            }
        };
        let mut fault = life.err();
        if let Some(f) = &fault {
            tracing::error!("stopping: {f}");
        }
        let stopped = bringup::safe_stop(
            self.io.bus.as_mut(),
            &mut self.io.sessions,
            self.config.stop_timeout_s,
        );
        if let Some(reported) = stopped.reported {
            tracing::error!("during the stop: {reported}");
            if fault.as_ref().is_none_or(is_symptom) {
                fault = Some(reported);
            }
        }
        let closed = self.io.bus.close(CLOSE_TIMEOUT_S).map_err(Fault::Bus);
        let mut stop_error = stopped.result.err().or(closed.err());
        if let Some(e) = &stop_error {
            tracing::error!("safe stop: {e}");
        }
        if fault.is_none() {
            fault = stop_error.take();
        }
        self.phase = Phase::Stopped;
        let elapsed_s = self.io.bus.now_s() - self.start_s;
        let clock = match self.io.bus.clock() {
            ClockKind::Virtual => "virtual",
            _ => "wall",
        };
        let mut timing = self
            .timing
            .report(clock, elapsed_s, self.traffic.total_bitrate_bit_s());
        let stats = self.io.bus.stats();
        timing.stream_errors = stats.stream_errors;
        timing.can_error_frames = stats.error_events;
        timing.last_can_error = stats.last_error.map(|e| e.names());
        timing.realtime = self.realtime;
        timing.snapshots_dropped = self.publisher.dropped();
        timing.buses = self
            .traffic
            .bus_loads()
            .iter()
            .map(|b| BusLoad {
                measured_load_pct: Some(self.timing.bus_load_pct_of(
                    b.index,
                    elapsed_s,
                    self.config.bitrate_bit_s,
                )),
                ..b.clone()
            })
            .collect();
        let last = self.snapshot(
            CycleTiming::default(),
            fault.as_ref().map(|f| f.to_string()),
            false,
        );
        self.publisher.publish_last(last);
        Outcome {
            fault,
            stop_error,
            timing,
            elapsed_s,
        }
    }

    fn life(&mut self, requests: &Receiver<Request>) -> Result<(), Fault> {
        self.publish_phase();
        if self.config.idle == IdleBehaviour::Idle {
            // The drives come up with the first motion.
            self.phase = Phase::Idle;
            self.publish_phase();
        } else {
            self.bring_up()?;
        }
        loop {
            self.handle_requests(requests);
            if let Some(reason) = self.requests.take_refusal() {
                return Err(Fault::Control { reason });
            }
            if self.requests.shutting_down() {
                return Ok(());
            }
            if let Some(signal) = self.io.interrupt.raised() {
                return Err(Fault::Interrupted { signal });
            }
            self.check_records()?;
            if self.phase == Phase::Idle {
                if self.requests.wants_wake_up() {
                    self.bring_up()?;
                } else {
                    self.idle_wait()?;
                }
                continue;
            }
            self.cycle(requests)?;
            if self.config.idle == IdleBehaviour::Idle
                && !self.requests.shutting_down()
                && self.joints.iter().all(JointController::is_idle)
            {
                self.go_idle()?;
            }
        }
    }

    fn publish_phase(&mut self) {
        let snapshot = self.snapshot(CycleTiming::default(), None, false);
        self.publisher.publish(snapshot, true);
    }

    /// The present state; `cycle` says whether it is a cycle's (its fresh samples are new)
    /// or a change of phase (nothing in it is new).
    fn snapshot(&self, timing: CycleTiming, fault: Option<String>, cycle: bool) -> Snapshot {
        Snapshot {
            seq: self.publisher.seq(),
            t_s: self.io.bus.now_s(),
            phase: self.phase,
            joints: self
                .states
                .iter()
                .flatten()
                .map(|state| JointState {
                    fresh: state.fresh && cycle,
                    ..*state
                })
                .collect(),
            timing,
            fault,
            missed: 0,
        }
    }

    fn bring_up(&mut self) -> Result<(), Fault> {
        self.phase = Phase::Starting;
        self.publisher.not_idle();
        for session in &mut self.io.sessions {
            session.reset();
        }
        self.listen_to_the_drives()?;
        bringup::bring_up(
            self.io.bus.as_mut(),
            &mut self.io.sessions,
            &self.io.interrupt,
        )?;
        for session in &self.io.sessions {
            if let Err(why) = session.watchdog_frames(true) {
                tracing::info!("{why}");
            }
        }
        let now_s = self.io.bus.now_s();
        self.samples.pacer_mut().restart(now_s);
        self.traffic.restart(now_s, &self.io.bus.stats());
        self.requests.woke_up();
        self.phase = Phase::Running;
        self.publish_phase();
        Ok(())
    }

    fn go_idle(&mut self) -> Result<(), Fault> {
        let stopped = bringup::safe_stop(
            self.io.bus.as_mut(),
            &mut self.io.sessions,
            self.config.stop_timeout_s,
        );
        if let Some(reported) = stopped.reported {
            return Err(reported);
        }
        stopped.result?;
        for joint in &mut self.joints {
            joint.restart();
        }
        self.samples.drop_pending();
        self.phase = Phase::Idle;
        self.publish_phase();
        Ok(())
    }

    fn idle_wait(&mut self) -> Result<(), Fault> {
        let wake_s = self.io.bus.now_s() + Interrupt::SLICE_S;
        if let Some(frame) = self.io.bus.recv_until(wake_s)? {
            for session in &mut self.io.sessions {
                // The drives are stopped: what they report matters again at the next bring-up.
                let _ = session.on_frame(&frame);
            }
        }
        // The subscribers hear the idle server at their rates.
        let periods = self.publisher.idle_periods_due(self.io.bus.now_s());
        if periods > 0 {
            let snapshot = self.snapshot(CycleTiming::default(), None, false);
            self.publisher.publish_idle(snapshot, periods);
        }
        Ok(())
    }

    fn check_records(&self) -> Result<(), Fault> {
        match self
            .io
            .records
            .iter()
            .find_map(|h| h.failure().map(|f| (h, f)))
        {
            Some((health, failure)) => Err(Fault::RecordFailed {
                what: health.what().to_owned(),
                reason: failure.to_owned(),
            }),
            None => Ok(()),
        }
    }

    fn handle_requests(&mut self, requests: &Receiver<Request>) {
        for _ in 0..MAX_REQUESTS_PER_CYCLE {
            match requests.try_recv() {
                Ok(Request::Command(command, reply_to)) => {
                    let idle = self.phase == Phase::Idle;
                    let reply =
                        self.requests
                            .handle(command, &mut self.joints, &self.node_ids, idle);
                    match reply_to {
                        Some(tx) => {
                            let _ = tx.try_send(reply);
                        }
                        // Queued at start-up with nobody to tell.
                        None => self.requests.unanswered(&reply),
                    }
                }
                Ok(Request::Subscribe(subscriber)) => self.publisher.add(subscriber),
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => {
                    // Every handle is gone: nobody can ever ask for anything again.
                    self.requests.shut_down();
                    break;
                }
            }
        }
    }

    /// Hands one received frame to every session; with `collect`, new samples become the
    /// coming cycle's.
    fn dispatch(&mut self, frame: &TimedFrame, collect: bool) -> Result<(), Fault> {
        self.timing
            .frame_on_bus(frame.bus, self.wire_bits(&frame.frame));
        for (j, session) in self.io.sessions.iter_mut().enumerate() {
            if let Some(fb) = session.on_frame(frame)? {
                let fb = self.config.joints[j].mounting.joint_side(fb);
                self.samples.heard(j, fb, collect);
            }
        }
        Ok(())
    }

    fn send(&mut self, j: usize, frame: &Frame) -> Result<(), Fault> {
        bringup::send(self.io.bus.as_mut(), self.io.sessions[j].as_mut(), frame)?;
        let bus = self.io.bus.bus_index_of(self.io.sessions[j].node_id());
        self.timing.frame_on_bus(bus, self.wire_bits(frame));
        Ok(())
    }

    /// The bits `frame` occupies on the wire at worst-case stuffing, counted at the nominal
    /// bitrate (an FD frame's switched data phase in the nominal bits of the same time).
    fn wire_bits(&self, frame: &Frame) -> f64 {
        let (nominal, data) = (self.config.bitrate_bit_s, self.config.data_bitrate_bit_s);
        WireFrame::of(frame).duration_s(Stuffing::Worst, nominal, data) * nominal
    }

    fn poll(&mut self) -> Result<(), Fault> {
        let poll_s = self.samples.pacer().next_poll_s(self.io.bus.now_s());
        // Until the poll, frames are replies to the last commands, not this cycle's samples.
        while self.io.bus.now_s() < poll_s {
            if self.io.interrupt.raised().is_some() {
                return Ok(());
            }
            let wake_s = poll_s.min(self.io.bus.now_s() + Interrupt::SLICE_S);
            if let Some(frame) = self.io.bus.recv_until(wake_s)? {
                self.dispatch(&frame, false)?;
            }
        }
        for j in 0..self.io.sessions.len() {
            let mut frames = std::mem::take(&mut self.frames);
            frames.clear();
            self.io.sessions[j].poll_frames(&mut frames);
            for frame in &frames {
                self.send(j, frame)?;
            }
            self.frames = frames;
        }
        let now_s = self.io.bus.now_s();
        self.samples.pacer_mut().polled(now_s);
        self.samples.drop_pending();
        Ok(())
    }

    /// Waits for the cycle's samples: `Ok(true)` to run the cycle, `Ok(false)` when there is
    /// nothing to run (a polled cycle lost, or a stop request).
    fn wait_for_samples(&mut self) -> Result<bool, Fault> {
        loop {
            if self.samples.complete() {
                self.take_what_is_waiting()?;
                return Ok(true);
            }
            let now_s = self.io.bus.now_s();
            let any = self.samples.any();
            let pacer = self.samples.pacer();
            let silence_s = pacer.silence_deadline_s();
            let deadline_s = if any || pacer.polling() {
                pacer.soft_deadline_s(now_s).min(silence_s)
            } else {
                silence_s
            };
            if now_s >= deadline_s - 1e-9 {
                if any {
                    return Ok(true);
                }
                if let Some(fault) = pacer.silence(now_s, &self.node_ids) {
                    return Err(fault);
                }
                // A polled cycle without a reply: lost; the next cycle polls again.
                let none = vec![None; self.joints.len()];
                self.samples.pacer_mut().cycle(&none, now_s)?;
                self.timing.lost(1);
                return Ok(false);
            }
            if self.io.interrupt.raised().is_some() {
                return Ok(false);
            }
            let wake_s = deadline_s.min(now_s + Interrupt::SLICE_S);
            if let Some(frame) = self.io.bus.recv_until(wake_s)? {
                self.dispatch(&frame, true)?;
            }
        }
    }

    /// Reads the frames already received, so that the cycle acts on the newest sample (after
    /// a stall of this thread or of a drive, several may be waiting), at most a bus's worth.
    fn take_what_is_waiting(&mut self) -> Result<(), Fault> {
        for _ in 0..MAX_DRAINED_FRAMES {
            let now_s = self.io.bus.now_s();
            match self.io.bus.recv_until(now_s)? {
                Some(frame) => self.dispatch(&frame, true)?,
                None => break,
            }
        }
        Ok(())
    }

    fn cycle(&mut self, requests: &Receiver<Request>) -> Result<(), Fault> {
        if self.samples.pacer().polling() {
            self.poll()?;
        }
        if !self.wait_for_samples()? {
            return Ok(());
        }
        // What came while the cycle waited for its samples acts on this cycle's command, not
        // the next one: a command waits for at most one period.
        self.handle_requests(requests);
        // A trajectory that ends here with a shutdown: no new command, the stop follows.
        let ends = self
            .joints
            .iter()
            .zip(self.samples.pending())
            .any(|(joint, fb)| fb.is_some_and(|fb| joint.shuts_down_by(fb.t_s)));
        if ends {
            self.requests.shut_down();
            return Ok(());
        }
        let now_s = self.io.bus.now_s();
        let n = self.joints.len();
        let mut samples = vec![None; n];
        let (mut sample_s, mut rx_s) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        let mut ended = Vec::new();
        let mut prepared = Vec::with_capacity(n);
        for j in 0..n {
            let Some(fb) = self.samples.take(j) else {
                prepared.push(None);
                continue;
            };
            let node_id = self.node_ids[j];
            let probe = self
                .io
                .probe
                .as_mut()
                .map(|p| p.sample(node_id))
                .unwrap_or_default();
            let ready = self.joints[j].prepare(&fb, probe, now_s)?;
            if ready.is_none() {
                // Too old to act on: no command this cycle (the drive holds the last one).
                self.timing.stale();
            }
            prepared.push(ready);
        }
        // One evaluation of the model for every joint, each at its newest sample.
        let inputs: Vec<_> = prepared
            .iter()
            .zip(&self.joints)
            .map(|(p, joint)| {
                p.as_ref()
                    .map_or_else(|| joint.present_input(), |p| p.input)
            })
            .collect();
        let terms = self.arm.terms(&inputs);
        for (j, ready) in prepared.into_iter().enumerate() {
            let Some(ready) = ready else {
                if let Some(state) = &mut self.states[j] {
                    state.fresh = false;
                }
                continue;
            };
            let fb_t_s = ready.input_t_s();
            let fb_rx_s = ready.input_rx_s();
            let out = self.joints[j].finish(ready, &terms[j])?;
            let command = self.config.joints[j].mounting.drive_side(&out.command);
            let mut gains = Vec::new();
            self.io.sessions[j].gain_frames(&command, &mut gains);
            for frame in &gains {
                self.send(j, frame)?;
            }
            let frame = self.io.sessions[j].command_frame(&command)?;
            self.send(j, &frame)?;
            self.states[j] = Some(out.state);
            samples[j] = Some(fb_t_s);
            sample_s = sample_s.max(fb_t_s);
            rx_s = rx_s.max(fb_rx_s);
            ended.extend(out.ended);
        }
        let send_s = self.io.bus.now_s();
        let verdict = self.samples.pacer_mut().cycle(&samples, send_s)?;
        self.timing.lost(verdict.lost);
        if samples.iter().any(Option::is_some) {
            // At least one command went out (a sample too old to act on sends none).
            self.record_cycle(sample_s, rx_s, send_s, verdict.late);
        }
        for end in ended {
            self.requests.ended(end, &mut self.joints);
        }
        for session in &self.io.sessions {
            session.check(now_s)?;
        }
        let stats = self.io.bus.stats();
        let total_bitrate_bit_s = self.traffic.total_bitrate_bit_s();
        self.traffic.check(
            now_s,
            &stats,
            || self.io.bus.describe(),
            || {
                self.timing
                    .bus_load_pct(now_s - self.start_s, total_bitrate_bit_s)
            },
        )
    }

    /// Records and publishes a cycle that sent commands computed from samples stamped up to
    /// `sample_s` and received up to `rx_s`.
    fn record_cycle(&mut self, sample_s: f64, rx_s: f64, send_s: f64, late: bool) {
        self.timing.command_sent(sample_s, rx_s, send_s);
        if late {
            self.timing.late();
        }
        self.publisher.next_cycle();
        let (late_cycles, lost_cycles) = self.timing.late_and_lost();
        let timing = CycleTiming {
            dt_s: self.samples.pacer().cycle_period_s(),
            latency_s: send_s - rx_s,
            age_s: send_s - sample_s,
            late,
            late_cycles,
            lost_cycles,
            bus_load_pct: self
                .timing
                .bus_load_pct(send_s - self.start_s, self.traffic.total_bitrate_bit_s()),
        };
        let snapshot = self.snapshot(timing, None, true);
        self.publisher.publish(snapshot, false);
    }

    /// Before a bring-up: listens for [`bus_load::LISTEN_S`] (the sessions take what they
    /// hear, e.g. heartbeats) and checks that the drives' own traffic leaves room for the loop.
    fn listen_to_the_drives(&mut self) -> Result<(), Fault> {
        let until_s = self.io.bus.now_s() + bus_load::LISTEN_S;
        // Counted over the frames' own bus stamps: a drive (or an emulation) that runs late
        // still shows the rate it keeps on its bus.
        let (mut frames, mut first_s, mut last_s) = (0_u32, f64::INFINITY, f64::NEG_INFINITY);
        while self.io.bus.now_s() < until_s {
            if let Some(signal) = self.io.interrupt.raised() {
                return Err(Fault::Interrupted { signal });
            }
            let wake_s = until_s.min(self.io.bus.now_s() + Interrupt::SLICE_S);
            if let Some(frame) = self.io.bus.recv_until(wake_s)? {
                frames += 1;
                first_s = first_s.min(frame.t_s);
                last_s = last_s.max(frame.t_s);
                for session in &mut self.io.sessions {
                    // Not up yet: what they report matters at the bring-up's own checks.
                    let _ = session.on_frame(&frame);
                }
            }
        }
        if frames < 2 || last_s <= first_s {
            return Ok(());
        }
        let drive_frames_per_s = f64::from(frames - 1) / (last_s - first_s);
        // Counted over every bus together, against their joint capacity.
        bus_load::check_measured(
            drive_frames_per_s,
            self.io.sessions.len(),
            self.config.rate_hz,
            self.traffic.total_bitrate_bit_s(),
        )
    }
}

/// Faults that a drive's own error report explains better when one arrives during the stop:
/// a drive that disarms shows zero torque, falls behind its reference or leaves closed loop
/// before its next status message names the reason.
fn is_symptom(fault: &Fault) -> bool {
    matches!(
        fault,
        Fault::Implausible(_) | Fault::FollowingError(_) | Fault::LeftClosedLoop { .. }
    )
}
