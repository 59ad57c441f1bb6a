//! The socketcand client against a fake daemon on 127.0.0.1 that speaks linux-can socketcand's
//! raw-mode dialogue byte for byte: `< hi >` on accept, `< ok >` after `< open CHANNEL >` and
//! after `< rawmode >`, frames as `< frame %03X|%08X sec.usec HEX >` (two spaces for empty
//! data), error frames as `< error %03X sec.usec >`. The expected texts are written out by
//! hand, not produced by the codec, so the codec cannot agree with itself by mistake.

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

use canjoint_gateway::Interrupt;
use canjoint_gateway::bus::{self, Bus, BusError, BusSpec, ClockKind, SocketcandBus};
use canjoint_protocol::{CanId, Frame};

/// The daemon's end of one connection.
struct Daemon {
    stream: TcpStream,
    pending: Vec<u8>,
}

impl Daemon {
    fn say(&mut self, text: &str) {
        self.stream.write_all(text.as_bytes()).unwrap();
    }

    /// The next message the client sent, `<` to `>` exactly as received; `None` at EOF.
    fn hear(&mut self) -> Option<String> {
        loop {
            if let Some(end) = self.pending.iter().position(|&b| b == b'>') {
                let message: Vec<u8> = self.pending.drain(..=end).collect();
                return Some(String::from_utf8(message).unwrap());
            }
            let mut buf = [0u8; 1024];
            match self.stream.read(&mut buf) {
                Ok(0) | Err(_) => return None,
                Ok(n) => self.pending.extend_from_slice(&buf[..n]),
            }
        }
    }

    /// The daemon's raw-mode handshake; `then` goes out in the same write as the last `< ok >`.
    fn handshake(&mut self, then: &str) {
        self.say("< hi >");
        assert_eq!(self.hear().as_deref(), Some("< open vcan0 >"));
        self.say("< ok >");
        assert_eq!(self.hear().as_deref(), Some("< rawmode >"));
        self.say(&format!("< ok >{then}"));
    }
}

/// Listens on 127.0.0.1, accepts one client and runs `script` on it.
fn serve(script: impl FnOnce(Daemon) + Send + 'static) -> (u16, JoinHandle<()>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let server = thread::spawn(move || {
        let (stream, _) = listener.accept().unwrap();
        stream
            .set_read_timeout(Some(Duration::from_secs(10)))
            .unwrap();
        script(Daemon {
            stream,
            pending: Vec::new(),
        });
    });
    (port, server)
}

fn connect(port: u16) -> SocketcandBus {
    SocketcandBus::connect("127.0.0.1", port, "vcan0", &Interrupt::new()).unwrap()
}

/// Connects to `channel`, which must fail (`accepted` says what was wrongly accepted).
fn connect_fails(port: u16, channel: &str, interrupt: &Interrupt, accepted: &str) -> BusError {
    match SocketcandBus::connect("127.0.0.1", port, channel, interrupt) {
        Ok(_) => panic!("{accepted}"),
        Err(err) => err,
    }
}

fn unix_now_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}

fn next_frame(bus: &mut SocketcandBus) -> Frame {
    bus.recv_until(bus.now_s() + 2.0)
        .unwrap()
        .expect("no frame within 2 s")
        .frame
}

fn std_id(id: u16) -> CanId {
    CanId::standard(id).unwrap()
}

#[test]
fn frames_travel_both_ways_in_the_daemons_text() {
    let (port, server) = serve(|mut daemon| {
        // The first frame shares a segment with the rawmode `< ok >`; the last is split.
        daemon.handshake("< frame 123 1797179990.384213 01F10010 >");
        daemon.say(
            "< frame 1ABCDEF0 1797179990.384250 AB >< frame 02A 1797179990.384300  >< frame 0",
        );
        thread::sleep(Duration::from_millis(20));
        daemon.say("29 1797179990.384400 0000A03F >");
        assert_eq!(daemon.hear().as_deref(), Some("< send 140 4 1 f1 0 10 >"));
        assert_eq!(
            daemon.hear().as_deref(),
            Some("< send 1ABCDEF0 8 0 1 22 33 44 55 66 ff >")
        );
        assert_eq!(daemon.hear().as_deref(), Some("< send 007 0 >"));
        assert_eq!(daemon.hear().as_deref(), Some("< send 00000140 1 7f >"));
    });
    let mut bus = connect(port);
    assert_eq!(
        bus.describe(),
        format!("socketcand://127.0.0.1:{port}/vcan0")
    );
    assert_eq!(bus.clock(), ClockKind::Wall);
    assert!(!bus.carries_remote_frames());

    assert_eq!(
        next_frame(&mut bus),
        Frame::data(std_id(0x123), &[0x01, 0xF1, 0x00, 0x10]).unwrap()
    );
    let extended = CanId::extended(0x1ABC_DEF0).unwrap();
    assert_eq!(
        next_frame(&mut bus),
        Frame::data(extended, &[0xAB]).unwrap()
    );
    assert_eq!(
        next_frame(&mut bus),
        Frame::data(std_id(0x02A), &[]).unwrap()
    );
    assert_eq!(
        next_frame(&mut bus),
        Frame::data(std_id(0x029), &[0x00, 0x00, 0xA0, 0x3F]).unwrap()
    );

    bus.send(&Frame::data(std_id(0x140), &[0x01, 0xF1, 0x00, 0x10]).unwrap())
        .unwrap();
    bus.send(&Frame::data(extended, &[0x00, 0x01, 0x22, 0x33, 0x44, 0x55, 0x66, 0xFF]).unwrap())
        .unwrap();
    bus.send(&Frame::data(std_id(0x007), &[]).unwrap()).unwrap();
    bus.send(&Frame::data(CanId::extended(0x140).unwrap(), &[0x7F]).unwrap())
        .unwrap();
    server.join().unwrap();
    let stats = bus.stats();
    assert_eq!(
        (
            stats.rx_frames,
            stats.tx_frames,
            stats.error_events,
            stats.tx_retries
        ),
        (4, 4, 0, 0)
    );
}

#[test]
fn frames_carry_the_bus_clock_of_their_arrival() {
    let (port, server) = serve(|mut daemon| {
        daemon.handshake("");
        assert_eq!(daemon.hear().as_deref(), Some("< send 001 0 >"));
        thread::sleep(Duration::from_millis(30));
        daemon.say("< frame 002 5.000000  >");
        daemon.hear();
    });
    let mut bus = connect(port);
    bus.send(&Frame::data(std_id(0x001), &[]).unwrap()).unwrap();
    let asked_s = bus.now_s();
    let reply = bus.recv_until(asked_s + 2.0).unwrap().expect("no reply");
    // The daemon's timestamp (5.000000, decades ago) is not plausible: t_s is the receipt.
    assert!(
        reply.t_s >= asked_s + 0.025 && reply.t_s <= bus.now_s() && reply.t_s == reply.rx_s,
        "t_s {} asked {asked_s}",
        reply.t_s
    );
    drop(bus);
    server.join().unwrap();
}

#[test]
fn a_plausible_server_stamp_is_the_frames_bus_time() {
    let (port, server) = serve(|mut daemon| {
        daemon.handshake("");
        assert_eq!(daemon.hear().as_deref(), Some("< send 001 0 >"));
        // Seen on the bus 20 ms before the server sends it.
        let stamp_s = unix_now_s() - 0.020;
        daemon.say(&format!(
            "< frame 002 {}.{:06}  >",
            stamp_s.floor(),
            ((stamp_s.fract()) * 1e6) as u64
        ));
        daemon.hear();
    });
    let mut bus = connect(port);
    bus.send(&Frame::data(std_id(0x001), &[]).unwrap()).unwrap();
    let reply = bus
        .recv_until(bus.now_s() + 2.0)
        .unwrap()
        .expect("no reply");
    let lag_s = reply.rx_s - reply.t_s;
    assert!((0.019..0.2).contains(&lag_s), "rx − t = {lag_s} s");
    drop(bus);
    server.join().unwrap();
}

#[test]
fn recv_until_returns_none_at_the_deadline() {
    let (port, server) = serve(|mut daemon| {
        daemon.handshake("");
        assert_eq!(daemon.hear(), None);
    });
    let mut bus = connect(port);
    let mut late_s = Vec::new();
    for wait_s in [
        0.002, 0.005, 0.01, 0.001, 0.02, 0.003, 0.004, 0.0005, 0.007, 0.015, 0.002,
    ] {
        let deadline_s = bus.now_s() + wait_s;
        assert_eq!(bus.recv_until(deadline_s).unwrap(), None);
        late_s.push(bus.now_s() - deadline_s);
    }
    let started_s = bus.now_s();
    assert_eq!(
        bus.recv_until(started_s - 1.0).unwrap(),
        None,
        "a past deadline returns at once"
    );
    assert!(bus.now_s() - started_s < 0.001);
    late_s.sort_by(f64::total_cmp);
    assert!(late_s[0] >= 0.0, "returned before the deadline: {late_s:?}");
    // Not a latency figure (the benchmarks measure that): a wait that sleeps in coarse slices
    // or misses its wake-up is late by milliseconds. Beside the CPU hogs the median was seen
    // at 255 µs.
    assert!(
        late_s[late_s.len() / 2] < 1e-3,
        "median lateness above 1 ms: {late_s:?}"
    );
    assert!(late_s[late_s.len() - 1] < 0.05, "{late_s:?}");
    drop(bus);
    server.join().unwrap();
}

#[test]
fn a_closed_connection_is_a_closed_error() {
    let (port, server) = serve(|mut daemon| daemon.handshake("< frame 001 1.000000 01 >"));
    let mut bus = connect(port);
    server.join().unwrap();
    assert_eq!(next_frame(&mut bus).payload(), &[0x01]);
    let waited = Instant::now();
    let err = bus.recv_until(bus.now_s() + 5.0).unwrap_err();
    assert!(
        waited.elapsed() < Duration::from_secs(1),
        "closing took {:?}",
        waited.elapsed()
    );
    assert!(matches!(err, BusError::Closed { .. }), "{err}");
    assert!(
        err.to_string()
            .contains(&format!("socketcand://127.0.0.1:{port}/vcan0")),
        "{err}"
    );
    let again = bus.recv_until(bus.now_s() + 5.0).unwrap_err();
    assert!(matches!(again, BusError::Closed { .. }), "{again}");

    let frame = Frame::data(std_id(0x001), &[]).unwrap();
    let send_err = (0..100)
        .find_map(|_| {
            thread::sleep(Duration::from_millis(5));
            bus.send(&frame).err()
        })
        .expect("sending to a closed connection kept succeeding");
    assert!(matches!(send_err, BusError::Closed { .. }), "{send_err}");
}

#[test]
fn remote_frames_are_refused_and_nothing_is_sent() {
    let (port, server) = serve(|mut daemon| {
        daemon.handshake("");
        assert_eq!(daemon.hear().as_deref(), Some("< send 029 0 >"));
    });
    let mut bus = connect(port);
    let err = bus
        .send(&Frame::remote(std_id(0x029), 8).unwrap())
        .unwrap_err();
    assert!(matches!(err, BusError::NoRemoteFrames { .. }), "{err}");
    assert!(
        err.to_string()
            .contains("raw mode has no remote (RTR) frames"),
        "{err}"
    );
    bus.send(&Frame::data(std_id(0x029), &[]).unwrap()).unwrap();
    server.join().unwrap();
    assert_eq!(bus.stats().tx_frames, 1);
}

#[test]
fn a_burst_of_1000_frames_arrives_complete_and_in_order() {
    const COUNT: u32 = 1000;
    let (port, server) = serve(|mut daemon| {
        daemon.handshake("");
        let burst: String = (0..COUNT)
            .map(|k| {
                format!(
                    "< frame {:08X} 1797179990.{:06} {:04X}{:02X} >",
                    0x10_0000 + k,
                    k,
                    k,
                    k % 7
                )
            })
            .collect();
        daemon.say(&burst);
        daemon.hear();
    });
    let mut bus = connect(port);
    let mut last_t_s = 0.0;
    for k in 0..COUNT {
        let got = bus
            .recv_until(bus.now_s() + 2.0)
            .unwrap()
            .unwrap_or_else(|| panic!("frame {k} missing"));
        let want = Frame::data(
            CanId::extended(0x10_0000 + k).unwrap(),
            &[(k >> 8) as u8, k as u8, (k % 7) as u8],
        );
        assert_eq!(got.frame, want.unwrap(), "frame {k}");
        assert!(
            got.t_s >= last_t_s,
            "frame {k} stamped before its predecessor"
        );
        last_t_s = got.t_s;
    }
    assert_eq!(bus.recv_until(bus.now_s() + 0.05).unwrap(), None);
    assert_eq!(bus.stats().rx_frames, u64::from(COUNT));
    drop(bus);
    server.join().unwrap();
}

#[test]
fn error_reports_are_counted_and_bus_off_is_fatal() {
    let (port, server) = serve(|mut daemon| {
        daemon
            .handshake("< error 004 1.000000 >< frame 001 1.000000 01 >< error unknown command >");
        daemon.say("< frame 002 1.000001 02 >< error 040 1.000002 >");
        daemon.hear();
    });
    let mut bus = connect(port);
    assert_eq!(next_frame(&mut bus).id(), std_id(0x001));
    assert_eq!(next_frame(&mut bus).id(), std_id(0x002));
    let err = bus.recv_until(bus.now_s() + 2.0).unwrap_err();
    assert!(matches!(err, BusError::BusOff { .. }), "{err}");
    assert_eq!(bus.stats().error_events, 3);
    drop(bus);
    server.join().unwrap();
}

#[test]
fn an_unreachable_server_gives_a_connect_error_naming_it() {
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let url = format!("socketcand://127.0.0.1:{port}/vcan0");
    let err = bus::open_wall_clock(&url.parse::<BusSpec>().unwrap(), &Interrupt::new())
        .err()
        .expect("connected to a closed port");
    let message = err.to_string();
    assert!(message.contains(&url), "{message}");
    assert!(
        message.contains(&format!(
            "cannot connect to a socketcand server at 127.0.0.1:{port}"
        )),
        "{message}"
    );
}

#[test]
fn a_refused_channel_is_named() {
    let (port, server) = serve(|mut daemon| {
        daemon.say("< hi >");
        assert_eq!(daemon.hear().as_deref(), Some("< open can9 >"));
        daemon.say("< error could not open bus >");
    });
    let err = connect_fails(port, "can9", &Interrupt::new(), "open of can9 accepted");
    server.join().unwrap();
    let message = err.to_string();
    assert!(
        message.contains("< open can9 >") && message.contains("could not open bus"),
        "{message}"
    );
}

#[test]
fn a_server_that_is_not_socketcand_is_rejected() {
    let (port, server) = serve(|mut daemon| daemon.say("SSH-2.0-OpenSSH_9.6\r\n"));
    let err = connect_fails(
        port,
        "vcan0",
        &Interrupt::new(),
        "accepted a non-socketcand server",
    );
    server.join().unwrap();
    assert!(matches!(err, BusError::Handshake { .. }), "{err}");
    assert!(
        err.to_string()
            .contains(&format!("socketcand://127.0.0.1:{port}/vcan0")),
        "{err}"
    );
}

#[test]
fn dropping_the_bus_closes_the_connection_promptly() {
    let (port, server) = serve(|mut daemon| {
        daemon.handshake("");
        let eof = Instant::now();
        assert_eq!(daemon.hear(), None);
        assert!(eof.elapsed() < Duration::from_secs(2));
    });
    let bus = connect(port);
    let dropping = Instant::now();
    drop(bus);
    assert!(
        dropping.elapsed() < Duration::from_millis(500),
        "drop took {:?}",
        dropping.elapsed()
    );
    server.join().unwrap();
}

#[test]
fn a_server_that_drips_its_greeting_is_given_up_on_in_bounded_time() {
    let (port, server) = serve(|mut daemon| {
        for byte in "< hi >".bytes() {
            if daemon.stream.write_all(&[byte]).is_err() {
                return;
            }
            thread::sleep(Duration::from_millis(900));
        }
    });
    let started = Instant::now();
    let err = connect_fails(
        port,
        "vcan0",
        &Interrupt::new(),
        "a one-byte-a-second greeting was waited out",
    );
    let waited = started.elapsed();
    assert!(matches!(err, BusError::Timeout { .. }), "{err}");
    assert!(
        waited < Duration::from_millis(3500),
        "the handshake bound is 3 s: waited {waited:?}"
    );
    server.join().unwrap();
}

#[test]
fn a_stop_request_ends_the_handshake_at_once() {
    let (port, server) = serve(|mut daemon| {
        daemon.say("< h");
        thread::sleep(Duration::from_secs(2));
    });
    let interrupt = Interrupt::new();
    let raiser = interrupt.clone();
    let signal = thread::spawn(move || {
        thread::sleep(Duration::from_millis(200));
        raiser.raise(2);
    });
    let started = Instant::now();
    let err = connect_fails(port, "vcan0", &interrupt, "connected to a silent server");
    assert!(
        matches!(
            err,
            BusError::Interrupted {
                signal: "SIGINT",
                ..
            }
        ),
        "{err}"
    );
    assert!(
        started.elapsed() < Duration::from_millis(400),
        "took {:?} to notice the stop",
        started.elapsed()
    );
    signal.join().unwrap();
    server.join().unwrap();
}

#[test]
fn close_shuts_down_the_write_side_and_waits_for_the_server_to_close() {
    let (port, server) = serve(|mut daemon| {
        daemon.handshake("");
        assert_eq!(daemon.hear().as_deref(), Some("< send 00E 1 0 >"));
        // The client's write side is shut: the daemon sees EOF, then closes its own side a
        // little later, as the real daemon does.
        assert_eq!(daemon.hear(), None);
        thread::sleep(Duration::from_millis(100));
    });
    let mut bus = connect(port);
    bus.send(&Frame::data(std_id(0x00E), &[0]).unwrap())
        .unwrap();
    let started = Instant::now();
    bus.close(1.0).unwrap();
    let took = started.elapsed();
    assert!(
        (Duration::from_millis(90)..Duration::from_millis(900)).contains(&took),
        "close returned after {took:?}: it must wait for the server's close"
    );
    server.join().unwrap();
}

#[test]
fn malformed_messages_are_counted_and_skipped() {
    let (port, server) = serve(|mut daemon| {
        daemon.handshake("< frame 00Z 1.0 01 >garbage< frame 001 1.000000 01 >");
        daemon.hear();
    });
    let mut bus = connect(port);
    assert_eq!(next_frame(&mut bus).id(), std_id(0x001));
    assert_eq!(bus.stats().stream_errors, 2);
    drop(bus);
    server.join().unwrap();
}
