//! State snapshots: what the server publishes after each cycle and at each change of phase
//! (the publishing is [`Publisher`](super::publisher::Publisher)'s).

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
    /// Measured time since the previous cycle's sample, s: from the newest sample of the
    /// cycle before to this cycle's newest, the loop's period as the samples measure it (0 on
    /// the first cycle after the drives come up). Each joint's own time step, from its previous
    /// sample, is its observer's and controller's and not in the snapshot.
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
