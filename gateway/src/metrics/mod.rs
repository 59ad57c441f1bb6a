//! The one place experiment metrics are defined: step-response times and
//! overshoot, RMS tracking errors, improvement %, and the friction-estimate score.
//!
//! Conventions: times are measured from the first sample of the series given and interpolated
//! linearly between samples; series of unequal length are read to the shorter one; a metric
//! that is undefined for its input (empty series, zero target) is `NaN` or `None`, which
//! serialise as JSON `null`.
//!
//! - [`step`]: rise time, `t90`, settling time, overshoot; [`StepMetrics`].
//! - [`tracking`]: recorded series and [`TrackingMetrics`].
//! - [`friction`]: velocity reversals and [`FrictionScore`].
//! - [`impedance`]: apparent stiffness, damping and friction under impedance control, the felt
//!   breakaway torque; [`ImpedanceMetrics`].

pub mod friction;
pub mod impedance;
pub mod step;
pub mod tracking;

pub use friction::{
    FrictionScore, REVERSAL_HALF_WINDOW_S, friction_score, near_reversal_mask, reversal_times_s,
};
pub use impedance::{ImpedanceMetrics, ImpedanceMetricsError, ImpedanceSeries, impedance_metrics};
pub use step::{
    SETTLING_BAND_FRAC, StepMetrics, overshoot_frac, rise_time_10_90_s, settling_time_s,
    time_to_fraction_s,
};
pub use tracking::{MetricsError, TrackingMetrics, TrackingSeries};

/// Root mean square of `x`; `NaN` for an empty slice.
pub fn rms(x: &[f64]) -> f64 {
    (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
}

/// RMS of `a − b` over the common length; `NaN` if either is empty.
pub fn rms_error(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let sum: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
    (sum / n as f64).sqrt()
}

/// Improvement of the compensated run over the uncompensated one in %:
/// `100·(rms_none − rms_comp)/rms_none` (positive = better, negative = worse).
pub fn improvement_pct(rms_none: f64, rms_comp: f64) -> f64 {
    100.0 * (rms_none - rms_comp) / rms_none
}
