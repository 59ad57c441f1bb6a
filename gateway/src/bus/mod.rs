//! One bus abstraction for every transport, chosen at run time from `--bus`.
//!
//! A [`Bus`] only moves frames: it sends them and waits for the next received frame until an
//! absolute deadline on its clock, each with its timestamps. On the embedded simulated joint
//! (`sim`, feature `sim`) that clock is virtual and waiting advances the plant, so experiments
//! are fast and deterministic; on SocketCAN and socketcand it is the monotonic wall clock.
//!
//! A wall-clock transport does its I/O on the caller's thread (the control thread): it
//! sleeps in `ppoll` on the socket until a frame arrives or the deadline passes, reads, and
//! writes its command on the same thread. One wake-up per cycle, no hand-over between
//! threads: under load every hand-over is a scheduling delay of its own. Several buses
//! ([`MultiBus`], an arm on `can0` and `can1`) get one I/O thread each, so that one bus's
//! stall (a full transmit queue, a slow server) delays no other bus; the control thread
//! waits on the one channel they all report to.
//!
//! What only a simulator knows (its plant's true friction, a link-side encoder) is not part
//! of this trait; it reaches the experiments through [`crate::probe::Probe`].

mod clock;
mod io_thread;
mod listen;
mod multi;

#[cfg(feature = "sim")]
pub mod sim;
mod socketcan;
mod socketcand;
mod spec;
mod wait;
mod wall;

pub use listen::{listen, listen_on};
pub use multi::{Member, MultiBus};
pub use socketcan::SocketCanBus;
pub use socketcand::SocketcandBus;
pub use spec::BusSpec;
pub use wait::set_fine_timer_slack;

use std::os::fd::BorrowedFd;

use canjoint_protocol::{Frame, TimedFrame};

use crate::Interrupt;

/// An open bus and, on the embedded sim, its probe.
pub type BusAndProbe = (Box<dyn Bus>, Option<Box<dyn crate::probe::Probe>>);

/// The most buses one server joins (an arm on `can0` … `can15`).
pub const MAX_BUSES: usize = 16;

/// Whether the bus clock is simulated or the wall clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
#[non_exhaustive]
pub enum ClockKind {
    /// Virtual time: waiting advances the simulation, no real time passes.
    Virtual,
    /// Monotonic wall clock (also a simulation paced to real time).
    Wall,
}

/// Traffic and error counters of a bus.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct BusStats {
    /// Frames sent by us.
    pub tx_frames: u64,
    /// Frames received.
    pub rx_frames: u64,
    /// Error frames or error events reported by the transport (non-fatal ones included).
    pub error_events: u64,
    /// Malformed messages from the transport (a socketcand server's garbled lines).
    pub stream_errors: u64,
    /// Sends that had to be retried (ENOBUFS on a full TX queue).
    pub tx_retries: u64,
    /// The last CAN error frame (or socketcand error report), by name.
    pub last_error: Option<CanErrorReport>,
}

/// One CAN error frame as the controller reported it: its class bits and data bytes.
/// Serialises as the names of what it reports (`"error-passive, error counters tx 128 rx 0"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CanErrorReport {
    /// The error class bits of the frame's id (CAN_ERR_MASK).
    pub class: u32,
    /// Its data bytes (controller state, protocol error location, counters).
    pub data: [u8; 8],
}

impl CanErrorReport {
    /// What the frame reports, by name.
    pub fn names(&self) -> String {
        ::socketcan::CanErrorFrame::new_error(self.class, &self.data)
            .map(|frame| self::socketcan::error_names(&frame.into_error()))
            .unwrap_or_else(|_| format!("error class 0x{:X}", self.class))
    }
}

impl serde::Serialize for CanErrorReport {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.names())
    }
}

impl BusStats {
    /// Both counts added (several buses).
    pub fn sum(&self, other: &BusStats) -> BusStats {
        BusStats {
            tx_frames: self.tx_frames + other.tx_frames,
            rx_frames: self.rx_frames + other.rx_frames,
            error_events: self.error_events + other.error_events,
            stream_errors: self.stream_errors + other.stream_errors,
            tx_retries: self.tx_retries + other.tx_retries,
            last_error: other.last_error.or(self.last_error),
        }
    }
}

/// Fatal bus conditions. Each ends the run with a safe stop (as far as the bus still works).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BusError {
    /// The controller went bus-off.
    #[error("bus-off on {bus}: the CAN controller stopped transmitting")]
    BusOff {
        /// The bus.
        bus: String,
    },
    /// The kernel has no SocketCAN.
    #[error(
        "this kernel has no SocketCAN support (AF_CAN gives EAFNOSUPPORT, errno 97), so `{interface}` cannot be opened; use `sim` for the embedded simulated joint or `socketcand://127.0.0.1:29536/vcan0` with a socketcand server"
    )]
    NoSocketCan {
        /// The interface asked for.
        interface: String,
    },
    /// The transport was closed by the other side.
    #[error("bus {bus} closed: {reason}")]
    Closed {
        /// The bus.
        bus: String,
        /// Why.
        reason: String,
    },
    /// A step that has a time bound did not complete within it.
    #[error("bus {bus}: {what} did not complete within {limit_s} s")]
    Timeout {
        /// The bus.
        bus: String,
        /// What took too long.
        what: String,
        /// The bound, s.
        limit_s: f64,
    },
    /// A stop request (signal) came while waiting on the bus.
    #[error("interrupted ({signal}) while {what}")]
    Interrupted {
        /// The signal.
        signal: &'static str,
        /// What the bus was doing.
        what: String,
    },
    /// The server at the other end does not follow the socketcand handshake.
    #[error("bus {bus}: the socketcand handshake failed: {reason}")]
    Handshake {
        /// The bus.
        bus: String,
        /// What the server said instead.
        reason: String,
    },
    /// Any other I/O failure.
    #[error("bus {bus}: {error}")]
    Io {
        /// The bus.
        bus: String,
        /// Shown in the message, so deliberately not the error's `source` (no repeat in chains).
        error: std::io::Error,
    },
    /// A malformed bus specification.
    #[error("--bus `{spec}`: {problem}")]
    BadSpec {
        /// The specification as given.
        spec: String,
        /// What is wrong with it.
        problem: SpecProblem,
    },
    /// A bus specification of no known kind.
    #[error(
        "--bus `{spec}` is neither `sim` (or `sim/CHANNEL`), a SocketCAN interface name (can0, vcan0) nor socketcand://HOST:PORT/CHANNEL"
    )]
    UnknownSpec {
        /// The specification as given.
        spec: String,
    },
    /// The embedded sim asked for as a wall-clock bus.
    #[error("`sim` is the embedded simulator, not a wall-clock bus")]
    NotWallClock,
    /// The embedded sim asked for of a gateway built without it.
    #[error(
        "--bus sim: this gateway was built without the embedded simulated joint (the `sim` feature)"
    )]
    NoSim,
    /// A frame the transport cannot encode.
    #[error("{frame}: {error}")]
    Unencodable {
        /// The frame, as cansend text.
        frame: String,
        /// Why.
        error: canjoint_protocol::ProtocolError,
    },
    /// A remote (RTR) frame on a transport without them.
    #[error(
        "{bus}: socketcand raw mode has no remote (RTR) frames, so the request for id 0x{id} cannot be sent; use the drive's cyclic feedback or, on fw 0.5 drives, a zero-length data frame"
    )]
    NoRemoteFrames {
        /// The bus.
        bus: String,
        /// The request's CAN id.
        id: canjoint_protocol::CanId,
    },
    /// A CAN FD frame on a transport or interface without FD.
    #[error("{bus}: {reason}, so the CAN FD frame for id 0x{id} cannot be sent")]
    NoFdFrames {
        /// The bus.
        bus: String,
        /// Why it carries no FD.
        reason: &'static str,
        /// The frame's CAN id.
        id: canjoint_protocol::CanId,
    },
    /// Buses joined into one that cannot be.
    #[error("{0}")]
    Join(JoinProblem),
    /// A frame addressed to no drive of the joined buses.
    #[error("{frame} is for no drive on {bus}: nothing to send it on")]
    NoRoute {
        /// The frame, as cansend text.
        frame: String,
        /// The joined buses.
        bus: String,
    },
    /// The embedded simulator could not be set up.
    #[cfg(feature = "sim")]
    #[error(transparent)]
    Sim(#[from] sim::SimSetupError),
}

/// What is wrong with a `--bus` specification.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum SpecProblem {
    /// `sim/CHANNEL` with a channel that is no interface name.
    #[error("channel `{0}` is not an interface name; expected sim/CHANNEL, e.g. sim/can1")]
    SimChannel(String),
    /// A socketcand address without its channel.
    #[error("no /CHANNEL; {SOCKETCAND_FORM}")]
    NoChannel,
    /// A socketcand address without its port.
    #[error("no :PORT; {SOCKETCAND_FORM}")]
    NoPort,
    /// A port that is no number in range.
    #[error("port `{0}` is not a number in 1..=65535; {SOCKETCAND_FORM}")]
    BadPort(String),
    /// Port 0.
    #[error("port 0; {SOCKETCAND_FORM}")]
    PortZero,
    /// No host.
    #[error("empty host; {SOCKETCAND_FORM}")]
    EmptyHost,
    /// A socketcand channel that is no interface name.
    #[error("channel `{0}` is not an interface name; {SOCKETCAND_FORM}")]
    SocketcandChannel(String),
}

/// The form of a socketcand specification, for a refusal.
const SOCKETCAND_FORM: &str =
    "expected socketcand://HOST:PORT/CHANNEL, e.g. socketcand://127.0.0.1:29536/vcan0";

/// Why buses cannot be joined into one.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum JoinProblem {
    /// No bus at all.
    #[error("no bus to join")]
    NoBuses,
    /// A bus that cannot be waited on beside others.
    #[error("{0} cannot be joined with other buses: only SocketCAN and socketcand buses can")]
    NotJoinable(String),
    /// One node on two buses.
    #[error(
        "node {node} is on both {first} and {second}: node ids must differ across the buses of one server"
    )]
    NodeOnTwoBuses {
        /// The node.
        node: u8,
        /// One bus.
        first: String,
        /// The other.
        second: String,
    },
    /// More buses than one server joins.
    #[error("{0} buses: one server joins at most {MAX_BUSES}")]
    TooMany(usize),
    /// The embedded sim beside other buses.
    #[error(
        "the embedded sim (`sim`, `sim/CHANNEL`) cannot share an arm with other buses: put every joint on it, or none"
    )]
    SimAndOthers,
}

/// A CAN transport as the control loop sees it.
pub trait Bus: Send {
    /// Queue one frame for transmission.
    fn send(&mut self, frame: &Frame) -> Result<(), BusError>;

    /// Wait for the next received frame until `deadline_s` on the bus clock.
    /// Returns `Ok(None)` when the deadline passes first.
    fn recv_until(&mut self, deadline_s: f64) -> Result<Option<TimedFrame>, BusError>;

    /// The bus clock in seconds since the bus was opened.
    fn now_s(&self) -> f64;

    /// Virtual or wall clock.
    fn clock(&self) -> ClockKind;

    /// Unix time at bus time 0, s (0 on a virtual clock): for logs in Unix time.
    fn unix_epoch_s(&self) -> f64 {
        0.0
    }

    /// Whether the transport carries CAN FD frames (the embedded sim does; socketcand's
    /// protocol has none, and SocketCAN interfaces are opened as classic sockets).
    fn carries_fd(&self) -> bool {
        false
    }

    /// Whether the transport carries remote (RTR) frames (socketcand raw mode does not).
    fn carries_remote_frames(&self) -> bool {
        true
    }

    /// A short human-readable name, e.g. `sim`, `vcan0`, `socketcand://127.0.0.1:29536/vcan0`.
    fn describe(&self) -> String;

    /// Counters so far.
    fn stats(&self) -> BusStats;

    /// The socket that becomes readable when a frame arrives, for a wait across several buses
    /// (`None`: this bus cannot be joined with others).
    fn wait_fd(&self) -> Option<BorrowedFd<'_>> {
        None
    }

    /// Gives the bus's own I/O threads, if it has any, SCHED_FIFO at `priority` (the control
    /// thread's, once it runs real-time).
    fn make_io_realtime(&self, _priority: i32) -> std::io::Result<()> {
        Ok(())
    }

    /// The index of the bus that carries node `node_id`, as its frames'
    /// [`TimedFrame::bus`] says (one bus: 0).
    fn bus_index_of(&self, _node_id: u8) -> u8 {
        0
    }

    /// The index of the bus a frame the host sends goes out on (one bus: 0).
    fn bus_index_of_frame(&self, _frame: &Frame) -> u8 {
        0
    }

    /// The name of the bus that carries node `node_id` (one bus: this one).
    fn bus_of(&self, _node_id: u8) -> String {
        self.describe()
    }

    /// Ends the connection so that everything sent has reached the bus before it closes,
    /// waiting at most `timeout_s` (socketcand: shut down the write side, read until the
    /// server closes, then close). After this, the bus sends nothing.
    fn close(&mut self, _timeout_s: f64) -> Result<(), BusError> {
        Ok(())
    }
}

/// A bus that wraps another (a recorder, a tap) and changes only what it sends or receives:
/// every other question goes to the bus inside. Implement this, not [`Bus`], for a wrapper:
/// every `Decorator` is a [`Bus`].
pub trait Decorator: Send {
    /// The bus inside.
    type Inner: Bus + ?Sized;

    /// The bus inside.
    fn inner(&self) -> &Self::Inner;

    /// The bus inside, to send and receive on.
    fn inner_mut(&mut self) -> &mut Self::Inner;

    /// [`Bus::send`]: the inner bus's, unless the wrapper adds to it.
    fn send_frame(&mut self, frame: &Frame) -> Result<(), BusError> {
        self.inner_mut().send(frame)
    }

    /// [`Bus::recv_until`]: the inner bus's, unless the wrapper adds to it.
    fn recv_frame_until(&mut self, deadline_s: f64) -> Result<Option<TimedFrame>, BusError> {
        self.inner_mut().recv_until(deadline_s)
    }
}

impl<D: Decorator> Bus for D {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        self.send_frame(frame)
    }
    fn recv_until(&mut self, deadline_s: f64) -> Result<Option<TimedFrame>, BusError> {
        self.recv_frame_until(deadline_s)
    }
    fn now_s(&self) -> f64 {
        self.inner().now_s()
    }
    fn clock(&self) -> ClockKind {
        self.inner().clock()
    }
    fn unix_epoch_s(&self) -> f64 {
        self.inner().unix_epoch_s()
    }
    fn carries_remote_frames(&self) -> bool {
        self.inner().carries_remote_frames()
    }
    fn carries_fd(&self) -> bool {
        self.inner().carries_fd()
    }
    fn describe(&self) -> String {
        self.inner().describe()
    }
    fn stats(&self) -> BusStats {
        self.inner().stats()
    }
    fn wait_fd(&self) -> Option<BorrowedFd<'_>> {
        self.inner().wait_fd()
    }
    fn bus_of(&self, node_id: u8) -> String {
        self.inner().bus_of(node_id)
    }
    fn make_io_realtime(&self, priority: i32) -> std::io::Result<()> {
        self.inner().make_io_realtime(priority)
    }
    fn bus_index_of(&self, node_id: u8) -> u8 {
        self.inner().bus_index_of(node_id)
    }
    fn bus_index_of_frame(&self, frame: &Frame) -> u8 {
        self.inner().bus_index_of_frame(frame)
    }
    fn close(&mut self, timeout_s: f64) -> Result<(), BusError> {
        self.inner_mut().close(timeout_s)
    }
}

/// A boxed bus is the bus in the box.
impl<B: Bus + ?Sized> Decorator for Box<B> {
    type Inner = B;
    fn inner(&self) -> &B {
        self
    }
    fn inner_mut(&mut self) -> &mut B {
        self
    }
}

/// Open a wall-clock bus: a SocketCAN interface or a socketcand server. Every wait during the
/// open is bounded and honours `interrupt`. (`sim` is opened by [`sim::SimBus`], which needs
/// the simulator's setup.)
pub fn open_wall_clock(spec: &BusSpec, interrupt: &Interrupt) -> Result<Box<dyn Bus>, BusError> {
    Ok(match spec {
        BusSpec::Sim | BusSpec::SimChannel { .. } => {
            return Err(BusError::NotWallClock);
        }
        BusSpec::SocketCan { interface } => Box::new(SocketCanBus::open(interface)?),
        BusSpec::Socketcand {
            host,
            port,
            channel,
        } => Box::new(SocketcandBus::connect(host, *port, channel, interrupt)?),
    })
}
