//! Why a run stopped. Every fault ends in the safe stop: zero torque, then the drive idle.

use canjoint_protocol::Shortest;

use crate::bus::BusError;
use crate::collision::CollisionEvent;

/// A condition that ends a run with the safe stop. Each names the quantity, its value and
/// its bound where there is one.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Fault {
    /// Nothing (or no feedback) heard from the node for too long, while the loop was awake
    /// to hear it.
    #[error("node {node_id} silent: no {what} for {shown_silent_for_ms} ms (limit {shown_limit_ms} ms)", shown_silent_for_ms = Shortest(*.silent_for_ms), shown_limit_ms = Shortest(*.limit_ms))]
    NodeSilent {
        /// The silent node.
        node_id: u8,
        /// What did not come: `feedback`, `heartbeat`, `reply`.
        what: &'static str,
        /// How long it has been silent, ms.
        silent_for_ms: f64,
        /// The limit, ms.
        limit_ms: f64,
    },
    /// Cycles were late or lost for longer than the sustained-failure threshold allows.
    #[error(
        "control loop overrun: {bad} of the last {window} cycles late or lost (limit {limit}, `[control] overrun_max_fraction`)"
    )]
    LoopOverrun {
        /// Late or lost cycles in the window.
        bad: u32,
        /// Cycles in the window.
        window: u32,
        /// The most allowed.
        limit: u32,
    },
    /// The control thread itself did not run for longer than allowed (the host is
    /// overloaded): the drive held its last command all that time.
    #[error(
        "control loop stalled: the control thread did not run for {shown_stalled_ms} ms (limit {shown_limit_ms} ms, `[control] max_stall_s`)",
        shown_stalled_ms = Shortest(*.stalled_ms), shown_limit_ms = Shortest(*.limit_ms))]
    LoopStalled {
        /// How long it did not run, ms.
        stalled_ms: f64,
        /// The limit, ms.
        limit_ms: f64,
    },
    /// The drive reports an error.
    #[error("node {node_id} reports drive errors: {errors} (axis state {state})")]
    DriveError {
        /// The node.
        node_id: u8,
        /// The errors by name.
        errors: String,
        /// Its state then.
        state: String,
    },
    /// The drive left closed-loop control on its own.
    #[error("node {node_id} left closed-loop control: axis state is now {state}")]
    LeftClosedLoop {
        /// The node.
        node_id: u8,
        /// Its state now.
        state: String,
    },
    /// The bus failed.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// The transport delivered malformed data too often.
    #[error("{what}: {count} malformed messages in the last second (limit {limit}); last: {last}")]
    StreamErrors {
        /// The transport.
        what: String,
        /// Malformed messages in the last second.
        count: u32,
        /// The most allowed.
        limit: u32,
        /// The last one, as received.
        last: String,
    },
    /// More frames arrived than the bus can carry: the loop would spend its time on them.
    #[error(
        "frame flood: {shown_frames_per_s} frames/s received (limit {shown_limit_per_s}, the bus's capacity)",
        shown_frames_per_s = Shortest(*.frames_per_s), shown_limit_per_s = Shortest(*.limit_per_s))]
    Flood {
        /// Frames per second received over the last second.
        frames_per_s: f64,
        /// The most a real bus of this bitrate carries.
        limit_per_s: f64,
    },
    /// The drives' own traffic plus the loop's would exceed what the bus carries.
    #[error(
        "bus overloaded: the drives send {shown_drive_frames_per_s} frames/s and the loop adds {shown_loop_frames_per_s}, {shown_load_pct} % of {shown_bitrate_kbit_s} kbit/s with typical bit stuffing; lower the drives' cyclic message rates (ODrive: encoder_msg_rate_ms, iq_msg_rate_ms) or `[control] rate_hz`, or spread the joints over more buses",
        shown_drive_frames_per_s = Shortest(*.drive_frames_per_s), shown_loop_frames_per_s = Shortest(*.loop_frames_per_s), shown_load_pct = Shortest(*.load_pct), shown_bitrate_kbit_s = Shortest(*.bitrate_kbit_s))]
    BusOverloaded {
        /// Frames per second the drives sent during the bring-up.
        drive_frames_per_s: f64,
        /// Frames per second the loop will send.
        loop_frames_per_s: f64,
        /// The total's share of the bitrate, %.
        load_pct: f64,
        /// The bitrate.
        bitrate_kbit_s: f64,
    },
    /// A feedback value or a computed command is not a finite number.
    #[error("{what} is not finite ({value})")]
    NonFinite {
        /// Which value.
        what: &'static str,
        /// The value.
        value: f64,
    },
    /// A joint's position, velocity or torque is outside its configured limit.
    #[error("node {}: {} = {} {} is outside the limit {} {}", .0.node_id, .0.what, Shortest(.0.value), .0.unit, Shortest(.0.limit), .0.unit)]
    Limit(Excess),
    /// The joint does not follow its reference within the following-error bound
    /// (`value` is |reference − measured|).
    #[error("node {}: {} following error {} {} exceeds {} {}", .0.node_id, .0.what, Shortest(.0.value), .0.unit, Shortest(.0.limit), .0.unit)]
    FollowingError(Excess),
    /// A feedback the joint cannot physically produce: a measurement error, not motion.
    #[error("node {}: implausible feedback: {} = {} {} (plausible up to {} {})", .0.node_id, .0.what, Shortest(.0.value), .0.unit, Shortest(.0.limit), .0.unit)]
    Implausible(Excess),
    /// The feedback is older than the loop's bandwidth tolerates.
    #[error(
        "node {node_id}: feedback {shown_age_ms} ms old (limit {shown_limit_ms} ms for the control bandwidth, `[limits] max_feedback_age_s`)",
        shown_age_ms = Shortest(*.age_ms), shown_limit_ms = Shortest(*.limit_ms))]
    FeedbackAge {
        /// The node.
        node_id: u8,
        /// Age of the sample when it was used, ms.
        age_ms: f64,
        /// The limit, ms.
        limit_ms: f64,
    },
    /// The start-up sequence did not complete.
    #[error("node {node_id} start-up failed at `{step}`: {reason}")]
    StartupFailed {
        /// The node.
        node_id: u8,
        /// The step that did not complete.
        step: &'static str,
        /// Why.
        reason: String,
    },
    /// Another master sends commands to one of our drives.
    #[error(
        "node {node_id}: another master on the bus sent it {message}; two masters on one drive fight, so this run stops"
    )]
    SecondMaster {
        /// The node.
        node_id: u8,
        /// What the other master sent.
        message: String,
    },
    /// The drive did not confirm the safe stop.
    #[error("node {node_id}: the stop was not confirmed: {reason}")]
    StopUnconfirmed {
        /// The node.
        node_id: u8,
        /// What was missing.
        reason: String,
    },
    /// The protocol cannot carry a command (e.g. a feed-forward outside its wire range).
    #[error("command rejected by the protocol codec: {reason}")]
    CommandRejected {
        /// Why.
        reason: String,
    },
    /// The controller refused the cycle's inputs.
    #[error("controller: {reason}")]
    Control {
        /// Why.
        reason: String,
    },
    /// A record (CSV, candump) could not be written.
    #[error("{what}: {reason}")]
    RecordFailed {
        /// Which record, e.g. `--candump out.log`.
        what: String,
        /// The I/O error.
        reason: String,
    },
    /// The control thread panicked; the stop guard stopped the drives.
    #[error("the control loop panicked: {message}")]
    Panic {
        /// The panic message.
        message: String,
    },
    /// The collision detector raised a collision and `[collision] reaction` is `stop`.
    #[error("{0}")]
    Collision(CollisionEvent),
    /// Stopped by a signal (SIGINT, SIGTERM, or any other terminating signal).
    #[error("interrupted ({signal})")]
    Interrupted {
        /// Which signal.
        signal: &'static str,
    },
}

impl Fault {
    /// A drive that answers each request (MIT, moteus) silent for longer than `limit_s` since
    /// its last reply at `last_reply_s` (`None`: none yet, or the stop is under way, when
    /// silence is no fault).
    pub fn reply_silence(
        node_id: u8,
        last_reply_s: Option<f64>,
        now_s: f64,
        limit_s: f64,
    ) -> Result<(), Fault> {
        match last_reply_s {
            Some(t) if now_s - t > limit_s => Err(Fault::NodeSilent {
                node_id,
                what: "reply",
                silent_for_ms: (now_s - t) * 1e3,
                limit_ms: limit_s * 1e3,
            }),
            _ => Ok(()),
        }
    }
}

/// A quantity of a joint beyond its bound, as a fault names it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Excess {
    /// The node.
    pub node_id: u8,
    /// The quantity, e.g. `velocity` or `position jump`.
    pub what: &'static str,
    /// Its value.
    pub value: f64,
    /// The bound it crossed.
    pub limit: f64,
    /// The unit of both.
    pub unit: &'static str,
}
