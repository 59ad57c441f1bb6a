//! `tune`: the paper's K_μ rule. Run the same velocity step with observer compensation for a
//! ladder of K_μ; the rise time improves with K_μ until it saturates, while the estimate gets
//! noisier. Admissible rungs keep K_μ·T ≤ 0.3 and the estimate's noise at constant velocity
//! below 5 % of the friction level; the choice is the first admissible rung after which the
//! rise time improves by less than 1 ms (or the last admissible rung).

use serde::Serialize;

use crate::controller::Compensation;
use crate::trajectory::Trajectory;

use super::evaluate::step_metrics;
use super::run::{LoopOwner, RunSpec};
use crate::rig::{Bench, RigError};

/// The default ladder of K_μ, 1/s.
pub const DEFAULT_LADDER_PER_S: [f64; 7] = [10.0, 20.0, 50.0, 100.0, 150.0, 200.0, 300.0];
/// Largest admissible K_μ·T.
pub const MAX_K_MU_T: f64 = 0.3;
/// Largest admissible estimate noise, as a fraction of the friction level.
pub const MAX_NOISE_FRACTION: f64 = 0.05;
/// Rise-time improvement below which the ladder counts as saturated, s.
pub const SATURATION_S: f64 = 1e-3;

/// One rung of the ladder.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TuneRung {
    /// K_μ, 1/s.
    pub k_mu_per_s: f64,
    /// K_μ·T.
    pub k_mu_t: f64,
    /// 10–90 % rise time of the velocity step, s.
    pub rise_time_s: Option<f64>,
    /// Standard deviation of r over the constant-velocity tail, N·m.
    pub estimate_noise_nm: f64,
    /// Mean of r over the tail (the friction level), N·m.
    pub friction_level_nm: f64,
    /// Whether the rung meets the K_μ·T and noise bounds.
    pub admissible: bool,
}

/// The ladder and the choice.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TuneReport {
    /// Velocity of the test step, rad/s.
    pub step_velocity_rad_s: f64,
    /// Every rung.
    pub ladder: Vec<TuneRung>,
    /// The chosen K_μ, 1/s.
    pub chosen_k_mu_per_s: f64,
    /// Why.
    pub reason: String,
}

/// Run the ladder on fresh servers and choose; `on_run` hears each run's number, the total and
/// its label before it starts.
pub fn tune(
    bench: &Bench,
    ladder_per_s: &[f64],
    step_velocity_rad_s: f64,
    duration_s: f64,
    on_run: &mut dyn FnMut(usize, usize, &str),
) -> Result<TuneReport, RigError> {
    let period_s = 1.0 / bench.config.control.rate_hz;
    let mut rungs = Vec::with_capacity(ladder_per_s.len());
    for (i, &k_mu_per_s) in ladder_per_s.iter().enumerate() {
        let spec = RunSpec {
            label: format!("tune-k{k_mu_per_s}"),
            owner: LoopOwner::Gateway(Compensation::Observer),
            k_mu_per_s,
            reversal_k_mu_per_s: None,
            payload_kg: None,
            trajectory: Trajectory::VelocityStep {
                vel_rad_s: step_velocity_rad_s,
                ramp_s: 0.0,
                start_s: 0.0,
            },
            duration_s,
            per_joint: Vec::new(),
            impedance: None,
        };
        on_run(i + 1, ladder_per_s.len(), &spec.label);
        let result = bench.run(&spec, None, &mut |_| {})?;
        if let Some(fault) = result.fault {
            return Err(RigError::Stopped {
                run: spec.label,
                fault,
            });
        }
        let rise_time_s = step_metrics(&result.rows, step_velocity_rad_s, k_mu_per_s)
            .and_then(|m| m.motion.rise_time_s);
        let tail: Vec<f64> = result
            .rows
            .iter()
            .filter(|r| r.t_s >= 0.5 * duration_s)
            .map(|r| r.friction_est_nm)
            .collect();
        let n = tail.len().max(1) as f64;
        let mean = tail.iter().sum::<f64>() / n;
        let noise = (tail.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
        let k_mu_t = k_mu_per_s * period_s;
        rungs.push(TuneRung {
            k_mu_per_s,
            k_mu_t,
            rise_time_s,
            estimate_noise_nm: noise,
            friction_level_nm: mean,
            admissible: k_mu_t <= MAX_K_MU_T && noise <= MAX_NOISE_FRACTION * mean.abs(),
        });
    }
    let (chosen_k_mu_per_s, reason) = choose(&rungs);
    Ok(TuneReport {
        step_velocity_rad_s,
        ladder: rungs,
        chosen_k_mu_per_s,
        reason,
    })
}

/// The rule itself, on measured rungs (ascending K_μ).
pub fn choose(rungs: &[TuneRung]) -> (f64, String) {
    let admissible: Vec<&TuneRung> = rungs.iter().filter(|r| r.admissible).collect();
    let Some(last) = admissible.last() else {
        let first = rungs.first().map_or(f64::NAN, |r| r.k_mu_per_s);
        return (
            first,
            format!(
                "no rung met K_μ·T ≤ {MAX_K_MU_T} and noise ≤ {:.0} % of the friction level; kept the smallest K_μ",
                MAX_NOISE_FRACTION * 100.0
            ),
        );
    };
    for pair in admissible.windows(2) {
        if let (Some(a), Some(b)) = (pair[0].rise_time_s, pair[1].rise_time_s) {
            if a - b < SATURATION_S {
                return (
                    pair[0].k_mu_per_s,
                    format!(
                        "rise time stops improving after K_μ = {}: {:.1} ms → {:.1} ms at K_μ = {} (< {:.0} ms better), with noise {:.3} N·m",
                        pair[0].k_mu_per_s,
                        a * 1e3,
                        b * 1e3,
                        pair[1].k_mu_per_s,
                        SATURATION_S * 1e3,
                        pair[0].estimate_noise_nm
                    ),
                );
            }
        }
    }
    (
        last.k_mu_per_s,
        format!(
            "rise time still improving at the largest admissible K_μ = {} (K_μ·T = {:.2}, noise {:.3} N·m)",
            last.k_mu_per_s, last.k_mu_t, last.estimate_noise_nm
        ),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rung(k: f64, rise_ms: f64, noise: f64) -> TuneRung {
        TuneRung {
            k_mu_per_s: k,
            k_mu_t: k * 1e-3,
            rise_time_s: Some(rise_ms * 1e-3),
            estimate_noise_nm: noise,
            friction_level_nm: 2.5,
            admissible: k * 1e-3 <= MAX_K_MU_T && noise <= MAX_NOISE_FRACTION * 2.5,
        }
    }

    #[test]
    fn picks_the_knee_of_the_rise_time_curve() {
        let rungs = [
            rung(10.0, 60.0, 0.01),
            rung(50.0, 30.0, 0.02),
            rung(100.0, 25.0, 0.03),
            rung(200.0, 24.5, 0.05),
        ];
        assert_eq!(choose(&rungs).0, 100.0);
    }

    #[test]
    fn noise_bound_excludes_rungs() {
        let rungs = [
            rung(10.0, 60.0, 0.01),
            rung(50.0, 30.0, 0.02),
            rung(100.0, 20.0, 0.5),
        ];
        let (k, reason) = choose(&rungs);
        assert_eq!(k, 50.0);
        assert!(reason.contains("largest admissible"), "{reason}");
    }
}
