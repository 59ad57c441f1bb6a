//! The command thread: every query, client presence change and ROS 2 command arrives here as
//! an [`Event`]; it checks each command, hands it to the joint server, replies, and runs the
//! watchdog between events.

use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use canjoint_gateway::server::{Client, Command, Reply};
use serde_json::{Value, json};
use zenoh::Wait;
use zenoh::query::Query;

use crate::keys::{Keys, Route, joint_name};
use crate::publish::{Shared, lock};
use crate::ros2::RosCommand;
use crate::watchdog::{Watch, Watchdog};

/// The longest command payload read, bytes.
pub const MAX_COMMAND_BYTES: usize = 64 * 1024;

/// How often the watchdog looks, at most.
const TICK: Duration = Duration::from_millis(5);

/// What reaches the command thread.
pub enum Event {
    /// A query on one of the gateway's keys.
    Query(Query),
    /// A client's liveliness token ended.
    ClientGone(String),
    /// A ROS 2 command array: one value per joint, in the order of the joints.
    Ros(RosCommand, Vec<f64>),
    /// Stop the thread.
    Close,
}

/// The command thread's state.
pub struct Commands {
    /// The server.
    pub client: Client,
    /// The gateway's keys.
    pub keys: Keys,
    /// The joints, in order.
    pub nodes: Vec<u8>,
    /// The effective configuration, for `config` queries.
    pub config: Value,
    /// What the publisher shares.
    pub shared: Arc<Mutex<Shared>>,
    /// The watch over streamed setpoints and client presence.
    pub watchdog: Watchdog,
}

/// How a command is watched once accepted.
fn watch_of(command: &Command) -> Watch {
    match command {
        Command::Torque { .. }
        | Command::Velocity { .. }
        | Command::Position { .. }
        | Command::Points { .. } => Watch::Streamed,
        Command::Step { .. }
        | Command::Ramp { .. }
        | Command::Sine { .. }
        | Command::Run { .. }
        | Command::Impedance { .. } => Watch::Bounded,
        Command::Hold { .. } | Command::Stop { .. } => Watch::Release,
        _ => Watch::Unchanged,
    }
}

impl Commands {
    /// Handles events until [`Event::Close`] or every sender is gone.
    pub fn run(mut self, events: Receiver<Event>) {
        let start = Instant::now();
        loop {
            let event = events.recv_timeout(TICK);
            // What the joints do now, before the event: a client that leaves right after its
            // step ended must not see the step's end missed and fall back.
            let motions: Vec<(u8, u64)> = lock(&self.shared)
                .status
                .iter()
                .map(|(&node, s)| (node, s.motion_id))
                .collect();
            for (node, motion) in motions {
                self.watchdog.motion_is(node, motion);
            }
            match event {
                Ok(Event::Close) | Err(RecvTimeoutError::Disconnected) => return,
                Ok(Event::Query(query)) => self.answer(&query, start.elapsed().as_secs_f64()),
                Ok(Event::ClientGone(client)) => {
                    let fallen = self.watchdog.client_gone(&client);
                    self.fall_back(fallen);
                }
                Ok(Event::Ros(kind, values)) => {
                    self.ros(kind, &values, start.elapsed().as_secs_f64())
                }
                Err(RecvTimeoutError::Timeout) => {}
            }
            let fallen = self.watchdog.expired(start.elapsed().as_secs_f64());
            self.fall_back(fallen);
        }
    }

    fn fall_back(&mut self, fallen: Vec<crate::watchdog::Fallback>) {
        for f in fallen {
            tracing::warn!(
                "{}: {}; falling back to the idle behaviour",
                joint_name(f.node),
                f.reason
            );
            // Said before the stop is sent: a client that sees the joint hold and asks why
            // must find the reason, whichever thread runs first.
            lock(&self.shared).events.insert(
                f.node,
                format!("{}; falling back to the idle behaviour", f.reason),
            );
            let reply = self.client.send(Command::Stop {
                joint: Some(f.node),
            });
            let event = match reply {
                Ok(r) if r.is_ok() => format!("{}; fell back to the idle behaviour", f.reason),
                Ok(r) => format!(
                    "{}; the fall-back was refused: {}",
                    f.reason,
                    reply_text(&r)
                ),
                Err(gone) => format!("{}; {gone}", f.reason),
            };
            lock(&self.shared).events.insert(f.node, event);
        }
    }

    fn answer(&mut self, query: &Query, now_s: f64) {
        let key = query.key_expr().as_str().to_owned();
        let reply = match self.keys.route(&key) {
            Some(Route::Status(node)) => match lock(&self.shared).status.get(&node) {
                Some(status) => serde_json::to_value(status).unwrap_or(Value::Null),
                None => refusal("status", self.unknown_joint(node).to_string()),
            },
            Some(Route::Config) => self.config.clone(),
            Some(Route::JointCmd(node)) => self.command(query, Some(node), now_s),
            Some(Route::GatewayCmd) => self.command(query, None, now_s),
            None => refusal("?", format!("`{key}` is not a key this gateway answers")),
        };
        let text = reply.to_string();
        if let Err(e) = query.reply(query.key_expr().clone(), text).wait() {
            tracing::debug!("zenoh reply on {key}: {e}");
        }
    }

    fn unknown_joint(&self, node: u8) -> Refused {
        Refused::UnknownJoint {
            node,
            joints: self.nodes.clone(),
        }
    }

    /// Checks and runs one command; the reply as JSON.
    fn command(&mut self, query: &Query, node: Option<u8>, now_s: f64) -> Value {
        let client_id = query
            .attachment()
            .and_then(|a| a.try_to_string().ok())
            .map(|s| s.into_owned());
        let command = match self.parse(query, node) {
            Ok(command) => command,
            Err(reason) => return refusal("?", reason.to_string()),
        };
        let name = command.name();
        let reply = match self.client.send(command.clone()) {
            Ok(reply) => reply,
            Err(gone) => return refusal(name, gone.to_string()),
        };
        if let Reply::Ok { motion, .. } = reply {
            let targets = match command.joint() {
                Some(node) => vec![node],
                None => self.nodes.clone(),
            };
            for node in targets {
                self.watchdog.command(
                    node,
                    client_id.as_deref(),
                    watch_of(&command),
                    motion,
                    now_s,
                );
                lock(&self.shared).events.remove(&node);
            }
        }
        let mut value = serde_json::to_value(&reply).unwrap_or(Value::Null);
        if let Some(node) = node {
            value["joint"] = json!(joint_name(node));
        }
        value
    }

    /// The command in a query's payload, for `node` (from the key) or for every joint.
    fn parse(&self, query: &Query, node: Option<u8>) -> Result<Command, Refused> {
        let payload = query.payload().ok_or(Refused::NoPayload)?;
        if payload.len() > MAX_COMMAND_BYTES {
            return Err(Refused::TooLong {
                length_bytes: payload.len(),
            });
        }
        let text = payload.try_to_string().map_err(Refused::NotUtf8)?;
        let mut value: Value = serde_json::from_str(&text).map_err(Refused::NotJson)?;
        let Some(object) = value.as_object_mut() else {
            return Err(Refused::NotAnObject {
                text: text.into_owned(),
            });
        };
        if let Some(node) = node {
            if !self.nodes.contains(&node) {
                return Err(self.unknown_joint(node));
            }
            if object.get("cmd").and_then(Value::as_str) == Some("shutdown") {
                return Err(Refused::ShutdownOfAJoint {
                    gateway_key: self.keys.gateway_cmd(),
                });
            }
            match object.get("joint") {
                None | Some(Value::Null) => {
                    object.insert("joint".into(), json!(node));
                }
                Some(other) if other == &json!(node) => {}
                Some(other) => {
                    return Err(Refused::JointMismatch {
                        node,
                        named: other.clone(),
                    });
                }
            }
        }
        let command: Command = serde_json::from_value(value).map_err(Refused::NoCommand)?;
        if let Some(node) = command.joint()
            && !self.nodes.contains(&node)
        {
            return Err(self.unknown_joint(node));
        }
        Ok(command)
    }

    /// A ROS 2 command array: one command per joint; a wrong length is refused whole.
    fn ros(&mut self, kind: RosCommand, values: &[f64], now_s: f64) {
        if values.len() != self.nodes.len() {
            tracing::warn!(
                "ROS 2 {kind:?} command with {} values for {} joints: ignored",
                values.len(),
                self.nodes.len()
            );
            return;
        }
        for (&node, &value) in self.nodes.clone().iter().zip(values) {
            let command = match kind {
                RosCommand::Effort => Command::Torque {
                    joint: Some(node),
                    torque_nm: value,
                },
                RosCommand::Position => Command::Position {
                    joint: Some(node),
                    q_rad: value,
                },
            };
            match self.client.send(command) {
                Ok(Reply::Ok { motion, .. }) => {
                    self.watchdog
                        .command(node, None, Watch::Streamed, motion, now_s);
                }
                Ok(refused) => tracing::warn!(
                    "ROS 2 {kind:?} command for {}: {}",
                    joint_name(node),
                    reply_text(&refused)
                ),
                Err(gone) => tracing::warn!("ROS 2 command: {gone}"),
            }
        }
    }
}

/// Why a command query is refused (the reply's `error` says it).
#[derive(Debug, thiserror::Error)]
enum Refused {
    /// The query has no payload.
    #[error("no payload: send the command as a JSON object, e.g. {{\"cmd\":\"hold\"}}")]
    NoPayload,
    /// The payload is longer than [`MAX_COMMAND_BYTES`].
    #[error("the command is {length_bytes} bytes, longer than {MAX_COMMAND_BYTES}")]
    TooLong { length_bytes: usize },
    /// The payload is not UTF-8.
    #[error("the command is not UTF-8 text")]
    NotUtf8(#[source] std::str::Utf8Error),
    /// The payload is not JSON.
    #[error("the command is not JSON: {0}")]
    NotJson(#[source] serde_json::Error),
    /// The payload is JSON but no object.
    #[error("the command must be a JSON object, not `{text}`")]
    NotAnObject { text: String },
    /// The command names a joint the gateway does not serve.
    #[error(
        "no joint {} on this gateway (the joints are {})",
        joint_name(*node),
        joints.iter().map(|&n| joint_name(n)).collect::<Vec<_>>().join(", ")
    )]
    UnknownJoint { node: u8, joints: Vec<u8> },
    /// `shutdown` sent to one joint's key.
    #[error("shutdown is for the whole gateway: send it to {gateway_key}")]
    ShutdownOfAJoint { gateway_key: String },
    /// The key names one joint and the command another.
    #[error("the key names {} but the command names joint {named}", joint_name(*node))]
    JointMismatch { node: u8, named: Value },
    /// The object is no command.
    #[error(transparent)]
    NoCommand(serde_json::Error),
}

fn refusal(cmd: &'static str, error: impl Into<String>) -> Value {
    serde_json::to_value(Reply::error(cmd, error)).unwrap_or(Value::Null)
}

fn reply_text(reply: &Reply) -> String {
    match reply {
        Reply::Error { error, .. } => error.clone(),
        other => format!("{other:?}"),
    }
}
