//! The realtime runner: a thread that advances a [`VirtualBus`] by elapsed monotonic time in
//! steps of at most [`STEP`], feeds it the host frames from the [`BusLink`], broadcasts what
//! the nodes send, and optionally writes the ground truth as CSV every millisecond of bus time.
//! Deadlines are absolute; the thread sleeps to ~50 µs before each and spins the rest.

use std::io::Write;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::thread;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use canjoint_protocol::Frame;

use super::{BusEvent, BusLink, Origin};
use crate::plant::Truth;
use crate::virtual_bus::VirtualBus;

/// Loop period of the runner.
pub const STEP: Duration = Duration::from_micros(250);
/// Spin (instead of sleeping) for this long before each deadline.
const SPIN: Duration = Duration::from_micros(50);
/// Bus time between two truth rows, s.
const TRUTH_PERIOD_S: f64 = 0.001;

/// Where the truth CSV goes.
pub type TruthSink = Box<dyn Write + Send>;

/// A running runner thread.
#[derive(Debug)]
pub struct Runner {
    stop: Arc<AtomicBool>,
    handle: Option<thread::JoinHandle<std::io::Result<VirtualBus>>>,
}

impl Runner {
    /// Starts the thread. Truth rows (`node,` + [`Truth::CSV_HEADER`]) go to `truth` if given.
    pub fn start(
        bus: VirtualBus,
        link: BusLink,
        from_hosts: mpsc::Receiver<(Frame, Origin)>,
        truth: Option<TruthSink>,
    ) -> std::io::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let thread_stop = Arc::clone(&stop);
        let handle = thread::Builder::new()
            .name("sim-realtime".into())
            .spawn(move || run(bus, link, from_hosts, truth, &thread_stop))?;
        Ok(Runner {
            stop,
            handle: Some(handle),
        })
    }

    /// Stops the thread, flushes the truth file and gives the bus back.
    pub fn stop(mut self) -> std::io::Result<VirtualBus> {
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

fn unix_now_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

fn sleep_until(deadline: Instant) {
    let now = Instant::now();
    if deadline > now + SPIN {
        thread::sleep(deadline - now - SPIN);
    }
    while Instant::now() < deadline {
        std::hint::spin_loop();
    }
}

fn write_truth(out: &mut TruthSink, id: u8, truth: &Truth) -> std::io::Result<()> {
    write!(out, "{id},")?;
    truth.write_csv_row(out)
}

fn run(
    mut bus: VirtualBus,
    link: BusLink,
    from_hosts: mpsc::Receiver<(Frame, Origin)>,
    mut truth: Option<TruthSink>,
    stop: &AtomicBool,
) -> std::io::Result<VirtualBus> {
    if let Some(out) = truth.as_mut() {
        writeln!(out, "node,{}", Truth::CSV_HEADER)?;
    }
    let ids = bus.node_ids();
    let start = Instant::now();
    let unix_start_s = unix_now_s() - bus.now_s();
    let mut deadline = start;
    let mut next_truth_s = bus.now_s();
    while !stop.load(Ordering::Relaxed) {
        deadline += STEP;
        sleep_until(deadline);
        while let Ok((frame, origin)) = from_hosts.try_recv() {
            bus.send(frame);
            // A host frame is on the bus for every other client too; send errors only mean
            // that nobody listens.
            let _ = link.events.send(BusEvent {
                frame,
                unix_s: unix_start_s + bus.now_s(),
                origin,
            });
        }
        let elapsed_s = start.elapsed().as_secs_f64();
        bus.step(elapsed_s - bus.now_s());
        while let Some(timed) = bus.recv() {
            let _ = link.events.send(BusEvent {
                frame: timed.frame,
                unix_s: unix_start_s + timed.t_s,
                origin: Origin::Node,
            });
        }
        if let Some(out) = truth.as_mut() {
            while next_truth_s <= bus.now_s() {
                for id in &ids {
                    if let Some(row) = bus.truth(*id) {
                        write_truth(out, *id, &row)?;
                    }
                }
                next_truth_s += TRUTH_PERIOD_S;
            }
        }
    }
    if let Some(out) = truth.as_mut() {
        out.flush()?;
    }
    Ok(bus)
}
