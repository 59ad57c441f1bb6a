//! Plumbing shared by the two wall-clock buses (SocketCAN and socketcand).
//!
//! Each such bus owns a small tokio runtime on a background thread (`canjoint-bus-io`). That
//! thread opens the transport and then runs the adapter's receive task, which stamps every
//! frame with the bus clock (seconds since open, from one [`Instant`]) and forwards it into a
//! std channel. The control loop runs on its own deadline-driven std thread and never touches
//! tokio: [`WallClock::recv_until`] waits on that channel, and the adapters write to their
//! socket directly from the control thread (see [`WallClock::write_with_retry`]), which keeps
//! the feedback-to-command path to one channel handover plus one syscall.
//!
//! Dropping a [`WallClock`] stops the receive task and joins the I/O thread.

use std::future::Future;
use std::hint;
use std::io;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError, TryRecvError};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

use canjoint_protocol::Frame;
use tokio::sync::oneshot;

use super::{BusError, BusStats, TimedFrame};

/// How long before a deadline [`WallClock::recv_until`] stops sleeping in the channel and
/// starts polling it. A futex wait with a timeout wakes 60–90 µs late on Linux (50 µs default
/// timer slack plus wake-up), measured on this project's machines; polling the last 150 µs
/// makes the deadline accurate to about a microsecond at the cost of ≈ 7 % of one core at 1 kHz.
const SPIN_MARGIN: Duration = Duration::from_micros(150);

/// How often a write is retried when the transmit queue is full (ENOBUFS / EAGAIN).
pub(crate) const MAX_TX_RETRIES: u32 = 20;

/// Back-off between two write attempts.
const TX_RETRY_BACKOFF: Duration = Duration::from_micros(50);

/// What the receive task hands to the control thread.
enum RxEvent {
    Frame(TimedFrame),
    Fatal(BusError),
}

/// Traffic counters shared by the receive task and the control thread.
#[derive(Debug, Default)]
struct Counters {
    tx_frames: AtomicU64,
    rx_frames: AtomicU64,
    error_events: AtomicU64,
    tx_retries: AtomicU64,
}

fn bump(counter: &AtomicU64) {
    counter.fetch_add(1, Ordering::Relaxed);
}

/// The receive task's end of the bus: clock, channel to the control thread and counters.
pub(crate) struct RxSink {
    name: Arc<str>,
    epoch: Instant,
    events: mpsc::Sender<RxEvent>,
    counters: Arc<Counters>,
}

impl RxSink {
    /// The bus name, for error messages.
    pub(crate) fn bus(&self) -> String {
        self.name.to_string()
    }

    /// The bus clock now, in seconds since the bus was opened.
    pub(crate) fn now_s(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    /// Forwards a received frame; false once the bus has been dropped (the task should end).
    pub(crate) fn frame(&self, t_s: f64, frame: Frame) -> bool {
        bump(&self.counters.rx_frames);
        self.events
            .send(RxEvent::Frame(TimedFrame { t_s, frame }))
            .is_ok()
    }

    /// Reports a non-fatal error event: logged by name and counted.
    pub(crate) fn error_event(&self, what: &str) {
        bump(&self.counters.error_events);
        tracing::warn!(bus = %self.name, "{what}");
    }

    /// Reports a fatal error; the receive task ends after this.
    pub(crate) fn fatal(&self, error: BusError) {
        if matches!(error, BusError::BusOff { .. }) {
            bump(&self.counters.error_events);
        }
        // When the bus has been dropped there is nobody left to tell.
        let _ = self.events.send(RxEvent::Fatal(error));
    }
}

/// Clock, receive channel, counters and I/O thread of a wall-clock bus.
pub(crate) struct WallClock {
    name: Arc<str>,
    epoch: Instant,
    events: mpsc::Receiver<RxEvent>,
    counters: Arc<Counters>,
    /// A frame received after the deadline of the call that dequeued it.
    early: Option<TimedFrame>,
    /// Why the receive task ended, once it has.
    failure: Option<String>,
    stop: Option<oneshot::Sender<()>>,
    io_thread: Option<JoinHandle<()>>,
}

impl WallClock {
    /// Starts the I/O thread and runs `open` on its runtime.
    ///
    /// `open` gets the [`RxSink`] and returns the control thread's writer `W` together with
    /// the receive task, which then runs until it ends by itself or the bus is dropped.
    pub(crate) fn start<W, Open, OpenFut, Task>(
        name: String,
        open: Open,
    ) -> Result<(Self, W), BusError>
    where
        W: Send + 'static,
        Open: FnOnce(RxSink) -> OpenFut + Send + 'static,
        OpenFut: Future<Output = Result<(W, Task), BusError>>,
        Task: Future<Output = ()>,
    {
        let name: Arc<str> = name.into();
        let epoch = Instant::now();
        let counters = Arc::new(Counters::default());
        let (events_tx, events) = mpsc::channel();
        let (opened_tx, opened) = mpsc::sync_channel(1);
        let (stop, stop_rx) = oneshot::channel::<()>();
        let sink = RxSink {
            name: name.clone(),
            epoch,
            events: events_tx,
            counters: counters.clone(),
        };
        let thread_bus = name.to_string();
        let io_thread = thread::Builder::new()
            .name("canjoint-bus-io".into())
            .spawn(move || {
                let runtime = match tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                {
                    Ok(runtime) => runtime,
                    Err(source) => {
                        let _ = opened_tx.send(Err(BusError::Io {
                            bus: thread_bus,
                            error: source,
                        }));
                        return;
                    }
                };
                runtime.block_on(async move {
                    let task = match open(sink).await {
                        Ok((writer, task)) => {
                            if opened_tx.send(Ok(writer)).is_err() {
                                return;
                            }
                            task
                        }
                        Err(error) => {
                            let _ = opened_tx.send(Err(error));
                            return;
                        }
                    };
                    tokio::select! {
                        () = task => {}
                        _ = stop_rx => {}
                    }
                });
            })
            .map_err(|source| BusError::Io {
                bus: name.to_string(),
                error: source,
            })?;
        let opened = opened.recv();
        // On failure, dropping `clock` joins the I/O thread.
        let clock = WallClock {
            name,
            epoch,
            events,
            counters,
            early: None,
            failure: None,
            stop: Some(stop),
            io_thread: Some(io_thread),
        };
        match opened {
            Ok(Ok(writer)) => Ok((clock, writer)),
            Ok(Err(error)) => Err(error),
            Err(mpsc::RecvError) => Err(BusError::Closed {
                bus: clock.describe(),
                reason: "the I/O thread ended while opening".into(),
            }),
        }
    }

    /// The bus name, e.g. `vcan0` or `socketcand://127.0.0.1:29536/vcan0`.
    pub(crate) fn describe(&self) -> String {
        self.name.to_string()
    }

    /// The bus clock now, in seconds since the bus was opened.
    pub(crate) fn now_s(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    /// The counters so far.
    pub(crate) fn stats(&self) -> BusStats {
        let c = &self.counters;
        BusStats {
            tx_frames: c.tx_frames.load(Ordering::Relaxed),
            rx_frames: c.rx_frames.load(Ordering::Relaxed),
            error_events: c.error_events.load(Ordering::Relaxed),
            tx_retries: c.tx_retries.load(Ordering::Relaxed),
        }
    }

    /// The next frame received up to `deadline_s` on the bus clock, `None` once it passes.
    ///
    /// Sleeps in the channel until [`SPIN_MARGIN`] before the deadline, then polls it.
    pub(crate) fn recv_until(&mut self, deadline_s: f64) -> Result<Option<TimedFrame>, BusError> {
        if let Some(frame) = self.early.take() {
            return Ok(self.due(frame, deadline_s));
        }
        let deadline = self.instant_at(deadline_s);
        if let Some(sleep) = deadline
            .checked_duration_since(Instant::now())
            .and_then(|d| d.checked_sub(SPIN_MARGIN))
        {
            match self.events.recv_timeout(sleep) {
                Ok(event) => return self.deliver(event, deadline_s),
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return Err(self.gone()),
            }
        }
        loop {
            match self.events.try_recv() {
                Ok(event) => return self.deliver(event, deadline_s),
                Err(TryRecvError::Empty) => {}
                Err(TryRecvError::Disconnected) => return Err(self.gone()),
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
            hint::spin_loop();
        }
    }

    /// Runs one write attempt, retrying up to [`MAX_TX_RETRIES`] times with a short back-off
    /// while `retryable` says the transmit queue is full. Counts the frame and the retries.
    pub(crate) fn write_with_retry(
        &self,
        mut attempt: impl FnMut() -> io::Result<()>,
        retryable: impl Fn(&io::Error) -> bool,
    ) -> io::Result<()> {
        let mut retries = 0;
        loop {
            match attempt() {
                Ok(()) => {
                    bump(&self.counters.tx_frames);
                    return Ok(());
                }
                Err(error) if retries < MAX_TX_RETRIES && retryable(&error) => {
                    retries += 1;
                    bump(&self.counters.tx_retries);
                    thread::sleep(TX_RETRY_BACKOFF);
                }
                Err(error) => return Err(error),
            }
        }
    }

    fn instant_at(&self, t_s: f64) -> Instant {
        if t_s.is_nan() || t_s <= 0.0 {
            return self.epoch;
        }
        Duration::try_from_secs_f64(t_s)
            .ok()
            .and_then(|d| self.epoch.checked_add(d))
            .unwrap_or_else(|| {
                // Beyond the representable range: a deadline a century away is as good as never.
                Instant::now() + Duration::from_secs(100 * 365 * 86_400)
            })
    }

    fn deliver(&mut self, event: RxEvent, deadline_s: f64) -> Result<Option<TimedFrame>, BusError> {
        match event {
            RxEvent::Frame(frame) => Ok(self.due(frame, deadline_s)),
            RxEvent::Fatal(error) => {
                self.failure = Some(error.to_string());
                Err(error)
            }
        }
    }

    /// A frame received after the deadline is kept for the next call.
    fn due(&mut self, frame: TimedFrame, deadline_s: f64) -> Option<TimedFrame> {
        if frame.t_s > deadline_s {
            self.early = Some(frame);
            return None;
        }
        Some(frame)
    }

    fn gone(&self) -> BusError {
        let reason = match &self.failure {
            Some(failure) => format!("receiving stopped after an earlier error: {failure}"),
            None => "the receive task has stopped".into(),
        };
        BusError::Closed {
            bus: self.describe(),
            reason,
        }
    }

    fn shut_down(&mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if self
            .io_thread
            .take()
            .is_some_and(|io_thread| io_thread.join().is_err())
        {
            tracing::error!(bus = %self.name, "the bus I/O thread panicked");
        }
    }
}

impl Drop for WallClock {
    fn drop(&mut self) {
        self.shut_down();
    }
}
