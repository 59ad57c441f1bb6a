//! What a run records each cycle, for the writers of `--record`: every joint's row, and the
//! cycle's timing once.

use schemars::JsonSchema;
use serde::{Deserialize, Deserializer, Serialize};

use crate::server::{CycleTiming, JointState};

/// One record of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CycleRecord {
    /// One joint's row of a cycle.
    Joint(CycleRow),
    /// The cycle's timing.
    Timing(TimingRow),
}

/// One control cycle, link side. NaN marks a value the bus or protocol does not provide
/// (ground truth off the embedded sim, measured current in MIT mode); JSON writes it as
/// `null`, so the schema allows `null` for those fields, and reading JSON takes `null` back
/// as NaN.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct CycleRow {
    /// Node (motor) id of the joint.
    pub node: u8,
    /// Time since the trajectory started, s.
    #[serde(deserialize_with = "null_is_nan")]
    pub t_s: f64,
    /// Desired position relative to the start, rad.
    #[schemars(with = "Option<f64>")]
    #[serde(deserialize_with = "null_is_nan")]
    pub q_ref_rad: f64,
    /// Desired velocity, rad/s.
    #[schemars(with = "Option<f64>")]
    #[serde(deserialize_with = "null_is_nan")]
    pub qd_ref_rad_s: f64,
    /// Measured position relative to the start, rad.
    #[serde(deserialize_with = "null_is_nan")]
    pub q_rad: f64,
    /// Measured velocity (the drive's estimate), rad/s.
    #[serde(deserialize_with = "null_is_nan")]
    pub qd_rad_s: f64,
    /// Measured q-axis current, A.
    #[schemars(with = "Option<f64>")]
    #[serde(deserialize_with = "null_is_nan")]
    pub iq_measured_a: f64,
    /// Motor torque from the measured current, N·m.
    #[serde(deserialize_with = "null_is_nan")]
    pub tau_m_nm: f64,
    /// Commanded torque before the clamp, N·m.
    #[serde(deserialize_with = "null_is_nan")]
    pub tau_cmd_nm: f64,
    /// Torque sent to the drive, after the clamp, N·m.
    #[serde(deserialize_with = "null_is_nan")]
    pub torque_out_nm: f64,
    /// Whether the torque command was clamped.
    pub saturated: bool,
    /// The observer's friction estimate r, N·m.
    #[serde(deserialize_with = "null_is_nan")]
    pub friction_est_nm: f64,
    /// The friction compensation added to the command, N·m.
    #[serde(deserialize_with = "null_is_nan")]
    pub friction_comp_nm: f64,
    /// The Coulomb + viscous model's friction at the measured velocity (when a model is
    /// configured): the baseline estimator, scored on the same motion as the observer, N·m.
    #[schemars(with = "Option<f64>")]
    #[serde(deserialize_with = "null_is_nan")]
    pub friction_model_nm: f64,
    /// The plant's true total friction (embedded sim only), N·m.
    #[schemars(with = "Option<f64>")]
    #[serde(deserialize_with = "null_is_nan")]
    pub friction_true_nm: f64,
    /// The plant's true velocity (embedded sim only), rad/s.
    #[schemars(with = "Option<f64>")]
    #[serde(deserialize_with = "null_is_nan")]
    pub qd_true_rad_s: f64,
    /// The external torque on the link, a push (embedded sim only), N·m. Absent in records
    /// from before this column: NaN.
    #[schemars(with = "Option<f64>")]
    #[serde(deserialize_with = "null_is_nan", default = "nan")]
    pub tau_ext_true_nm: f64,
    /// The external torque estimate (the observer's estimate less the friction model), N·m,
    /// where a friction model is configured. Absent in records from before this column: NaN.
    #[schemars(with = "Option<f64>")]
    #[serde(deserialize_with = "null_is_nan", default = "nan")]
    pub tau_ext_est_nm: f64,
    /// `|tau_ext_est_nm|` beyond what the models allow for, N·m, where the sample is watched:
    /// the joint tracks a motion, past the grace after a jump of its reference (a collision:
    /// beyond `[collision] threshold_nm` for `min_duration_s`). Absent in records from before
    /// this column: NaN.
    #[schemars(with = "Option<f64>")]
    #[serde(deserialize_with = "null_is_nan", default = "nan")]
    pub collision_excess_nm: f64,
    /// Whether the detector raised a collision at this sample. Absent in older records: false.
    #[serde(default)]
    pub collision: bool,
}

impl CycleRow {
    /// The row of one joint's state in a cycle: times and positions relative to the start of
    /// its motion; NaN where the state has no value.
    pub fn from_state(j: &JointState) -> Self {
        let origin = j.motion.origin_rad;
        let (q_ref_rad, qd_ref_rad_s) = j
            .reference
            .map_or((f64::NAN, f64::NAN), |r| (r.q_rad - origin, r.qd_rad_s));
        CycleRow {
            node: j.node,
            t_s: j.motion.elapsed_s,
            q_ref_rad,
            qd_ref_rad_s,
            q_rad: j.q_rad - origin,
            qd_rad_s: j.qd_rad_s,
            iq_measured_a: j.iq_measured_a.unwrap_or(f64::NAN),
            tau_m_nm: j.tau_m_nm,
            tau_cmd_nm: j.tau_cmd_nm,
            torque_out_nm: j.torque_out_nm,
            saturated: j.saturated,
            friction_est_nm: j.friction_est_nm,
            friction_comp_nm: j.friction_comp_nm,
            friction_model_nm: j.friction_model_nm.unwrap_or(f64::NAN),
            friction_true_nm: j.probe.friction_nm.unwrap_or(f64::NAN),
            qd_true_rad_s: j.probe.vel_rad_s.unwrap_or(f64::NAN),
            tau_ext_true_nm: j.probe.external_torque_nm.unwrap_or(f64::NAN),
            tau_ext_est_nm: j.external_torque_nm.unwrap_or(f64::NAN),
            collision_excess_nm: j.collision_excess_nm.unwrap_or(f64::NAN),
            collision: j.collision_raised(),
        }
    }
}

fn nan() -> f64 {
    f64::NAN
}

/// A number that JSON may carry as `null` (NaN when it was written).
fn null_is_nan<'de, D: Deserializer<'de>>(deserializer: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(deserializer)?.unwrap_or(f64::NAN))
}

/// How one control cycle of a run went, at the time of its rows.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, JsonSchema)]
pub struct TimingRow {
    /// Time since the trajectory started, s (the cycle's rows' `t_s`).
    pub t_s: f64,
    /// The cycle's timing.
    #[serde(flatten)]
    pub timing: CycleTiming,
}
