//! A second socketcand client on a sim-node: it opens the bus in raw mode, sends nothing, and
//! records every frame it sees with the time it arrived, on a thread of its own. It shows
//! what the drive did, independent of the gateway (which may have been killed).

use std::io::{Read, Write};
use std::net::TcpStream;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use canjoint_protocol::Frame;
use canjoint_protocol::odrive::{self, Body, Heartbeat, Message, Profile};
use canjoint_protocol::socketcand::{Message as Sc, Splitter};

/// How long the handshake may take.
const HANDSHAKE_LIMIT: Duration = Duration::from_secs(5);
/// How often the reader thread looks at the stop flag.
const READ_POLL: Duration = Duration::from_millis(20);

/// A frame the observer saw, with its arrival time and the server's timestamp of it (for
/// the sim-node: Unix time when its runner put the frame on the bus).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seen {
    pub at: Instant,
    pub stamp_s: f64,
    pub frame: Frame,
}

/// A decoded fw 0.6 message of one node, with the server's timestamp, Unix s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stamped {
    pub stamp_s: f64,
    pub message: Message,
}

/// Unix time now, s: what the sim-node's stamps are compared with.
pub fn unix_now_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .expect("after 1970")
        .as_secs_f64()
}

/// A raw-mode client that records the bus until dropped.
#[derive(Debug)]
pub struct Observer {
    seen: Arc<Mutex<Vec<Seen>>>,
    stop: Arc<AtomicBool>,
    reader: Option<JoinHandle<()>>,
}

impl Observer {
    /// Connects to `addr` (`127.0.0.1:PORT`), opens `vcan0` in raw mode and starts recording.
    pub fn connect(addr: &str) -> Self {
        Self::connect_keeping(addr, |_| true)
    }

    /// [`Observer::connect`], keeping only the frames for which `keep` is true (a long watch
    /// of a 1 kHz bus keeps what it needs, not every cyclic message).
    pub fn connect_keeping(addr: &str, keep: fn(&Frame) -> bool) -> Self {
        assert!(addr.starts_with("127.0.0.1:"), "not loopback: {addr}");
        let mut stream = TcpStream::connect(addr).unwrap_or_else(|e| panic!("connect {addr}: {e}"));
        stream
            .set_read_timeout(Some(HANDSHAKE_LIMIT))
            .expect("read timeout");
        let mut splitter = Splitter::new();
        expect(&mut stream, &mut splitter, Sc::Hi);
        stream.write_all(b"< open vcan0 >").expect("send open");
        expect(&mut stream, &mut splitter, Sc::Ok);
        stream.write_all(b"< rawmode >").expect("send rawmode");
        expect(&mut stream, &mut splitter, Sc::Ok);
        stream
            .set_read_timeout(Some(READ_POLL))
            .expect("read timeout");
        let seen = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let reader = {
            let (seen, stop) = (seen.clone(), stop.clone());
            std::thread::spawn(move || record(stream, splitter, keep, &seen, &stop))
        };
        Observer {
            seen,
            stop,
            reader: Some(reader),
        }
    }

    /// Every frame seen so far.
    pub fn seen(&self) -> Vec<Seen> {
        self.seen.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }

    /// The fw 0.6 messages of `node` seen so far, with the server's timestamps.
    pub fn odrive(&self, node: u8) -> Vec<Stamped> {
        self.odrive_from(node, 0).0
    }

    /// The fw 0.6 messages of `node` among the frames seen from index `from` on, and the
    /// index to go on from.
    pub fn odrive_from(&self, node: u8, from: usize) -> (Vec<Stamped>, usize) {
        let seen: Vec<Seen> = {
            let all = self.seen.lock().unwrap_or_else(|e| e.into_inner());
            all.get(from..).unwrap_or_default().to_vec()
        };
        let next = from + seen.len();
        let messages = seen
            .into_iter()
            .filter_map(|seen| {
                let decoded = odrive::decode(Profile::Fw06, &seen.frame).ok()?;
                match decoded.body {
                    Body::Message(message) if decoded.node_id == node => Some(Stamped {
                        stamp_s: seen.stamp_s,
                        message,
                    }),
                    _ => None,
                }
            })
            .collect();
        (messages, next)
    }

    /// Waits (at most `limit`) until `wanted` holds for the messages of `node`; returns
    /// whether it did.
    pub fn wait_for(&self, node: u8, limit: Duration, wanted: impl Fn(&[Stamped]) -> bool) -> bool {
        let end = Instant::now() + limit;
        loop {
            if wanted(&self.odrive(node)) {
                return true;
            }
            if Instant::now() >= end {
                return false;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Observer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(reader) = self.reader.take() {
            let _ = reader.join();
        }
    }
}

/// The heartbeats among `messages`, with their stamps.
pub fn heartbeats(messages: &[Stamped]) -> Vec<(f64, Heartbeat)> {
    messages
        .iter()
        .filter_map(|m| match m.message {
            Message::Heartbeat(hb) => Some((m.stamp_s, hb)),
            _ => None,
        })
        .collect()
}

/// The Get_Iq values (stamp, setpoint A, measured A) among `messages`.
pub fn currents(messages: &[Stamped]) -> Vec<(f64, f32, f32)> {
    messages
        .iter()
        .filter_map(|m| match m.message {
            Message::Iq {
                setpoint_a,
                measured_a,
            } => Some((m.stamp_s, setpoint_a, measured_a)),
            _ => None,
        })
        .collect()
}

fn expect(stream: &mut TcpStream, splitter: &mut Splitter, wanted: Sc) {
    let mut buf = [0u8; 256];
    loop {
        if let Some(text) = splitter.next_message() {
            let text = text.expect("a socketcand message");
            let message = Sc::parse(&text).expect("a known socketcand message");
            assert_eq!(message, wanted, "handshake");
            return;
        }
        let n = stream.read(&mut buf).expect("handshake read");
        assert!(n > 0, "the server closed during the handshake");
        splitter.push(&buf[..n]);
    }
}

fn record(
    mut stream: TcpStream,
    mut splitter: Splitter,
    keep: fn(&Frame) -> bool,
    seen: &Mutex<Vec<Seen>>,
    stop: &AtomicBool,
) {
    let mut buf = [0u8; 16384];
    while !stop.load(Ordering::Relaxed) {
        match stream.read(&mut buf) {
            Ok(0) => return,
            Ok(n) => {
                let at = Instant::now();
                splitter.push(&buf[..n]);
                let mut seen = seen.lock().unwrap_or_else(|e| e.into_inner());
                while let Some(text) = splitter.next_message() {
                    if let Ok(Ok(Sc::Frame(frame, stamp))) = text.map(|t| Sc::parse(&t)) {
                        if !keep(&frame) {
                            continue;
                        }
                        seen.push(Seen {
                            at,
                            stamp_s: stamp.as_secs_f64(),
                            frame,
                        });
                    }
                }
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(_) => return,
        }
    }
}
