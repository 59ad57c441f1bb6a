//! socketcand client in raw mode (`--bus socketcand://HOST:PORT/CHANNEL`).
//!
//! Speaks the dialogue of linux-can's socketcand daemon (and of our sim-node's server) over
//! TCP with TCP_NODELAY: the server greets with `< hi >`, we send `< open CHANNEL >` and
//! `< rawmode >`, each answered with `< ok >`; then the server streams `< frame … >` and we
//! send `< send … >` (messages are built and parsed by [`canjoint_protocol::socketcand`]).
//! Raw mode has no remote (RTR) frames in either direction, so [`Bus::carries_remote_frames`]
//! is false and sending one is refused. `< error CLASS sec.usec >` reports from the server are
//! decoded like SocketCAN error frames: bus-off ends the run, the rest is logged and counted.
//! The UDP discovery beacon is neither sent nor listened for.

use std::fmt::Write as _;
use std::io::{self, Write as _};
use std::os::fd::AsFd;
use std::time::Duration;

use canjoint_protocol::socketcand::{Message, Splitter};
use canjoint_protocol::{CanId, Frame};
use socketcan::CanErrorFrame;
use tokio::io::AsyncReadExt;
use tokio::net::TcpStream;
use tokio::time::timeout;

use super::socketcan::decode_error_frame;
use super::wall_clock::{MAX_TX_RETRIES, RxSink, WallClock};
use super::{Bus, BusError, BusStats, ClockKind, TimedFrame};

/// How long connecting, and then each handshake answer, may take.
const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(3);

/// A connection to a socketcand server in raw mode.
pub struct SocketcandBus {
    clock: WallClock,
    /// A second handle on the receive task's socket. The control thread writes each `< send >`
    /// itself, straight into the (non-blocking) socket: a handover through a tokio channel to
    /// a writer task would add a cross-thread wake-up (≈ 15–30 µs, more under load) to every
    /// command, which is most of the ≤ 50 µs feedback-to-command budget. The write never
    /// blocks the loop for long: a full send buffer is retried briefly, then reported.
    writer: std::net::TcpStream,
    /// The message being sent, reused so that sending does not allocate.
    line: String,
}

impl SocketcandBus {
    /// Connects to `host:port`, opens `channel` and switches to raw mode.
    pub fn connect(host: &str, port: u16, channel: &str) -> Result<Self, BusError> {
        let name = format!("socketcand://{host}:{port}/{channel}");
        let (host, channel) = (host.to_owned(), channel.to_owned());
        let (clock, writer) = WallClock::start(name, move |sink| async move {
            let (stream, splitter) = handshake(&host, port, &channel, &sink).await?;
            let io_error = |source| BusError::Io {
                bus: sink.bus(),
                error: source,
            };
            let writer =
                std::net::TcpStream::from(stream.as_fd().try_clone_to_owned().map_err(io_error)?);
            Ok((writer, receive(stream, splitter, sink)))
        })?;
        Ok(SocketcandBus {
            clock,
            writer,
            line: String::with_capacity(64),
        })
    }

    fn closed(&self) -> BusError {
        BusError::Closed {
            bus: self.clock.describe(),
            reason: "the socketcand server closed the connection".into(),
        }
    }
}

impl Bus for SocketcandBus {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        if frame.is_remote() {
            return Err(BusError::Invalid(format!(
                "{}: socketcand raw mode has no remote (RTR) frames, so the request for id 0x{:03X} cannot be \
                 sent; use the drive's cyclic feedback or, on fw 0.5 drives, a zero-length data frame",
                self.clock.describe(),
                frame.id().raw()
            )));
        }
        let id_fits = match frame.id() {
            CanId::Standard(raw) => CanId::standard(raw).is_ok(),
            CanId::Extended(raw) => CanId::extended(raw).is_ok(),
        };
        if !id_fits {
            return Err(BusError::Invalid(format!(
                "CAN id 0x{:X} does not fit its identifier format",
                frame.id().raw()
            )));
        }
        self.line.clear();
        // Writing into a String cannot fail.
        let _ = write!(self.line, "{}", Message::Send(*frame));
        let (writer, bytes) = (&self.writer, self.line.as_bytes());
        let mut written = 0;
        let attempt = || {
            while written < bytes.len() {
                match (&*writer).write(&bytes[written..])? {
                    0 => return Err(io::ErrorKind::WriteZero.into()),
                    n => written += n,
                }
            }
            Ok(())
        };
        let buffer_full = |e: &io::Error| e.kind() == io::ErrorKind::WouldBlock;
        self.clock.write_with_retry(attempt, buffer_full).map_err(|e| match e.kind() {
            io::ErrorKind::BrokenPipe | io::ErrorKind::ConnectionReset | io::ErrorKind::ConnectionAborted => self.closed(),
            io::ErrorKind::WouldBlock => BusError::Io {
                bus: self.clock.describe(),
                error: io::Error::new(
                    e.kind(),
                    format!("send buffer still full after {MAX_TX_RETRIES} retries: the server is not reading"),
                ),
            },
            _ => BusError::Io { bus: self.clock.describe(), error: e },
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

    fn carries_remote_frames(&self) -> bool {
        false
    }

    fn describe(&self) -> String {
        self.clock.describe()
    }

    fn stats(&self) -> BusStats {
        self.clock.stats()
    }
}

/// Connects and runs `< hi >`, `< open CHANNEL >` → `< ok >`, `< rawmode >` → `< ok >`.
/// Returns the stream and the splitter, which may already hold the first frames.
async fn handshake(
    host: &str,
    port: u16,
    channel: &str,
    sink: &RxSink,
) -> Result<(TcpStream, Splitter), BusError> {
    let connect_error = |detail: String| BusError::Io {
        bus: sink.bus(),
        error: io::Error::new(
            io::ErrorKind::ConnectionRefused,
            format!("cannot connect to a socketcand server at {host}:{port}: {detail}"),
        ),
    };
    let stream = match timeout(HANDSHAKE_TIMEOUT, TcpStream::connect((host, port))).await {
        Ok(Ok(stream)) => stream,
        Ok(Err(error)) => return Err(connect_error(error.to_string())),
        Err(_) => {
            return Err(connect_error(format!(
                "no answer within {} s",
                HANDSHAKE_TIMEOUT.as_secs()
            )));
        }
    };
    stream.set_nodelay(true).map_err(|source| BusError::Io {
        bus: sink.bus(),
        error: source,
    })?;
    let mut dialogue = Dialogue {
        stream,
        splitter: Splitter::new(),
        bus: sink.bus(),
    };
    dialogue.expect(Message::Hi, "connecting").await?;
    let open = Message::Open(channel.to_owned());
    dialogue.say(&open).await?;
    dialogue.expect(Message::Ok, &open.to_string()).await?;
    dialogue.say(&Message::RawMode).await?;
    dialogue
        .expect(Message::Ok, &Message::RawMode.to_string())
        .await?;
    Ok((dialogue.stream, dialogue.splitter))
}

/// The connection during the handshake.
struct Dialogue {
    stream: TcpStream,
    splitter: Splitter,
    bus: String,
}

impl Dialogue {
    async fn say(&mut self, message: &Message) -> Result<(), BusError> {
        use tokio::io::AsyncWriteExt;
        self.stream
            .write_all(message.to_string().as_bytes())
            .await
            .map_err(|source| BusError::Io {
                bus: self.bus.clone(),
                error: source,
            })
    }

    async fn expect(&mut self, wanted: Message, after: &str) -> Result<(), BusError> {
        let got = loop {
            if let Some(next) = self.splitter.next_message() {
                break next.and_then(|text| Message::parse(&text)).map_err(|e| {
                    BusError::Invalid(format!("{}: bad answer to {after}: {e}", self.bus))
                })?;
            }
            let mut buf = [0u8; 512];
            let closed = |why: String| BusError::Closed {
                bus: self.bus.clone(),
                reason: why,
            };
            match timeout(HANDSHAKE_TIMEOUT, self.stream.read(&mut buf)).await {
                Ok(Ok(0)) => {
                    return Err(closed(format!(
                        "the server hung up instead of answering {after} with {wanted}"
                    )));
                }
                Ok(Ok(n)) => self.splitter.push(&buf[..n]),
                Ok(Err(source)) => {
                    return Err(BusError::Io {
                        bus: self.bus.clone(),
                        error: source,
                    });
                }
                Err(_) => {
                    return Err(closed(format!(
                        "no {wanted} within {} s after {after}: is this a socketcand server?",
                        HANDSHAKE_TIMEOUT.as_secs()
                    )));
                }
            }
        };
        match got {
            got if got == wanted => Ok(()),
            Message::Error(text) => Err(BusError::Closed {
                bus: self.bus.clone(),
                reason: format!("the server refused {after}: {text}"),
            }),
            other => Err(BusError::Invalid(format!(
                "{}: expected {wanted} after {after}, got {other}",
                self.bus
            ))),
        }
    }
}

/// The receive task: splits the stream into messages and forwards the frames.
async fn receive(mut stream: TcpStream, mut splitter: Splitter, sink: RxSink) {
    let mut buf = vec![0u8; 16 * 1024];
    let mut t_s = sink.now_s();
    loop {
        while let Some(next) = splitter.next_message() {
            match next.and_then(|text| Message::parse(&text)) {
                Ok(Message::Frame(frame, _server_time)) => {
                    if !sink.frame(t_s, frame) {
                        return;
                    }
                }
                Ok(Message::Error(text)) => {
                    if let Err(fatal) = server_error(&sink, &text) {
                        sink.fatal(fatal);
                        return;
                    }
                }
                Ok(Message::Echo | Message::Ok) => {}
                Ok(other) => sink.error_event(&format!("unexpected socketcand message {other}")),
                Err(error) => sink.error_event(&error.to_string()),
            }
        }
        match stream.read(&mut buf).await {
            Ok(0) => {
                let reason = "the socketcand server closed the connection".into();
                sink.fatal(BusError::Closed {
                    bus: sink.bus(),
                    reason,
                });
                return;
            }
            Ok(n) => {
                t_s = sink.now_s();
                splitter.push(&buf[..n]);
            }
            // A reset is the server going away, like a clean close: say it the same way.
            Err(source) if source.kind() == std::io::ErrorKind::ConnectionReset => {
                sink.fatal(BusError::Closed {
                    bus: sink.bus(),
                    reason: format!("the socketcand server closed the connection ({source})"),
                });
                return;
            }
            Err(source) => {
                sink.fatal(BusError::Io {
                    bus: sink.bus(),
                    error: source,
                });
                return;
            }
        }
    }
}

/// `< error CLASS sec.usec >` carries the error class bits of a CAN error frame (bus-off is
/// fatal); any other `< error … >` text is a server complaint, logged and counted.
fn server_error(sink: &RxSink, text: &str) -> Result<(), BusError> {
    let words: Vec<&str> = text.split_ascii_whitespace().collect();
    let class = match words.as_slice() {
        [class, time, ..] if time.contains('.') && time.parse::<f64>().is_ok() => {
            u32::from_str_radix(class, 16).ok()
        }
        _ => None,
    };
    match class.and_then(|class| CanErrorFrame::new_error(class, &[]).ok()) {
        Some(error_frame) => {
            let names = decode_error_frame(&sink.bus(), error_frame)?;
            sink.error_event(&format!(
                "CAN error reported by the socketcand server: {names}"
            ));
        }
        None => sink.error_event(&format!("socketcand server error: {text}")),
    }
    Ok(())
}
