//! Scoring a run's records with the metrics of [`crate::metrics`] (defined there, once).
//!
//! The velocity a metric is about is the plant's true velocity on the embedded sim and the
//! drive's estimate elsewhere, so a simulated result is not flattered or hurt by the drive's
//! velocity filter; the friction score needs the sim's ground truth.

use serde::Serialize;

use crate::metrics::{FrictionScore, StepMetrics, TrackingMetrics, TrackingSeries, friction_score};

use crate::record::CycleRow;

/// The start of a sinusoid's run that its tracking metrics skip, s (the paper's sinusoid
/// experiments): `gateway sine` and the Python binding's `sine` score the same cycles.
pub const SINE_SKIP_S: f64 = 1.0;

/// A run's metrics: the motion's and, on the sim, the friction estimate's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RunMetrics<M> {
    /// Step or tracking metrics.
    #[serde(flatten)]
    pub motion: M,
    /// The observer's estimate r against the true total friction.
    pub observer_friction: Option<FrictionScore>,
    /// The applied compensation (model or observer) against the true total friction.
    pub compensation_friction: Option<FrictionScore>,
    /// The Coulomb + viscous model at the measured velocity, on the same motion (when a model
    /// is configured): the baseline estimator the observer is compared with.
    pub model_friction: Option<FrictionScore>,
}

struct Columns {
    t_s: Vec<f64>,
    q_rad: Vec<f64>,
    q_ref_rad: Vec<f64>,
    qd_rad_s: Vec<f64>,
    qd_ref_rad_s: Vec<f64>,
    truth: Option<[Vec<f64>; 4]>,
}

impl Columns {
    fn new(rows: &[CycleRow]) -> Self {
        let col = |f: fn(&CycleRow) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
        let has_truth = !rows.is_empty() && rows.iter().all(|r| r.friction_true_nm.is_finite());
        Columns {
            t_s: col(|r| r.t_s),
            q_rad: col(|r| r.q_rad),
            q_ref_rad: col(|r| r.q_ref_rad),
            qd_rad_s: if has_truth {
                col(|r| r.qd_true_rad_s)
            } else {
                col(|r| r.qd_rad_s)
            },
            qd_ref_rad_s: col(|r| r.qd_ref_rad_s),
            truth: has_truth.then(|| {
                [
                    col(|r| r.friction_true_nm),
                    col(|r| r.friction_est_nm),
                    col(|r| r.friction_comp_nm),
                    col(|r| r.friction_model_nm),
                ]
            }),
        }
    }

    fn series(&self) -> Option<TrackingSeries<'_>> {
        TrackingSeries::new(
            &self.t_s,
            &self.q_rad,
            &self.q_ref_rad,
            &self.qd_rad_s,
            &self.qd_ref_rad_s,
        )
        .ok()
    }

    /// Scores of the observer, the applied compensation and the model estimate (none for a
    /// record too short to score).
    fn friction(&self, skip_s: f64) -> [Option<FrictionScore>; 3] {
        let Some([truth, est, comp, model]) = &self.truth else {
            return [None; 3];
        };
        let score = |x: &[f64]| {
            Some(friction_score(&self.t_s, x, truth, &self.qd_rad_s, skip_s))
                .filter(|s| s.samples > 0)
        };
        let has_model = model.iter().all(|v| v.is_finite());
        [
            score(est),
            score(comp),
            has_model.then(|| score(model)).flatten(),
        ]
    }
}

/// Score a velocity step to `target_rad_s`; the friction score skips the first `5/K_μ` s.
/// `None` for an empty record.
pub fn step_metrics(
    rows: &[CycleRow],
    target_rad_s: f64,
    k_mu_per_s: f64,
) -> Option<RunMetrics<StepMetrics>> {
    let c = Columns::new(rows);
    let motion = StepMetrics::compute(&c.series()?, 0.0, target_rad_s);
    let [observer_friction, compensation_friction, model_friction] = c.friction(5.0 / k_mu_per_s);
    Some(RunMetrics {
        motion,
        observer_friction,
        compensation_friction,
        model_friction,
    })
}

/// Score a tracking run after its first `skip_s` seconds (and at least `5/K_μ` for the
/// friction score). `None` for an empty record.
pub fn tracking_metrics(
    rows: &[CycleRow],
    skip_s: f64,
    k_mu_per_s: f64,
) -> Option<RunMetrics<TrackingMetrics>> {
    let c = Columns::new(rows);
    let motion = TrackingMetrics::compute(&c.series()?, skip_s);
    let [observer_friction, compensation_friction, model_friction] =
        c.friction(skip_s.max(5.0 / k_mu_per_s));
    Some(RunMetrics {
        motion,
        observer_friction,
        compensation_friction,
        model_friction,
    })
}
