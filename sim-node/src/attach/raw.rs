//! The socketcand clients in raw mode, served by the runner thread itself.
//!
//! Each step the runner reads every client's input from its non-blocking socket, as far as
//! the client's [`Credit`] goes, and writes it the step's frames: the node frames and the
//! other clients' frames, as `< frame ID SEC.USEC DATA >`, each message with one `send` call
//! (like the daemon; `MSG_MORE` lets one step's messages leave in one TCP segment). Nothing
//! waits:
//!
//! - **Write side.** A client's outgoing messages wait in a buffer of at most [`OUT_LIMIT`]
//!   bytes, which each step empties as far as the kernel takes them; the kernel's own send
//!   buffer is [`SEND_BUFFER`]. A message that does not fit (the client does not read) is
//!   dropped whole and counted, for the client and in total: the stream never carries half
//!   a message.
//! - **Read side.** At most one [`READ_CHUNK`] per step, and only while the client has
//!   credit; the splitter holds at most one incomplete message.
//! - **Input.** Each message costs one frame of credit; beyond it, messages are dropped and
//!   counted. `< send >` puts a frame on the bus; `< echo >` is answered. Anything else —
//!   malformed, unknown or out of place — is dropped silently and counted: python-can's
//!   client cannot handle an `< error … >` reply. Raw mode has no remote frames: none is
//!   ever taken from a client or written to one.
//! - **Close.** At end of input the connection is dropped, which closes the server's side
//!   after the client's FIN. By default a client's input is read before its frames are
//!   written, and if a write finds the connection reset, what the client sent before the
//!   reset (the kernel keeps it) is still read and forwarded: no client loses its last frames.
//! - **Quirk.** With [`Quirk::ResetOnClose`] a step is ordered like a round of the socketcand
//!   daemon — bus frames out first, then one read of the client's input — and a connection
//!   found reset (by that write, or by a pending socket error) is dropped before its unread
//!   input is read, as the daemon dies when it writes to a reset connection. A client that
//!   closes straight after writing (a reset, if it had frames unread) can thus lose its last
//!   frames; one that drains (shuts down its write side, reads until the server closes, then
//!   closes) never does.

use std::io::{self, Read};
use std::net::TcpStream;
use std::os::fd::AsRawFd;
use std::time::Instant;

use canjoint_protocol::Frame;
use canjoint_protocol::socketcand::{Message, Splitter};

use super::Quirk;
use super::credit::{Credit, READ_CHUNK};
use super::stats::{ServerStats, Slot};

/// Largest backlog of outgoing messages per client, bytes (≈ 200 frames).
pub const OUT_LIMIT: usize = 8 * 1024;
/// Kernel send buffer asked for each client, bytes (Linux doubles it): what a client that
/// stops reading can find waiting when it resumes, ≈ 1 s of one node's stream.
pub const SEND_BUFFER: usize = 64 * 1024;

/// A socketcand connection past its handshake, owned by the runner.
#[derive(Debug)]
pub struct RawClient {
    slot: Slot,
    stream: TcpStream,
    splitter: Splitter,
    credit: Credit,
    /// Messages not yet written, back to back; the first may have been written in part.
    out: Vec<u8>,
    /// Where each message in `out` ends.
    ends: Vec<usize>,
    dropped_full: u64,
    dropped_flood: u64,
    malformed: u64,
    /// The bus of the channel it opened.
    channel: usize,
}

impl RawClient {
    /// A client on a connected `stream` (made non-blocking here), with the input that came
    /// with its handshake still in `splitter`.
    /// `channel` is the runner's bus of the channel it opened.
    pub fn new(
        slot: Slot,
        stream: TcpStream,
        splitter: Splitter,
        channel: usize,
    ) -> io::Result<Self> {
        stream.set_nonblocking(true)?;
        set_send_buffer(&stream, SEND_BUFFER)?;
        Ok(RawClient {
            slot,
            stream,
            splitter,
            credit: Credit::new(Instant::now()),
            out: Vec::with_capacity(OUT_LIMIT),
            ends: Vec::new(),
            dropped_full: 0,
            dropped_flood: 0,
            malformed: 0,
            channel,
        })
    }

    /// The connection's number.
    pub fn id(&self) -> u64 {
        self.slot.id()
    }

    fn stats(&self) -> &ServerStats {
        self.slot.stats()
    }

    /// Queues one message; dropped (and counted) if the backlog is full.
    fn queue(&mut self, message: &[u8]) {
        if self.out.len() + message.len() <= OUT_LIMIT {
            self.out.extend_from_slice(message);
            self.ends.push(self.out.len());
        } else {
            self.dropped_full += 1;
            self.slot.stats().note_dropped_full(Some(self.slot.id()), 1);
        }
    }

    /// Writes the queued messages, one `send` call each (all but the last with `MSG_MORE`, so
    /// that they leave in one segment), until the socket takes no more; `Err` if the
    /// connection has failed. A message the kernel takes only in part (its buffer is full)
    /// is finished by the next call.
    fn flush(&mut self) -> io::Result<()> {
        let (mut sent, mut done, mut result) = (0, 0, Ok(()));
        while let Some(&end) = self.ends.get(done) {
            let more = done + 1 < self.ends.len();
            match send(&self.stream, &self.out[sent..end], more) {
                Ok(n) => {
                    sent += n;
                    if sent < end {
                        break;
                    }
                    done += 1;
                }
                Err(e) if transient(&e) => break,
                Err(e) => {
                    result = Err(e);
                    break;
                }
            }
        }
        self.out.drain(..sent);
        self.ends.drain(..done);
        self.ends.iter_mut().for_each(|end| *end -= sent);
        result
    }

    /// Reads once (within the credit) and handles the complete messages.
    fn read_once(
        &mut self,
        buf: &mut [u8],
        host: &mut Vec<(Frame, u64, usize)>,
    ) -> io::Result<Input> {
        self.credit.refill(Instant::now());
        let budget = self.credit.read_budget().min(buf.len());
        if budget == 0 {
            return Ok(Input::Idle);
        }
        match self.stream.read(&mut buf[..budget]) {
            Ok(0) => Ok(Input::End),
            Ok(n) => {
                self.splitter.push(&buf[..n]);
                self.handle_input(host);
                Ok(Input::Data)
            }
            Err(e) if transient(&e) => Ok(Input::Idle),
            Err(e) => Err(e),
        }
    }

    /// Every message costs one frame of credit; without credit it is dropped and counted.
    fn handle_input(&mut self, host: &mut Vec<(Frame, u64, usize)>) {
        while let Some(next) = self.splitter.next_message() {
            if !self.credit.take() {
                self.dropped_flood += 1;
                self.stats().note_dropped_flood(self.id());
                continue;
            }
            match next.and_then(|text| Message::parse(&text)) {
                Ok(Message::Send(frame)) if !frame.is_remote() => {
                    host.push((frame, self.id(), self.channel))
                }
                Ok(Message::Echo) => self.queue(Message::Echo.to_string().as_bytes()),
                Ok(other) => {
                    self.malformed += 1;
                    let what = format!("unexpected {other} in raw mode");
                    self.stats().note_malformed(self.id(), &what);
                }
                Err(err) => {
                    self.malformed += 1;
                    self.stats().note_malformed(self.id(), &err);
                }
            }
        }
    }

    /// The step's read; `Err(why)` once the connection is to be dropped.
    fn serve_input(
        &mut self,
        quirk: Option<Quirk>,
        buf: &mut [u8],
        host: &mut Vec<(Frame, u64, usize)>,
    ) -> Result<(), Gone> {
        if quirk == Some(Quirk::ResetOnClose) {
            // The daemon notices a reset when it writes, before it reads what is left.
            if let Ok(Some(err)) | Err(err) = self.stream.take_error() {
                return Err(Gone::Reset(err));
            }
        }
        match self.read_once(buf, host) {
            Ok(Input::Data | Input::Idle) => Ok(()),
            Ok(Input::End) => Err(Gone::Closed),
            Err(err) => Err(Gone::Read(err)),
        }
    }

    /// After a failed write (outside quirk mode): what the client sent before the reset is
    /// still readable, and goes to `host` before the connection is dropped.
    fn salvage(&mut self, buf: &mut [u8], host: &mut Vec<(Frame, u64, usize)>) {
        for _ in 0..SALVAGE_READS {
            if !matches!(self.read_once(buf, host), Ok(Input::Data)) {
                return;
            }
        }
    }
}

/// What one read found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Input {
    /// Bytes, handled.
    Data,
    /// Nothing now (or no credit to read it).
    Idle,
    /// The client's end of input.
    End,
}

/// Reads of a reset connection's last input, at most.
const SALVAGE_READS: usize = 4;

/// One `send(2)`, with `MSG_MORE` if more data follows at once (never raising SIGPIPE).
fn send(stream: &TcpStream, bytes: &[u8], more: bool) -> io::Result<usize> {
    let flags = libc::MSG_NOSIGNAL | if more { libc::MSG_MORE } else { 0 };
    // SAFETY: a valid socket descriptor and a readable buffer of the length given.
    let n = unsafe {
        libc::send(
            stream.as_raw_fd(),
            bytes.as_ptr().cast(),
            bytes.len(),
            flags,
        )
    };
    // A negative count is an error, reported by errno.
    usize::try_from(n).map_err(|_| io::Error::last_os_error())
}

fn set_send_buffer(stream: &TcpStream, bytes: usize) -> io::Result<()> {
    let size = libc::c_int::try_from(bytes).unwrap_or(libc::c_int::MAX);
    // SAFETY: a valid socket descriptor, and a c_int option value of the size given.
    let rc = unsafe {
        libc::setsockopt(
            stream.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_SNDBUF,
            (&size as *const libc::c_int).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        )
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

fn transient(err: &io::Error) -> bool {
    matches!(
        err.kind(),
        io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted
    )
}

/// The raw-mode clients of one runner.
#[derive(Debug)]
pub(crate) struct Clients {
    list: Vec<RawClient>,
    quirk: Option<Quirk>,
    buf: Vec<u8>,
}

impl Clients {
    pub fn new(quirk: Option<Quirk>) -> Self {
        Clients {
            list: Vec::new(),
            quirk,
            buf: vec![0; READ_CHUNK],
        }
    }

    pub fn add(&mut self, client: RawClient) {
        tracing::info!(client = client.id(), "socketcand client in raw mode");
        self.list.push(client);
    }

    /// Reads every client's input; its host frames go to `host` with the client's number.
    pub fn read(&mut self, host: &mut Vec<(Frame, u64, usize)>) {
        let (quirk, buf) = (self.quirk, &mut self.buf);
        self.list
            .retain_mut(|client| match client.serve_input(quirk, buf, host) {
                Ok(()) => true,
                Err(why) => {
                    gone(client, &why);
                    false
                }
            });
    }

    /// Queues `message` (the `< frame … >` of `frame`, on bus `channel`) for every client of
    /// that channel but `except`. Remote frames are never queued: raw mode has no syntax for
    /// them.
    pub fn queue(&mut self, message: &[u8], frame: &Frame, except: Option<u64>, channel: usize) {
        if frame.is_remote() {
            return;
        }
        for client in &mut self.list {
            if Some(client.id()) != except && client.channel == channel {
                client.queue(message);
            }
        }
    }

    /// Queues an error report (`< error … >`) for every client on `channel`.
    pub fn queue_report(&mut self, message: &[u8], channel: usize) {
        for client in self.list.iter_mut().filter(|c| c.channel == channel) {
            client.queue(message);
        }
    }

    /// Writes every client's backlog, one call each. A client whose write fails is dropped;
    /// outside quirk mode its last input goes to `host` first.
    pub fn flush(&mut self, host: &mut Vec<(Frame, u64, usize)>) {
        let (quirk, buf) = (self.quirk, &mut self.buf);
        self.list.retain_mut(|client| match client.flush() {
            Ok(()) => true,
            Err(err) if quirk.is_some() => {
                gone(client, &Gone::WriteLostInput(err));
                false
            }
            Err(err) => {
                client.salvage(buf, host);
                gone(client, &Gone::Write(err));
                false
            }
        });
    }
}

/// Why a raw-mode client's connection was dropped.
#[derive(Debug, thiserror::Error)]
enum Gone {
    /// The client reset the connection (`--quirk reset-on-close`).
    #[error("reset ({0}); unread input lost")]
    Reset(#[source] io::Error),
    /// The client closed its end.
    #[error("closed by the client")]
    Closed,
    /// A read failed.
    #[error(transparent)]
    Read(io::Error),
    /// A write failed (in quirk mode): what the client sent last is not read.
    #[error("{0}; unread input lost")]
    WriteLostInput(#[source] io::Error),
    /// A write failed; what the client sent last was read first.
    #[error(transparent)]
    Write(io::Error),
}

fn gone(client: &RawClient, why: &Gone) {
    tracing::info!(
        client = client.id(),
        dropped_full = client.dropped_full,
        dropped_flood = client.dropped_flood,
        malformed = client.malformed,
        "socketcand client gone: {why}"
    );
}
