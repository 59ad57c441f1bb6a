//! A SocketCAN interface (`--bus vcan0`) as the sim-node's transport, through the socketcan
//! crate's tokio socket: frames read from the interface go to the nodes (through the
//! runner's bounded host queue; dropped and counted when it is full), node frames come from
//! the runner's tap ([`super::Hub::tap`]) and are written to it. A thin adapter; it needs a
//! kernel with CAN (not this project's CI).

use std::time::Duration;

use canjoint_protocol::Frame;
use socketcan::{CanErrorFrame, CanFrame};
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
    /// Reading from or writing to the open interface failed; serving stops.
    #[error("CAN interface '{interface}'")]
    Io {
        /// The interface name as given, e.g. `vcan0`.
        interface: String,
        /// The error from the failed read or write.
        source: std::io::Error,
    },
}

/// Serves the nodes on `interface` until an I/O error; `tap` carries the nodes' frames.
pub async fn serve(
    interface: &str,
    link: BusLink,
    mut tap: mpsc::Receiver<BusEvent>,
) -> Result<(), SocketcanError> {
    let socket = socketcan::tokio::CanSocket::open(interface).map_err(|source| {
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
            read = socket.read_frame() => {
                let frame = read.map_err(io)?;
                match Frame::try_from(&frame) {
                    Ok(frame) => match link.send(frame, Origin::Client(0), 0) {
                        Ok(()) => {}
                        Err(SendError::Full) => link.stats().note_dropped_flood(0),
                        Err(SendError::Gone) => return Ok(()),
                    },
                    Err(_) => {
                        if let Some(held) = error_frames.allow() {
                            tracing::warn!(%interface, held_back = held, "CAN error frame: {frame:?}");
                        }
                    }
                }
            }
            event = tap.recv() => match event {
                Some(event) => {
                    let frame = match event.what {
                        OnWire::Frame(frame) => match CanFrame::try_from(&frame) {
                            Ok(frame) => frame,
                            Err(_) => continue,
                        },
                        OnWire::Error(class) => match CanErrorFrame::new_error(class, &[0; 8]) {
                            Ok(frame) => CanFrame::Error(frame),
                            Err(_) => continue,
                        },
                    };
                    write_with_retry(&socket, frame).await.map_err(io)?;
                }
                None => return Ok(()),
            },
        }
    }
}

async fn write_with_retry(
    socket: &socketcan::tokio::CanSocket,
    frame: CanFrame,
) -> std::io::Result<()> {
    let mut attempt = 0;
    loop {
        match socket.write_frame(frame).await {
            Err(err) if err.raw_os_error() == Some(libc::ENOBUFS) && attempt < WRITE_RETRIES => {
                attempt += 1;
                tokio::time::sleep(Duration::from_micros(200)).await;
            }
            other => return other,
        }
    }
}
