//! Why a motion or a setting a command asks for is refused before it starts: one variant per
//! kind of refusal, so that a client matches on the kind; the message names the value and its
//! bound.

use canjoint_protocol::Shortest;

use crate::controller::Compensation;
use crate::impedance::ImpedanceError;
use crate::trajectory::TrajectoryError;

use super::joint::JointError;
use super::motion::MAX_STREAM_POINTS;
use super::supervisor::{MAX_DURATION_S, MIN_RATE_PER_BANDWIDTH};

/// A motion refused before it starts; the message names the value and its bound.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MotionRefused {
    /// The motion's duration is not a time in (0, [`MAX_DURATION_S`]].
    #[error("duration {} s: must be a time in s in (0, {max}]", Shortest(*.duration_s), max = MAX_DURATION_S)]
    DurationOutOfRange {
        /// The duration asked for, s.
        duration_s: f64,
    },
    /// The motion's peak velocity (a jump included) exceeds the velocity limit.
    #[error(
        "the motion's peak velocity {shown_vel_rad_s} rad/s exceeds the joint's velocity limit {shown_limit_rad_s} rad/s (`[limits] velocity_rad_s`)",
        shown_vel_rad_s = Shortest(*.vel_rad_s), shown_limit_rad_s = Shortest(*.limit_rad_s))]
    VelocityOverLimit {
        /// The motion's peak velocity, rad/s.
        vel_rad_s: f64,
        /// The joint's velocity limit, rad/s.
        limit_rad_s: f64,
    },
    /// The motion's peak torque (inertia × acceleration, friction, gravity) exceeds the
    /// drive's torque limit.
    #[error(
        "the motion needs a peak torque of {shown_torque_nm} N·m (inertia × peak acceleration {shown_accel_rad_s2} rad/s² + friction + gravity), more than the drive's torque limit {shown_limit_nm} N·m",
        shown_torque_nm = Shortest(*.torque_nm), shown_accel_rad_s2 = Shortest(*.accel_rad_s2), shown_limit_nm = Shortest(*.limit_nm))]
    PeakTorqueOverLimit {
        /// The torque the motion needs at its peak, N·m.
        torque_nm: f64,
        /// The motion's peak acceleration, rad/s².
        accel_rad_s2: f64,
        /// The drive's torque limit, N·m.
        limit_nm: f64,
    },
    /// A spring–damper faster than the loop can render on this joint.
    #[error(
        "stiffness {shown_stiffness_nm_per_rad} N·m/rad with damping {shown_damping_nm_s_per_rad} N·m·s/rad is a {shown_bandwidth_hz} Hz spring on this joint (inertia {shown_inertia_kg_m2} kg·m²); a {shown_rate_hz} Hz loop renders at most {shown_max_bandwidth_hz} Hz (rate ≥ {min} × bandwidth): stiffness up to {shown_max_stiffness_nm_per_rad} N·m/rad, damping up to {shown_max_damping_nm_s_per_rad} N·m·s/rad",
        min = MIN_RATE_PER_BANDWIDTH
    , shown_bandwidth_hz = Shortest(*.bandwidth_hz), shown_inertia_kg_m2 = Shortest(*.inertia_kg_m2), shown_max_bandwidth_hz = Shortest(*.max_bandwidth_hz), shown_max_stiffness_nm_per_rad = Shortest(*.max_stiffness_nm_per_rad), shown_max_damping_nm_s_per_rad = Shortest(*.max_damping_nm_s_per_rad), shown_stiffness_nm_per_rad = Shortest(*.stiffness_nm_per_rad), shown_damping_nm_s_per_rad = Shortest(*.damping_nm_s_per_rad), shown_rate_hz = Shortest(*.rate_hz))]
    ImpedanceTooStiff {
        /// The stiffness asked for, N·m/rad.
        stiffness_nm_per_rad: f64,
        /// The damping asked for, N·m·s/rad.
        damping_nm_s_per_rad: f64,
        /// The spring–damper's bandwidth on this joint, Hz.
        bandwidth_hz: f64,
        /// The joint's inertia, kg·m².
        inertia_kg_m2: f64,
        /// The loop rate, Hz.
        rate_hz: f64,
        /// The largest bandwidth the loop renders, Hz.
        max_bandwidth_hz: f64,
        /// The largest stiffness the loop renders on this joint, N·m/rad.
        max_stiffness_nm_per_rad: f64,
        /// The largest damping the loop renders on this joint, N·m·s/rad.
        max_damping_nm_s_per_rad: f64,
    },
    /// A torque setpoint beyond the drive's torque limit (or not a number).
    #[error("torque {} N·m: must be within ±{shown_limit_nm} N·m, the drive's torque limit", Shortest(*.torque_nm), shown_limit_nm = Shortest(*.limit_nm))]
    TorqueOverLimit {
        /// The torque asked for, N·m.
        torque_nm: f64,
        /// The drive's torque limit, N·m.
        limit_nm: f64,
    },
    /// A position setpoint that is not a number.
    #[error("position {} rad: not a number", Shortest(*.q_rad))]
    PositionNotANumber {
        /// The position asked for, rad.
        q_rad: f64,
    },
    /// A position setpoint outside the joint's range.
    #[error("position {} rad is outside the joint's range [{shown_min_rad}, {shown_max_rad}] rad", Shortest(*.q_rad), shown_min_rad = Shortest(*.min_rad), shown_max_rad = Shortest(*.max_rad))]
    PositionOutOfRange {
        /// The position asked for, rad.
        q_rad: f64,
        /// The range's lower end, rad.
        min_rad: f64,
        /// The range's upper end, rad.
        max_rad: f64,
    },
    /// A position setpoint further from the present one than the following-error bound.
    #[error(
        "position {} rad is {} rad from the present one, more than the following-error bound {shown_limit_rad} rad; use `ramp` to go there",
        Shortest(*.q_rad),
        Shortest(*.step_rad), shown_limit_rad = Shortest(*.limit_rad))]
    PositionStepTooLarge {
        /// The position asked for, rad.
        q_rad: f64,
        /// Its distance from the present one, rad.
        step_rad: f64,
        /// The following-error bound, rad.
        limit_rad: f64,
    },
    /// The motion would leave the joint's range.
    #[error(
        "the motion would reach [{shown_reach_min_rad}, {shown_reach_max_rad}] rad, outside the joint's range [{shown_min_rad}, {shown_max_rad}] rad",
        shown_reach_min_rad = Shortest(*.reach_min_rad), shown_reach_max_rad = Shortest(*.reach_max_rad), shown_min_rad = Shortest(*.min_rad), shown_max_rad = Shortest(*.max_rad))]
    OutsideRange {
        /// The lowest position the motion reaches, rad.
        reach_min_rad: f64,
        /// The highest position the motion reaches, rad.
        reach_max_rad: f64,
        /// The range's lower end, rad.
        min_rad: f64,
        /// The range's upper end, rad.
        max_rad: f64,
    },
    /// The trajectory's parameters are invalid.
    #[error(transparent)]
    Trajectory(#[from] TrajectoryError),
    /// A velocity step whose ramp is not shorter than the step.
    #[error("ramp_s {shown_ramp_s} s: must be shorter than the step's duration {shown_duration_s} s", shown_ramp_s = Shortest(*.ramp_s), shown_duration_s = Shortest(*.duration_s))]
    RampTooLong {
        /// The ramp asked for, s.
        ramp_s: f64,
        /// The step's duration, s.
        duration_s: f64,
    },
    /// Streamed points without a point.
    #[error("points: the list is empty")]
    NoPoints,
    /// A streamed point with a value that is not a finite number.
    #[error("point {index}: every value must be a finite number")]
    PointNotFinite {
        /// The point's index in the list.
        index: usize,
    },
    /// A streamed point that is not after the one before it.
    #[error("point {index}: t_s = {shown_t_s} s is not after the point before it ({shown_after_s} s)", shown_t_s = Shortest(*.t_s), shown_after_s = Shortest(*.after_s))]
    PointNotAfter {
        /// The point's index in the list.
        index: usize,
        /// Its time, s.
        t_s: f64,
        /// The time of the point before it, s.
        after_s: f64,
    },
    /// Points that extend a stream, for a joint that follows none.
    #[error("the joint is not following streamed points")]
    NotStreaming,
    /// More points than a joint's stream holds.
    #[error(
        "{points} points would be queued, more than the {max} a joint holds; send them closer to their time",
        max = MAX_STREAM_POINTS
    )]
    StreamFull {
        /// The points that would be queued.
        points: usize,
    },
    /// A motion that starts from the joint's position, before the joint's first sample.
    #[error("no feedback from the joint yet: nothing to {motion} from")]
    NoFeedback {
        /// What the motion does from there: `step`, `ramp` or `stream`.
        motion: &'static str,
    },
    /// A ramp's target that is not a number.
    #[error("to_rad {shown_to_rad}: not a number", shown_to_rad = Shortest(*.to_rad))]
    TargetNotANumber {
        /// The target asked for, rad.
        to_rad: f64,
    },
    /// The spring–damper's parameters are invalid.
    #[error(transparent)]
    Impedance(#[from] ImpedanceError),
    /// A spring without damping through a cascade whose stiffness acts through its
    /// velocity gain.
    #[error(
        "impedance through an ODrive's cascade needs damping > 0: its stiffness is the velocity gain times the position gain"
    )]
    ImpedanceNeedsDamping,
    /// A spring–damper gain beyond what the drive's command can carry.
    #[error("{what} {shown} {unit}: the drive takes at most {shown_limit} {unit}", shown = Shortest(*.value), shown_limit = Shortest(*.limit))]
    DriveGainOverRange {
        /// `stiffness` or `damping`.
        what: &'static str,
        /// Asked for.
        value: f64,
        /// The drive's range.
        limit: f64,
        /// Their unit.
        unit: &'static str,
    },
    /// An impedance with a compensation that uses the observer's estimate.
    #[error(
        "impedance with compensation `{mode}`: the observer's estimate holds the push as well as the friction and would make the joint rigid; use none or model (`gateway impedance --compensation observer` fits the model to the observer first)"
    )]
    ImpedanceWithObserver {
        /// The compensation asked for or in use.
        mode: Compensation,
    },
    /// A compensation change that changes nothing.
    #[error("nothing to change: give `mode`, `k_mu_per_s` or both")]
    NothingToChange,
    /// An observer gain out of range.
    #[error("k_mu_per_s {shown_k_mu_per_s}: must be in (0, 1e6] 1/s", shown_k_mu_per_s = Shortest(*.k_mu_per_s))]
    KMuOutOfRange {
        /// The gain asked for, 1/s.
        k_mu_per_s: f64,
    },
    /// A compensation that needs a friction model, on a joint without one.
    #[error("compensation `{mode}` needs a [friction_model] (run `gateway identify`)")]
    NeedsFrictionModel {
        /// The compensation asked for.
        mode: Compensation,
    },
    /// The joint's controller or observer settings are invalid.
    #[error(transparent)]
    Joint(#[from] JointError),
}
