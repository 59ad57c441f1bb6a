//! Step-response metrics of a response `y(t)` to a step from 0 to `target` applied at the
//! first sample (subtract the initial value first if the step does not start from 0).

use serde::Serialize;

use super::rms_error;
use super::tracking::TrackingSeries;

/// The settling band: within ±2 % of the target.
pub const SETTLING_BAND_FRAC: f64 = 0.02;

/// Time from the first sample until `y` first reaches `frac·target` (for a negative target:
/// falls to it); `None` if it never does or `target` is 0.
pub fn time_to_fraction_s(t_s: &[f64], y: &[f64], target: f64, frac: f64) -> Option<f64> {
    if target == 0.0 || t_s.is_empty() || y.is_empty() {
        return None;
    }
    let level = frac * target.abs();
    let norm = |v: f64| v * target.signum();
    let hit = t_s.iter().zip(y).position(|(_, v)| norm(*v) >= level)?;
    if hit == 0 {
        return Some(0.0);
    }
    let (y0, y1) = (norm(y[hit - 1]), norm(y[hit]));
    let crossing_s = t_s[hit - 1] + (level - y0) / (y1 - y0) * (t_s[hit] - t_s[hit - 1]);
    Some(crossing_s - t_s[0])
}

/// 10–90 % rise time in s: from first reaching 10 % of `target` to first reaching 90 %.
pub fn rise_time_10_90_s(t_s: &[f64], y: &[f64], target: f64) -> Option<f64> {
    Some(time_to_fraction_s(t_s, y, target, 0.9)? - time_to_fraction_s(t_s, y, target, 0.1)?)
}

/// Settling time in s: from the first sample until `y` stays within `band_frac·|target|` of
/// `target` ([`SETTLING_BAND_FRAC`] is the usual 2 %); `None` if the last sample is still
/// outside or `target` is 0.
pub fn settling_time_s(t_s: &[f64], y: &[f64], target: f64, band_frac: f64) -> Option<f64> {
    let n = t_s.len().min(y.len());
    if target == 0.0 || n == 0 {
        return None;
    }
    let band = band_frac * target.abs();
    let dev = |i: usize| (y[i] - target).abs();
    match (0..n).rev().find(|&i| dev(i) > band) {
        None => Some(0.0),
        Some(last_out) if last_out + 1 == n => None,
        Some(i) => {
            let (d0, d1) = (dev(i), dev(i + 1));
            let crossing_s = t_s[i] + (d0 - band) / (d0 - d1) * (t_s[i + 1] - t_s[i]);
            Some(crossing_s - t_s[0])
        }
    }
}

/// Overshoot as a fraction of `target`: `max(0, peak/target − 1)`; `NaN` if `target` is 0 or
/// `y` is empty.
pub fn overshoot_frac(y: &[f64], target: f64) -> f64 {
    if target == 0.0 || y.is_empty() {
        return f64::NAN;
    }
    let peak = y
        .iter()
        .map(|v| v * target.signum())
        .fold(f64::NEG_INFINITY, f64::max);
    (peak / target.abs() - 1.0).max(0.0)
}

/// Metrics of a velocity-step experiment, computed on the samples from the step on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepMetrics {
    /// The commanded velocity in rad/s.
    pub target_vel_rad_s: f64,
    /// 10–90 % rise time of the velocity in s.
    pub rise_time_s: Option<f64>,
    /// Time from the step to 90 % of the target velocity in s.
    pub t90_s: Option<f64>,
    /// 2 % settling time of the velocity from the step in s.
    pub settling_time_s: Option<f64>,
    /// Velocity overshoot in % of the target.
    pub overshoot_pct: f64,
    /// RMS velocity tracking error after the step in rad/s.
    pub rms_vel_error_rad_s: f64,
    /// RMS position tracking error after the step in rad.
    pub rms_pos_error_rad: f64,
    /// RMS velocity error over the last 20 % of the time after the step (steady state) in
    /// rad/s.
    pub steady_rms_vel_error_rad_s: f64,
}

impl StepMetrics {
    /// Metrics of the velocity `series.qd_rad_s` for a step to `target_vel_rad_s` at
    /// `step_start_s` (times are from the step, not from the first sample after it).
    pub fn compute(series: &TrackingSeries<'_>, step_start_s: f64, target_vel_rad_s: f64) -> Self {
        let after = series.from_time(step_start_s);
        let (t, vel) = (after.t_s(), after.qd_rad_s());
        let offset_s = t.first().map_or(0.0, |t0| t0 - step_start_s);
        let from_step = |x: Option<f64>| x.map(|x| x + offset_s);
        let steady = after.skip(0.8 * (t.last().unwrap_or(&0.0) - t.first().unwrap_or(&0.0)));
        StepMetrics {
            target_vel_rad_s,
            rise_time_s: rise_time_10_90_s(t, vel, target_vel_rad_s),
            t90_s: from_step(time_to_fraction_s(t, vel, target_vel_rad_s, 0.9)),
            settling_time_s: from_step(settling_time_s(
                t,
                vel,
                target_vel_rad_s,
                SETTLING_BAND_FRAC,
            )),
            overshoot_pct: 100.0 * overshoot_frac(vel, target_vel_rad_s),
            rms_vel_error_rad_s: rms_error(vel, after.qd_ref_rad_s()),
            rms_pos_error_rad: rms_error(after.q_rad(), after.q_ref_rad()),
            steady_rms_vel_error_rad_s: rms_error(steady.qd_rad_s(), steady.qd_ref_rad_s()),
        }
    }
}
