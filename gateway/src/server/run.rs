//! The control thread: bring-up, the cycle loop, requests from clients, and the safe stop on
//! every way out (a guard catches a panic in a cycle too).

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::mpsc::{Receiver, TryRecvError};

use canjoint_protocol::{Frame, TimedFrame};

use super::arm::Arm;
use super::bringup::{self, CLOSE_TIMEOUT_S};
use super::bus_load::{self, BusLoad};
use super::command::{Command, IdleBehaviour, Reply, Then};
use super::joint::{JointController, JointState};
use super::pacing::Pacer;
use super::rt::{self, Realtime};
use super::snapshot::{CycleTiming, Phase, Publisher, Snapshot};
use super::supervisor::MIN_RATE_PER_BANDWIDTH;
use super::timing::TimingRecorder;
use super::{Outcome, Request, ServerConfig, ServerError};
use crate::Interrupt;
use crate::bus::{Bus, ClockKind, set_fine_timer_slack};
use crate::probe::Probe;
use crate::record::Health;
use crate::session::{DriveSession, Fault, JointFeedback};

/// Requests handled between two cycles at most (a flood of commands cannot stall a cycle).
const MAX_REQUESTS_PER_CYCLE: usize = 16;

/// How often the bus's traffic is checked for a flood and for malformed messages, s.
const HEALTH_WINDOW_S: f64 = 1.0;
/// Frames read at most, without waiting, before a cycle acts (about 10 ms of a full 1 Mbit/s bus).
const MAX_DRAINED_FRAMES: usize = 100;

/// Malformed transport messages per health window before the run stops.
const MAX_STREAM_ERRORS: u32 = 100;

/// Shortest classic frame on the wire, bits (no data, no stuffing, with the inter-frame space).
const MIN_FRAME_BITS: f64 = 47.0;

pub(crate) struct Loop {
    config: ServerConfig,
    bus: Box<dyn Bus>,
    probe: Option<Box<dyn Probe>>,
    sessions: Vec<Box<dyn DriveSession>>,
    joints: Vec<JointController>,
    arm: Arm,
    node_ids: Vec<u8>,
    records: Vec<Health>,
    interrupt: Interrupt,
    publisher: Publisher,
    timing: TimingRecorder,
    pacer: Pacer,
    phase: Phase,
    seq: u64,
    /// While the drives are idle: up to when the subscribers have heard of it.
    idle_published_s: Option<f64>,
    next_motion_id: u64,
    shutdown: bool,
    refused: Option<String>,
    wake_up: bool,
    pending: Vec<Option<JointFeedback>>,
    /// Per joint, the samples heard since the last one taken into a cycle.
    heard_since: Vec<u32>,
    states: Vec<Option<JointState>>,
    frames: Vec<Frame>,
    start_s: f64,
    health_since_s: f64,
    health_rx: u64,
    health_stream_errors: u64,
    realtime: bool,
    warned_bus_load: bool,
    bus_loads: Vec<BusLoad>,
}

impl Loop {
    pub(crate) fn new(
        config: ServerConfig,
        bus: Box<dyn Bus>,
        probe: Option<Box<dyn Probe>>,
        sessions: Vec<Box<dyn DriveSession>>,
        records: Vec<Health>,
        interrupt: Interrupt,
    ) -> Result<Self, ServerError> {
        let invalid = |s: String| Err(ServerError::Invalid(s));
        if !(config.rate_hz.is_finite() && (1.0..=20_000.0).contains(&config.rate_hz)) {
            return invalid(format!(
                "rate {} Hz: must be in [1, 20000] Hz",
                config.rate_hz
            ));
        }
        if !(config.bandwidth_hz.is_finite() && config.bandwidth_hz > 0.0) {
            return invalid(format!(
                "bandwidth {} Hz: must be a number > 0",
                config.bandwidth_hz
            ));
        }
        if config.rate_hz < MIN_RATE_PER_BANDWIDTH * config.bandwidth_hz {
            return invalid(format!(
                "rate {} Hz is too low for the control bandwidth {} Hz: the sampled loop needs at least {} × the bandwidth = {} Hz to stay stable",
                config.rate_hz,
                config.bandwidth_hz,
                MIN_RATE_PER_BANDWIDTH,
                MIN_RATE_PER_BANDWIDTH * config.bandwidth_hz
            ));
        }
        if !(config.stop_timeout_s.is_finite() && (0.01..=60.0).contains(&config.stop_timeout_s)) {
            return invalid(format!(
                "stop timeout {} s: must be in [0.01, 60] s",
                config.stop_timeout_s
            ));
        }
        if sessions.len() != config.joints.len() || sessions.is_empty() {
            return invalid(format!(
                "{} sessions for {} joints: give one session per joint",
                sessions.len(),
                config.joints.len()
            ));
        }
        // Each bus carries its own joints' frames.
        let bus_loads = match bus_load::plan(
            bus.as_ref(),
            &sessions,
            config.rate_hz,
            config.bandwidth_hz,
            config.bitrate_bit_s,
        )
        .into_iter()
        .collect::<Result<Vec<BusLoad>, String>>()
        {
            Ok(loads) => loads,
            Err(reason) => return invalid(reason),
        };
        let node_ids: Vec<u8> = sessions.iter().map(|s| s.node_id()).collect();
        for (i, (session, joint)) in sessions.iter().zip(&config.joints).enumerate() {
            if session.node_id() != joint.node_id {
                return invalid(format!(
                    "session {i} is for node {} but joint {i} is node {}",
                    session.node_id(),
                    joint.node_id
                ));
            }
            if node_ids[..i].contains(&joint.node_id) {
                return invalid(format!(
                    "node {} is configured twice: one drive can have one master only",
                    joint.node_id
                ));
            }
        }
        let joints = sessions
            .iter()
            .zip(&config.joints)
            .map(|(session, joint)| {
                JointController::new(
                    *joint,
                    session.torque_limit_nm(),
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
        let arm = Arm::new(config.arm.as_ref(), &config.joints).map_err(ServerError::Invalid)?;
        let polling = sessions.iter().any(|s| s.needs_polling());
        let now_s = bus.now_s();
        let n = joints.len();
        Ok(Loop {
            publisher: Publisher::new(bus.clock() == ClockKind::Virtual),
            timing: TimingRecorder::new(config.rate_hz),
            pacer: Pacer::new(config.rate_hz, n, polling, config.pacing, now_s),
            phase: Phase::Starting,
            seq: 0,
            idle_published_s: None,
            next_motion_id: 1,
            shutdown: false,
            refused: None,
            wake_up: false,
            pending: vec![None; n],
            heard_since: vec![0; n],
            states: vec![None; n],
            frames: Vec::new(),
            start_s: now_s,
            health_since_s: now_s,
            health_rx: 0,
            health_stream_errors: 0,
            realtime: false,
            warned_bus_load: false,
            bus_loads,
            config,
            bus,
            probe,
            sessions,
            joints,
            arm,
            node_ids,
            records,
            interrupt,
        })
    }

    /// Each bus's planned load, as checked.
    pub(crate) fn bus_loads(&self) -> &[BusLoad] {
        &self.bus_loads
    }

    /// The thread's body: the server's whole life, always ending in the safe stop.
    pub(crate) fn run(mut self, requests: Receiver<Request>, realtime: Realtime) -> Outcome {
        set_fine_timer_slack();
        let life = match rt::setup(realtime, self.bus.as_ref()) {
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
            self.bus.as_mut(),
            &mut self.sessions,
            self.config.stop_timeout_s,
        );
        if let Some(reported) = stopped.reported {
            tracing::error!("during the stop: {reported}");
            if fault.as_ref().is_none_or(is_symptom) {
                fault = Some(reported);
            }
        }
        let closed = self.bus.close(CLOSE_TIMEOUT_S).map_err(Fault::Bus);
        let mut stop_error = stopped.result.err().or(closed.err());
        if let Some(e) = &stop_error {
            tracing::error!("safe stop: {e}");
        }
        if fault.is_none() {
            fault = stop_error.take();
        }
        self.phase = Phase::Stopped;
        let elapsed_s = self.bus.now_s() - self.start_s;
        let clock = match self.bus.clock() {
            ClockKind::Virtual => "virtual",
            _ => "wall",
        };
        let mut timing = self
            .timing
            .report(clock, elapsed_s, self.total_bitrate_bit_s());
        let stats = self.bus.stats();
        timing.stream_errors = stats.stream_errors;
        timing.can_error_frames = stats.error_events;
        timing.last_can_error = stats.last_error.map(|e| e.names());
        timing.realtime = self.realtime;
        timing.snapshots_dropped = self.publisher.dropped();
        timing.buses = self
            .bus_loads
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
            if let Some(reason) = self.refused.take() {
                return Err(Fault::Control { reason });
            }
            if self.shutdown {
                return Ok(());
            }
            if let Some(signal) = self.interrupt.raised() {
                return Err(Fault::Interrupted { signal });
            }
            self.check_records()?;
            if self.phase == Phase::Idle {
                if self.wake_up {
                    self.bring_up()?;
                } else {
                    self.idle_wait()?;
                }
                continue;
            }
            self.cycle(requests)?;
            if self.config.idle == IdleBehaviour::Idle
                && !self.shutdown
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
            seq: self.seq,
            t_s: self.bus.now_s(),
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
        self.idle_published_s = None;
        for session in &mut self.sessions {
            session.reset();
        }
        self.listen_to_the_drives()?;
        bringup::bring_up(self.bus.as_mut(), &mut self.sessions, &self.interrupt)?;
        for session in &self.sessions {
            if let Err(why) = session.watchdog_frames(true) {
                tracing::info!("{why}");
            }
        }
        let now_s = self.bus.now_s();
        self.pacer.restart(now_s);
        self.health_since_s = now_s;
        self.health_rx = self.bus.stats().rx_frames;
        self.health_stream_errors = self.bus.stats().stream_errors;
        self.wake_up = false;
        self.phase = Phase::Running;
        self.publish_phase();
        Ok(())
    }

    fn go_idle(&mut self) -> Result<(), Fault> {
        let stopped = bringup::safe_stop(
            self.bus.as_mut(),
            &mut self.sessions,
            self.config.stop_timeout_s,
        );
        if let Some(reported) = stopped.reported {
            return Err(reported);
        }
        stopped.result?;
        for joint in &mut self.joints {
            joint.restart();
        }
        self.pending.iter_mut().for_each(|p| *p = None);
        self.phase = Phase::Idle;
        self.publish_phase();
        Ok(())
    }

    fn idle_wait(&mut self) -> Result<(), Fault> {
        let wake_s = self.bus.now_s() + Interrupt::SLICE_S;
        if let Some(frame) = self.bus.recv_until(wake_s)? {
            for session in &mut self.sessions {
                // The drives are stopped: what they report matters again at the next bring-up.
                let _ = session.on_frame(&frame);
            }
        }
        // The subscribers hear the idle server at their rates.
        let now_s = self.bus.now_s();
        let since_s = *self.idle_published_s.get_or_insert(now_s);
        let periods = ((now_s - since_s) * self.config.rate_hz).floor();
        if periods >= 1.0 {
            self.idle_published_s = Some(since_s + periods / self.config.rate_hz);
            let snapshot = self.snapshot(CycleTiming::default(), None, false);
            self.publisher.publish_idle(snapshot, periods as u64);
        }
        Ok(())
    }

    fn check_records(&self) -> Result<(), Fault> {
        match self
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
                    let reply = self.handle(command);
                    match (reply_to, &reply) {
                        (Some(tx), _) => {
                            let _ = tx.try_send(reply);
                        }
                        // Queued at start-up with nobody to tell: a refusal ends the run.
                        (None, Reply::Error { cmd, error, .. }) => {
                            self.refused
                                .get_or_insert(format!("the queued `{cmd}` was refused: {error}"));
                        }
                        (None, _) => {}
                    }
                }
                Ok(Request::Subscribe(subscriber)) => self.publisher.add(subscriber),
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => {
                    // Every handle is gone: nobody can ever ask for anything again.
                    self.shutdown = true;
                    break;
                }
            }
        }
    }

    fn handle(&mut self, command: Command) -> Reply {
        let name = command.name();
        let targets: Vec<usize> = match command.joint() {
            None => (0..self.joints.len()).collect(),
            Some(node) => match self.node_ids.iter().position(|&n| n == node) {
                Some(j) => vec![j],
                None => {
                    return Reply::error(
                        name,
                        format!(
                            "no joint with node id {node} (the joints are {:?})",
                            self.node_ids
                        ),
                    );
                }
            },
        };
        match &command {
            Command::Shutdown => {
                self.shutdown = true;
                return Reply::ok(name, None);
            }
            Command::Stop { .. } => {
                for &j in &targets {
                    self.joints[j].enter_idle();
                }
                return Reply::ok(name, None);
            }
            _ => {}
        }
        let mut motions = Vec::with_capacity(targets.len());
        for &j in &targets {
            match self.joints[j].motion_for(&command) {
                Ok(motion) => motions.push(motion),
                Err(refused) => {
                    return Reply::error(name, format!("node {}: {refused}", self.node_ids[j]));
                }
            }
        }
        if let Command::Compensation {
            mode, k_mu_per_s, ..
        } = command
        {
            for &j in &targets {
                if let Err(refused) = self.joints[j].set_compensation(mode, k_mu_per_s) {
                    return Reply::error(name, format!("node {}: {refused}", self.node_ids[j]));
                }
            }
            return Reply::ok(name, None);
        }
        let id = self.next_motion_id;
        self.next_motion_id += 1;
        let mut reply_id = id;
        for (&j, motion) in targets.iter().zip(motions) {
            if let Some(motion) = motion {
                match self.joints[j].start(motion, id) {
                    Ok(started) => reply_id = started,
                    Err(refused) => {
                        return Reply::error(name, format!("node {}: {refused}", self.node_ids[j]));
                    }
                }
            }
        }
        if self.phase == Phase::Idle {
            self.wake_up = true;
        }
        Reply::ok(name, Some(reply_id))
    }

    /// Hands one received frame to every session; with `collect`, new samples become the
    /// coming cycle's.
    fn dispatch(&mut self, frame: &TimedFrame, collect: bool) -> Result<(), Fault> {
        self.timing.frame_on_bus(frame.bus, frame.frame.dlc());
        for (j, session) in self.sessions.iter_mut().enumerate() {
            if let Some(fb) = session.on_frame(frame)? {
                let fb = self.config.joints[j].mounting.joint_side(fb);
                self.heard_since[j] += fb.samples_since.max(1);
                self.pacer.heard(j, fb.t_s);
                if collect && self.pacer.usable(j, fb.t_s) {
                    self.pending[j] = Some(fb);
                }
            }
        }
        Ok(())
    }

    fn send(&mut self, j: usize, frame: &Frame) -> Result<(), Fault> {
        bringup::send(self.bus.as_mut(), self.sessions[j].as_mut(), frame)?;
        let bus = self.bus.bus_index_of(self.sessions[j].node_id());
        self.timing.frame_on_bus(bus, frame.dlc());
        Ok(())
    }

    fn poll(&mut self) -> Result<(), Fault> {
        let poll_s = self.pacer.next_poll_s(self.bus.now_s());
        // Until the poll, frames are replies to the last commands, not this cycle's samples.
        while self.bus.now_s() < poll_s {
            if self.interrupt.raised().is_some() {
                return Ok(());
            }
            let wake_s = poll_s.min(self.bus.now_s() + Interrupt::SLICE_S);
            if let Some(frame) = self.bus.recv_until(wake_s)? {
                self.dispatch(&frame, false)?;
            }
        }
        for j in 0..self.sessions.len() {
            let mut frames = std::mem::take(&mut self.frames);
            frames.clear();
            self.sessions[j].poll_frames(&mut frames);
            for frame in &frames {
                self.send(j, frame)?;
            }
            self.frames = frames;
        }
        self.pacer.polled(self.bus.now_s());
        self.pending.iter_mut().for_each(|p| *p = None);
        Ok(())
    }

    /// Waits for the cycle's samples: `Ok(true)` to run the cycle, `Ok(false)` when there is
    /// nothing to run (a polled cycle lost, or a stop request).
    fn wait_for_samples(&mut self) -> Result<bool, Fault> {
        loop {
            if self.pending.iter().all(Option::is_some) {
                self.take_what_is_waiting()?;
                return Ok(true);
            }
            let now_s = self.bus.now_s();
            let any = self.pending.iter().any(Option::is_some);
            let silence_s = self.pacer.silence_deadline_s();
            let deadline_s = if any || self.pacer.polling() {
                self.pacer.soft_deadline_s(now_s).min(silence_s)
            } else {
                silence_s
            };
            if now_s >= deadline_s - 1e-9 {
                if any {
                    return Ok(true);
                }
                if let Some(fault) = self.pacer.silence(now_s, &self.node_ids) {
                    return Err(fault);
                }
                // A polled cycle without a reply: lost; the next cycle polls again.
                let none = vec![None; self.joints.len()];
                self.pacer.cycle(&none, now_s)?;
                self.timing.lost(1);
                return Ok(false);
            }
            if self.interrupt.raised().is_some() {
                return Ok(false);
            }
            let wake_s = deadline_s.min(now_s + Interrupt::SLICE_S);
            if let Some(frame) = self.bus.recv_until(wake_s)? {
                self.dispatch(&frame, true)?;
            }
        }
    }

    /// Reads the frames already received, so that the cycle acts on the newest sample (after
    /// a stall of this thread or of a drive, several may be waiting), at most a bus's worth.
    fn take_what_is_waiting(&mut self) -> Result<(), Fault> {
        for _ in 0..MAX_DRAINED_FRAMES {
            let now_s = self.bus.now_s();
            match self.bus.recv_until(now_s)? {
                Some(frame) => self.dispatch(&frame, true)?,
                None => break,
            }
        }
        Ok(())
    }

    fn cycle(&mut self, requests: &Receiver<Request>) -> Result<(), Fault> {
        if self.pacer.polling() {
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
            .zip(&self.pending)
            .any(|(joint, fb)| fb.is_some_and(|fb| joint.shuts_down_by(fb.t_s)));
        if ends {
            self.shutdown = true;
            return Ok(());
        }
        let now_s = self.bus.now_s();
        let n = self.joints.len();
        let mut samples = vec![None; n];
        let (mut sample_s, mut rx_s) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        let mut ended = Vec::new();
        let mut dt_s = 0.0;
        let mut prepared = Vec::with_capacity(n);
        for j in 0..n {
            let Some(mut fb) = self.pending[j].take() else {
                prepared.push(None);
                continue;
            };
            fb.samples_since = std::mem::take(&mut self.heard_since[j]);
            let node_id = self.node_ids[j];
            let probe = self
                .probe
                .as_mut()
                .map(|p| p.sample(node_id))
                .unwrap_or_default();
            if let Some(prev) = &self.states[j] {
                dt_s = fb.t_s - prev.t_s;
            }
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
            let frame = self.sessions[j].command_frame(&command)?;
            self.send(j, &frame)?;
            self.states[j] = Some(out.state);
            samples[j] = Some(fb_t_s);
            sample_s = sample_s.max(fb_t_s);
            rx_s = rx_s.max(fb_rx_s);
            ended.extend(out.ended);
        }
        let send_s = self.bus.now_s();
        let verdict = self.pacer.cycle(&samples, send_s)?;
        self.timing.lost(verdict.lost);
        if samples.iter().any(Option::is_some) {
            // At least one command went out (a sample too old to act on sends none).
            self.record_cycle(sample_s, rx_s, send_s, dt_s, verdict.late);
        }
        for end in ended {
            match end.then {
                Then::Shutdown => self.shutdown = true,
                _ => {
                    for joint in &mut self.joints {
                        if joint.motion_id() == end.id {
                            joint.enter_idle();
                        }
                    }
                }
            }
        }
        for session in &self.sessions {
            session.check(now_s)?;
        }
        self.check_traffic(now_s)
    }

    /// Records and publishes a cycle that sent commands computed from samples stamped up to
    /// `sample_s` and received up to `rx_s`.
    fn record_cycle(&mut self, sample_s: f64, rx_s: f64, send_s: f64, dt_s: f64, late: bool) {
        self.timing.command_sent(sample_s, rx_s, send_s);
        if late {
            self.timing.late();
        }
        self.seq += 1;
        let (late_cycles, lost_cycles) = self.timing.late_and_lost();
        let timing = CycleTiming {
            dt_s,
            latency_s: send_s - rx_s,
            age_s: send_s - sample_s,
            late,
            late_cycles,
            lost_cycles,
            bus_load_pct: self
                .timing
                .bus_load_pct(send_s - self.start_s, self.total_bitrate_bit_s()),
        };
        let snapshot = self.snapshot(timing, None, true);
        self.publisher.publish(snapshot, false);
    }

    /// Before a bring-up: listens for [`bus_load::LISTEN_S`] (the sessions take what they
    /// hear, e.g. heartbeats) and checks that the drives' own traffic leaves room for the loop.
    fn listen_to_the_drives(&mut self) -> Result<(), Fault> {
        let until_s = self.bus.now_s() + bus_load::LISTEN_S;
        // Counted over the frames' own bus stamps: a drive (or an emulation) that runs late
        // still shows the rate it keeps on its bus.
        let (mut frames, mut first_s, mut last_s) = (0_u32, f64::INFINITY, f64::NEG_INFINITY);
        while self.bus.now_s() < until_s {
            if let Some(signal) = self.interrupt.raised() {
                return Err(Fault::Interrupted { signal });
            }
            let wake_s = until_s.min(self.bus.now_s() + Interrupt::SLICE_S);
            if let Some(frame) = self.bus.recv_until(wake_s)? {
                frames += 1;
                first_s = first_s.min(frame.t_s);
                last_s = last_s.max(frame.t_s);
                for session in &mut self.sessions {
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
            self.sessions.len(),
            self.config.rate_hz,
            self.total_bitrate_bit_s(),
        )
    }

    /// The bitrate of all the server's buses together, bit/s: the measured load figures and
    /// the flood limit are over all of them (each bus's own planned load is in `bus_loads`).
    fn total_bitrate_bit_s(&self) -> f64 {
        self.config.bitrate_bit_s * self.bus_loads.len().max(1) as f64
    }

    /// Once a health window: a flood of frames, or a stream of malformed messages, stops the
    /// run; a bus load above [`bus_load::WARN_PCT`] is warned about once.
    fn check_traffic(&mut self, now_s: f64) -> Result<(), Fault> {
        let span_s = now_s - self.health_since_s;
        if span_s < HEALTH_WINDOW_S {
            return Ok(());
        }
        let stats = self.bus.stats();
        let frames_per_s = (stats.rx_frames - self.health_rx) as f64 / span_s;
        let limit_per_s = 1.5 * self.total_bitrate_bit_s() / MIN_FRAME_BITS;
        if frames_per_s > limit_per_s {
            return Err(Fault::Flood {
                frames_per_s,
                limit_per_s,
            });
        }
        let errors = stats.stream_errors - self.health_stream_errors;
        if errors > u64::from(MAX_STREAM_ERRORS) {
            return Err(Fault::StreamErrors {
                what: self.bus.describe(),
                count: u32::try_from(errors).unwrap_or(u32::MAX),
                limit: MAX_STREAM_ERRORS,
                last: "see the log".into(),
            });
        }
        let load_pct = self
            .timing
            .bus_load_pct(now_s - self.start_s, self.total_bitrate_bit_s());
        if load_pct > bus_load::WARN_PCT && !self.warned_bus_load {
            self.warned_bus_load = true;
            tracing::warn!(
                "bus load {load_pct:.0} % of {:.0} kbit/s (worst-case stuffing): frames queue on the wire and feedback arrives late; lower `[control] rate_hz` or spread the joints over more buses",
                self.config.bitrate_bit_s / 1e3
            );
        }
        self.health_since_s = now_s;
        self.health_rx = stats.rx_frames;
        self.health_stream_errors = stats.stream_errors;
        Ok(())
    }
}

/// Faults that a drive's own error report explains better when one arrives during the stop:
/// a drive that disarms shows zero torque, falls behind its reference or leaves closed loop
/// before its next status message names the reason.
fn is_symptom(fault: &Fault) -> bool {
    matches!(
        fault,
        Fault::Implausible { .. } | Fault::FollowingError { .. } | Fault::LeftClosedLoop { .. }
    )
}
