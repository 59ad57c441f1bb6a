//! The JSON payloads the server publishes and answers with, self-describing and with units in
//! the key names, like the CLI's `--json`. Clients read them back with the same types.
//!
//! ```
//! use canjoint_zenoh::StateMessage;
//!
//! let text = r#"{"seq":12,"server_t_s":0.5,"phase":"running","motion_id":3,"motion":"run",
//!   "position_rad":1.25,"compensation":"observer","k_mu_per_s":200.0,
//!   "node":1,"t_s":0.1,"q_ref_rad":0.01,"qd_ref_rad_s":0.1,"q_rad":0.0099,"qd_rad_s":0.1,
//!   "iq_measured_a":null,"tau_m_nm":0.3,"tau_cmd_nm":0.3,"torque_out_nm":0.3,"saturated":false,
//!   "friction_est_nm":0.2,"friction_comp_nm":0.2,"friction_model_nm":null,
//!   "friction_true_nm":null,"qd_true_rad_s":null,"tau_ext_true_nm":null}"#;
//! let state: StateMessage = serde_json::from_str(text).unwrap();
//! assert_eq!(state.row.node, 1);
//! assert!(state.row.iq_measured_a.is_nan(), "null reads back as NaN");
//! ```

use canjoint_gateway::collision::CollisionEvent;
use canjoint_gateway::controller::Compensation;
use canjoint_gateway::record::CycleRow;
use canjoint_gateway::server::{BusLoad, CycleTiming, JointState, Phase, Snapshot};
use serde::{Deserialize, Serialize};

/// One joint's state in one cycle: `<joint>/state`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateMessage {
    /// The server's cycle number.
    pub seq: u64,
    /// The cycle's time on the server's clock, s (the clock of streamed setpoints).
    pub server_t_s: f64,
    /// Where the server is.
    pub phase: Phase,
    /// The joint's motion (a command's reply gives the id of the motion it started).
    pub motion_id: u64,
    /// The motion's kind: `hold`, `run`, `points`, …
    pub motion: String,
    /// The measured position, rad (absolute, where `q_rad` is relative to the motion's start).
    pub position_rad: f64,
    /// The friction compensation in use.
    pub compensation: Compensation,
    /// The observer gain in use, 1/s.
    pub k_mu_per_s: f64,
    /// The cycle's row as `--record` writes it: times and positions relative to the motion's
    /// start.
    #[serde(flatten)]
    pub row: CycleRow,
}

impl StateMessage {
    /// The message of `joint` in `snapshot`.
    pub fn new(snapshot: &Snapshot, joint: &JointState) -> Self {
        StateMessage {
            seq: snapshot.seq,
            server_t_s: snapshot.t_s,
            phase: snapshot.phase,
            motion_id: joint.motion.id,
            motion: joint.motion.kind.to_owned(),
            position_rad: joint.q_rad,
            compensation: joint.compensation,
            k_mu_per_s: joint.k_mu_per_s,
            row: CycleRow::from_state(joint),
        }
    }
}

/// A joint's status: `<joint>/status`, published when it changes and answered on a query.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StatusMessage {
    /// The joint's name in keys.
    pub joint: String,
    /// Node id.
    pub node: u8,
    /// The bus its drive is on.
    pub bus: String,
    /// The load the loop's frames put on that bus, % of its bitrate at worst-case bit
    /// stuffing (checked at start: the loop refuses a rate the bus cannot carry).
    pub bus_planned_load_pct: Option<f64>,
    /// Where the server is.
    pub phase: Phase,
    /// The joint's motion.
    pub motion_id: u64,
    /// The motion's kind.
    pub motion: String,
    /// The friction compensation in use.
    pub compensation: Compensation,
    /// The observer gain in use, 1/s.
    pub k_mu_per_s: f64,
    /// Why the server stopped, once it has (a drive's errors by name, a timeout, …).
    pub fault: Option<String>,
    /// The last thing the network side did to this joint on its own (a watchdog fall-back).
    pub event: Option<String>,
    /// The joint's last collision, from the collision detector (published when it changes).
    #[serde(default)]
    pub collision: Option<CollisionEvent>,
    /// When, on the server's clock, s.
    pub server_t_s: f64,
}

impl StatusMessage {
    /// The status of `joint` on `bus` in `snapshot`, with the last `event`.
    pub fn new(
        snapshot: &Snapshot,
        joint: &JointState,
        bus: Option<&BusLoad>,
        event: Option<String>,
    ) -> Self {
        StatusMessage {
            joint: crate::keys::joint_name(joint.node),
            node: joint.node,
            bus: bus.map(|b| b.bus.clone()).unwrap_or_default(),
            bus_planned_load_pct: bus.map(|b| b.planned_load_pct),
            phase: snapshot.phase,
            motion_id: joint.motion.id,
            motion: joint.motion.kind.to_owned(),
            compensation: joint.compensation,
            k_mu_per_s: joint.k_mu_per_s,
            fault: snapshot.fault.clone(),
            event,
            collision: joint.collision,
            server_t_s: snapshot.t_s,
        }
    }

    /// Whether `other` says something new (anything but the time).
    pub fn differs(&self, other: &StatusMessage) -> bool {
        let mut same_time = other.clone();
        same_time.server_t_s = self.server_t_s;
        *self != same_time
    }
}

/// The loop's timing as one joint sees it: `<joint>/timing`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TimingMessage {
    /// The server's cycle number.
    pub seq: u64,
    /// The cycle's time on the server's clock, s.
    pub server_t_s: f64,
    /// Measured time since the previous cycle's sample, s.
    pub dt_s: f64,
    /// Period jitter over the published cycles since the last timing message: the largest
    /// |dt − period|, s.
    pub jitter_max_s: f64,
    /// From receiving the cycle's last sample to sending its commands, s.
    pub latency_s: f64,
    /// Age of the sample when the command went out, s.
    pub age_s: f64,
    /// Late cycles so far.
    pub late_cycles: u64,
    /// Lost cycles so far.
    pub lost_cycles: u64,
    /// The bus load since the loop started, %.
    pub bus_load_pct: f64,
    /// Snapshots the server dropped because the network side was behind, so far.
    pub snapshots_dropped: u64,
    /// Snapshots the network side skipped to publish the newest one, so far.
    pub publish_skipped: u64,
}

impl TimingMessage {
    /// The timing of `snapshot`, with the window's jitter and the drop counts.
    pub fn new(
        snapshot: &Snapshot,
        jitter_max_s: f64,
        snapshots_dropped: u64,
        publish_skipped: u64,
    ) -> Self {
        let CycleTiming {
            dt_s,
            latency_s,
            age_s,
            late_cycles,
            lost_cycles,
            bus_load_pct,
            ..
        } = snapshot.timing;
        TimingMessage {
            seq: snapshot.seq,
            server_t_s: snapshot.t_s,
            dt_s,
            jitter_max_s,
            latency_s,
            age_s,
            late_cycles,
            lost_cycles,
            bus_load_pct,
            snapshots_dropped,
            publish_skipped,
        }
    }
}
