//! A SocketCAN interface (`--bus vcan0`) as the sim-node's transport, through the socketcan
//! crate's tokio socket: frames read from the interface go to the nodes (through the
//! runner's bounded host queue; dropped and counted when it is full), node frames come from
//! the runner's tap ([`super::Hub::tap`]) and are written to it. A thin adapter; it needs a
//! kernel with CAN (not this project's CI).
//!
//! Nodes that speak CAN FD (moteus) need an FD socket ([`Mode::Fd`]): it reads and writes
//! classic and FD frames alike, on an interface whose MTU is 72 (`ip link set vcan0 mtu 72`);
//! an interface with the classic MTU of 16 is refused before anything is sent. Classic nodes
//! use a classic socket ([`Mode::Classic`]), on which FD frames cannot arrive.

use std::time::Duration;

use canjoint_protocol::Frame;
use socketcan::{CanAnyFrame, CanErrorFrame, CanFrame};
use tokio::sync::mpsc;

use super::stats::RateLimited;
use super::{BusEvent, BusLink, OnWire, Origin, SendError};

/// Attempts to write a frame while the TX queue is full (ENOBUFS).
const WRITE_RETRIES: u32 = 20;

/// Why the interface cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum SocketcanError {
    /// The kernel has no CAN socket family (opening the socket failed with `EAFNOSUPPORT`),
    /// as in most containers and CI runners.
    #[error(
        "this kernel has no SocketCAN (AF_CAN, errno 97): use --listen 127.0.0.1:PORT for socketcand, \
         or the gateway's --bus sim"
    )]
    NoSocketcan,
    /// The interface could not be opened (no such interface, no permission, …).
    #[error("cannot open CAN interface '{interface}'")]
    Open {
        /// The interface name as given, e.g. `vcan0`.
        interface: String,
        /// The error from opening the socket.
        source: std::io::Error,
    },
    /// The nodes speak CAN FD and the interface carries classic frames only.
    #[error(
        "CAN interface '{interface}' has MTU {mtu}: the emulated drives speak CAN FD, which \
         needs MTU 72 (ip link set {interface} mtu 72)"
    )]
    NotFd {
        /// The interface name as given.
        interface: String,
        /// Its MTU.
        mtu: u32,
    },
    /// Reading from or writing to the open interface failed; serving stops.
    #[error("CAN interface '{interface}'")]
    Io {
        /// The interface name as given, e.g. `vcan0`.
        interface: String,
        /// The error from the failed read or write.
        source: std::io::Error,
    },
}

/// Which socket the interface is opened with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// A classic CAN socket (ODrive, MIT, RobStride, CyberGear nodes).
    Classic,
    /// A CAN FD socket, classic frames included (moteus nodes).
    Fd,
}

/// MTU of an interface that carries classic frames only.
const CLASSIC_MTU: u32 = 16;

/// The open socket of either kind.
enum Socket {
    Classic(socketcan::tokio::CanSocket),
    Fd(socketcan::tokio::CanFdSocket),
}

/// What a read gave: a frame for the nodes, or an error frame (or a frame the nodes cannot
/// take) as text, for the log.
enum Read {
    Frame(Frame),
    Other(String),
}

impl Socket {
    fn open(interface: &str, mode: Mode) -> std::io::Result<Self> {
        Ok(match mode {
            Mode::Classic => Socket::Classic(socketcan::tokio::CanSocket::open(interface)?),
            Mode::Fd => Socket::Fd(socketcan::tokio::CanFdSocket::open(interface)?),
        })
    }

    async fn read(&self) -> std::io::Result<Read> {
        Ok(match self {
            Socket::Classic(socket) => {
                let frame = socket.read_frame().await?;
                Frame::try_from(&frame)
                    .map_or_else(|_| Read::Other(format!("{frame:?}")), Read::Frame)
            }
            Socket::Fd(socket) => {
                let frame = socket.read_frame().await?;
                Frame::try_from(&frame)
                    .map_or_else(|_| Read::Other(format!("{frame:?}")), Read::Frame)
            }
        })
    }

    /// Writes what went on the virtual wire; a frame the socket cannot carry is skipped.
    async fn write(&self, what: OnWire) -> std::io::Result<()> {
        let classic = match what {
            OnWire::Frame(frame) => CanFrame::try_from(&frame).ok(),
            OnWire::Error(class) => CanErrorFrame::new_error(class, &[0; 8])
                .ok()
                .map(CanFrame::Error),
        };
        match (self, what) {
            (Socket::Fd(socket), OnWire::Frame(frame)) => match CanAnyFrame::try_from(&frame) {
                Ok(any) => retry(|| socket.write_frame(&any)).await,
                Err(_) => Ok(()),
            },
            (Socket::Fd(socket), OnWire::Error(_)) => match classic.map(CanAnyFrame::from) {
                Some(any) => retry(|| socket.write_frame(&any)).await,
                None => Ok(()),
            },
            (Socket::Classic(socket), _) => match classic {
                Some(frame) => retry(|| socket.write_frame(frame)).await,
                None => Ok(()),
            },
        }
    }
}

/// The interface's MTU from sysfs, `None` where it cannot be read.
fn mtu(interface: &str) -> Option<u32> {
    let path = std::path::Path::new("/sys/class/net")
        .join(interface)
        .join("mtu");
    std::fs::read_to_string(path).ok()?.trim().parse().ok()
}

/// Serves the nodes on `interface` with a socket of `mode` until an I/O error; `tap` carries
/// the nodes' frames.
pub async fn serve(
    interface: &str,
    mode: Mode,
    link: BusLink,
    mut tap: mpsc::Receiver<BusEvent>,
) -> Result<(), SocketcanError> {
    if let (Mode::Fd, Some(mtu @ CLASSIC_MTU)) = (mode, mtu(interface)) {
        return Err(SocketcanError::NotFd {
            interface: interface.to_owned(),
            mtu,
        });
    }
    let socket = Socket::open(interface, mode).map_err(|source| {
        if source.raw_os_error() == Some(libc::EAFNOSUPPORT) {
            SocketcanError::NoSocketcan
        } else {
            SocketcanError::Open {
                interface: interface.to_owned(),
                source,
            }
        }
    })?;
    let io = |source| SocketcanError::Io {
        interface: interface.to_owned(),
        source,
    };
    let error_frames = RateLimited::default();
    loop {
        tokio::select! {
            read = socket.read() => match read.map_err(io)? {
                Read::Frame(frame) => match link.send(frame, Origin::Client(0), 0) {
                    Ok(()) => {}
                    Err(SendError::Full) => link.stats().note_dropped_flood(0),
                    Err(SendError::Gone) => return Ok(()),
                },
                Read::Other(text) => {
                    if let Some(held) = error_frames.allow() {
                        tracing::warn!(%interface, held_back = held, "CAN error frame: {text}");
                    }
                }
            },
            event = tap.recv() => match event {
                Some(event) => socket.write(event.what).await.map_err(io)?,
                None => return Ok(()),
            },
        }
    }
}

/// Runs `write` until it succeeds or fails otherwise than with a full TX queue (ENOBUFS),
/// at most [`WRITE_RETRIES`] times more.
async fn retry<F, Fut>(write: F) -> std::io::Result<()>
where
    F: Fn() -> Fut,
    Fut: std::future::Future<Output = std::io::Result<()>>,
{
    let mut attempt = 0;
    loop {
        match write().await {
            Err(err) if err.raw_os_error() == Some(libc::ENOBUFS) && attempt < WRITE_RETRIES => {
                attempt += 1;
                tokio::time::sleep(Duration::from_micros(200)).await;
            }
            other => return other,
        }
    }
}
