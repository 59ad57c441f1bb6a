//! A socketcand raw-mode server on TCP, so that socketcand clients such as python-can's
//! `interface="socketcand"` or the gateway's `socketcand://` bus reach the emulated nodes
//! where the kernel has no SocketCAN. It behaves like linux-can's socketcand daemon where
//! clients rely on it.
//!
//! This module runs the accept loop and each connection's handshake on tokio:
//! - the server greets with `< hi >`; `< open CHANNEL >` (any name when the sim has one bus;
//!   one of its channels' names when it has several, e.g. an arm's two buses) is
//!   answered `< ok >`; `< rawmode >` is answered `< ok >`, and ~50 ms later the connection is
//!   handed to the runner thread, which serves it from then on ([`super::raw`]): bus frames
//!   flow as `< frame ID SEC.USEC DATA >` (python-can reads the `< ok >` alone);
//! - `< echo >` is answered `< echo >` at any time;
//! - after `open`, `< send ID DLC B… >` puts a frame on the bus, within the client's credit
//!   ([`super::credit`]);
//! - before `open`, a malformed or out-of-place message is answered `< error … >`; after it,
//!   such messages are dropped silently (python-can's client cannot take an error reply).
//!   Both are counted ([`ServerStats::malformed`]).
//!
//! At most [`MAX_CLIENTS`] connections are open at once; more are closed at once, with a log
//! line. A connection that has not reached raw mode [`HANDSHAKE_LIMIT`] after it was
//! accepted is closed and counted. Both limits can be changed ([`Limits`], [`serve_with`]).
//! Warnings are rate-limited ([`super::stats`]). No UDP beacon is ever sent. How a client's
//! close is handled, by default and with `--quirk reset-on-close` ([`super::Quirk`]), is
//! described in [`super::raw`].
//!
//! socketcand has no CAN FD: nodes that speak it (moteus) are refused before the server
//! starts ([`refuse_fd`]).

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use canjoint_protocol::DriveProtocol;
use canjoint_protocol::socketcand::{Message, SocketcandError, Splitter};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};

use super::credit::{Credit, READ_CHUNK};
use super::raw::RawClient;
use super::stats::{RateLimited, Slot};
use super::{BusLink, NoChannel, Origin, SendError};

pub use super::stats::ServerStats;

/// Pause between the rawmode `< ok >` and the first frame.
pub const RAWMODE_SETTLE: Duration = Duration::from_millis(50);
/// Most connections open at once.
pub const MAX_CLIENTS: usize = 32;
/// Longest time from accepting a connection to raw mode.
pub const HANDSHAKE_LIMIT: Duration = Duration::from_secs(10);
/// Pause while a client in the handshake has no credit left.
const CREDIT_WAIT: Duration = Duration::from_millis(1);

/// The server's limits on its clients.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Most connections open at once.
    pub max_clients: usize,
    /// Longest time from accepting a connection to raw mode.
    pub handshake: Duration,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_clients: MAX_CLIENTS,
            handshake: HANDSHAKE_LIMIT,
        }
    }
}

/// Accepts clients on `listener` for ever (until the task is dropped), with the default
/// [`Limits`].
pub async fn serve(listener: TcpListener, link: BusLink) {
    serve_with(listener, link, Limits::default()).await;
}

/// A CAN FD drive offered to the socketcand transport, which has no FD frames.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[error(
    "{protocol} speaks CAN FD and socketcand carries classic CAN frames only: serve it on a \
     SocketCAN interface with MTU 72 (--bus vcan0), or use the gateway's --bus sim"
)]
pub struct FdOverSocketcand {
    /// The protocol that needs FD.
    pub protocol: DriveProtocol,
}

/// Refuses, before anything is served, nodes of a `protocol` that needs CAN FD (moteus).
pub fn refuse_fd(protocol: DriveProtocol) -> Result<(), FdOverSocketcand> {
    if protocol.needs_fd() {
        Err(FdOverSocketcand { protocol })
    } else {
        Ok(())
    }
}

/// Accepts clients on `listener` for ever (until the task is dropped).
pub async fn serve_with(listener: TcpListener, link: BusLink, limits: Limits) {
    let accept_failed = RateLimited::default();
    loop {
        match listener.accept().await {
            Ok((stream, peer)) => {
                let Some(slot) = link.stats().try_open(limits.max_clients, peer) else {
                    continue;
                };
                tracing::info!(%peer, client = slot.id(), "socketcand client connected");
                let link = link.clone();
                tokio::spawn(connection(stream, peer, slot, link, limits.handshake));
            }
            Err(err) => {
                if let Some(held) = accept_failed.allow() {
                    tracing::warn!(held_back = held, "accept failed: {err}");
                }
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
        }
    }
}

async fn connection(
    stream: TcpStream,
    peer: SocketAddr,
    slot: Slot,
    link: BusLink,
    limit: Duration,
) {
    let id = slot.id();
    // Pinned here so that a timed-out connection is counted before it is closed.
    let handshake = std::pin::pin!(handshake(stream, id, &link));
    match tokio::time::timeout(limit, handshake).await {
        Ok(Ok(Some((stream, splitter, channel)))) => {
            match stream
                .into_std()
                .and_then(|stream| RawClient::new(slot, stream, splitter, channel))
            {
                Ok(client) => {
                    if !link.register(client) {
                        tracing::info!(
                            client = id,
                            "socketcand client dropped: the runner has stopped"
                        );
                    }
                }
                Err(err) => tracing::info!(client = id, %peer, "socketcand client gone: {err}"),
            }
        }
        Ok(Ok(None)) => tracing::info!(client = id, "socketcand client gone in the handshake"),
        Ok(Err(err)) => tracing::info!(client = id, "socketcand client gone: {err}"),
        Err(_) => link.stats().note_handshake_timeout(id, limit),
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stage {
    Greeted,
    /// The channel's bus is open.
    Open(usize),
    Raw(usize),
}

/// Text for `< error … >`: printable ASCII without angle brackets.
fn error_message(text: &str) -> String {
    let clean: String = text
        .chars()
        .map(|c| {
            if c == '<' || c == '>' || !(c.is_ascii_graphic() || c == ' ') {
                '\''
            } else {
                c
            }
        })
        .collect();
    Message::Error(clean).to_string()
}

/// Greets, opens and enters raw mode; the stream and the input that came after `< rawmode >`,
/// or `None` if the client closed first.
async fn handshake(
    mut stream: TcpStream,
    id: u64,
    link: &BusLink,
) -> std::io::Result<Option<(TcpStream, Splitter, usize)>> {
    stream.set_nodelay(true)?;
    stream.write_all(Message::Hi.to_string().as_bytes()).await?;
    let mut stage = Stage::Greeted;
    let mut splitter = Splitter::new();
    let mut credit = Credit::new(Instant::now());
    let mut buf = vec![0u8; READ_CHUNK];
    loop {
        credit.refill(Instant::now());
        let budget = credit.read_budget();
        if budget == 0 {
            tokio::time::sleep(CREDIT_WAIT).await;
            continue;
        }
        let n = stream.read(&mut buf[..budget]).await?;
        if n == 0 {
            return Ok(None);
        }
        splitter.push(&buf[..n]);
        while let Some(next) = splitter.next_message() {
            if !credit.take() {
                link.stats().note_dropped_flood(id);
                continue;
            }
            let reply = match next.and_then(|text| Message::parse(&text)) {
                Ok(message) => handle(message, &mut stage, id, link),
                Err(err) => Err(Refused::Malformed(err)),
            };
            match reply {
                Ok(Some(reply)) => stream.write_all(reply.as_bytes()).await?,
                Ok(None) => {}
                Err(why) => {
                    link.stats().note_malformed(id, &why);
                    if stage == Stage::Greeted {
                        stream
                            .write_all(error_message(&why.to_string()).as_bytes())
                            .await?;
                    }
                }
            }
            if let Stage::Raw(channel) = stage {
                tokio::time::sleep(RAWMODE_SETTLE).await;
                return Ok(Some((stream, splitter, channel)));
            }
        }
    }
}

/// Why a handshake message was not taken.
#[derive(Debug, thiserror::Error)]
enum Refused {
    /// It is no socketcand message.
    #[error(transparent)]
    Malformed(#[from] SocketcandError),
    /// `< open CHANNEL >` of a channel the server does not have.
    #[error(transparent)]
    NoChannel(#[from] NoChannel),
    /// `< send … >` before `< open … >`.
    #[error("send before open")]
    SendBeforeOpen,
    /// A message out of place at this stage.
    #[error("unexpected {0} here")]
    Unexpected(Message),
}

/// The reply to one well-formed message, if any; `Err` for an out-of-place one.
fn handle(
    message: Message,
    stage: &mut Stage,
    id: u64,
    link: &BusLink,
) -> Result<Option<String>, Refused> {
    match (message, *stage) {
        (Message::Echo, _) => Ok(Some(Message::Echo.to_string())),
        (Message::Open(channel), Stage::Greeted) => {
            let bus = link.channel(&channel)?;
            tracing::info!(client = id, %channel, "channel opened");
            *stage = Stage::Open(bus);
            Ok(Some(Message::Ok.to_string()))
        }
        (Message::RawMode, Stage::Open(bus)) => {
            *stage = Stage::Raw(bus);
            Ok(Some(Message::Ok.to_string()))
        }
        (Message::Send(frame), Stage::Open(bus) | Stage::Raw(bus)) => {
            match link.send(frame, Origin::Client(id), bus) {
                Ok(()) => {}
                Err(SendError::Full) => link.stats().note_dropped_flood(id),
                Err(SendError::Gone) => tracing::debug!(client = id, "the runner has stopped"),
            }
            Ok(None)
        }
        (Message::Send(_), Stage::Greeted) => Err(Refused::SendBeforeOpen),
        (other, _) => Err(Refused::Unexpected(other)),
    }
}
