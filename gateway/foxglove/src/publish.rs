//! The publishing thread: the server's snapshots in, the MCAP recording's channels out. It
//! reads its bounded snapshot queue (decimated by the server to `--foxglove-rate`), skips to
//! the newest snapshot when it falls behind and counts what it skipped, and logs each joint's
//! [`CycleRow`] and the cycle's [`TimingRow`] as JSON. Logging never waits: the SDK queues each
//! message per client and drops a slow client's oldest. A change of a joint's settings in the
//! snapshots goes to the parameter subscribers; drops go to every client as a status.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::Receiver;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

use canjoint_gateway::record::{
    CYCLE_SCHEMA_NAME, CycleRow, TIMING_SCHEMA_NAME, TIMING_TOPIC, TimingRow, cycle_schema,
    cycle_topic, timing_schema,
};
use canjoint_gateway::server::Snapshot;
use foxglove::websocket::Status;
use foxglove::{Context, FoxgloveError, RawChannel, Schema, WebSocketServerHandle};

use crate::params::Settings;

/// The id of the status that counts drops (each new count replaces it in the client).
pub const DROPS_STATUS_ID: &str = "canjoint-drops";

/// How often the drop status is renewed, at most.
const DROPS_STATUS_PERIOD: Duration = Duration::from_secs(1);

/// What the publisher, the command thread and the server's owner share.
#[derive(Debug, Default)]
pub struct Shared {
    /// Each joint's settings in the last snapshot.
    pub settings: Mutex<BTreeMap<u8, Settings>>,
    /// The counts of what was published and dropped.
    pub counts: Counts,
}

impl Shared {
    /// A lock on the settings that survives a panicked holder.
    pub fn settings(&self) -> MutexGuard<'_, BTreeMap<u8, Settings>> {
        self.settings.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// What the publisher has done, for the status and the log.
#[derive(Debug, Default)]
pub struct Counts {
    /// Snapshots published.
    pub published: AtomicU64,
    /// Snapshots the server dropped because this publisher's queue was full.
    pub missed: AtomicU64,
    /// Snapshots this publisher skipped to catch up with the newest.
    pub skipped: AtomicU64,
}

impl Counts {
    /// (published, missed, skipped).
    pub fn get(&self) -> (u64, u64, u64) {
        (
            self.published.load(Ordering::Relaxed),
            self.missed.load(Ordering::Relaxed),
            self.skipped.load(Ordering::Relaxed),
        )
    }
}

/// The channels of the MCAP recording: one per joint and the timing.
pub struct Channels {
    joints: Vec<(u8, Arc<RawChannel>)>,
    timing: Arc<RawChannel>,
}

impl Channels {
    /// Creates the channels of `nodes` in `context`, with the recording's schemas.
    pub fn new(context: &Arc<Context>, nodes: &[u8]) -> Result<Self, FoxgloveError> {
        let cycle = Schema::new(CYCLE_SCHEMA_NAME, "jsonschema", cycle_schema());
        let joints = nodes
            .iter()
            .map(|&node| {
                let channel = context
                    .channel_builder(cycle_topic(node))
                    .message_encoding("json")
                    .schema(cycle.clone())
                    .build_raw()?;
                Ok((node, channel))
            })
            .collect::<Result<_, FoxgloveError>>()?;
        let timing = context
            .channel_builder(TIMING_TOPIC)
            .message_encoding("json")
            .schema(Schema::new(
                TIMING_SCHEMA_NAME,
                "jsonschema",
                timing_schema(),
            ))
            .build_raw()?;
        Ok(Channels { joints, timing })
    }

    /// Logs `snapshot`'s rows; a snapshot without joints (before the first cycle) has none.
    fn log(&self, snapshot: &Snapshot) {
        let mut t_s = None;
        for joint in &snapshot.joints {
            let Some((_, channel)) = self.joints.iter().find(|(n, _)| *n == joint.node) else {
                continue;
            };
            let row = CycleRow::from_state(joint);
            t_s.get_or_insert(row.t_s);
            log_json(channel, &row);
        }
        if let Some(t_s) = t_s {
            let row = TimingRow {
                t_s,
                timing: snapshot.timing,
            };
            log_json(&self.timing, &row);
        }
    }
}

fn log_json(channel: &RawChannel, value: &impl serde::Serialize) {
    match serde_json::to_vec(value) {
        Ok(data) => channel.log(&data),
        Err(e) => tracing::debug!("foxglove: {}: {e}", channel.topic()),
    }
}

/// The publishing thread's state.
pub struct Publisher {
    /// The channels.
    pub channels: Channels,
    /// The server, for parameter updates and statuses.
    pub handle: Arc<WebSocketServerHandle>,
    /// What is shared with the command thread.
    pub shared: Arc<Shared>,
}

impl Publisher {
    /// Publishes until the server ends (its snapshot queue closes).
    pub fn run(self, snapshots: Receiver<Arc<Snapshot>>) {
        let counts = &self.shared.counts;
        let mut reported = (0, 0);
        let mut next_status = Instant::now();
        while let Ok(mut snapshot) = snapshots.recv() {
            counts.missed.fetch_add(snapshot.missed, Ordering::Relaxed);
            for newer in snapshots.try_iter() {
                counts.skipped.fetch_add(1, Ordering::Relaxed);
                counts.missed.fetch_add(newer.missed, Ordering::Relaxed);
                snapshot = newer;
            }
            self.channels.log(&snapshot);
            counts.published.fetch_add(1, Ordering::Relaxed);
            self.note_settings(&snapshot);
            let (_, missed, skipped) = counts.get();
            if (missed, skipped) != reported && Instant::now() >= next_status {
                reported = (missed, skipped);
                next_status = Instant::now() + DROPS_STATUS_PERIOD;
                self.handle.publish_status(
                    Status::warning(drops_message(missed, skipped)).with_id(DROPS_STATUS_ID),
                );
            }
        }
    }

    /// Sends each joint's settings that changed to the parameter subscribers.
    fn note_settings(&self, snapshot: &Snapshot) {
        let mut changed = Vec::new();
        let mut settings = self.shared.settings();
        for joint in &snapshot.joints {
            let now = Settings::of(joint);
            if settings.insert(joint.node, now) != Some(now) {
                changed.extend(now.parameters(joint.node));
            }
        }
        drop(settings);
        if !changed.is_empty() {
            self.handle.publish_parameter_values(changed);
        }
    }
}

/// The drop status's text.
pub fn drops_message(missed: u64, skipped: u64) -> String {
    format!(
        "canjoint: {} snapshots dropped before publishing ({missed} by the server: the publisher's queue was full; {skipped} skipped by the publisher to catch up)",
        missed + skipped
    )
}
