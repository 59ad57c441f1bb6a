//! The binding's own subscriber: a thread that takes every snapshot of the server (lossless on
//! a virtual clock, as an experiment's record is), keeps the latest one for `Gateway.state`,
//! and collects the cycle rows of each motion a Python handle waits for, as the CLI's
//! experiments collect theirs.

use std::collections::BTreeMap;
use std::sync::mpsc::Receiver;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::Duration;

use canjoint_gateway::record::CycleRow;
use canjoint_gateway::server::Snapshot;

/// The most rows one motion keeps (10 minutes at 1 kHz); its metrics are of the first ones.
pub const MAX_ROWS: usize = 600_000;

/// One motion's record.
#[derive(Debug, Default)]
pub struct Track {
    /// Its length, s (`INFINITY` for motions that last until replaced).
    pub duration_s: f64,
    /// One row per cycle and joint of the motion, while it lasts (`elapsed < duration`).
    pub rows: Vec<CycleRow>,
    /// Whether a snapshot has shown it.
    pub seen: bool,
    /// Whether it has ended (by itself, replaced, stopped, or with the server).
    pub ended: bool,
    /// Whether a handle asked for it.
    pub registered: bool,
    /// Whether it was still running when the server ended.
    pub ended_with_server: bool,
}

/// What the collector knows.
#[derive(Debug, Default)]
pub struct Known {
    /// The newest snapshot.
    pub latest: Option<Arc<Snapshot>>,
    /// Motions by id, from their first snapshot on.
    pub tracks: BTreeMap<u64, Track>,
    /// The length of the motion whose command is on its way, s: the next new motion id is
    /// its (commands are serialised).
    pub expected_s: Option<f64>,
    /// The highest motion id a snapshot has shown.
    pub newest_seen: u64,
    /// The server has ended (its snapshots stopped).
    pub ended: bool,
}

/// The collector's state, shared with the gateway and its handles.
#[derive(Debug, Default)]
pub struct Collector {
    known: Mutex<Known>,
    changed: Condvar,
}

impl Collector {
    /// Starts the collector thread on `snapshots`.
    pub fn start(self: &Arc<Self>, snapshots: Receiver<Arc<Snapshot>>) -> std::io::Result<()> {
        let own = self.clone();
        std::thread::Builder::new()
            .name("canjoint-py-collector".into())
            .spawn(move || own.run(snapshots))?;
        Ok(())
    }

    /// The state, locked (a poisoned lock still holds consistent data: every update is
    /// whole before it is published).
    pub fn lock(&self) -> MutexGuard<'_, Known> {
        self.known.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// What `pred` finds in the state, waiting up to `slice` for a change if it finds
    /// nothing at first.
    pub fn wait_for<R>(&self, slice: Duration, pred: impl Fn(&Known) -> Option<R>) -> Option<R> {
        let known = self.lock();
        if let Some(r) = pred(&known) {
            return Some(r);
        }
        let known = match self.changed.wait_timeout(known, slice) {
            Ok((known, _)) => known,
            Err(p) => p.into_inner().0,
        };
        pred(&known)
    }

    /// A command that may start a motion of `duration_s` is about to be sent: the next new
    /// motion id is its, and its rows are kept from its first cycle on.
    pub fn expect(&self, duration_s: f64) {
        self.lock().expected_s = Some(duration_s);
    }

    /// The command's reply has come: motion `id` (if any) has a handle; the motions no
    /// handle asked for are forgotten.
    pub fn register(&self, id: Option<u64>) {
        let mut known = self.lock();
        let duration_s = known.expected_s.take().unwrap_or(f64::INFINITY);
        if let Some(id) = id {
            let track = known.tracks.entry(id).or_insert_with(|| Track {
                duration_s,
                ..Track::default()
            });
            track.registered = true;
        }
        known.tracks.retain(|_, t| t.registered);
    }

    /// The handle of motion `id` is gone: its rows are freed.
    pub fn forget(&self, id: u64) {
        self.lock().tracks.remove(&id);
    }

    fn run(&self, snapshots: Receiver<Arc<Snapshot>>) {
        for snapshot in snapshots.iter() {
            let mut known = self.lock();
            known.take(&snapshot);
            known.latest = Some(snapshot);
            drop(known);
            self.changed.notify_all();
        }
        let mut known = self.lock();
        known.ended = true;
        for track in known.tracks.values_mut().filter(|t| !t.ended) {
            track.ended = true;
            track.ended_with_server = true;
        }
        drop(known);
        self.changed.notify_all();
    }
}

impl Known {
    /// Takes one snapshot into the motions' records.
    fn take(&mut self, snapshot: &Snapshot) {
        // A motion that appears before its reply: the one of the command on its way.
        for joint in &snapshot.joints {
            let id = joint.motion.id;
            if id > self.newest_seen {
                self.newest_seen = id;
                if let Some(duration_s) = self.expected_s {
                    self.tracks.entry(id).or_insert_with(|| Track {
                        duration_s,
                        ..Track::default()
                    });
                }
            }
        }
        for (&id, track) in self.tracks.iter_mut().filter(|(_, t)| !t.ended) {
            let mut present = false;
            for joint in snapshot.joints.iter().filter(|j| j.motion.id == id) {
                present = true;
                if joint.fresh && joint.motion.elapsed_s < track.duration_s {
                    if track.rows.len() < MAX_ROWS {
                        track.rows.push(CycleRow::from_state(joint));
                    }
                } else if joint.motion.elapsed_s >= track.duration_s {
                    // Its last cycle, at its end, already holds.
                    track.ended = true;
                }
            }
            if present {
                track.seen = true;
            } else if track.seen && !snapshot.joints.is_empty() {
                track.ended = true;
            }
        }
    }
}
