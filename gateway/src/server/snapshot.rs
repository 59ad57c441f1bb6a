//! State snapshots, published to any number of subscribers without the control loop ever
//! waiting on one: each subscriber has a bounded queue, and a full queue on a wall clock
//! drops the snapshot and counts it (the subscriber sees the count in the next one it gets).
//! On a virtual clock a lossless subscriber (an experiment's record) makes the loop wait
//! instead, which costs no bus time. The last snapshot, after the loop has ended, waits a
//! little for room in each queue: nothing depends on the loop's timing any more, and a
//! subscriber that is reading should learn how the server ended.

use std::sync::Arc;
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::time::{Duration, Instant};

use serde::Serialize;

use super::joint::JointState;

/// Where the server is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
#[non_exhaustive]
pub enum Phase {
    /// Bringing the drives up.
    Starting,
    /// The drives are in closed loop and the loop runs.
    Running,
    /// The drives are idle (the idle behaviour `idle`); a motion brings them up again.
    Idle,
    /// The safe stop is in progress or done; the server ends.
    Stopped,
}

/// How one cycle went.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default, schemars::JsonSchema)]
pub struct CycleTiming {
    /// Measured time since the previous cycle's sample, s.
    pub dt_s: f64,
    /// From receiving the cycle's last sample to sending its commands, s.
    pub latency_s: f64,
    /// Age of the sample when the command went out, s.
    pub age_s: f64,
    /// Whether the cycle ran after its deadline.
    pub late: bool,
    /// Late cycles so far.
    pub late_cycles: u64,
    /// Lost cycles so far.
    pub lost_cycles: u64,
    /// The bus load since the loop started, % of the bitrate (with worst-case bit stuffing).
    pub bus_load_pct: f64,
}

/// The server's state after one cycle (or a change of phase).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Snapshot {
    /// Cycle number (0 before the first).
    pub seq: u64,
    /// The cycle's time (its latest sample), bus clock, s.
    pub t_s: f64,
    /// Where the server is.
    pub phase: Phase,
    /// Every joint, in configuration order.
    pub joints: Vec<JointState>,
    /// How the cycle went.
    pub timing: CycleTiming,
    /// Why the server stopped, once it has.
    pub fault: Option<String>,
    /// Snapshots this subscriber missed before this one (its queue was full).
    pub missed: u64,
}

/// How a subscriber wants snapshots.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Subscription {
    /// Every n-th cycle (1 = every cycle). Phase changes always come.
    pub every: u64,
    /// Queue length.
    pub queue: usize,
    /// On a virtual clock, wait for room instead of dropping (for complete records).
    pub lossless: bool,
}

impl Subscription {
    /// Every cycle, lossless on a virtual clock: an experiment's record.
    pub fn record() -> Self {
        Subscription {
            every: 1,
            queue: crate::record::QUEUE_LEN,
            lossless: true,
        }
    }

    /// Every `every`-th cycle, dropping when full.
    pub fn decimated(every: u64) -> Self {
        Subscription {
            every: every.max(1),
            queue: 64,
            lossless: false,
        }
    }
}

pub(crate) struct Subscriber {
    tx: SyncSender<Arc<Snapshot>>,
    subscription: Subscription,
    missed: u64,
}

impl Subscriber {
    pub(crate) fn new(subscription: Subscription) -> (Self, Receiver<Arc<Snapshot>>) {
        let (tx, rx) = std::sync::mpsc::sync_channel(subscription.queue.max(1));
        (
            Subscriber {
                tx,
                subscription,
                missed: 0,
            },
            rx,
        )
    }
}

/// Every subscriber of a server.
#[derive(Default)]
pub(crate) struct Publisher {
    subscribers: Vec<Subscriber>,
    /// Whether lossless subscribers may make the loop wait (a virtual clock).
    may_wait: bool,
    dropped: u64,
    /// Loop periods the server has spent idle, over its life (see [`Self::publish_idle`]).
    idle_periods: u64,
}

impl Publisher {
    pub(crate) fn new(may_wait: bool) -> Self {
        Publisher {
            subscribers: Vec::new(),
            may_wait,
            dropped: 0,
            idle_periods: 0,
        }
    }

    pub(crate) fn add(&mut self, subscriber: Subscriber) {
        self.subscribers.push(subscriber);
    }

    /// Snapshots dropped so far, over all subscribers.
    pub(crate) fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Sends `snapshot` to each subscriber it is due for; a change of phase (`always`) goes
    /// to every one. Subscribers that went away are forgotten.
    pub(crate) fn publish(&mut self, snapshot: Snapshot, always: bool) {
        let seq = snapshot.seq;
        self.publish_where(snapshot, |every| always || seq % every == 0);
    }

    /// Sends `snapshot` of a server whose drives are idle, `periods` loop periods after the
    /// last such one: no cycle runs then, yet each subscriber hears the server at its own
    /// rate, as if the periods were cycles.
    pub(crate) fn publish_idle(&mut self, snapshot: Snapshot, periods: u64) {
        let (from, to) = (self.idle_periods, self.idle_periods + periods);
        self.idle_periods = to;
        self.publish_where(snapshot, |every| to / every > from / every);
    }

    /// Sends `snapshot` to each subscriber whose decimation (`every`) `due` accepts.
    fn publish_where(&mut self, snapshot: Snapshot, due: impl Fn(u64) -> bool) {
        if self.subscribers.is_empty() {
            return;
        }
        let shared = Arc::new(snapshot);
        let may_wait = self.may_wait;
        let mut dropped = 0;
        self.subscribers.retain_mut(|s| {
            if !due(s.subscription.every) {
                return true;
            }
            let snapshot = if s.missed > 0 {
                let mut own = (*shared).clone();
                own.missed = s.missed;
                Arc::new(own)
            } else {
                shared.clone()
            };
            if may_wait && s.subscription.lossless {
                return s.tx.send(snapshot).is_ok();
            }
            match s.tx.try_send(snapshot) {
                Ok(()) => {
                    s.missed = 0;
                    true
                }
                Err(TrySendError::Full(_)) => {
                    s.missed += 1;
                    dropped += 1;
                    true
                }
                Err(TrySendError::Disconnected(_)) => false,
            }
        });
        self.dropped += dropped;
    }

    /// Sends the server's last snapshot to every subscriber, waiting up to
    /// [`LAST_SNAPSHOT_WAIT`] in all for room in full queues (as long as it takes for a
    /// lossless subscriber on a virtual clock, as every snapshot does).
    pub(crate) fn publish_last(&mut self, snapshot: Snapshot) {
        let shared = Arc::new(snapshot);
        let give_up = Instant::now() + LAST_SNAPSHOT_WAIT;
        for s in &self.subscribers {
            if self.may_wait && s.subscription.lossless {
                let _ = s.tx.send(shared.clone());
                continue;
            }
            let mut pending = shared.clone();
            loop {
                match s.tx.try_send(pending) {
                    Ok(()) | Err(TrySendError::Disconnected(_)) => break,
                    Err(TrySendError::Full(back)) if Instant::now() < give_up => {
                        pending = back;
                        std::thread::sleep(Duration::from_millis(1));
                    }
                    Err(TrySendError::Full(_)) => {
                        self.dropped += 1;
                        break;
                    }
                }
            }
        }
    }
}

/// How long the last snapshot waits in all for subscribers with full queues.
pub(crate) const LAST_SNAPSHOT_WAIT: Duration = Duration::from_millis(200);
