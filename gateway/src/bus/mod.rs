//! One bus abstraction for every transport, chosen at run time from `--bus`.
//!
//! The control loop only ever talks to a [`Bus`]: it sends frames and waits for the next
//! received frame until an absolute deadline on the bus clock. On the embedded simulated
//! joint (`sim`) that clock is virtual and waiting advances the plant, so experiments are
//! fast and deterministic; on SocketCAN and socketcand it is the monotonic wall clock.

mod recording;
mod sim;
mod socketcan;
mod socketcand;
mod spec;
mod wall_clock;

pub use recording::RecordingBus;
pub use sim::{SimBus, SimDriver, SimSetup};
pub use socketcan::SocketCanBus;
pub use socketcand::SocketcandBus;
pub use spec::BusSpec;

use canjoint_protocol::Frame;
use canjoint_sim::plant::Truth;

/// Received frames carry their time on the bus clock (seconds since the bus was opened).
pub use canjoint_protocol::TimedFrame;

/// Whether the bus clock is simulated or the wall clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClockKind {
    /// Virtual time: waiting advances the simulation, no real time passes.
    Virtual,
    /// Monotonic wall clock.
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
    /// Sends that had to be retried (ENOBUFS on a full TX queue).
    pub tx_retries: u64,
}

/// Fatal bus conditions. Each ends the run with a safe stop.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// The controller went bus-off.
    #[error("bus-off on {bus}: the CAN controller stopped transmitting")]
    BusOff { bus: String },
    /// The kernel has no SocketCAN.
    #[error(
        "this kernel has no SocketCAN support (AF_CAN gives EAFNOSUPPORT, errno 97), so `{interface}` cannot be opened; use `--bus sim` for the embedded simulated joint or `--bus socketcand://127.0.0.1:29536/vcan0` with a socketcand server"
    )]
    NoSocketCan { interface: String },
    /// The transport was closed by the other side.
    #[error("bus {bus} closed: {reason}")]
    Closed { bus: String, reason: String },
    /// Any other I/O failure.
    #[error("bus {bus}: {error}")]
    Io {
        bus: String,
        /// Shown in the message, so deliberately not the error's `source` (no repeat in chains).
        error: std::io::Error,
    },
    /// A malformed `--bus` value or transport message.
    #[error("{0}")]
    Invalid(String),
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

    /// Whether the transport carries remote (RTR) frames (socketcand raw mode does not).
    fn carries_remote_frames(&self) -> bool {
        true
    }

    /// A short human-readable name, e.g. `sim`, `vcan0`, `socketcand://127.0.0.1:29536/vcan0`.
    fn describe(&self) -> String;

    /// Counters so far.
    fn stats(&self) -> BusStats;

    /// The simulated plant's ground truth for `node_id`, where the bus has one (only `sim`).
    fn truth(&self, _node_id: u8) -> Option<Truth> {
        None
    }

    /// A second, link-side encoder's `(position rad, velocity rad/s)` for `node_id`, where the
    /// bus can read one (the embedded sim always can; CANSimple has no message for it).
    fn link_encoder(&self, _node_id: u8) -> Option<(f64, f64)> {
        None
    }
}

/// Open the bus `spec` names; `sim` builds the embedded simulated joint's setup when the spec
/// is `sim` (and is not called otherwise).
pub fn open(spec: &BusSpec, sim: impl FnOnce() -> SimSetup) -> Result<Box<dyn Bus>, BusError> {
    Ok(match spec {
        BusSpec::Sim => Box::new(SimBus::new(&sim())?),
        BusSpec::SocketCan { interface } => Box::new(SocketCanBus::open(interface)?),
        BusSpec::Socketcand {
            host,
            port,
            channel,
        } => Box::new(SocketcandBus::connect(host, *port, channel)?),
    })
}

impl<B: Bus + ?Sized> Bus for Box<B> {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        (**self).send(frame)
    }
    fn recv_until(&mut self, deadline_s: f64) -> Result<Option<TimedFrame>, BusError> {
        (**self).recv_until(deadline_s)
    }
    fn now_s(&self) -> f64 {
        (**self).now_s()
    }
    fn clock(&self) -> ClockKind {
        (**self).clock()
    }
    fn carries_remote_frames(&self) -> bool {
        (**self).carries_remote_frames()
    }
    fn describe(&self) -> String {
        (**self).describe()
    }
    fn stats(&self) -> BusStats {
        (**self).stats()
    }
    fn truth(&self, node_id: u8) -> Option<Truth> {
        (**self).truth(node_id)
    }
    fn link_encoder(&self, node_id: u8) -> Option<(f64, f64)> {
        (**self).link_encoder(node_id)
    }
}
