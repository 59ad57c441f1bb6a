//! Snapshots published to any number of subscribers without the control loop ever
//! waiting on one: each subscriber has a bounded queue, and a full queue on a wall clock
//! drops the snapshot and counts it (the subscriber sees the count in the next one it gets).
//! On a virtual clock a lossless subscriber (an experiment's record) makes the loop wait
//! instead, which costs no bus time. The last snapshot, after the loop has ended, waits a
//! little for room in each queue: nothing depends on the loop's timing any more, and a
//! subscriber that is reading should learn how the server ended.

use std::sync::Arc;
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::time::{Duration, Instant};

use super::snapshot::{Snapshot, Subscription};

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

/// Every subscriber of a server, and the count of the cycles published to them.
pub(crate) struct Publisher {
    subscribers: Vec<Subscriber>,
    /// Whether lossless subscribers may make the loop wait (a virtual clock).
    may_wait: bool,
    dropped: u64,
    /// The cycle number of the last cycle's snapshot.
    seq: u64,
    /// The loop's rate, Hz.
    rate_hz: f64,
    /// While the drives are idle: up to when the subscribers have heard of it, s.
    idle_until_s: Option<f64>,
    /// Loop periods the server has spent idle, over its life (see [`Self::publish_idle`]).
    idle_periods: u64,
}

impl Publisher {
    /// Publishes for a loop at `rate_hz`; `may_wait`: lossless subscribers may make it wait
    /// (a virtual clock).
    pub(crate) fn new(may_wait: bool, rate_hz: f64) -> Self {
        Publisher {
            subscribers: Vec::new(),
            may_wait,
            dropped: 0,
            seq: 0,
            rate_hz,
            idle_until_s: None,
            idle_periods: 0,
        }
    }

    /// The cycle number of the last cycle (0 before the first).
    pub(crate) fn seq(&self) -> u64 {
        self.seq
    }

    /// A cycle has run: its snapshot, numbered [`Self::seq`], is next.
    pub(crate) fn next_cycle(&mut self) {
        self.seq += 1;
    }

    /// While the drives are idle, at `now_s`: the loop periods since the subscribers last
    /// heard of it, which they are told of now (the first call of an idle time starts it).
    pub(crate) fn idle_periods_due(&mut self, now_s: f64) -> u64 {
        let since_s = *self.idle_until_s.get_or_insert(now_s);
        let periods = ((now_s - since_s) * self.rate_hz).floor();
        if periods < 1.0 {
            return 0;
        }
        self.idle_until_s = Some(since_s + periods / self.rate_hz);
        periods as u64
    }

    /// The drives are up: the next idle time starts afresh.
    pub(crate) fn not_idle(&mut self) {
        self.idle_until_s = None;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_idle_server_is_heard_once_a_period() {
        let mut p = Publisher::new(false, 1000.0);
        assert_eq!(p.idle_periods_due(1.0), 0);
        assert_eq!(p.idle_periods_due(1.0025), 2);
        // The half period left over counts towards the next one.
        assert_eq!(p.idle_periods_due(1.0031), 1);
        assert_eq!(p.idle_periods_due(1.0035), 0);
        p.not_idle();
        assert_eq!(p.idle_periods_due(2.0), 0);
        assert_eq!(p.idle_periods_due(2.0011), 1);
        assert_eq!(p.seq(), 0);
        p.next_cycle();
        assert_eq!(p.seq(), 1);
    }
}
