//! [`Remote`]: a client of a gateway served over Zenoh, on any machine that reaches it. It
//! announces itself with a liveliness token (the server's watchdog stops the joints it moves
//! when the token goes), sends commands as queries carrying its id, and reads the state.

use std::time::{Duration, Instant};

use canjoint_gateway::record::CycleRow;
use serde_json::Value;
use zenoh::Wait;
use zenoh::handlers::FifoChannelHandler;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;

use crate::keys::{Keys, joint_name};
use crate::message::{StateMessage, StatusMessage};
use crate::server::NetError;

/// How long a query waits for the server's reply.
pub const QUERY_TIMEOUT: Duration = Duration::from_secs(5);

/// States buffered for a reader (a second of them at 1 kHz is 1000).
const STATE_BUFFER: usize = 1 << 16;
/// How long after a motion's planned end [`Remote::run_motion`] waits for its last state, s.
pub const MOTION_END_MARGIN_S: f64 = 10.0;

/// A connection to one gateway.
pub struct Remote {
    session: zenoh::Session,
    keys: Keys,
    id: String,
    _token: LivelinessToken,
}

/// A joint's state stream.
pub struct StateStream {
    subscriber: Subscriber<FifoChannelHandler<Sample>>,
}

impl StateStream {
    /// The next state, waiting up to `timeout`; `Ok(None)` when none came. A payload that is
    /// not a state message is an error naming it.
    pub fn next(&self, timeout: Duration) -> Result<Option<StateMessage>, NetError> {
        let Some(sample) = self
            .subscriber
            .recv_timeout(timeout)
            .map_err(NetError::Zenoh)?
        else {
            return Ok(None);
        };
        let bytes = sample.payload().to_bytes();
        serde_json::from_slice(&bytes)
            .map(Some)
            .map_err(|source| NetError::Payload {
                what: format!("state on {}", sample.key_expr()),
                source,
            })
    }
}

/// A motion run through a server.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionRun {
    /// The server's reply to the command.
    pub reply: Value,
    /// The rows of the motion, as the server published them.
    pub rows: Vec<CycleRow>,
    /// The server's fault, if it stopped during the motion.
    pub fault: Option<String>,
    /// Cycles between the first and last row that the stream did not carry (the state rate's
    /// decimation, or states dropped on the way).
    pub missing_cycles: u64,
}

impl Remote {
    /// Opens a session with `config` to the gateway named `gateway`, and announces it.
    pub fn connect(config: zenoh::Config, gateway: &str) -> Result<Self, NetError> {
        let keys = Keys::new(gateway)?;
        let session = zenoh::open(config).wait().map_err(|source| {
            // Zenoh's message ends with where in its source it was raised: not for users.
            let text = source.to_string();
            let what = text.split(" at /").next().unwrap_or(&text).trim_end();
            NetError::Connect {
                what: what.to_owned(),
                source,
            }
        })?;
        let id = session.zid().to_string();
        let token = session
            .liveliness()
            .declare_token(keys.client(&id))
            .wait()
            .map_err(NetError::Zenoh)?;
        Ok(Remote {
            session,
            keys,
            id,
            _token: token,
        })
    }

    /// This client's id (its liveliness token's last chunk).
    pub fn id(&self) -> &str {
        &self.id
    }

    /// The gateway's keys.
    pub fn keys(&self) -> &Keys {
        &self.keys
    }

    /// A query on `key` with `payload`: the first reply, as JSON.
    pub fn query(&self, key: &str, payload: Option<Vec<u8>>) -> Result<Value, NetError> {
        let mut get = self
            .session
            .get(key)
            .attachment(self.id.clone())
            .timeout(QUERY_TIMEOUT);
        if let Some(payload) = payload {
            get = get.payload(payload);
        }
        let replies = get.wait().map_err(NetError::Zenoh)?;
        match replies.recv() {
            Ok(reply) => match reply.result() {
                Ok(sample) => {
                    serde_json::from_slice(&sample.payload().to_bytes()).map_err(|source| {
                        NetError::Payload {
                            what: format!("reply on {key}"),
                            source,
                        }
                    })
                }
                Err(e) => Err(NetError::ErrorReply {
                    key: key.to_owned(),
                    reply: e.payload().try_to_string().unwrap_or_default().into_owned(),
                }),
            },
            Err(_) => Err(NetError::NoReply {
                key: key.to_owned(),
                timeout_s: QUERY_TIMEOUT.as_secs(),
                gateway: self
                    .keys
                    .base()
                    .rsplit('/')
                    .next()
                    .unwrap_or_default()
                    .to_owned(),
            }),
        }
    }

    /// Sends `command` (a JSON object such as `{"cmd":"hold"}`) to joint `node`, or to every
    /// joint; the server's reply.
    pub fn command(&self, node: Option<u8>, command: &Value) -> Result<Value, NetError> {
        let key = match node {
            Some(node) => self.keys.cmd(node),
            None => self.keys.gateway_cmd(),
        };
        self.query(&key, Some(command.to_string().into_bytes()))
    }

    /// Joint `node`'s status.
    pub fn status(&self, node: u8) -> Result<StatusMessage, NetError> {
        let value = self.query(&self.keys.status(node), None)?;
        if value.get("ok") == Some(&Value::Bool(false)) {
            return Err(NetError::Refused(
                value["error"].as_str().unwrap_or_default().to_owned(),
            ));
        }
        serde_json::from_value(value).map_err(|source| NetError::Payload {
            what: format!("status of {}", joint_name(node)),
            source,
        })
    }

    /// The server's effective configuration.
    pub fn config(&self) -> Result<Value, NetError> {
        self.query(&self.keys.config(), None)
    }

    /// The node ids of the server's joints, from its configuration.
    pub fn joints(&self) -> Result<Vec<u8>, NetError> {
        let config = self.config()?;
        serde_json::from_value(config["nodes"].clone()).map_err(|source| NetError::Payload {
            what: "the server's `nodes`".to_owned(),
            source,
        })
    }

    /// The joint a client means when it names none: the server's only joint; refused,
    /// naming them, when it has several.
    pub fn only_joint(&self) -> Result<u8, NetError> {
        match self.joints()?.as_slice() {
            [node] => Ok(*node),
            nodes => Err(NetError::SeveralJoints(nodes.to_vec())),
        }
    }

    /// Subscribes to joint `node`'s state.
    pub fn states(&self, node: u8) -> Result<StateStream, NetError> {
        let subscriber = self
            .session
            .declare_subscriber(self.keys.state(node))
            .with(zenoh::handlers::FifoChannel::new(STATE_BUFFER))
            .wait()
            .map_err(NetError::Zenoh)?;
        Ok(StateStream { subscriber })
    }

    /// Runs `command`, a motion of `duration_s` that ends by itself, on joint `node`, and
    /// collects its rows until the joint's state shows another motion, the server stops, or
    /// [`MOTION_END_MARGIN_S`] passes after the planned end; `progress` sees the motion's
    /// elapsed time. The rows are those of the motion's first `duration_s` (the cycle that
    /// ends it already follows what comes next), as an in-process experiment records them.
    pub fn run_motion(
        &self,
        node: u8,
        command: &Value,
        duration_s: f64,
        mut progress: impl FnMut(f64),
    ) -> Result<MotionRun, NetError> {
        let timeout_s = duration_s + MOTION_END_MARGIN_S;
        let states = self.states(node)?;
        let reply = self.command(Some(node), command)?;
        let Some(motion) = reply.get("motion").and_then(Value::as_u64) else {
            return Ok(MotionRun {
                reply,
                rows: Vec::new(),
                fault: None,
                missing_cycles: 0,
            });
        };
        let give_up = Instant::now() + Duration::from_secs_f64(timeout_s);
        let mut rows = Vec::new();
        let mut fault = None;
        let (mut first_seq, mut last_seq) = (None, 0);
        while Instant::now() < give_up {
            let Some(state) = states.next(Duration::from_millis(100))? else {
                continue;
            };
            if state.motion_id == motion {
                progress(state.row.t_s);
                if state.row.t_s < duration_s {
                    first_seq.get_or_insert(state.seq);
                    last_seq = state.seq;
                    rows.push(state.row);
                }
            } else if !rows.is_empty() {
                break;
            }
            if state.phase == canjoint_gateway::server::Phase::Stopped {
                fault = Some(
                    self.status(node)
                        .ok()
                        .and_then(|s| s.fault)
                        .unwrap_or_else(|| "the server stopped during the motion".to_owned()),
                );
                break;
            }
        }
        if rows.is_empty() && fault.is_none() {
            return Err(NetError::NoMotionState {
                motion,
                key: self.keys.state(node),
                timeout_s,
            });
        }
        let span = first_seq.map_or(0, |first| last_seq - first + 1);
        Ok(MotionRun {
            reply,
            missing_cycles: span.saturating_sub(rows.len() as u64),
            rows,
            fault,
        })
    }

    /// The Zenoh session, for what this API does not wrap.
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    /// Closes the session: the liveliness token ends, as it would if the process died.
    pub fn close(self) {
        drop(self._token);
        let _ = self.session.close().wait();
    }
}
