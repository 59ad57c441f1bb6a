//! One bus's I/O on a thread of its own, for [`super::MultiBus`]: a bus whose transmit queue
//! is full, whose server is slow to read, or whose controller floods error frames keeps its
//! thread busy and no other bus's.
//!
//! The thread owns its bus. It sleeps in `ppoll` on the bus's socket and on an `eventfd` that
//! the control thread writes after queueing a frame to send. Every frame it reads goes, in
//! the joined clock's time, to the one channel the control thread waits on; so does every bus
//! error, which the control thread meets at its next wait.

use std::os::fd::{AsFd, AsRawFd, BorrowedFd, FromRawFd, OwnedFd, RawFd};
use std::os::unix::thread::JoinHandleExt;
use std::sync::mpsc::{self, Receiver, Sender, TryRecvError};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::Duration;

use canjoint_protocol::{Frame, TimedFrame};

use super::wait::any_readable;
use super::{Bus, BusError, BusStats};

/// What a bus's thread reports: a frame it read, or an error of its bus.
pub(super) type Event = Result<TimedFrame, BusError>;

enum Command {
    Send(Frame),
    Close {
        timeout_s: f64,
        done: Sender<Result<(), BusError>>,
    },
}

/// The control thread's handle on one bus's thread.
pub(super) struct IoThread {
    name: String,
    commands: Sender<Command>,
    wake: Arc<OwnedFd>,
    stats: Arc<Mutex<BusStats>>,
    handle: Option<JoinHandle<()>>,
}

impl IoThread {
    /// Starts the thread for `bus`, whose frames it reports on `events` as bus `index`'s,
    /// with their times shifted by `offset_s`.
    pub(super) fn spawn(
        bus: Box<dyn Bus>,
        index: u8,
        offset_s: f64,
        events: Sender<Event>,
    ) -> Result<Self, BusError> {
        let name = bus.describe();
        let io_error = |error| BusError::Io {
            bus: name.clone(),
            error,
        };
        let wake = Arc::new(eventfd().map_err(io_error)?);
        let stats = Arc::new(Mutex::new(bus.stats()));
        let (commands, queue) = mpsc::channel();
        let worker = Worker {
            bus,
            index,
            offset_s,
            events,
            queue,
            wake: Arc::clone(&wake),
            stats: Arc::clone(&stats),
        };
        let handle = std::thread::Builder::new()
            .name(format!("bus {name}"))
            .spawn(move || worker.run())
            .map_err(io_error)?;
        Ok(IoThread {
            name,
            commands,
            wake,
            stats,
            handle: Some(handle),
        })
    }

    /// The bus's name.
    pub(super) fn name(&self) -> &str {
        &self.name
    }

    /// Queues `frame` for the bus; a failure to send it comes back as an [`Event`].
    pub(super) fn send(&self, frame: &Frame) -> Result<(), BusError> {
        self.command(Command::Send(*frame))
    }

    /// The bus's counters as of its thread's last wake-up.
    pub(super) fn stats(&self) -> BusStats {
        *self.stats.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Gives the thread SCHED_FIFO at `priority`, as the control thread has.
    pub(super) fn make_realtime(&self, priority: i32) -> std::io::Result<()> {
        let Some(handle) = &self.handle else {
            return Ok(());
        };
        let param = libc::sched_param {
            sched_priority: priority.clamp(1, 99),
        };
        // SAFETY: the handle's thread has not been joined, so its pthread_t is valid; `param`
        // outlives the call.
        let rc =
            unsafe { libc::pthread_setschedparam(handle.as_pthread_t(), libc::SCHED_FIFO, &param) };
        if rc == 0 {
            Ok(())
        } else {
            Err(std::io::Error::from_raw_os_error(rc))
        }
    }

    /// Asks the thread to close its bus (see [`Bus::close`]); returns a receiver of the result.
    pub(super) fn start_close(&self, timeout_s: f64) -> Receiver<Result<(), BusError>> {
        let (done, result) = mpsc::channel();
        if let Err(e) = self.command(Command::Close { timeout_s, done }) {
            let (done, result) = mpsc::channel();
            let _ = done.send(Err(e));
            return result;
        }
        result
    }

    fn command(&self, command: Command) -> Result<(), BusError> {
        self.commands.send(command).map_err(|_| BusError::Closed {
            bus: self.name.clone(),
            reason: "its I/O thread has ended".into(),
        })?;
        signal(self.wake.as_fd()).map_err(|error| BusError::Io {
            bus: self.name.clone(),
            error,
        })
    }
}

impl Drop for IoThread {
    /// Ends the thread (its bus is dropped with it) and waits for it.
    fn drop(&mut self) {
        let (commands, _) = mpsc::channel();
        drop(std::mem::replace(&mut self.commands, commands));
        let _ = signal(self.wake.as_fd());
        if let Some(handle) = self.handle.take() {
            let _ = handle.join();
        }
    }
}

/// The thread's side.
struct Worker {
    bus: Box<dyn Bus>,
    index: u8,
    offset_s: f64,
    events: Sender<Event>,
    queue: Receiver<Command>,
    wake: Arc<OwnedFd>,
    stats: Arc<Mutex<BusStats>>,
}

impl Worker {
    fn run(mut self) {
        let Some(socket) = self.bus.wait_fd().map(|fd| fd.as_raw_fd()) else {
            return;
        };
        // After a receive error the socket stays readable (a closed connection): the thread
        // then only serves commands, so that it does not spin reporting the same error.
        let mut reading = true;
        loop {
            let mut ready = [false; 2];
            // SAFETY: the socket belongs to `self.bus`, which lives as long as this loop.
            let socket_fd = unsafe { BorrowedFd::borrow_raw(socket) };
            let fds = [self.wake.as_fd(), socket_fd];
            let n = if reading { 2 } else { 1 };
            if let Err(error) = any_readable(&fds[..n], None, &mut ready[..n]) {
                let bus = self.bus.describe();
                let _ = self.events.send(Err(BusError::Io { bus, error }));
                return;
            }
            if ready[0] && !self.serve_commands() {
                return;
            }
            if ready[1] {
                reading = self.read_all();
            }
            *self.stats.lock().unwrap_or_else(PoisonError::into_inner) = self.bus.stats();
        }
    }

    /// Sends what is queued; false when the thread is to end.
    fn serve_commands(&mut self) -> bool {
        let _ = drain(self.wake.as_fd());
        loop {
            match self.queue.try_recv() {
                Ok(Command::Send(frame)) => {
                    if let Err(e) = self.bus.send(&frame) {
                        let _ = self.events.send(Err(e));
                    }
                }
                Ok(Command::Close { timeout_s, done }) => {
                    let _ = done.send(self.bus.close(timeout_s));
                    *self.stats.lock().unwrap_or_else(PoisonError::into_inner) = self.bus.stats();
                    return false;
                }
                Err(TryRecvError::Empty) => return true,
                Err(TryRecvError::Disconnected) => return false,
            }
        }
    }

    /// Reports every frame the bus has ready; false after a receive error.
    fn read_all(&mut self) -> bool {
        loop {
            let now_s = self.bus.now_s();
            match self.bus.recv_until(now_s) {
                Ok(Some(mut timed)) => {
                    timed.t_s += self.offset_s;
                    timed.rx_s += self.offset_s;
                    timed.bus = self.index;
                    if self.events.send(Ok(timed)).is_err() {
                        return false;
                    }
                }
                Ok(None) => return true,
                Err(e) => {
                    let _ = self.events.send(Err(e));
                    return false;
                }
            }
        }
    }
}

/// A non-blocking eventfd.
fn eventfd() -> std::io::Result<OwnedFd> {
    // SAFETY: eventfd takes an initial value and flags and returns a new descriptor or -1.
    let fd: RawFd = unsafe { libc::eventfd(0, libc::EFD_NONBLOCK | libc::EFD_CLOEXEC) };
    if fd < 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: `fd` is a fresh descriptor that nothing else owns.
    Ok(unsafe { OwnedFd::from_raw_fd(fd) })
}

/// Makes the eventfd readable.
fn signal(fd: BorrowedFd<'_>) -> std::io::Result<()> {
    let one: u64 = 1;
    // SAFETY: writes the 8 bytes of `one`, which outlives the call, to a valid descriptor.
    let rc = unsafe { libc::write(fd.as_raw_fd(), (&one as *const u64).cast(), 8) };
    if rc == 8 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Resets the eventfd's count to zero.
fn drain(fd: BorrowedFd<'_>) -> std::io::Result<()> {
    let mut count: u64 = 0;
    // SAFETY: reads at most 8 bytes into `count`, which outlives the call.
    let rc = unsafe { libc::read(fd.as_raw_fd(), (&mut count as *mut u64).cast(), 8) };
    if rc == 8 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// How long [`super::MultiBus::close`] waits for a thread beyond the bus's own close bound.
pub(super) const CLOSE_MARGIN: Duration = Duration::from_millis(500);
