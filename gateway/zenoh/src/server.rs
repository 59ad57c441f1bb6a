//! [`NetServer`]: a running joint server's Zenoh side. It declares the joints' publications,
//! queryables and liveliness tokens, and runs two threads beside the control loop: the
//! publisher (the `publish` module) and the command thread (the `commands` module).

use std::sync::mpsc::{self, Sender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use canjoint_gateway::server::{JointServer, Subscription};
use serde_json::Value;
use zenoh::Wait;
use zenoh::liveliness::LivelinessToken;
use zenoh::sample::{Sample, SampleKind};

use crate::commands::{Commands, Event};
use crate::keys::{Keys, NameError, joint_name};
use crate::publish::{RosStates, Shared, StatePublisher};
use crate::ros2::{
    FLOAT64_MULTI_ARRAY_HASH, FLOAT64_MULTI_ARRAY_TYPE, Float64MultiArray, JOINT_STATE_HASH,
    JOINT_STATE_TYPE, RosCommand, Topic, TopicNameError, cdr_decode, node_token,
};
use crate::watchdog::Watchdog;

/// The ROS 2 node name the gateway shows in the ROS graph.
pub const ROS_NODE_NAME: &str = "canjoint_gateway";

/// The ROS 2 side: topics on one domain.
#[derive(Debug, Clone, PartialEq)]
pub struct Ros2Options {
    /// `ROS_DOMAIN_ID`.
    pub domain: u32,
    /// Where `sensor_msgs/msg/JointState` is published.
    pub joint_states: String,
    /// Where the external torques are published, as the efforts of a
    /// `sensor_msgs/msg/JointState` (N·m, NaN without a friction model).
    pub external_torque: String,
    /// `std_msgs/msg/Float64MultiArray` link torques, N·m, one per joint.
    pub effort_command: String,
    /// `std_msgs/msg/Float64MultiArray` positions, rad, one per joint.
    pub position_command: String,
}

impl Ros2Options {
    /// The command topics the server subscribes to, each with what it sets.
    pub fn command_topics(&self) -> Result<Vec<(Topic, RosCommand)>, NetError> {
        let topic = |name: &str| {
            Topic::new(
                self.domain,
                name,
                FLOAT64_MULTI_ARRAY_TYPE,
                FLOAT64_MULTI_ARRAY_HASH,
            )
            .map_err(NetError::Topic)
        };
        Ok(vec![
            (topic(&self.effort_command)?, RosCommand::Effort),
            (topic(&self.position_command)?, RosCommand::Position),
        ])
    }
}

impl Default for Ros2Options {
    fn default() -> Self {
        Ros2Options {
            domain: 0,
            joint_states: "/canjoint/joint_states".into(),
            external_torque: "/canjoint/external_torque".into(),
            effort_command: "/canjoint/effort_command".into(),
            position_command: "/canjoint/position_command".into(),
        }
    }
}

/// What the network side serves.
#[derive(Debug, Clone, PartialEq)]
pub struct NetOptions {
    /// The gateway's name in keys.
    pub gateway: String,
    /// State publication rate, Hz (at most the loop rate).
    pub state_rate_hz: f64,
    /// The loop rate, Hz.
    pub loop_rate_hz: f64,
    /// How long a streamed setpoint lasts without renewal, s.
    pub watchdog_s: f64,
    /// The ROS 2 topics, if any.
    pub ros2: Option<Ros2Options>,
}

/// One way a command reaches the server: the key expression it arrives on and the Zenoh
/// message that carries it, by the name access control rules give it (`query`, `put`). A
/// rule that denies a subject commands must deny each of these.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CommandInput {
    /// The key expression (with `*` where a joint's name goes).
    pub key_expr: String,
    /// The Zenoh message kind, as `access_control` names it.
    pub message: &'static str,
    /// What it is, for people.
    pub what: String,
}

impl NetOptions {
    /// Every command input of a server with these options: the command queries and each ROS
    /// 2 command topic. A new way for commands to come in over Zenoh belongs in this list: the
    /// access-control test (`tests/access_control.rs`) then requires the README's rule to deny
    /// it to the user who may only read.
    pub fn command_inputs(&self) -> Result<Vec<CommandInput>, NetError> {
        let keys = Keys::new(&self.gateway)?;
        let mut inputs = vec![
            CommandInput {
                key_expr: format!("{}/*/cmd", keys.base()),
                message: "query",
                what: "a joint's command query".into(),
            },
            CommandInput {
                key_expr: keys.gateway_cmd(),
                message: "query",
                what: "the gateway's command query".into(),
            },
        ];
        if let Some(ros2) = &self.ros2 {
            for (topic, kind) in ros2.command_topics()? {
                inputs.push(CommandInput {
                    key_expr: topic.key,
                    message: "put",
                    what: format!("the ROS 2 {kind:?} command topic"),
                });
            }
        }
        Ok(inputs)
    }
}

/// Why the network side could not start, or a remote client's request failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum NetError {
    /// A gateway's or joint's name that cannot be a chunk of a key.
    #[error(transparent)]
    Name(#[from] NameError),
    /// A ROS 2 topic name that cannot be one.
    #[error(transparent)]
    Topic(#[from] TopicNameError),
    /// The state publication rate is out of range.
    #[error("state rate {state_rate_hz} Hz: must be in (0, {loop_rate_hz}] Hz (the loop rate)")]
    StateRate {
        /// The rate asked for, Hz.
        state_rate_hz: f64,
        /// The loop rate, Hz.
        loop_rate_hz: f64,
    },
    /// The watchdog's time is no time > 0.
    #[error("watchdog {watchdog_s} s: must be a time in s > 0")]
    Watchdog {
        /// The time given, s.
        watchdog_s: f64,
    },
    /// Zenoh refused (a port in use, a bad configuration, a closed session).
    #[error("zenoh: {0}")]
    Zenoh(#[source] zenoh::Error),
    /// A remote client could not open its session.
    #[error("zenoh: connecting: {what} (is `gateway serve --zenoh` running there?)")]
    Connect {
        /// Zenoh's message, without where in its source it was raised.
        what: String,
        /// Zenoh's error.
        #[source]
        source: zenoh::Error,
    },
    /// The server answered a query with an error reply (its access control, a closed key).
    #[error("zenoh: {key}: {reply}")]
    ErrorReply {
        /// The query's key.
        key: String,
        /// The error reply's text.
        reply: String,
    },
    /// No reply to a query in time.
    #[error(
        "zenoh: no reply on {key} within {timeout_s} s: is `gateway serve --zenoh` running as gateway `{gateway}` on the endpoint, and does its access control allow this client?"
    )]
    NoReply {
        /// The query's key.
        key: String,
        /// How long the client waited, s.
        timeout_s: u64,
        /// The gateway's name.
        gateway: String,
    },
    /// No state of a motion arrived in time.
    #[error("zenoh: no state of motion {motion} on {key} within {timeout_s} s")]
    NoMotionState {
        /// The motion's id.
        motion: u64,
        /// The state key.
        key: String,
        /// How long the client waited, s.
        timeout_s: f64,
    },
    /// A payload the server sent is not what its key carries.
    #[error("{what}: {source}")]
    Payload {
        /// Which payload (`state on KEY`, `reply on KEY`, `status of node1`, …).
        what: String,
        /// The decoder's error.
        #[source]
        source: serde_json::Error,
    },
    /// The server refused a request; its reply's `error`.
    #[error("{0}")]
    Refused(String),
    /// The gateway has several joints and the client named none.
    #[error(
        "the gateway has {} joints ({}): name one with --joint",
        .0.len(),
        .0.iter().map(|&n| joint_name(n)).collect::<Vec<_>>().join(", ")
    )]
    SeveralJoints(Vec<u8>),
    /// A thread could not start.
    #[error("starting a thread: {0}")]
    Thread(#[from] std::io::Error),
}

/// The values of a ROS 2 command sample on the topic `key`, or `None` (said in the log).
///
/// Only a put on the topic's own key is a command, as only a query on a command key is one. A
/// subscriber also gets puts on wildcard keys that intersect its key (`**`, `0/**`), and access
/// control, which denies a message when a rule's key expression includes the message's key,
/// cannot deny those short of denying every put.
fn ros_command(kind: RosCommand, key: &str, sample: &Sample) -> Option<Vec<f64>> {
    if sample.kind() != SampleKind::Put || sample.key_expr().as_str() != key {
        tracing::warn!(
            "ROS 2 {kind:?} command: a {} on `{}`, not a put on the topic's key: ignored",
            sample.kind(),
            sample.key_expr()
        );
        return None;
    }
    match cdr_decode::<Float64MultiArray>(&sample.payload().to_bytes()) {
        Ok(array) => {
            let offset = array.layout.data_offset as usize;
            Some(array.data.get(offset..).unwrap_or_default().to_vec())
        }
        Err(e) => {
            tracing::warn!("ROS 2 {kind:?} command: {e}");
            None
        }
    }
}

/// The Zenoh side of a running joint server.
pub struct NetServer {
    session: zenoh::Session,
    events: Sender<Event>,
    publisher: Option<JoinHandle<()>>,
    commands: Option<JoinHandle<()>>,
    _tokens: Vec<LivelinessToken>,
    _declared: Vec<Box<dyn std::any::Any + Send>>,
}

impl NetServer {
    /// Serves `server`'s joints `nodes` on `session`; `config` answers `config` queries.
    pub fn start(
        session: zenoh::Session,
        server: &JointServer,
        nodes: &[u8],
        config: Value,
        options: &NetOptions,
    ) -> Result<Self, NetError> {
        let keys = Keys::new(&options.gateway)?;
        if !(options.state_rate_hz > 0.0 && options.state_rate_hz <= options.loop_rate_hz) {
            return Err(NetError::StateRate {
                state_rate_hz: options.state_rate_hz,
                loop_rate_hz: options.loop_rate_hz,
            });
        }
        if !(options.watchdog_s.is_finite() && options.watchdog_s > 0.0) {
            return Err(NetError::Watchdog {
                watchdog_s: options.watchdog_s,
            });
        }
        let shared = Arc::new(Mutex::new(Shared::default()));
        let (events, rx) = mpsc::channel::<Event>();
        let mut declared: Vec<Box<dyn std::any::Any + Send>> = Vec::new();
        let mut tokens = Vec::new();
        let zid = session.zid().to_string();

        let ros = match &options.ros2 {
            Some(ros2) => {
                let topic =
                    |name: &str, t, h| Topic::new(ros2.domain, name, t, h).map_err(NetError::Topic);
                let states = topic(&ros2.joint_states, JOINT_STATE_TYPE, JOINT_STATE_HASH)?;
                let external = topic(&ros2.external_torque, JOINT_STATE_TYPE, JOINT_STATE_HASH)?;
                let commands = ros2.command_topics()?;
                let mut graph = vec![
                    node_token(ros2.domain, &zid, ROS_NODE_NAME, 0),
                    states.endpoint_token(ros2.domain, &zid, ROS_NODE_NAME, 0, 1, "MP"),
                    external.endpoint_token(ros2.domain, &zid, ROS_NODE_NAME, 0, 2, "MP"),
                ];
                for (entity, (topic, _)) in (3..).zip(&commands) {
                    graph.push(topic.endpoint_token(
                        ros2.domain,
                        &zid,
                        ROS_NODE_NAME,
                        0,
                        entity,
                        "MS",
                    ));
                }
                for token in graph {
                    tokens.push(
                        session
                            .liveliness()
                            .declare_token(token)
                            .wait()
                            .map_err(NetError::Zenoh)?,
                    );
                }
                for (topic, kind) in commands {
                    let events = events.clone();
                    let key = topic.key.clone();
                    let subscriber = session
                        .declare_subscriber(topic.key.clone())
                        .callback(move |sample| {
                            if let Some(values) = ros_command(kind, &key, &sample) {
                                let _ = events.send(Event::Ros(kind, values));
                            }
                        })
                        .wait()
                        .map_err(NetError::Zenoh)?;
                    declared.push(Box::new(subscriber));
                }
                // One publisher id each: the session's, its last byte told apart by the entity.
                let gid = session.zid().to_le_bytes();
                let mut external_gid = gid;
                external_gid[15] ^= 2;
                Some(
                    RosStates::declare(&session, &states, &external, [gid, external_gid])
                        .map_err(NetError::Zenoh)?,
                )
            }
            None => None,
        };

        let publisher = StatePublisher::declare(
            &session,
            &keys,
            nodes,
            server.bus_loads(),
            1.0 / options.loop_rate_hz,
            ros,
            shared.clone(),
        )
        .map_err(NetError::Zenoh)?;
        let every = (options.loop_rate_hz / options.state_rate_hz)
            .round()
            .max(1.0) as u64;
        let snapshots = server.subscribe(Subscription::decimated(every));
        let publisher = std::thread::Builder::new()
            .name("zenoh-publish".into())
            .spawn(move || publisher.run(snapshots))?;

        let queries = {
            let events = events.clone();
            session
                .declare_queryable(keys.queries())
                .callback(move |query| {
                    let _ = events.send(Event::Query(query));
                })
                .wait()
                .map_err(NetError::Zenoh)?
        };
        declared.push(Box::new(queries));
        let clients = {
            let events = events.clone();
            let keys = keys.clone();
            session
                .liveliness()
                .declare_subscriber(keys.clients())
                .callback(move |sample| {
                    if sample.kind() == SampleKind::Delete
                        && let Some(id) = keys.client_id(sample.key_expr().as_str())
                    {
                        let _ = events.send(Event::ClientGone(id.to_owned()));
                    }
                })
                .wait()
                .map_err(NetError::Zenoh)?
        };
        declared.push(Box::new(clients));
        for &node in nodes {
            tokens.push(
                session
                    .liveliness()
                    .declare_token(keys.joint(node))
                    .wait()
                    .map_err(NetError::Zenoh)?,
            );
        }

        let commands = Commands {
            client: server.client(),
            keys,
            nodes: nodes.to_vec(),
            config,
            shared,
            watchdog: Watchdog::new(options.watchdog_s),
        };
        let commands = std::thread::Builder::new()
            .name("zenoh-commands".into())
            .spawn(move || commands.run(rx))?;
        Ok(NetServer {
            session,
            events,
            publisher: Some(publisher),
            commands: Some(commands),
            _tokens: tokens,
            _declared: declared,
        })
    }

    /// After the joint server has ended: publishes what is left, stops the threads, withdraws
    /// the tokens and closes the session.
    pub fn close(mut self) {
        if let Some(publisher) = self.publisher.take() {
            let _ = publisher.join();
        }
        let _ = self.events.send(Event::Close);
        if let Some(commands) = self.commands.take() {
            let _ = commands.join();
        }
        self._declared.clear();
        self._tokens.clear();
        if let Err(e) = self.session.close().wait() {
            tracing::debug!("closing the zenoh session: {e}");
        }
    }
}
