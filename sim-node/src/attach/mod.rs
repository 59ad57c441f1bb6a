//! Wall-clock attachments for the `sim-node` binary: a realtime runner thread
//! ([`realtime`], timed by [`clock`]) that steps a [`crate::virtual_bus::VirtualBus`] by
//! elapsed monotonic time, and the transports that carry its frames: a socketcand raw-mode
//! TCP server ([`socketcand`] for the handshake, [`raw`] for the clients in raw mode, which
//! the runner serves itself) and a SocketCAN interface ([`socketcan`]). Each client's share
//! of the bus is in [`credit`]; the counters, and the rate-limited warnings that go with
//! them, are in [`stats`].
//!
//! The transports and the runner meet in a [`BusLink`] (the transports' end, cheap to clone)
//! and a [`Hub`] (the runner's end):
//! - a socketcand connection that has finished its handshake is handed to the runner as a
//!   [`raw::RawClient`]; from then on the runner thread reads its `< send >`s and writes it
//!   the bus frames right after the step that produced them, with no other thread involved;
//! - host frames from elsewhere (SocketCAN, or a socketcand client before raw mode) reach the
//!   runner through a bounded queue (`BusLink::send`, crate-internal);
//! - the SocketCAN transport hears the nodes' frames through a bounded tap ([`Hub::tap`]).
//!
//! Every host frame goes to the nodes and to every other client, never back to its sender
//! (as on a real bus without loopback). Every queue is bounded (the hand-over of clients by
//! the connection cap), and nothing on the runner's path ever blocks: what does not fit is
//! dropped and counted in [`ServerStats`].

pub mod clock;
pub mod credit;
pub mod raw;
pub mod realtime;
pub mod socketcan;
pub mod socketcand;
pub mod stats;

use std::sync::{Arc, mpsc};

use canjoint_protocol::Frame;

pub use stats::ServerStats;

/// Host frames waiting for the runner (SocketCAN, socketcand before raw mode).
const HOST_QUEUE: usize = 1024;
/// Node frames waiting for the SocketCAN transport (≈ 0.3 s of one node's 3 kHz stream).
const TAP_QUEUE: usize = 1024;

/// Who put a frame on the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Origin {
    /// An emulated node.
    Node,
    /// A transport client, by its connection number.
    Client(u64),
}

/// What went on the bus.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OnWire {
    /// A frame as it left the wire (after any injected corruption).
    Frame(Frame),
    /// A controller event (bus-off, restart) with these error class bits, which SocketCAN
    /// reports as an error frame.
    Error(u32),
}

/// A frame or controller event seen on the bus.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BusEvent {
    /// What it was.
    pub what: OnWire,
    /// Unix time at which it was on the bus, s.
    pub unix_s: f64,
    /// Who sent it; the tap ([`Hub::tap`]) only ever carries [`Origin::Node`].
    pub origin: Origin,
}

/// Deliberate departures from the default server behaviour, for tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Quirk {
    /// Behave like linux-can's socketcand daemon when a client closes: each step, the
    /// client's bus frames are written before its input is read (once), and a connection
    /// found reset or at its end is dropped with whatever input the server has not read yet.
    /// A client that closes right after writing can lose its last frames; one that shuts down
    /// its write side and reads until the server closes cannot.
    ResetOnClose,
}

/// Why a host frame did not reach the runner.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub(crate) enum SendError {
    #[error("the runner's queue is full")]
    Full,
    #[error("the runner has stopped")]
    Gone,
}

/// A client opened a channel this server does not have.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("no channel {name}: this server has {channels}")]
pub(crate) struct NoChannel {
    /// The channel the client named.
    name: String,
    /// The server's channels, comma-separated.
    channels: String,
}

/// The transports' end of the plumbing.
#[derive(Debug, Clone)]
pub struct BusLink {
    to_bus: mpsc::SyncSender<(Frame, Origin, usize)>,
    clients: mpsc::Sender<raw::RawClient>,
    stats: Arc<ServerStats>,
    channels: Arc<Vec<String>>,
}

/// The runner's end of the plumbing.
#[derive(Debug)]
pub struct Hub {
    pub(crate) from_hosts: mpsc::Receiver<(Frame, Origin, usize)>,
    pub(crate) clients: mpsc::Receiver<raw::RawClient>,
    pub(crate) tap: Option<tokio::sync::mpsc::Sender<BusEvent>>,
    pub(crate) stats: Arc<ServerStats>,
}

impl BusLink {
    /// A link and the hub that [`realtime::Runner::start`] takes, with fresh counters, for
    /// one bus: a client may open it under any channel name.
    pub fn new() -> (Self, Hub) {
        Self::with_channels(Vec::new())
    }

    /// The same for several buses, one per channel name (index `k`: the runner's bus `k`); a
    /// client must open one of them by name.
    pub fn with_channels(channels: Vec<String>) -> (Self, Hub) {
        let (to_bus, from_hosts) = mpsc::sync_channel(HOST_QUEUE);
        let (clients_tx, clients_rx) = mpsc::channel();
        let stats = Arc::new(ServerStats::default());
        let link = BusLink {
            to_bus,
            clients: clients_tx,
            stats: Arc::clone(&stats),
            channels: Arc::new(channels),
        };
        let hub = Hub {
            from_hosts,
            clients: clients_rx,
            tap: None,
            stats,
        };
        (link, hub)
    }

    /// The bus of the channel a client opened; the error names the channels there are.
    pub(crate) fn channel(&self, name: &str) -> Result<usize, NoChannel> {
        if self.channels.is_empty() {
            return Ok(0);
        }
        self.channels
            .iter()
            .position(|c| c == name)
            .ok_or_else(|| NoChannel {
                name: name.to_owned(),
                channels: self.channels.join(", "),
            })
    }

    /// Puts a host frame on channel `channel`'s bus (at the runner's next step), without waiting.
    pub(crate) fn send(
        &self,
        frame: Frame,
        origin: Origin,
        channel: usize,
    ) -> Result<(), SendError> {
        self.to_bus
            .try_send((frame, origin, channel))
            .map_err(|err| match err {
                mpsc::TrySendError::Full(_) => SendError::Full,
                mpsc::TrySendError::Disconnected(_) => SendError::Gone,
            })
    }

    /// Hands a raw-mode client to the runner; `false` if the runner has stopped.
    pub fn register(&self, client: raw::RawClient) -> bool {
        self.clients.send(client).is_ok()
    }

    /// The counters of this server.
    pub fn stats(&self) -> &Arc<ServerStats> {
        &self.stats
    }
}

impl Hub {
    /// The nodes' frames, for a transport that the runner does not serve itself (SocketCAN).
    /// Bounded: frames that do not fit are dropped and counted as
    /// [`ServerStats::dropped_full`]. Replaces an earlier tap.
    pub fn tap(&mut self) -> tokio::sync::mpsc::Receiver<BusEvent> {
        let (tx, rx) = tokio::sync::mpsc::channel(TAP_QUEUE);
        self.tap = Some(tx);
        rx
    }

    /// The counters of this server.
    pub fn stats(&self) -> &Arc<ServerStats> {
        &self.stats
    }
}
