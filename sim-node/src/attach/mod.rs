//! Wall-clock attachments for the `sim-node` binary: a realtime runner thread
//! ([`realtime`]) that steps a [`crate::virtual_bus::VirtualBus`] by elapsed monotonic time,
//! and the transports that carry its frames: a socketcand raw-mode TCP server
//! ([`socketcand`]) and a SocketCAN interface ([`socketcan`]).
//!
//! The runner and the transports meet in a [`BusLink`]: host frames go to the runner over a
//! channel; everything seen on the bus (node frames and host frames) is broadcast to every
//! transport client with its Unix time, tagged with the client it came from so that nobody
//! hears its own frames back (as on a real bus without loopback).

pub mod realtime;
pub mod socketcan;
pub mod socketcand;

use std::sync::mpsc;

use canjoint_protocol::Frame;
use tokio::sync::broadcast;

/// Who put a frame on the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Origin {
    /// An emulated node.
    Node,
    /// A transport client, by its connection number.
    Client(u64),
}

/// A frame seen on the bus.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BusEvent {
    pub frame: Frame,
    /// Unix time at which it was on the bus, s.
    pub unix_s: f64,
    pub origin: Origin,
}

/// Capacity of the broadcast channel, frames (≈ 1 s of a 1 kHz stream of 3 frames per node).
const BROADCAST_CAPACITY: usize = 4096;

/// The runner's end and the transports' end of the frame plumbing.
#[derive(Debug, Clone)]
pub struct BusLink {
    /// Host frames to the nodes, with their origin.
    pub to_bus: mpsc::Sender<(Frame, Origin)>,
    /// Every frame on the bus.
    pub events: broadcast::Sender<BusEvent>,
}

impl BusLink {
    /// A link and the receiver of host frames that the runner takes.
    pub fn new() -> (Self, mpsc::Receiver<(Frame, Origin)>) {
        let (to_bus, from_hosts) = mpsc::channel();
        let (events, _) = broadcast::channel(BROADCAST_CAPACITY);
        (BusLink { to_bus, events }, from_hosts)
    }
}
