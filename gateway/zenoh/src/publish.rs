//! The publishing thread: snapshots in, Zenoh puts out. It reads the server's bounded snapshot
//! queue and, when it falls behind, skips to the newest snapshot (dropping the oldest) and
//! counts what it skipped. Every put uses congestion control `Drop`, so a stalled subscriber
//! or a dead router costs the control loop nothing: the loop only ever sees a full queue,
//! which it counts and moves on.

use std::collections::BTreeMap;
use std::sync::mpsc::Receiver;
use std::sync::{Arc, Mutex};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use canjoint_gateway::server::{BusLoad, Snapshot};
use zenoh::Wait;
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;

use crate::keys::Keys;
use crate::message::{StateMessage, StatusMessage, TimingMessage};
use crate::ros2::{JointStateMsg, Topic, attachment, cdr_encode};

/// How often timing is published, at most, s of server time.
pub const TIMING_PERIOD_S: f64 = 0.1;

/// What the command thread and the publisher share.
#[derive(Debug, Default)]
pub struct Shared {
    /// Each joint's last published status.
    pub status: BTreeMap<u8, StatusMessage>,
    /// Each joint's last event (a watchdog fall-back), for its status.
    pub events: BTreeMap<u8, String>,
}

/// A lock on the shared state that survives a panicked holder.
pub fn lock(shared: &Mutex<Shared>) -> std::sync::MutexGuard<'_, Shared> {
    shared
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

struct JointPublishers {
    node: u8,
    bus: Option<BusLoad>,
    state: Publisher<'static>,
    status: Publisher<'static>,
    timing: Publisher<'static>,
}

/// One ROS 2 publication: its publisher, its id in the attachments and its sequence.
struct RosPublication {
    publisher: Publisher<'static>,
    gid: [u8; 16],
    sequence: i64,
}

impl RosPublication {
    fn declare(session: &zenoh::Session, topic: &Topic, gid: [u8; 16]) -> zenoh::Result<Self> {
        Ok(RosPublication {
            publisher: declare(session, topic.key.clone())?,
            gid,
            sequence: 0,
        })
    }

    fn put(&mut self, msg: &JointStateMsg, now: Duration) {
        let Ok(payload) = cdr_encode(msg) else {
            return;
        };
        self.sequence += 1;
        let stamp_ns = i64::try_from(now.as_nanos()).unwrap_or(i64::MAX);
        put(self
            .publisher
            .put(payload)
            .attachment(attachment(self.sequence, stamp_ns, self.gid)));
    }
}

/// The ROS 2 `JointState` publications: the joint states, and the external torques as the
/// efforts of a `JointState` of their own.
pub struct RosStates {
    joint_states: RosPublication,
    external_torque: RosPublication,
}

impl RosStates {
    /// Declares the publications of `joint_states` and `external_torque`, with the publisher
    /// ids `gids` (one each).
    pub fn declare(
        session: &zenoh::Session,
        joint_states: &Topic,
        external_torque: &Topic,
        gids: [[u8; 16]; 2],
    ) -> zenoh::Result<Self> {
        Ok(RosStates {
            joint_states: RosPublication::declare(session, joint_states, gids[0])?,
            external_torque: RosPublication::declare(session, external_torque, gids[1])?,
        })
    }

    fn publish(&mut self, snapshot: &Snapshot) {
        let now = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap_or_default();
        self.joint_states
            .put(&JointStateMsg::of(snapshot, now), now);
        self.external_torque
            .put(&JointStateMsg::external_torques(snapshot, now), now);
    }
}

fn declare(session: &zenoh::Session, key: String) -> zenoh::Result<Publisher<'static>> {
    session
        .declare_publisher(key)
        .congestion_control(CongestionControl::Drop)
        .wait()
}

fn put(builder: impl Wait<To = zenoh::Result<()>>) {
    if let Err(e) = builder.wait() {
        tracing::debug!("zenoh put: {e}");
    }
}

/// Publishes every joint's state, status and timing, and the ROS 2 joint states.
pub struct StatePublisher {
    joints: Vec<JointPublishers>,
    ros: Option<RosStates>,
    shared: Arc<Mutex<Shared>>,
    period_s: f64,
    last_timing_s: f64,
    jitter_max_s: f64,
    snapshots_dropped: u64,
    skipped: u64,
}

impl StatePublisher {
    /// Declares the publications of `nodes` (on `buses`) for a loop of period `period_s`.
    pub fn declare(
        session: &zenoh::Session,
        keys: &Keys,
        nodes: &[u8],
        buses: &[BusLoad],
        period_s: f64,
        ros: Option<RosStates>,
        shared: Arc<Mutex<Shared>>,
    ) -> zenoh::Result<Self> {
        let joints = nodes
            .iter()
            .map(|&node| {
                Ok(JointPublishers {
                    node,
                    bus: buses.iter().find(|b| b.nodes.contains(&node)).cloned(),
                    state: declare(session, keys.state(node))?,
                    status: declare(session, keys.status(node))?,
                    timing: declare(session, keys.timing(node))?,
                })
            })
            .collect::<zenoh::Result<_>>()?;
        Ok(StatePublisher {
            joints,
            ros,
            shared,
            period_s,
            last_timing_s: f64::NEG_INFINITY,
            jitter_max_s: 0.0,
            snapshots_dropped: 0,
            skipped: 0,
        })
    }

    /// Publishes until the server ends (its snapshot queue closes).
    pub fn run(mut self, snapshots: Receiver<Arc<Snapshot>>) {
        while let Ok(mut snapshot) = snapshots.recv() {
            for newer in snapshots.try_iter() {
                self.note(&snapshot);
                self.skipped += 1;
                snapshot = newer;
            }
            self.note(&snapshot);
            self.publish(&snapshot);
        }
    }

    /// Counts what every snapshot says, published or skipped.
    fn note(&mut self, snapshot: &Snapshot) {
        self.snapshots_dropped += snapshot.missed;
        if snapshot.timing.dt_s > 0.0 {
            self.jitter_max_s = self
                .jitter_max_s
                .max((snapshot.timing.dt_s - self.period_s).abs());
        }
    }

    fn publish(&mut self, snapshot: &Snapshot) {
        let timing_due = snapshot.t_s - self.last_timing_s >= TIMING_PERIOD_S;
        let timing = TimingMessage::new(
            snapshot,
            self.jitter_max_s,
            self.snapshots_dropped,
            self.skipped,
        );
        let mut shared = lock(&self.shared);
        for joint in &snapshot.joints {
            let Some(publishers) = self.joints.iter().find(|p| p.node == joint.node) else {
                continue;
            };
            if let Ok(text) = serde_json::to_string(&StateMessage::new(snapshot, joint)) {
                put(publishers.state.put(text));
            }
            let event = shared.events.get(&joint.node).cloned();
            let status = StatusMessage::new(snapshot, joint, publishers.bus.as_ref(), event);
            if shared
                .status
                .get(&joint.node)
                .is_none_or(|last| last.differs(&status))
            {
                if let Ok(text) = serde_json::to_string(&status) {
                    put(publishers.status.put(text));
                }
            }
            shared.status.insert(joint.node, status);
            if timing_due && let Ok(text) = serde_json::to_string(&timing) {
                put(publishers.timing.put(text));
            }
        }
        drop(shared);
        if timing_due {
            self.last_timing_s = snapshot.t_s;
            self.jitter_max_s = 0.0;
        }
        if let Some(ros) = &mut self.ros
            && !snapshot.joints.is_empty()
        {
            ros.publish(snapshot);
        }
    }
}
