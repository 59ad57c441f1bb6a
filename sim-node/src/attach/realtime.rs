//! The realtime runner: a thread that advances a [`VirtualBus`] (or a [`Rig`] of several, one
//! per socketcand channel) by elapsed monotonic time in steps of at most [`STEP`], and serves
//! the socketcand raw-mode clients itself, each on the bus of the channel it opened.
//!
//! Each step the thread sleeps to an absolute deadline (never spins: a spinning thread loses
//! its scheduler priority on a loaded machine), with a timer slack of 1 µs and a short
//! scheduler slice ([`clock`]). Then it:
//! 1. takes the clients that finished their handshake, and reads every client's input
//!    (with [`Quirk::ResetOnClose`]: at the end of the step instead, after writing);
//! 2. puts the host frames on the bus and queues them for every other client (those the
//!    bus's full wire queue refused for none: they are dropped and counted by the bus);
//! 3. steps the bus and queues the nodes' frames for every client (and the SocketCAN tap);
//! 4. writes each client its queued messages, one `send` call per message
//!    ([`super::raw`]);
//! 5. writes the ground truth as CSV every millisecond of bus time, if asked to.
//!
//! A step that wakes more than a step late covers the lost time at once (the bus catches up
//! in one step, before the host frames that came meanwhile are put on it) and the deadlines
//! move on from now, instead of running a burst of steps;
//! late wake-ups are counted ([`ServerStats::late_steps`]). With `--rt` the thread
//! runs at SCHED_FIFO priority 50 with the memory locked: the sim stands in for hardware,
//! which does not share the host's CPU.

use std::fmt::Write as _;
use std::io::Write;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::thread;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use canjoint_protocol::Frame;
use canjoint_protocol::socketcand::{Message, Timestamp};

use super::clock;
use super::raw::Clients;
use super::{BusEvent, Hub, OnWire, Origin, Quirk, ServerStats};
use crate::plant::Truth;
use crate::rig::Rig;
use crate::virtual_bus::VirtualBus;

/// Longest step of the runner.
pub const STEP: Duration = Duration::from_micros(100);
/// Bus time between two truth rows, s.
const TRUTH_PERIOD_S: f64 = 0.001;
/// Host frames taken from the shared queue per step, at most.
const HOST_QUEUE_PER_STEP: usize = 64;

/// Where the truth CSV goes.
pub type TruthSink = Box<dyn Write + Send>;

/// How the runner runs.
#[derive(Default)]
pub struct RunnerOptions {
    /// Truth rows (`node,` + [`Truth::CSV_HEADER`]) go here if given.
    pub truth: Option<TruthSink>,
    /// SCHED_FIFO priority [`clock::RT_PRIORITY`] and locked memory (`--rt`).
    pub realtime: bool,
    /// A deliberate departure from the default behaviour (`--quirk`).
    pub quirk: Option<Quirk>,
}

impl std::fmt::Debug for RunnerOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunnerOptions")
            .field("truth", &self.truth.is_some())
            .field("realtime", &self.realtime)
            .field("quirk", &self.quirk)
            .finish()
    }
}

/// A running runner thread.
#[derive(Debug)]
pub struct Runner {
    stop: Arc<AtomicBool>,
    stats: Arc<ServerStats>,
    handle: Option<thread::JoinHandle<std::io::Result<Rig>>>,
}

impl Runner {
    /// Starts the thread on one bus; fails if it cannot be started or made realtime as asked.
    pub fn start(bus: VirtualBus, hub: Hub, options: RunnerOptions) -> std::io::Result<Self> {
        Self::start_rig(Rig::single(bus), hub, options)
    }

    /// Starts the thread on a rig of buses, bus `k` serving the link's channel `k`.
    pub fn start_rig(rig: Rig, hub: Hub, options: RunnerOptions) -> std::io::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let stats = Arc::clone(hub.stats());
        let thread_stop = Arc::clone(&stop);
        let (ready_tx, ready_rx) = mpsc::channel();
        let handle = thread::Builder::new()
            .name("sim-realtime".into())
            .spawn(move || {
                let ready = prepare_thread(options.realtime);
                let failed = ready.is_err();
                let _ = ready_tx.send(ready);
                if failed {
                    return Ok(rig);
                }
                run(rig, hub, options, &thread_stop)
            })?;
        let runner = Runner {
            stop,
            stats,
            handle: Some(handle),
        };
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(runner),
            Ok(Err(err)) => Err(err),
            Err(_) => Err(std::io::Error::other("the realtime thread panicked")),
        }
    }

    /// The counters of the server this runner serves.
    pub fn stats(&self) -> &Arc<ServerStats> {
        &self.stats
    }

    /// Stops the thread, flushes the truth file and gives the buses back.
    pub fn stop(mut self) -> std::io::Result<Rig> {
        self.stop.store(true, Ordering::Relaxed);
        match self.handle.take().map(thread::JoinHandle::join) {
            Some(Ok(result)) => result,
            _ => Err(std::io::Error::other("the realtime thread panicked")),
        }
    }
}

impl Drop for Runner {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

fn prepare_thread(realtime: bool) -> std::io::Result<()> {
    if let Err(err) = clock::set_timer_slack(clock::TIMER_SLACK_NS) {
        tracing::warn!("cannot set the runner's timer slack: {err}");
    }
    if realtime {
        clock::make_realtime()?;
    } else if let Err(err) = clock::request_slice(clock::SLICE_NS) {
        tracing::debug!("cannot ask for a short scheduler slice: {err}");
    }
    Ok(())
}

fn unix_now_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

fn write_truth(out: &mut TruthSink, id: u8, truth: &Truth) -> std::io::Result<()> {
    write!(out, "{id},")?;
    truth.write_csv_row(out)
}

/// Formats `< frame … >` for `frame` at Unix time `unix_s` into `line`.
fn format_frame(line: &mut String, frame: Frame, unix_s: f64) {
    line.clear();
    let _ = write!(
        line,
        "{}",
        Message::Frame(frame, Timestamp::from_secs_f64(unix_s))
    );
}

fn run(
    mut rig: Rig,
    mut hub: Hub,
    options: RunnerOptions,
    stop: &AtomicBool,
) -> std::io::Result<Rig> {
    let RunnerOptions {
        mut truth, quirk, ..
    } = options;
    if let Some(out) = truth.as_mut() {
        writeln!(out, "node,{}", Truth::CSV_HEADER)?;
    }
    let step_ns = STEP.as_nanos() as u64;
    let start_ns = clock::now_ns();
    let bus_start_s = rig.now_s();
    let unix_start_s = unix_now_s() - rig.now_s();
    let mut next_truth_s = rig.now_s();
    let mut clients = Clients::new(quirk);
    let mut host: Vec<(Frame, u64, usize)> = Vec::new();
    let mut line = String::new();
    let mut deadline_ns = start_ns;
    while !stop.load(Ordering::Relaxed) {
        deadline_ns += step_ns;
        clock::sleep_until_ns(deadline_ns);
        let woke_ns = clock::now_ns();
        let late_ns = woke_ns.saturating_sub(deadline_ns);
        hub.stats.note_wake_up(Duration::from_nanos(late_ns));
        if late_ns > step_ns {
            // Late by more than a step: this one covers the lost time, the grid moves on.
            deadline_ns = woke_ns;
        }

        while let Ok(client) = hub.clients.try_recv() {
            clients.add(client);
        }
        if quirk.is_none() {
            clients.read(&mut host);
        }
        for (frame, origin, channel) in hub.from_hosts.try_iter().take(HOST_QUEUE_PER_STEP) {
            let id = match origin {
                Origin::Client(id) => id,
                Origin::Node => continue,
            };
            host.push((frame, id, channel));
        }
        let elapsed_s = (woke_ns - start_ns) as f64 * 1e-9;
        // After a late wake-up the missed time passes first, with the commands the drives
        // had then: what the hosts sent meanwhile reaches the bus a step before now, not
        // where the runner fell behind (frames stamped there would show commands that had
        // not been sent yet).
        rig.step(bus_start_s + elapsed_s - STEP.as_secs_f64() - rig.now_s());
        let now_s = rig.now_s();
        for (frame, id, channel) in host.drain(..) {
            let Some(bus) = rig.buses_mut().get_mut(channel) else {
                continue;
            };
            // A frame the wire's full queue refused never was on the bus: no client hears it.
            if !bus.send(frame) {
                continue;
            }
            format_frame(&mut line, frame, unix_start_s + now_s);
            clients.queue(line.as_bytes(), &frame, Some(id), channel);
        }

        rig.step(bus_start_s + elapsed_s - rig.now_s());
        for (channel, bus) in rig.buses_mut().iter_mut().enumerate() {
            for report in bus.take_error_reports() {
                let unix_s = unix_start_s + report.t_s;
                line.clear();
                let stamp = Timestamp::from_secs_f64(unix_s);
                let _ = write!(
                    line,
                    "{}",
                    Message::Error(format!("{:X} {stamp}", report.class))
                );
                clients.queue_report(line.as_bytes(), channel);
                if channel == 0 {
                    tap(&mut hub, OnWire::Error(report.class), unix_s);
                }
            }
            while let Some(timed) = bus.recv() {
                let unix_s = unix_start_s + timed.t_s;
                format_frame(&mut line, timed.frame, unix_s);
                clients.queue(line.as_bytes(), &timed.frame, None, channel);
                if channel == 0 {
                    tap(&mut hub, OnWire::Frame(timed.frame), unix_s);
                }
            }
        }
        clients.flush(&mut host);
        if quirk.is_some() {
            clients.read(&mut host);
        }

        if let Some(out) = truth.as_mut() {
            while next_truth_s <= rig.now_s() {
                for bus in rig.buses() {
                    for id in bus.node_ids() {
                        if let Some(row) = bus.truth(id) {
                            write_truth(out, id, &row)?;
                        }
                    }
                }
                next_truth_s += TRUTH_PERIOD_S;
            }
        }
    }
    if let Some(out) = truth.as_mut() {
        out.flush()?;
    }
    Ok(rig)
}

/// Offers a node frame or a controller event to the SocketCAN transport, if one listens.
fn tap(hub: &mut Hub, what: OnWire, unix_s: f64) {
    let Some(tap) = hub.tap.as_ref() else { return };
    let event = BusEvent {
        what,
        unix_s,
        origin: Origin::Node,
    };
    match tap.try_send(event) {
        Ok(()) => {}
        Err(tokio::sync::mpsc::error::TrySendError::Full(_)) => {
            hub.stats.note_dropped_full(None, 1);
        }
        Err(tokio::sync::mpsc::error::TrySendError::Closed(_)) => hub.tap = None,
    }
}
