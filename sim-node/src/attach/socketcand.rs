//! A socketcand raw-mode server on TCP (design.md §5), so that socketcand clients such as
//! python-can's `interface="socketcand"` or the gateway's `socketcand://` bus reach the
//! emulated nodes where the kernel has no SocketCAN.
//!
//! Per connection: the server sends `< hi >`; `< open CHANNEL >` (any name: the sim has one
//! bus) is answered `< ok >`; `< rawmode >` is answered `< ok >`, and ~50 ms later bus frames
//! start to flow as `< frame ID SEC.USEC DATA >` (python-can reads the `< ok >` alone). After
//! `open`, `< send ID DLC B… >` puts a frame on the bus. `< echo >` is answered `< echo >`.
//! Malformed or out-of-place messages are answered `< error … >` and counted, never fatal.
//! Raw mode carries no remote frames, so none is ever sent; no UDP beacon is ever sent.
//! Several clients may connect at once; each hears the nodes and the other clients.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use canjoint_protocol::socketcand::{Message, Splitter, Timestamp};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::broadcast;

use super::{BusEvent, BusLink, Origin};

/// Pause between the rawmode `< ok >` and the first frame.
const RAWMODE_SETTLE: Duration = Duration::from_millis(50);

/// Counters shared by all connections.
#[derive(Debug, Default)]
pub struct ServerStats {
    malformed: AtomicU64,
    connections: AtomicU64,
}

impl ServerStats {
    /// Malformed or out-of-place messages received so far.
    pub fn malformed(&self) -> u64 {
        self.malformed.load(Ordering::Relaxed)
    }

    /// Connections accepted so far.
    pub fn connections(&self) -> u64 {
        self.connections.load(Ordering::Relaxed)
    }
}

/// Accepts clients on `listener` for ever (until the task is dropped).
pub async fn serve(listener: TcpListener, link: BusLink, stats: Arc<ServerStats>) {
    loop {
        match listener.accept().await {
            Ok((stream, peer)) => {
                let id = stats.connections.fetch_add(1, Ordering::Relaxed);
                tracing::info!(%peer, client = id, "socketcand client connected");
                let (link, stats) = (link.clone(), Arc::clone(&stats));
                tokio::spawn(async move {
                    if let Err(err) = session(stream, id, link, &stats).await {
                        tracing::info!(client = id, "socketcand client gone: {err}");
                    }
                });
            }
            Err(err) => {
                tracing::warn!("accept failed: {err}");
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stage {
    Greeted,
    Open,
    Raw,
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

async fn session(
    stream: TcpStream,
    id: u64,
    link: BusLink,
    stats: &ServerStats,
) -> std::io::Result<()> {
    stream.set_nodelay(true)?;
    let (mut reader, mut writer) = stream.into_split();
    writer.write_all(Message::Hi.to_string().as_bytes()).await?;
    let mut stage = Stage::Greeted;
    let mut splitter = Splitter::new();
    let mut events: Option<broadcast::Receiver<BusEvent>> = None;
    let mut buf = [0u8; 4096];
    loop {
        tokio::select! {
            read = reader.read(&mut buf) => {
                let n = read?;
                if n == 0 {
                    return Ok(());
                }
                splitter.push(&buf[..n]);
                while let Some(next) = splitter.next_message() {
                    let reply = match next.map(|text| Message::parse(&text)) {
                        Ok(Ok(message)) => handle(message, &mut stage, id, &link),
                        Ok(Err(err)) => Some(error_message(&err.to_string())),
                        Err(err) => Some(error_message(&err.to_string())),
                    };
                    let Some(reply) = reply else { continue };
                    if reply.starts_with("< error") {
                        stats.malformed.fetch_add(1, Ordering::Relaxed);
                        tracing::debug!(client = id, "{reply}");
                    }
                    writer.write_all(reply.as_bytes()).await?;
                    if stage == Stage::Raw && events.is_none() {
                        tokio::time::sleep(RAWMODE_SETTLE).await;
                        events = Some(link.events.subscribe());
                    }
                }
            }
            event = next_event(&mut events) => {
                let mut out = String::new();
                push_frame(&mut out, event, id);
                while let Some(Ok(more)) = events.as_mut().map(broadcast::Receiver::try_recv) {
                    push_frame(&mut out, Ok(more), id);
                }
                if !out.is_empty() {
                    writer.write_all(out.as_bytes()).await?;
                }
            }
        }
    }
}

/// The next bus event, or never while the client is not in raw mode.
async fn next_event(
    events: &mut Option<broadcast::Receiver<BusEvent>>,
) -> Result<BusEvent, broadcast::error::RecvError> {
    match events {
        Some(rx) => rx.recv().await,
        None => std::future::pending().await,
    }
}

fn push_frame(out: &mut String, event: Result<BusEvent, broadcast::error::RecvError>, id: u64) {
    match event {
        Ok(event) if event.origin != Origin::Client(id) && !event.frame.is_remote() => {
            out.push_str(
                &Message::Frame(event.frame, Timestamp::from_secs_f64(event.unix_s)).to_string(),
            );
        }
        Ok(_) => {}
        Err(broadcast::error::RecvError::Lagged(n)) => {
            tracing::warn!(client = id, "client too slow: {n} frames lost")
        }
        Err(broadcast::error::RecvError::Closed) => {}
    }
}

/// The reply to one well-formed message, if any.
fn handle(message: Message, stage: &mut Stage, id: u64, link: &BusLink) -> Option<String> {
    match (message, *stage) {
        (Message::Echo, _) => Some(Message::Echo.to_string()),
        (Message::Open(channel), Stage::Greeted) => {
            tracing::info!(client = id, %channel, "channel opened");
            *stage = Stage::Open;
            Some(Message::Ok.to_string())
        }
        (Message::RawMode, Stage::Open) => {
            *stage = Stage::Raw;
            Some(Message::Ok.to_string())
        }
        (Message::Send(frame), Stage::Open | Stage::Raw) => {
            if link.to_bus.send((frame, Origin::Client(id))).is_err() {
                return Some(error_message("the bus is gone"));
            }
            None
        }
        (Message::Send(_), Stage::Greeted) => Some(error_message("send before open")),
        (other, _) => Some(error_message(&format!("unexpected {other} here"))),
    }
}
