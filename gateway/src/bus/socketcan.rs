//! SocketCAN transport (`--bus can0`, `--bus vcan0`) over the socketcan crate's tokio socket.
//!
//! Error frames are enabled and decoded: bus-off ends the run ([`BusError::BusOff`]);
//! error-passive, error-warning, no-ack, lost arbitration, transceiver and protocol faults are
//! logged by name and counted in [`BusStats::error_events`]. A full transmit queue (ENOBUFS)
//! is retried a bounded number of times. On a kernel without SocketCAN the open fails with
//! [`BusError::NoSocketCan`], which says so in plain words.
//!
//! This module is the only place that converts between [`Frame`] and socketcan's frame types.

use std::io;
use std::sync::Arc;

use canjoint_protocol::{CanId, Frame, ProtocolError};
use socketcan::tokio::CanSocket;
use socketcan::{
    CanError, CanErrorFrame, CanFrame, EmbeddedFrame, ErrorCause, ExtendedId, Id, SocketOptions,
    StandardId,
};

use super::wall_clock::{MAX_TX_RETRIES, RxSink, WallClock};
use super::{Bus, BusError, BusStats, ClockKind, TimedFrame};

/// A SocketCAN interface such as `can0` or `vcan0`.
pub struct SocketCanBus {
    /// Shared with the receive task. Writes go straight to the non-blocking socket from the
    /// control thread (`try_write_frame`): one syscall, no hop through the runtime thread.
    /// Declared before `clock` so that this handle goes while the runtime still runs.
    socket: Arc<CanSocket>,
    clock: WallClock,
}

impl SocketCanBus {
    /// Opens `interface` with error frames enabled.
    pub fn open(interface: &str) -> Result<Self, BusError> {
        let name = interface.to_owned();
        let (clock, socket) = WallClock::start(interface.to_owned(), move |sink| async move {
            let socket = Arc::new(CanSocket::open(&name).map_err(|e| open_error(&name, e))?);
            socket
                .set_error_filter_accept_all()
                .map_err(|source| BusError::Io {
                    bus: name.clone(),
                    error: source,
                })?;
            Ok((socket.clone(), receive(socket, sink)))
        })?;
        Ok(SocketCanBus { socket, clock })
    }
}

impl Bus for SocketCanBus {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        let can_frame = to_socketcan(frame)?;
        let queue_full = |e: &io::Error| {
            e.raw_os_error() == Some(libc::ENOBUFS) || e.kind() == io::ErrorKind::WouldBlock
        };
        self.clock
            .write_with_retry(|| self.socket.try_write_frame(can_frame), queue_full)
            .map_err(|e| {
                let source = if queue_full(&e) {
                    io::Error::new(
                        e.kind(),
                        format!("transmit queue still full after {MAX_TX_RETRIES} retries: {e}"),
                    )
                } else {
                    e
                };
                BusError::Io {
                    bus: self.clock.describe(),
                    error: source,
                }
            })
    }

    fn recv_until(&mut self, deadline_s: f64) -> Result<Option<TimedFrame>, BusError> {
        self.clock.recv_until(deadline_s)
    }

    fn now_s(&self) -> f64 {
        self.clock.now_s()
    }

    fn clock(&self) -> ClockKind {
        ClockKind::Wall
    }

    fn describe(&self) -> String {
        self.clock.describe()
    }

    fn stats(&self) -> BusStats {
        self.clock.stats()
    }
}

/// The receive task: forwards frames, decodes error frames, ends on bus-off or a socket error.
async fn receive(socket: Arc<CanSocket>, sink: RxSink) {
    loop {
        let read = socket.read_frame().await;
        let t_s = sink.now_s();
        let delivered = match read {
            Ok(CanFrame::Error(error_frame)) => {
                match decode_error_frame(&sink.bus(), error_frame) {
                    Ok(names) => {
                        sink.error_event(&format!("CAN error frame: {names}"));
                        true
                    }
                    Err(fatal) => {
                        sink.fatal(fatal);
                        return;
                    }
                }
            }
            Ok(can_frame) => match from_socketcan(&can_frame) {
                Ok(frame) => sink.frame(t_s, frame),
                Err(error) => {
                    sink.error_event(&format!("undecodable frame: {error}"));
                    true
                }
            },
            Err(source) => {
                sink.fatal(BusError::Io {
                    bus: sink.bus(),
                    error: source,
                });
                return;
            }
        };
        if !delivered {
            return;
        }
    }
}

/// EAFNOSUPPORT means the kernel has no SocketCAN. A missing interface gives ENODEV before the
/// socket is even created, so that case probes for AF_CAN support to tell the two apart.
fn open_error(interface: &str, error: io::Error) -> BusError {
    let no_can = |e: &io::Error| e.raw_os_error() == Some(libc::EAFNOSUPPORT);
    use socketcan::Socket as _;
    if no_can(&error)
        || socketcan::CanSocket::open_iface(0)
            .err()
            .is_some_and(|e| no_can(&e))
    {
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

fn error_names(error: &CanError) -> String {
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
            ErrorCause::NoAck => names.push("no-ack (no node acknowledged the frame)".into()),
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

/// Our frame as a socketcan frame; fails for an identifier outside its 11/29-bit range.
fn to_socketcan(frame: &Frame) -> Result<CanFrame, BusError> {
    let bad_id = || {
        BusError::Invalid(format!(
            "CAN id 0x{:X} does not fit its identifier format",
            frame.id().raw()
        ))
    };
    let id = match frame.id() {
        CanId::Standard(raw) => Id::Standard(StandardId::new(raw).ok_or_else(bad_id)?),
        CanId::Extended(raw) => Id::Extended(ExtendedId::new(raw).ok_or_else(bad_id)?),
    };
    let converted = if frame.is_remote() {
        CanFrame::new_remote(id, usize::from(frame.dlc()))
    } else {
        CanFrame::new(id, frame.payload())
    };
    converted
        .ok_or_else(|| BusError::Invalid(format!("frame {frame:?} is not a classic CAN frame")))
}

/// A received data or remote frame as our frame.
fn from_socketcan(frame: &impl EmbeddedFrame) -> Result<Frame, ProtocolError> {
    let id = match frame.id() {
        Id::Standard(id) => CanId::Standard(id.as_raw()),
        Id::Extended(id) => CanId::Extended(id.as_raw()),
    };
    if frame.is_remote_frame() {
        let dlc = u8::try_from(frame.dlc())
            .map_err(|_| ProtocolError::DataTooLong { len: frame.dlc() })?;
        Frame::remote(id, dlc)
    } else {
        Frame::data(id, frame.data())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames() -> Vec<Frame> {
        let ids = [
            CanId::Standard(0),
            CanId::Standard(0x7FF),
            CanId::Standard(0x029),
            CanId::Extended(0x1FFF_FFFF),
            CanId::Extended(0),
        ];
        let mut frames = Vec::new();
        for id in ids {
            for len in 0..=8u8 {
                let payload: Vec<u8> = (0..len).map(|i| 0xA0 | i).collect();
                frames.push(Frame::data(id, &payload).unwrap());
                frames.push(Frame::remote(id, len).unwrap());
            }
        }
        frames
    }

    #[test]
    fn frames_round_trip_through_socketcan_types() {
        for frame in frames() {
            let can_frame = to_socketcan(&frame).unwrap();
            assert_eq!(can_frame.is_remote_frame(), frame.is_remote(), "{frame:?}");
            assert_eq!(
                can_frame.is_extended(),
                frame.id().is_extended(),
                "{frame:?}"
            );
            assert_eq!(can_frame.dlc(), usize::from(frame.dlc()), "{frame:?}");
            assert_eq!(from_socketcan(&can_frame).unwrap(), frame);
        }
    }

    #[test]
    fn socketcan_id_word_carries_the_flags() {
        use socketcan::Frame as _;
        let ext = to_socketcan(&Frame::data(CanId::Extended(0x123), &[1]).unwrap()).unwrap();
        assert_eq!(ext.id_word(), 0x123 | libc::CAN_EFF_FLAG);
        let rtr = to_socketcan(&Frame::remote(CanId::Standard(0x029), 8).unwrap()).unwrap();
        assert_eq!(rtr.id_word(), 0x029 | libc::CAN_RTR_FLAG);
    }

    #[test]
    fn out_of_range_ids_are_rejected() {
        for id in [CanId::Standard(0x800), CanId::Extended(0x2000_0000)] {
            let err = to_socketcan(&Frame::data(id, &[]).unwrap()).unwrap_err();
            assert!(matches!(err, BusError::Invalid(_)), "{err}");
        }
    }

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
                    "--bus sim",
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
                use socketcan::Socket as _;
                assert!(
                    socketcan::CanSocket::open_iface(0).is_ok(),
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
        for frame in frames() {
            a.send(&frame).unwrap();
            let got = b
                .recv_until(b.now_s() + 1.0)
                .unwrap()
                .expect("frame not received within 1 s");
            assert_eq!(got.frame, frame);
        }
        assert_eq!(a.stats().tx_frames, frames().len() as u64);
        assert_eq!(b.stats().rx_frames, frames().len() as u64);
        assert!(b.recv_until(b.now_s() + 0.01).unwrap().is_none());
    }
}
