//! canjoint on the network: the joint server's state, status and timing published over Zenoh,
//! its commands taken as Zenoh queries with a reply each, and ROS 2 `JointState` published
//! (and `Float64MultiArray` commands taken) with `rmw_zenoh`'s conventions, so ROS 2 nodes see
//! normal topics with no ROS on the gateway.
//!
//! The 1 kHz loop, the observer and the compensation stay in the joint server, on the CAN
//! host. This crate adds two threads beside it: a publisher that never makes the loop wait
//! (bounded queues, the oldest dropped and counted, puts that drop on congestion) and a
//! command thread that checks every command and runs the network watchdog.
//!
//! - [`keys`]: the key expressions.
//! - [`message`]: the JSON payloads.
//! - [`server::NetServer`]: the server side; [`remote::Remote`]: a client.
//! - [`watchdog`]: when a joint falls back because its client went quiet or away.
//! - [`ros2`]: CDR, type hashes, keys and attachments of ROS 2 over Zenoh.
//! - [`config`]: loopback-only sessions unless configured otherwise.
//!
//! ```no_run
//! use canjoint_zenoh::config::{Mode, session_config};
//! use canjoint_zenoh::remote::Remote;
//!
//! let config = session_config(Mode::Client, None, &[], &["tcp/127.0.0.1:7447".into()])?;
//! let remote = Remote::connect(config, "canjoint")?;
//! let reply = remote.command(Some(1), &serde_json::json!({"cmd": "hold"}))?;
//! assert_eq!(reply["ok"], true);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod commands;
pub mod config;
pub mod keys;
pub mod message;
mod publish;
pub mod remote;
pub mod ros2;
pub mod server;
pub mod watchdog;

pub use message::{StateMessage, StatusMessage, TimingMessage};
pub use server::{CommandInput, NetError, NetOptions, NetServer, Ros2Options};

/// The gateway name in keys when none is given.
pub const DEFAULT_GATEWAY: &str = "canjoint";
