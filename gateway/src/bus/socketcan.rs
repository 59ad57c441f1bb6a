//! SocketCAN transport (`--bus can0`, `--bus vcan0`) over the socketcan crate's socket, served
//! on the caller's thread like every wall-clock bus: `ppoll` on the socket until a frame comes
//! or the deadline passes, then a non-blocking read; writes go straight to the socket.
//!
//! Each frame carries the kernel's receive timestamp (SO_TIMESTAMP) as its bus time, so a
//! late wake-up of the control thread does not make a sample look late or its interval wrong.
//!
//! Error frames are enabled and decoded: bus-off ends the run ([`BusError::BusOff`]);
//! error-passive, error-warning, no-ack, lost arbitration, transceiver and protocol faults are
//! logged by name (at most once a second) and counted in [`BusStats::error_events`]. A full
//! transmit queue (ENOBUFS) is retried a bounded number of times. On a kernel without
//! SocketCAN the open fails with [`BusError::NoSocketCan`], which says so in plain words.

use std::io;
use std::os::fd::{AsRawFd, BorrowedFd};
use std::time::{Duration, UNIX_EPOCH};

use canjoint_protocol::Frame;
use socketcan::{CanError, CanErrorFrame, CanFrame, CanSocket, ErrorCause, Socket, SocketOptions};

use super::BusError;
use super::wall::{Link, Port, WallBus};

/// How often a write is retried when the transmit queue is full (ENOBUFS / EAGAIN).
const MAX_TX_RETRIES: u32 = 20;

/// Back-off between two write attempts.
const TX_RETRY_BACKOFF: Duration = Duration::from_micros(50);

/// A SocketCAN interface such as `can0` or `vcan0`.
pub type SocketCanBus = WallBus<SocketCanLink>;

/// A SocketCAN socket, the transport of a [`SocketCanBus`].
pub struct SocketCanLink {
    port: Port,
    socket: CanSocket,
}

impl SocketCanBus {
    /// Opens `interface` with error frames and kernel receive timestamps enabled.
    pub fn open(interface: &str) -> Result<Self, BusError> {
        let socket = CanSocket::open(interface).map_err(|e| open_error(interface, e))?;
        let port = Port::new(interface.to_owned());
        let io_error = |error| port.io_error(error);
        socket.set_error_filter_accept_all().map_err(io_error)?;
        socket.set_recv_timestamp(true).map_err(io_error)?;
        socket.set_nonblocking(true).map_err(io_error)?;
        Ok(WallBus::new(SocketCanLink { port, socket }))
    }
}

impl Link for SocketCanLink {
    fn port(&self) -> &Port {
        &self.port
    }

    fn port_mut(&mut self) -> &mut Port {
        &mut self.port
    }

    fn fd(&self) -> BorrowedFd<'_> {
        // SAFETY: the descriptor belongs to `self.socket`, which outlives the borrow.
        unsafe { BorrowedFd::borrow_raw(self.socket.as_raw_fd()) }
    }

    fn send_frame(&mut self, frame: &Frame) -> Result<(), BusError> {
        let can_frame = CanFrame::try_from(frame).map_err(|error| BusError::Unencodable {
            frame: canjoint_protocol::candump::frame_text(frame).to_string(),
            error,
        })?;
        let queue_full = |e: &io::Error| {
            e.raw_os_error() == Some(libc::ENOBUFS) || e.kind() == io::ErrorKind::WouldBlock
        };
        let mut retries = 0;
        loop {
            match self.socket.write_frame(&can_frame) {
                Ok(()) => return Ok(()),
                Err(e) if retries < MAX_TX_RETRIES && queue_full(&e) => {
                    retries += 1;
                    self.port.stats_mut().tx_retries += 1;
                    std::thread::sleep(TX_RETRY_BACKOFF);
                }
                Err(e) => {
                    let error = if queue_full(&e) {
                        io::Error::new(
                            e.kind(),
                            format!(
                                "transmit queue still full after {MAX_TX_RETRIES} retries: {e}"
                            ),
                        )
                    } else {
                        e
                    };
                    return Err(self.port.io_error(error));
                }
            }
        }
    }

    fn poll_frame(&mut self) -> Result<Option<(Frame, f64)>, BusError> {
        loop {
            match self.socket.read_frame_with_timestamp() {
                Ok((CanFrame::Error(error_frame), _)) => {
                    let mut data = [0u8; 8];
                    let bytes = socketcan::EmbeddedFrame::data(&error_frame);
                    data[..bytes.len()].copy_from_slice(bytes);
                    self.port.stats_mut().last_error = Some(super::CanErrorReport {
                        class: error_frame.error_bits(),
                        data,
                    });
                    let names = decode_error_frame(self.port.name(), error_frame)?;
                    self.port.error_event(&format!("CAN error frame: {names}"));
                }
                Ok((can_frame, stamp)) => {
                    let unix_s = stamp
                        .duration_since(UNIX_EPOCH)
                        .map_or(f64::NAN, |d| d.as_secs_f64());
                    match Frame::try_from(&can_frame) {
                        Ok(frame) => return Ok(Some((frame, unix_s))),
                        Err(error) => self
                            .port
                            .error_event(&format!("undecodable frame: {error}")),
                    }
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(None),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(error) => return Err(self.port.io_error(error)),
            }
        }
    }
}

/// EAFNOSUPPORT means the kernel has no SocketCAN. A missing interface gives ENODEV before the
/// socket is even created, so that case probes for AF_CAN support to tell the two apart.
fn open_error(interface: &str, error: io::Error) -> BusError {
    let no_can = |e: &io::Error| e.raw_os_error() == Some(libc::EAFNOSUPPORT);
    if no_can(&error) || CanSocket::open_iface(0).err().is_some_and(|e| no_can(&e)) {
        return BusError::NoSocketCan {
            interface: interface.to_owned(),
        };
    }
    BusError::Io {
        bus: interface.to_owned(),
        error: io::Error::new(
            error.kind(),
            format!("cannot open the SocketCAN interface: {error}"),
        ),
    }
}

/// Bus-off is fatal; anything else yields the names of what the error frame reports.
pub(super) fn decode_error_frame(
    bus: &str,
    error_frame: CanErrorFrame,
) -> Result<String, BusError> {
    let error = error_frame.into_error();
    if error.is_bus_off() {
        return Err(BusError::BusOff {
            bus: bus.to_owned(),
        });
    }
    Ok(error_names(&error))
}

pub(super) fn error_names(error: &CanError) -> String {
    let mut names = Vec::new();
    for cause in error.causes() {
        match cause {
            ErrorCause::Controller(problems) => {
                use socketcan::errors::ControllerProblems as P;
                let named = [
                    (P::RX_PASSIVE | P::TX_PASSIVE, "error-passive"),
                    (P::RX_WARNING | P::TX_WARNING, "error-warning"),
                    (P::RX_OVERFLOW, "rx-overflow"),
                    (P::TX_OVERFLOW, "tx-overflow"),
                    (P::ACTIVE, "error-active again"),
                ];
                let before = names.len();
                names.extend(
                    named
                        .iter()
                        .filter(|(bits, _)| problems.intersects(*bits))
                        .map(|(_, name)| (*name).to_owned()),
                );
                if names.len() == before {
                    names.push("controller problem".into());
                }
            }
            ErrorCause::NoAck => names.push(
                "no-ack: no other node acknowledged the frame (is the drive powered, on this bus at this bitrate, and the bus terminated?)"
                    .into(),
            ),
            ErrorCause::LostArbitration(bit) => {
                names.push(format!("lost arbitration at bit {bit}"))
            }
            ErrorCause::Counters { tx, rx } => {
                names.push(format!("error counters tx {tx} rx {rx}"))
            }
            other => names.push(other.to_string()),
        }
    }
    names.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bus::Bus;
    use canjoint_protocol::CanId;

    fn error_frame(class: u32, data: &[u8]) -> CanErrorFrame {
        CanErrorFrame::new_error(class, data).unwrap()
    }

    #[test]
    fn bus_off_is_fatal() {
        let err = decode_error_frame("can0", error_frame(libc::CAN_ERR_BUSOFF, &[])).unwrap_err();
        assert!(
            matches!(err, BusError::BusOff { ref bus } if bus == "can0"),
            "{err}"
        );
    }

    #[test]
    fn other_error_frames_are_named() {
        let passive = [0, libc::CAN_ERR_CRTL_TX_PASSIVE as u8, 0, 0, 0, 0, 128, 0];
        let names = decode_error_frame(
            "can0",
            error_frame(libc::CAN_ERR_CRTL | libc::CAN_ERR_CNT, &passive),
        )
        .unwrap();
        assert_eq!(names, "error-passive, error counters tx 128 rx 0");
        let warning = [0, libc::CAN_ERR_CRTL_RX_WARNING as u8];
        assert_eq!(
            decode_error_frame("can0", error_frame(libc::CAN_ERR_CRTL, &warning)).unwrap(),
            "error-warning"
        );
        let no_ack = decode_error_frame("can0", error_frame(libc::CAN_ERR_ACK, &[])).unwrap();
        assert!(no_ack.starts_with("no-ack"), "{no_ack}");
        let lost = decode_error_frame("can0", error_frame(libc::CAN_ERR_LOSTARB, &[5])).unwrap();
        assert_eq!(lost, "lost arbitration at bit 5");
    }

    /// The tests that use vcan0 take turns: every socket on it sees every frame sent on it,
    /// so two loopbacks at once would receive each other's frames.
    static VCAN0: std::sync::Mutex<()> = std::sync::Mutex::new(());

    fn vcan0_turn() -> std::sync::MutexGuard<'static, ()> {
        VCAN0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Without kernel CAN support (this project's CI) the open must say so in plain words;
    /// where vcan0 exists, two sockets on it must see each other's frames.
    #[test]
    fn vcan0_opens_or_explains_why_not() {
        let _turn = vcan0_turn();
        match SocketCanBus::open("vcan0") {
            Err(BusError::NoSocketCan { interface }) => {
                assert_eq!(interface, "vcan0");
                let message = BusError::NoSocketCan { interface }.to_string();
                for words in [
                    "no SocketCAN",
                    "EAFNOSUPPORT",
                    "`vcan0`",
                    "sim",
                    "socketcand://",
                ] {
                    assert!(message.contains(words), "{message}");
                }
            }
            Ok(mut a) => {
                let mut b = SocketCanBus::open("vcan0").unwrap();
                loopback(&mut a, &mut b);
            }
            // A CAN-capable kernel without a vcan0 interface: nothing to test here.
            Err(err @ BusError::Io { .. }) => {
                assert!(
                    CanSocket::open_iface(0).is_ok(),
                    "kernel without CAN must give NoSocketCan: {err}"
                );
                assert!(err.to_string().contains("vcan0"), "{err}");
            }
            Err(other) => panic!("unexpected error opening vcan0: {other}"),
        }
    }

    #[cfg(feature = "vcan_tests")]
    #[test]
    fn vcan0_loopback() {
        let _turn = vcan0_turn();
        let mut a = SocketCanBus::open("vcan0").expect("vcan_tests needs vcan0 (see scripts)");
        let mut b = SocketCanBus::open("vcan0").unwrap();
        loopback(&mut a, &mut b);
    }

    fn loopback(a: &mut SocketCanBus, b: &mut SocketCanBus) {
        let frames: Vec<Frame> = [0x000u16, 0x7FF, 0x029]
            .into_iter()
            .flat_map(|id| {
                let id = CanId::standard(id).unwrap();
                (0..=8u8).flat_map(move |len| {
                    let payload: Vec<u8> = (0..len).map(|i| 0xA0 | i).collect();
                    [
                        Frame::data(id, &payload).unwrap(),
                        Frame::remote(id, len).unwrap(),
                    ]
                })
            })
            .collect();
        for frame in &frames {
            a.send(frame).unwrap();
            let got = b
                .recv_until(b.now_s() + 1.0)
                .unwrap()
                .expect("frame not received within 1 s");
            assert_eq!(got.frame, *frame);
            assert!(got.t_s <= got.rx_s && got.rx_s - got.t_s < 0.5, "{got:?}");
        }
        assert_eq!(a.stats().tx_frames, frames.len() as u64);
        assert_eq!(b.stats().rx_frames, frames.len() as u64);
        assert!(b.recv_until(b.now_s() + 0.01).unwrap().is_none());
    }
}
