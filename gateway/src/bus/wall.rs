//! What the wall-clock transports (SocketCAN, socketcand) share: a [`Port`] (the bus's name,
//! clock, counters and rate-limited error log) and one [`Bus`] implementation over any
//! [`Link`], served on the caller's thread: read what the socket already has, else sleep in
//! `ppoll` on it until a frame comes or the deadline passes; stamp each frame with the
//! transport's own receive time where it is plausible.

use std::io;
use std::os::fd::{AsFd, BorrowedFd};
use std::time::Instant;

use canjoint_protocol::{Frame, TimedFrame};

use super::clock::WallClock;
use super::wait::readable;
use super::{Bus, BusError, BusStats, ClockKind};
use crate::rate_limit::RateLimited;

/// A wall-clock bus's own state, whatever carries its frames.
#[derive(Debug)]
pub struct Port {
    name: String,
    clock: WallClock,
    stats: BusStats,
    events: RateLimited,
}

impl Port {
    /// A port named `name` (as errors and logs show it), its clock started now.
    pub(super) fn new(name: String) -> Self {
        Port {
            name,
            clock: WallClock::start(),
            stats: BusStats::default(),
            events: RateLimited::new(1.0),
        }
    }

    /// The bus's name.
    pub(super) fn name(&self) -> &str {
        &self.name
    }

    /// Seconds since the bus was opened.
    pub(super) fn now_s(&self) -> f64 {
        self.clock.now_s()
    }

    /// The counters, to count into.
    pub(super) fn stats_mut(&mut self) -> &mut BusStats {
        &mut self.stats
    }

    /// An I/O failure of this bus.
    pub(super) fn io_error(&self, error: io::Error) -> BusError {
        BusError::Io {
            bus: self.name.clone(),
            error,
        }
    }

    /// Counts an error event (a CAN error, a frame the bus could not decode) and logs it,
    /// at most once a second with the count of those not shown.
    pub(super) fn error_event(&mut self, what: &str) {
        self.stats.error_events += 1;
        self.warn(what);
    }

    /// Logs `what` at most once a second, with the count of those not shown.
    pub(super) fn warn(&mut self, what: &str) {
        if let Some(suppressed) = self.events.allow(self.clock.now_s()) {
            tracing::warn!(bus = %self.name, "{what} ({suppressed} more not shown)");
        }
    }
}

/// The transport's half of a wall-clock bus: its socket and how frames cross it.
pub trait Link: Send {
    /// The bus's state.
    fn port(&self) -> &Port;

    /// The bus's state, to count into.
    fn port_mut(&mut self) -> &mut Port;

    /// The socket that becomes readable when a frame arrives.
    fn fd(&self) -> BorrowedFd<'_>;

    /// Sends one frame.
    fn send_frame(&mut self, frame: &Frame) -> Result<(), BusError>;

    /// The next frame the socket already has, with the transport's Unix time of it, s;
    /// `None` when reading would block.
    fn poll_frame(&mut self) -> Result<Option<(Frame, f64)>, BusError>;

    /// Whether the transport carries remote (RTR) frames.
    fn carries_remote_frames(&self) -> bool {
        true
    }

    /// Ends the connection, everything sent delivered, within `timeout_s`.
    fn close(&mut self, _timeout_s: f64) -> Result<(), BusError> {
        Ok(())
    }
}

/// A wall-clock bus over `L`.
pub struct WallBus<L> {
    link: L,
}

impl<L: Link> WallBus<L> {
    pub(super) fn new(link: L) -> Self {
        WallBus { link }
    }
}

impl<L: Link> Bus for WallBus<L> {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        self.link.send_frame(frame)?;
        self.link.port_mut().stats.tx_frames += 1;
        Ok(())
    }

    fn recv_until(&mut self, deadline_s: f64) -> Result<Option<TimedFrame>, BusError> {
        let deadline: Instant = self.link.port().clock.instant_at(deadline_s);
        loop {
            if let Some((frame, unix_s)) = self.link.poll_frame()? {
                let port = self.link.port_mut();
                let rx_s = port.clock.now_s();
                port.stats.rx_frames += 1;
                return Ok(Some(TimedFrame {
                    t_s: port.clock.stamp(unix_s, rx_s),
                    rx_s,
                    bus: 0,
                    frame,
                }));
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
            let ready = readable(self.link.fd(), deadline)
                .map_err(|error| self.link.port().io_error(error))?;
            if !ready {
                return Ok(None);
            }
        }
    }

    fn now_s(&self) -> f64 {
        self.link.port().now_s()
    }

    fn clock(&self) -> ClockKind {
        ClockKind::Wall
    }

    fn unix_epoch_s(&self) -> f64 {
        self.link.port().clock.unix_epoch_s()
    }

    fn carries_remote_frames(&self) -> bool {
        self.link.carries_remote_frames()
    }

    fn describe(&self) -> String {
        self.link.port().name.clone()
    }

    fn stats(&self) -> BusStats {
        self.link.port().stats
    }

    fn wait_fd(&self) -> Option<BorrowedFd<'_>> {
        Some(self.link.fd())
    }

    fn close(&mut self, timeout_s: f64) -> Result<(), BusError> {
        self.link.close(timeout_s)
    }
}

impl<L: Link> AsFd for WallBus<L> {
    fn as_fd(&self) -> BorrowedFd<'_> {
        self.link.fd()
    }
}
