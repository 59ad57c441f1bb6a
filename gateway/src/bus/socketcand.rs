//! socketcand client in raw mode (`--bus socketcand://HOST:PORT/CHANNEL`).
//!
//! Speaks the dialogue of linux-can's socketcand daemon (and of sim-node's server) over TCP
//! with TCP_NODELAY: the server greets with `< hi >`, we send `< open CHANNEL >` and
//! `< rawmode >`, each answered with `< ok >`; then the server streams `< frame … >` and we
//! send `< send … >`. Every step of the handshake has one overall time bound
//! ([`HANDSHAKE_LIMIT_S`]) and looks at the stop flag between short waits, so a server that
//! drips one byte a second cannot hold the gateway, and Ctrl-C ends it at once.
//!
//! After the handshake the socket is non-blocking and served on the caller's thread: the
//! control thread sleeps in `ppoll` on it, reads, parses and writes its command, with no
//! hand-over to another thread. Each `< send >` is written with one `write` call: the daemon
//! cannot reassemble a message split across two reads and drops the connection.
//!
//! The server stamps each frame with the time it saw it on the bus; that stamp is the frame's
//! [`TimedFrame::t_s`] (mapped to our clock) where it is plausible, the receive time otherwise.
//!
//! Raw mode has no remote (RTR) frames in either direction, so sending one is refused.
//! `< error CLASS sec.usec >` reports are decoded like SocketCAN error frames: bus-off ends the
//! run, the rest is logged and counted. Malformed messages are counted
//! ([`BusStats::stream_errors`]) and logged at most once a second. The UDP discovery beacon
//! is neither sent nor listened for.
//!
//! [`close`](Bus::close) drains: it shuts down the write side, reads until the server closes
//! (bounded), then closes. The daemon handles bus frames before client input and dies on a
//! connection reset, so a client that closes straight after its last frames can lose them.

use std::io::{self, Read, Write as _};
use std::net::{Shutdown, SocketAddr, TcpStream, ToSocketAddrs};
use std::os::fd::{AsFd, BorrowedFd};
use std::time::{Duration, Instant};

use canjoint_protocol::Frame;
use canjoint_protocol::socketcand::{Message, Splitter};
use socket2::{Domain, Protocol, SockAddr, Socket, Type};
use socketcan::CanErrorFrame;

use super::BusError;
use super::socketcan::decode_error_frame;
use super::wait::readable;
use super::wall::{Link, Port, WallBus};
use crate::Interrupt;
use crate::rate_limit::RateLimited;

/// Longest time the connection and the whole handshake may take, s.
pub const HANDSHAKE_LIMIT_S: f64 = 3.0;

/// Largest read per call, bytes.
const READ_CHUNK: usize = 16 * 1024;

/// How long a write may wait for room in a full send buffer, s.
const WRITE_WAIT_S: f64 = 0.002;

/// A connection to a socketcand server in raw mode.
pub type SocketcandBus = WallBus<SocketcandLink>;

/// A TCP connection in socketcand's raw mode, the transport of a [`SocketcandBus`].
pub struct SocketcandLink {
    port: Port,
    stream: TcpStream,
    splitter: Splitter,
    /// The message being sent, reused so that sending does not allocate.
    line: String,
    buf: Vec<u8>,
    /// Why reading stopped, once the server has closed.
    closed: Option<String>,
    malformed: RateLimited,
}

impl SocketcandBus {
    /// Connects to `host:port`, opens `channel` and switches to raw mode.
    pub fn connect(
        host: &str,
        port: u16,
        channel: &str,
        interrupt: &Interrupt,
    ) -> Result<Self, BusError> {
        let name = format!("socketcand://{host}:{port}/{channel}");
        let deadline = Instant::now() + Duration::from_secs_f64(HANDSHAKE_LIMIT_S);
        let stream = connect(&name, host, port, deadline, interrupt)?;
        let port = Port::new(name);
        stream.set_nodelay(true).map_err(|e| port.io_error(e))?;
        stream.set_nonblocking(true).map_err(|e| port.io_error(e))?;
        let mut bus = SocketcandLink {
            port,
            stream,
            splitter: Splitter::new(),
            line: String::with_capacity(64),
            buf: vec![0; READ_CHUNK],
            closed: None,
            malformed: RateLimited::new(1.0),
        };
        bus.expect(Message::Hi, "connecting", deadline, interrupt)?;
        let open = Message::Open(channel.to_owned());
        bus.say(&open)?;
        bus.expect(Message::Ok, &open.to_string(), deadline, interrupt)?;
        bus.say(&Message::RawMode)?;
        bus.expect(
            Message::Ok,
            &Message::RawMode.to_string(),
            deadline,
            interrupt,
        )?;
        Ok(WallBus::new(bus))
    }
}

impl SocketcandLink {
    fn gone(&self) -> BusError {
        BusError::Closed {
            bus: self.port.name().to_owned(),
            reason: self
                .closed
                .clone()
                .unwrap_or_else(|| "the socketcand server closed the connection".into()),
        }
    }

    fn say(&mut self, message: &Message) -> Result<(), BusError> {
        self.line.clear();
        use std::fmt::Write as _;
        // Writing into a String cannot fail.
        let _ = write!(self.line, "{message}");
        let line = std::mem::take(&mut self.line);
        let written = self.write_message(line.as_bytes());
        self.line = line;
        written
    }

    /// Writes one message with one `write` where the send buffer has room, waiting briefly
    /// for room when it has none.
    fn write_message(&mut self, bytes: &[u8]) -> Result<(), BusError> {
        let give_up = Instant::now() + Duration::from_secs_f64(WRITE_WAIT_S);
        let mut written = 0;
        while written < bytes.len() {
            match (&self.stream).write(&bytes[written..]) {
                Ok(0) => return Err(self.write_error(io::ErrorKind::WriteZero.into())),
                Ok(n) => written += n,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                    if Instant::now() >= give_up {
                        return Err(BusError::Io {
                            bus: self.port.name().to_owned(),
                            error: io::Error::new(
                                e.kind(),
                                "send buffer still full after 2 ms: the server is not reading",
                            ),
                        });
                    }
                    self.port.stats_mut().tx_retries += 1;
                    std::thread::sleep(Duration::from_micros(50));
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(self.write_error(e)),
            }
        }
        Ok(())
    }

    fn write_error(&self, error: io::Error) -> BusError {
        match error.kind() {
            io::ErrorKind::BrokenPipe
            | io::ErrorKind::ConnectionReset
            | io::ErrorKind::ConnectionAborted => BusError::Closed {
                bus: self.port.name().to_owned(),
                reason: format!("the socketcand server closed the connection ({error})"),
            },
            _ => BusError::Io {
                bus: self.port.name().to_owned(),
                error,
            },
        }
    }

    /// Reads what the socket has (non-blocking). `Ok(false)`: nothing there.
    fn read_some(&mut self) -> Result<bool, BusError> {
        if self.closed.is_some() {
            return Err(self.gone());
        }
        match self.stream.read(&mut self.buf) {
            Ok(0) => {
                self.closed = Some("the socketcand server closed the connection".into());
                Err(self.gone())
            }
            Ok(n) => {
                self.splitter.push(&self.buf[..n]);
                Ok(true)
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => Ok(false),
            Err(e) if e.kind() == io::ErrorKind::Interrupted => Ok(true),
            // A reset is the server going away, like a clean close: say it the same way.
            Err(e) if e.kind() == io::ErrorKind::ConnectionReset => {
                self.closed = Some(format!("the socketcand server closed the connection ({e})"));
                Err(self.gone())
            }
            Err(error) => Err(BusError::Io {
                bus: self.port.name().to_owned(),
                error,
            }),
        }
    }

    /// The next parsed message already received, counting and skipping malformed ones.
    fn next_buffered(&mut self) -> Option<Message> {
        while let Some(next) = self.splitter.next_message() {
            match next.and_then(|text| Message::parse(&text)) {
                Ok(message) => return Some(message),
                Err(error) => {
                    self.port.stats_mut().stream_errors += 1;
                    if let Some(suppressed) = self.malformed.allow(self.port.now_s()) {
                        tracing::warn!(
                            bus = %self.port.name(),
                            "malformed socketcand message: {error} ({suppressed} more not shown)"
                        );
                    }
                }
            }
        }
        None
    }

    /// During the handshake: waits for `wanted`, bounded by `deadline` and the stop flag.
    fn expect(
        &mut self,
        wanted: Message,
        after: &str,
        deadline: Instant,
        interrupt: &Interrupt,
    ) -> Result<(), BusError> {
        loop {
            let next = match self.splitter.next_message() {
                Some(Ok(text)) => Some(Message::parse(&text).map_err(|e| e.to_string())),
                Some(Err(e)) => Some(Err(e.to_string())),
                None => None,
            };
            if let Some(got) = next {
                let got = got.map_err(|e| BusError::Handshake {
                    bus: self.port.name().to_owned(),
                    reason: format!("bad answer to {after} ({e}): is this a socketcand server?"),
                })?;
                return match got {
                    got if got == wanted => Ok(()),
                    Message::Error(text) => Err(BusError::Closed {
                        bus: self.port.name().to_owned(),
                        reason: format!("the server refused {after}: {text}"),
                    }),
                    other => Err(BusError::Handshake {
                        bus: self.port.name().to_owned(),
                        reason: format!("expected {wanted} after {after}, got {other}"),
                    }),
                };
            }
            if let Some(signal) = interrupt.raised() {
                return Err(BusError::Interrupted {
                    signal,
                    what: format!("waiting for {wanted} from {}", self.port.name()),
                });
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(BusError::Timeout {
                    bus: self.port.name().to_owned(),
                    what: format!(
                        "the socketcand handshake (no {wanted} after {after}: is this a socketcand server?)"
                    ),
                    limit_s: HANDSHAKE_LIMIT_S,
                });
            }
            let slice = deadline.min(now + Duration::from_secs_f64(Interrupt::SLICE_S));
            let ready = readable(self.stream.as_fd(), slice).map_err(|error| BusError::Io {
                bus: self.port.name().to_owned(),
                error,
            })?;
            if ready {
                match self.read_some() {
                    Ok(_) => {}
                    Err(BusError::Closed { bus, .. }) => {
                        return Err(BusError::Closed {
                            bus,
                            reason: format!(
                                "the server hung up instead of answering {after} with {wanted}"
                            ),
                        });
                    }
                    Err(e) => return Err(e),
                }
            }
        }
    }

    /// `< error CLASS sec.usec >` carries the class bits of a CAN error frame (bus-off is
    /// fatal); any other `< error … >` text is a server complaint, logged and counted.
    fn server_error(&mut self, text: &str) -> Result<(), BusError> {
        let words: Vec<&str> = text.split_ascii_whitespace().collect();
        let class = match words.as_slice() {
            [class, time, ..] if time.contains('.') && time.parse::<f64>().is_ok() => {
                u32::from_str_radix(class, 16).ok()
            }
            _ => None,
        };
        self.port.stats_mut().error_events += 1;
        if let Some(class) = class {
            self.port.stats_mut().last_error = Some(super::CanErrorReport {
                class,
                data: [0; 8],
            });
        }
        let what = match class.and_then(|class| CanErrorFrame::new_error(class, &[]).ok()) {
            Some(error_frame) => format!(
                "CAN error reported by the socketcand server: {}",
                decode_error_frame(self.port.name(), error_frame)?
            ),
            None => format!("socketcand server error: {text}"),
        };
        self.port.warn(&what);
        Ok(())
    }
}

/// A TCP connection to `host:port` that gives up at `deadline` and looks at the stop flag
/// while it waits.
fn connect(
    name: &str,
    host: &str,
    port: u16,
    deadline: Instant,
    interrupt: &Interrupt,
) -> Result<TcpStream, BusError> {
    let refused = |detail: String| BusError::Io {
        bus: name.to_owned(),
        error: io::Error::new(
            io::ErrorKind::ConnectionRefused,
            format!("cannot connect to a socketcand server at {host}:{port}: {detail}"),
        ),
    };
    let addrs: Vec<SocketAddr> = (host, port)
        .to_socket_addrs()
        .map_err(|e| refused(format!("cannot resolve the host ({e})")))?
        .collect();
    let addr = *addrs
        .first()
        .ok_or_else(|| refused("the host has no address".into()))?;
    let socket = Socket::new(Domain::for_address(addr), Type::STREAM, Some(Protocol::TCP))
        .map_err(|e| refused(e.to_string()))?;
    socket
        .set_nonblocking(true)
        .map_err(|e| refused(e.to_string()))?;
    match socket.connect(&SockAddr::from(addr)) {
        Ok(()) => {}
        Err(e) if e.raw_os_error() == Some(libc::EINPROGRESS) => loop {
            if let Some(signal) = interrupt.raised() {
                return Err(BusError::Interrupted {
                    signal,
                    what: format!("connecting to {name}"),
                });
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(refused(format!("no answer within {HANDSHAKE_LIMIT_S} s")));
            }
            let slice = deadline.min(now + Duration::from_secs_f64(Interrupt::SLICE_S));
            if writable(&socket, slice).map_err(|e| refused(e.to_string()))? {
                if let Some(error) = socket.take_error().map_err(|e| refused(e.to_string()))? {
                    return Err(refused(error.to_string()));
                }
                break;
            }
        },
        Err(e) => return Err(refused(e.to_string())),
    }
    Ok(socket.into())
}

/// Sleeps until the connecting socket is writable (connected or failed) or `deadline`.
fn writable(socket: &Socket, deadline: Instant) -> io::Result<bool> {
    use std::os::fd::AsRawFd;
    let left = deadline.saturating_duration_since(Instant::now());
    let mut pollfd = libc::pollfd {
        fd: socket.as_raw_fd(),
        events: libc::POLLOUT,
        revents: 0,
    };
    let timeout_ms = i32::try_from(left.as_millis()).unwrap_or(i32::MAX).max(1);
    // SAFETY: one valid pollfd that outlives the call.
    let rc = unsafe { libc::poll(&mut pollfd, 1, timeout_ms) };
    match rc {
        0 => Ok(false),
        n if n > 0 => Ok(true),
        _ => {
            let e = io::Error::last_os_error();
            if e.kind() == io::ErrorKind::Interrupted {
                Ok(false)
            } else {
                Err(e)
            }
        }
    }
}

impl Link for SocketcandLink {
    fn port(&self) -> &Port {
        &self.port
    }

    fn port_mut(&mut self) -> &mut Port {
        &mut self.port
    }

    fn fd(&self) -> BorrowedFd<'_> {
        self.stream.as_fd()
    }

    fn send_frame(&mut self, frame: &Frame) -> Result<(), BusError> {
        if frame.is_fd() {
            return Err(BusError::NoFdFrames {
                bus: self.port.name().to_owned(),
                reason: "socketcand's protocol has no CAN FD frames",
                id: frame.id(),
            });
        }
        if frame.is_remote() {
            return Err(BusError::NoRemoteFrames {
                bus: self.port.name().to_owned(),
                id: frame.id(),
            });
        }
        self.say(&Message::Send(*frame))
    }

    fn poll_frame(&mut self) -> Result<Option<(Frame, f64)>, BusError> {
        loop {
            while let Some(message) = self.next_buffered() {
                match message {
                    Message::Frame(frame, stamp) => {
                        let unix_s = stamp.secs as f64 + f64::from(stamp.micros) * 1e-6;
                        return Ok(Some((frame, unix_s)));
                    }
                    Message::Error(text) => self.server_error(&text)?,
                    Message::Echo | Message::Ok => {}
                    other => {
                        self.port.stats_mut().stream_errors += 1;
                        if let Some(suppressed) = self.malformed.allow(self.port.now_s()) {
                            tracing::warn!(
                                bus = %self.port.name(),
                                "unexpected socketcand message {other} ({suppressed} more not shown)"
                            );
                        }
                    }
                }
            }
            if !self.read_some()? {
                return Ok(None);
            }
        }
    }

    fn carries_remote_frames(&self) -> bool {
        false
    }

    fn close(&mut self, timeout_s: f64) -> Result<(), BusError> {
        if self.closed.is_some() {
            return Ok(());
        }
        let _ = self.stream.shutdown(Shutdown::Write);
        let deadline = Instant::now() + Duration::from_secs_f64(timeout_s.max(0.0));
        loop {
            match self.read_some() {
                Ok(true) => {
                    // Drop what arrives: only the server's close matters now.
                    while self.splitter.next_message().is_some() {}
                }
                Ok(false) => {}
                Err(BusError::Closed { .. }) => return Ok(()),
                Err(e) => return Err(e),
            }
            if Instant::now() >= deadline {
                return Err(BusError::Timeout {
                    bus: self.port.name().to_owned(),
                    what: "closing (the server did not close its side after ours)".into(),
                    limit_s: timeout_s,
                });
            }
            readable(self.stream.as_fd(), deadline).map_err(|error| self.port.io_error(error))?;
        }
    }
}
