//! A run's external-torque estimate read back from its records: the noise `identify` saves
//! beside its model, and what `compare` reports of each run (see [`crate::collision`]).

use serde::Serialize;

use crate::collision::{CollisionConfig, ExternalTorque, ExternalTorqueNoise, lasted};
use crate::friction_model::CoulombViscous;
use crate::record::CycleRow;

/// The noise of the external-torque estimate over a run without compensation (the observer's
/// estimate is then the total friction), with the friction `model` fitted to it: the estimate
/// replayed from the rows as the server computes it, with the observer gain `k_mu_per_s`, the
/// allowances of `collision` for a joint of `inertia_kg_m2`, over the rows from
/// `watched_from_s` on (past the grace after the run's start).
pub fn identification_noise(
    rows: &[CycleRow],
    model: CoulombViscous,
    k_mu_per_s: f64,
    collision: &CollisionConfig,
    inertia_kg_m2: f64,
    watched_from_s: f64,
) -> ExternalTorqueNoise {
    let mut estimator = ExternalTorque::new(
        model,
        collision.inertia_margin * inertia_kg_m2,
        collision.stiction_velocity_rad_s,
    );
    let (mut sum_sq, mut count, mut peak_nm) = (0.0, 0usize, 0.0_f64);
    let mut prev_t_s = None;
    for row in rows {
        let dt_s = prev_t_s.map_or(0.0, |t| row.t_s - t);
        prev_t_s = Some(row.t_s);
        let e = estimator.step(dt_s, k_mu_per_s, row.qd_rad_s, row.friction_est_nm, 0.0);
        if row.t_s >= watched_from_s {
            sum_sq += e.torque_nm * e.torque_nm;
            count += 1;
            peak_nm = peak_nm.max(e.excess_nm());
        }
    }
    ExternalTorqueNoise {
        rms_nm: (sum_sq / count.max(1) as f64).sqrt(),
        peak_nm,
    }
}

/// What a run's records say of its external torque.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ExternalTorqueSummary {
    /// The largest `|τ̂_ext|` where the detector watched, N·m.
    pub peak_nm: Option<f64>,
    /// The smallest `[collision] threshold_nm` with which the run raises no collision at the
    /// minimum duration: the largest excess held that long, N·m.
    pub quiet_threshold_nm: Option<f64>,
    /// The collisions the detector raised.
    pub collisions: usize,
}

impl ExternalTorqueSummary {
    /// The summary of `rows` (one joint's), for a detector with `min_duration_s`.
    pub fn of(rows: &[CycleRow], min_duration_s: f64) -> Self {
        let watched = |r: &CycleRow| r.collision_excess_nm.is_finite();
        let peak_nm = rows
            .iter()
            .filter(|r| watched(r))
            .map(|r| r.tau_ext_est_nm.abs())
            .reduce(f64::max);
        // As the detector: every sample of a window of the minimum duration beyond it.
        let mut quiet_threshold_nm: Option<f64> = None;
        for (i, start) in rows.iter().enumerate() {
            let mut least_nm = f64::INFINITY;
            for row in rows[i..].iter().take_while(|r| watched(r)) {
                least_nm = least_nm.min(row.collision_excess_nm);
                if lasted(start.t_s, row.t_s, min_duration_s) {
                    quiet_threshold_nm =
                        Some(quiet_threshold_nm.map_or(least_nm, |q| q.max(least_nm)));
                    break;
                }
            }
        }
        ExternalTorqueSummary {
            peak_nm,
            quiet_threshold_nm,
            collisions: rows.iter().filter(|r| r.collision).count(),
        }
    }
}
