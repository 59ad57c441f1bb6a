//! Several buses as one (an arm whose joints sit on `can0` and `can1`, or on two socketcand
//! channels): each frame the host sends goes to the bus of the drive it is addressed to, and
//! the loop's wait covers every bus at once — one `ppoll` over all their sockets, on the loop's
//! own thread, so a frame is still read by the thread that acts on it and a command reaches
//! its socket without a hop through another thread. Times are the first bus's: the others'
//! are shifted by the difference of their clocks' epochs.

use std::os::fd::{AsRawFd, BorrowedFd};
use std::time::{Duration, Instant};

use canjoint_protocol::{DriveProtocol, Frame, TimedFrame};

use super::{Bus, BusError, BusStats, ClockKind};

/// One bus and the drives on it.
pub struct Member {
    /// The bus.
    pub bus: Box<dyn Bus>,
    /// The drives it carries.
    pub nodes: Vec<u8>,
    /// The protocol they speak (which says whom a frame is addressed to).
    pub protocol: DriveProtocol,
}

/// Several wall-clock buses behind one [`Bus`].
pub struct MultiBus {
    members: Vec<Member>,
    /// Added to member `k`'s times to make them the first member's.
    offset_s: Vec<f64>,
    /// The member read first next time (no bus starves the others).
    next: usize,
}

impl MultiBus {
    /// The buses, each with its drives and their protocol, whose addressing routes the frames.
    /// Every member must run on the wall clock and say which socket to wait on.
    pub fn new(members: Vec<Member>) -> Result<Self, BusError> {
        if members.is_empty() {
            return Err(BusError::Invalid("no bus to join".into()));
        }
        for m in &members {
            if m.bus.clock() != ClockKind::Wall || m.bus.wait_fd().is_none() {
                return Err(BusError::Invalid(format!(
                    "{} cannot be joined with other buses: only SocketCAN and socketcand buses can",
                    m.bus.describe()
                )));
            }
        }
        for (i, m) in members.iter().enumerate() {
            for n in &m.nodes {
                if let Some(other) = members[..i].iter().find(|o| o.nodes.contains(n)) {
                    return Err(BusError::Invalid(format!(
                        "node {n} is on both {} and {}: node ids must differ across the buses of one server",
                        other.bus.describe(),
                        m.bus.describe()
                    )));
                }
            }
        }
        let epoch0_s = members[0].bus.unix_epoch_s();
        let offset_s = members
            .iter()
            .map(|m| m.bus.unix_epoch_s() - epoch0_s)
            .collect();
        Ok(MultiBus {
            members,
            offset_s,
            next: 0,
        })
    }

    fn member_of(&self, node_id: u8) -> Option<usize> {
        self.members.iter().position(|m| m.nodes.contains(&node_id))
    }

    /// Sleeps until one member's socket is readable or `deadline` passes.
    fn wait(&self, deadline: Instant) -> Result<(), BusError> {
        let mut fds: Vec<libc::pollfd> = self
            .members
            .iter()
            .filter_map(|m| m.bus.wait_fd())
            .map(|fd: BorrowedFd<'_>| libc::pollfd {
                fd: fd.as_raw_fd(),
                events: libc::POLLIN,
                revents: 0,
            })
            .collect();
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let timeout = libc::timespec {
                tv_sec: libc::time_t::try_from(left.as_secs()).unwrap_or(libc::time_t::MAX),
                tv_nsec: libc::c_long::from(left.subsec_nanos()),
            };
            // SAFETY: `fds` holds valid pollfds that outlive the call, with a valid timespec
            // and no signal mask.
            let rc = unsafe {
                libc::ppoll(
                    fds.as_mut_ptr(),
                    fds.len() as libc::nfds_t,
                    &timeout,
                    std::ptr::null(),
                )
            };
            if rc >= 0 {
                return Ok(());
            }
            let error = std::io::Error::last_os_error();
            if error.kind() != std::io::ErrorKind::Interrupted {
                return Err(BusError::Io {
                    bus: self.describe(),
                    error,
                });
            }
        }
    }
}

impl Bus for MultiBus {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        let member = self
            .members
            .iter()
            .position(|m| {
                m.protocol
                    .addressee(frame)
                    .is_some_and(|n| m.nodes.contains(&n))
            })
            .ok_or_else(|| {
                BusError::Invalid(format!(
                    "{frame:?} is for no drive on {}: nothing to send it on",
                    self.describe()
                ))
            })?;
        self.members[member].bus.send(frame)
    }

    fn recv_until(&mut self, deadline_s: f64) -> Result<Option<TimedFrame>, BusError> {
        let n = self.members.len();
        loop {
            for i in 0..n {
                let k = (self.next + i) % n;
                let now_k_s = self.members[k].bus.now_s();
                if let Some(mut timed) = self.members[k].bus.recv_until(now_k_s)? {
                    self.next = (k + 1) % n;
                    timed.t_s += self.offset_s[k];
                    timed.rx_s += self.offset_s[k];
                    return Ok(Some(timed));
                }
            }
            let left_s = deadline_s - self.now_s();
            if left_s <= 0.0 {
                return Ok(None);
            }
            self.wait(Instant::now() + Duration::from_secs_f64(left_s))?;
        }
    }

    fn now_s(&self) -> f64 {
        self.members[0].bus.now_s()
    }

    fn clock(&self) -> ClockKind {
        ClockKind::Wall
    }

    fn unix_epoch_s(&self) -> f64 {
        self.members[0].bus.unix_epoch_s()
    }

    fn carries_remote_frames(&self) -> bool {
        self.members.iter().all(|m| m.bus.carries_remote_frames())
    }

    fn describe(&self) -> String {
        self.members
            .iter()
            .map(|m| m.bus.describe())
            .collect::<Vec<_>>()
            .join(" + ")
    }

    fn stats(&self) -> BusStats {
        self.members
            .iter()
            .map(|m| m.bus.stats())
            .fold(BusStats::default(), |a, b| a.sum(&b))
    }

    fn close(&mut self, timeout_s: f64) -> Result<(), BusError> {
        let mut first_error = None;
        for m in &mut self.members {
            if let Err(e) = m.bus.close(timeout_s) {
                first_error.get_or_insert(e);
            }
        }
        first_error.map_or(Ok(()), Err)
    }

    fn bus_of(&self, node_id: u8) -> String {
        self.member_of(node_id)
            .map_or_else(|| self.describe(), |k| self.members[k].bus.describe())
    }
}
