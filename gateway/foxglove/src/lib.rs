//! The joint server live in Foxglove (or Lichtblick): a Foxglove WebSocket server, through the
//! official `foxglove` SDK, beside the joint server's other clients. What it serves:
//!
//! - the channels of the MCAP recording (`--record FILE.mcap`), with the same JSON Schemas:
//!   each joint's cycle row on `/canjoint/node<N>/cycle` and the cycle timing on
//!   `/canjoint/timing`, decimated by the server to a chosen rate;
//! - each joint's compensation mode and K_μ as parameters (`node<N>/compensation`,
//!   `node<N>/k_mu_per_s`), their values from the snapshots;
//! - with commands on, the JSON commands of `serve`'s stdin on [`COMMAND_TOPIC`], and new
//!   parameter values, through the server's `Client` with the same checks and refusals.
//!
//! The control loop knows nothing of it: the adapter subscribes to snapshots like any client
//! (the loop drops a snapshot for a full queue and counts it), and the SDK queues each client's
//! messages and drops a slow client's oldest. It binds to loopback unless told otherwise.
//!
//! ```no_run
//! use canjoint_foxglove::{FoxgloveOptions, FoxgloveServer};
//! # fn serve(server: &canjoint_gateway::server::JointServer) -> Result<(), canjoint_foxglove::FoxgloveError> {
//! let options = FoxgloveOptions {
//!     bind: "127.0.0.1:8765".parse().unwrap(),
//!     rate_hz: 50.0,
//!     loop_rate_hz: 1000.0,
//!     commands: false,
//! };
//! let live = FoxgloveServer::start(server, &[1], &options)?;
//! println!("open ws://{} in Foxglove", live.local_addr());
//! // … once the joint server has ended:
//! live.close();
//! # Ok(()) }
//! ```

mod commands;
pub mod params;
mod publish;

pub use commands::{COMMAND_TOPIC, COMMANDS_OFF, MAX_COMMAND_BYTES};
pub use publish::{Counts, DROPS_STATUS_ID, drops_message};

use std::net::SocketAddr;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use canjoint_gateway::server::{JointServer, Subscription};
use foxglove::websocket::Capability;
use foxglove::{Context, WebSocketServerHandle};

use crate::commands::{Callbacks, Commands};
use crate::publish::{Channels, Publisher, Shared};

/// Where the server listens when nothing else is asked for.
pub const DEFAULT_BIND: &str = "127.0.0.1:8765";

/// Messages the SDK queues for each client before it drops the oldest: about a second of the
/// channels at the rate (at least this many).
pub const MIN_BACKLOG: usize = 64;

/// What the live view serves.
#[derive(Debug, Clone, PartialEq)]
pub struct FoxgloveOptions {
    /// Where to listen (port 0: any free port).
    pub bind: SocketAddr,
    /// Publication rate, Hz (at most the loop rate).
    pub rate_hz: f64,
    /// The loop rate, Hz.
    pub loop_rate_hz: f64,
    /// Whether clients may send commands and set parameters.
    pub commands: bool,
}

/// Why the live view could not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FoxgloveError {
    /// The publication rate is out of range.
    #[error("foxglove rate {rate_hz} Hz: must be in (0, {loop_rate_hz}] Hz (the loop rate)")]
    Rate {
        /// The rate asked for, Hz.
        rate_hz: f64,
        /// The loop rate, Hz.
        loop_rate_hz: f64,
    },
    /// The SDK refused (the port in use, a channel twice).
    #[error("foxglove: {0}")]
    Sdk(#[from] foxglove::FoxgloveError),
    /// A thread could not start.
    #[error("starting a thread: {0}")]
    Thread(#[from] std::io::Error),
}

/// The Foxglove side of a running joint server.
pub struct FoxgloveServer {
    /// The channels' context: channels close when it is dropped.
    _context: Arc<Context>,
    handle: Arc<WebSocketServerHandle>,
    addr: SocketAddr,
    shared: Arc<Shared>,
    events: mpsc::Sender<commands::Event>,
    publisher: Option<JoinHandle<()>>,
    commands: Option<JoinHandle<()>>,
}

impl FoxgloveServer {
    /// Serves `server`'s joints `nodes`.
    pub fn start(
        server: &JointServer,
        nodes: &[u8],
        options: &FoxgloveOptions,
    ) -> Result<Self, FoxgloveError> {
        if !(options.rate_hz > 0.0 && options.rate_hz <= options.loop_rate_hz) {
            return Err(FoxgloveError::Rate {
                rate_hz: options.rate_hz,
                loop_rate_hz: options.loop_rate_hz,
            });
        }
        let context = Context::new();
        let channels = Channels::new(&context, nodes)?;
        let shared = Arc::new(Shared::default());
        let (events, rx) = mpsc::channel();
        let callbacks = Arc::new(Callbacks {
            events: Mutex::new(events.clone()),
            shared: shared.clone(),
        });
        let backlog = ((nodes.len() + 1) as f64 * options.rate_hz).ceil() as usize;
        let handle = context
            .websocket_server()
            .name("canjoint")
            .bind(options.bind.ip().to_string(), options.bind.port())
            .capabilities([Capability::ClientPublish])
            .supported_encodings(["json"])
            .parameter_handler(callbacks.clone())
            .listener(callbacks)
            .message_backlog_size(backlog.max(MIN_BACKLOG))
            .start_blocking()?;
        let addr = SocketAddr::new(options.bind.ip(), handle.port());
        let handle = Arc::new(handle);

        let every = (options.loop_rate_hz / options.rate_hz).round().max(1.0) as u64;
        let snapshots = server.subscribe(Subscription::decimated(every));
        let publisher = Publisher {
            channels,
            handle: handle.clone(),
            shared: shared.clone(),
        };
        let publisher = std::thread::Builder::new()
            .name("foxglove-publish".into())
            .spawn(move || publisher.run(snapshots))?;
        let commands = Commands {
            client: server.client(),
            nodes: nodes.to_vec(),
            enabled: options.commands,
            shared: shared.clone(),
        };
        let commands = std::thread::Builder::new()
            .name("foxglove-commands".into())
            .spawn(move || commands.run(rx))?;
        Ok(FoxgloveServer {
            _context: context,
            handle,
            addr,
            shared,
            events,
            publisher: Some(publisher),
            commands: Some(commands),
        })
    }

    /// Where the server listens.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// What the publisher has published and dropped so far.
    pub fn counts(&self) -> &Counts {
        &self.shared.counts
    }

    /// After the joint server has ended: publishes what is left, logs the counts, stops the
    /// server and its threads.
    pub fn close(mut self) {
        if let Some(publisher) = self.publisher.take() {
            let _ = publisher.join();
        }
        let (published, missed, skipped) = self.shared.counts.get();
        tracing::info!(
            "foxglove: {published} snapshots published; {}",
            drops_message(missed, skipped)
        );
        if let Ok(handle) = Arc::try_unwrap(self.handle) {
            handle.stop().wait_blocking();
        }
        let _ = self.events.send(commands::Event::Close);
        if let Some(commands) = self.commands.take() {
            let _ = commands.join();
        }
    }
}
