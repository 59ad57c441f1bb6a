//! Several buses as one (an arm whose joints sit on `can0` and `can1`, or on two socketcand
//! channels), each with an I/O thread of its own ([`super::io_thread`]): each frame the host
//! sends goes to the thread of the bus of the drive it is addressed to, and every frame read
//! on any bus reaches the control loop through one channel, in the joined clock's time. The
//! joined clock is the first bus's; the others' times are shifted by the difference of their
//! clocks, measured when the buses are joined.

use std::sync::mpsc::{self, Receiver, RecvTimeoutError, TryRecvError};
use std::time::{Duration, Instant};

use canjoint_protocol::{DriveProtocol, Frame, TimedFrame};

use super::clock::read_with_instant;
use super::io_thread::{CLOSE_MARGIN, Event, IoThread};
use super::{Bus, BusError, BusStats, ClockKind, JoinProblem, MAX_BUSES};

/// One bus and the drives on it.
pub struct Member {
    /// The bus.
    pub bus: Box<dyn Bus>,
    /// The drives it carries.
    pub nodes: Vec<u8>,
    /// The protocol they speak (which says whom a frame is addressed to).
    pub protocol: DriveProtocol,
}

/// A member's routing, kept on the control thread.
struct Route {
    nodes: Vec<u8>,
    protocol: DriveProtocol,
    io: IoThread,
}

/// Several wall-clock buses behind one [`Bus`].
pub struct MultiBus {
    routes: Vec<Route>,
    events: Receiver<Event>,
    /// Bus time 0 of the joined clock.
    epoch: Instant,
    unix_epoch_s: f64,
    remote_frames: bool,
    fd: bool,
}

impl MultiBus {
    /// The buses, each with its drives and their protocol, whose addressing routes the frames.
    /// Every member must run on the wall clock and say which socket to wait on.
    pub fn new(members: Vec<Member>) -> Result<Self, BusError> {
        if members.is_empty() {
            return Err(BusError::Join(JoinProblem::NoBuses));
        }
        for m in &members {
            if m.bus.clock() != ClockKind::Wall || m.bus.wait_fd().is_none() {
                return Err(BusError::Join(JoinProblem::NotJoinable(m.bus.describe())));
            }
        }
        for (i, m) in members.iter().enumerate() {
            for n in &m.nodes {
                if let Some(other) = members[..i].iter().find(|o| o.nodes.contains(n)) {
                    return Err(BusError::Join(JoinProblem::NodeOnTwoBuses {
                        node: *n,
                        first: other.bus.describe(),
                        second: m.bus.describe(),
                    }));
                }
            }
        }
        // Each clock read beside ours at one instant (a preemption between two readings
        // would shift a bus's frames by a time slice against the others').
        let (at, first_s) = read_with_instant(|| members[0].bus.now_s());
        let epoch = at - Duration::from_secs_f64(first_s);
        let unix_epoch_s = members[0].bus.unix_epoch_s();
        let remote_frames = members.iter().all(|m| m.bus.carries_remote_frames());
        let fd = members.iter().all(|m| m.bus.carries_fd());
        let (events_tx, events) = mpsc::channel();
        if members.len() > MAX_BUSES {
            return Err(BusError::Join(JoinProblem::TooMany(members.len())));
        }
        let routes = members
            .into_iter()
            .zip(0u8..)
            .map(|(m, index)| {
                let (at, bus_s) = read_with_instant(|| m.bus.now_s());
                let offset_s = at.saturating_duration_since(epoch).as_secs_f64() - bus_s;
                Ok(Route {
                    io: IoThread::spawn(m.bus, index, offset_s, events_tx.clone())?,
                    nodes: m.nodes,
                    protocol: m.protocol,
                })
            })
            .collect::<Result<Vec<_>, BusError>>()?;
        Ok(MultiBus {
            routes,
            events,
            epoch,
            unix_epoch_s,
            remote_frames,
            fd,
        })
    }

    /// The route of the drive `frame` is addressed to.
    fn route_of_frame(&self, frame: &Frame) -> Option<usize> {
        self.routes.iter().position(|r| {
            r.protocol
                .addressee(frame)
                .is_some_and(|n| r.nodes.contains(&n))
        })
    }

    fn route_of(&self, node_id: u8) -> Option<&Route> {
        self.routes.iter().find(|r| r.nodes.contains(&node_id))
    }

    fn all_closed(&self) -> BusError {
        BusError::Closed {
            bus: self.describe(),
            reason: "every bus's I/O thread has ended".into(),
        }
    }
}

impl Bus for MultiBus {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        let route = self
            .route_of_frame(frame)
            .ok_or_else(|| BusError::NoRoute {
                frame: canjoint_protocol::candump::frame_text(frame).to_string(),
                bus: self.describe(),
            })?;
        self.routes[route].io.send(frame)
    }

    fn recv_until(&mut self, deadline_s: f64) -> Result<Option<TimedFrame>, BusError> {
        let left_s = deadline_s - self.now_s();
        let event = if left_s > 0.0 {
            match self.events.recv_timeout(Duration::from_secs_f64(left_s)) {
                Ok(event) => event,
                Err(RecvTimeoutError::Timeout) => return Ok(None),
                Err(RecvTimeoutError::Disconnected) => return Err(self.all_closed()),
            }
        } else {
            match self.events.try_recv() {
                Ok(event) => event,
                Err(TryRecvError::Empty) => return Ok(None),
                Err(TryRecvError::Disconnected) => return Err(self.all_closed()),
            }
        };
        event.map(Some)
    }

    fn now_s(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    fn clock(&self) -> ClockKind {
        ClockKind::Wall
    }

    fn unix_epoch_s(&self) -> f64 {
        self.unix_epoch_s
    }

    fn carries_remote_frames(&self) -> bool {
        self.remote_frames
    }

    fn carries_fd(&self) -> bool {
        self.fd
    }

    fn describe(&self) -> String {
        self.routes
            .iter()
            .map(|r| r.io.name())
            .collect::<Vec<_>>()
            .join(" + ")
    }

    fn stats(&self) -> BusStats {
        self.routes
            .iter()
            .map(|r| r.io.stats())
            .fold(BusStats::default(), |a, b| a.sum(&b))
    }

    /// Closes every bus at once, each on its own thread.
    fn close(&mut self, timeout_s: f64) -> Result<(), BusError> {
        let pending: Vec<_> = self
            .routes
            .iter()
            .map(|r| (r.io.name().to_owned(), r.io.start_close(timeout_s)))
            .collect();
        let deadline = Instant::now() + Duration::from_secs_f64(timeout_s.max(0.0)) + CLOSE_MARGIN;
        let mut first_error = None;
        for (bus, result) in pending {
            let left = deadline.saturating_duration_since(Instant::now());
            let outcome = match result.recv_timeout(left) {
                Ok(outcome) => outcome,
                Err(RecvTimeoutError::Timeout) => Err(BusError::Timeout {
                    bus,
                    what: "closing".into(),
                    limit_s: timeout_s,
                }),
                Err(RecvTimeoutError::Disconnected) => Err(BusError::Closed {
                    bus,
                    reason: "its I/O thread ended before closing it".into(),
                }),
            };
            if let Err(e) = outcome {
                first_error.get_or_insert(e);
            }
        }
        first_error.map_or(Ok(()), Err)
    }

    fn bus_of(&self, node_id: u8) -> String {
        self.route_of(node_id)
            .map_or_else(|| self.describe(), |r| r.io.name().to_owned())
    }

    fn bus_index_of(&self, node_id: u8) -> u8 {
        self.routes
            .iter()
            .zip(0u8..)
            .find_map(|(r, index)| r.nodes.contains(&node_id).then_some(index))
            .unwrap_or(0)
    }

    fn bus_index_of_frame(&self, frame: &Frame) -> u8 {
        self.route_of_frame(frame).map_or(0, |k| k as u8)
    }

    fn make_io_realtime(&self, priority: i32) -> std::io::Result<()> {
        self.routes
            .iter()
            .try_for_each(|r| r.io.make_realtime(priority))
    }
}
