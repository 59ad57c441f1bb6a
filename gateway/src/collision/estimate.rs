//! The external torque on one joint from its observer's estimate and a friction model, and
//! the allowance for what the models cannot know. Sans-IO: stepped with each sample's
//! measured time step and the observer's gain in use.

use crate::friction_model::CoulombViscous;

/// One sample's external torque estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// `τ̂_ext`, N·m, positive along `q`.
    pub torque_nm: f64,
    /// What the models cannot know at this sample (missing inertia, stiction), N·m ≥ 0.
    pub allowance_nm: f64,
}

impl Estimate {
    /// `|τ̂_ext|` beyond the allowance, N·m (negative within it): what the detector compares
    /// with its threshold.
    pub fn excess_nm(&self) -> f64 {
        self.torque_nm.abs() - self.allowance_nm
    }
}

/// The model's friction and the joint's motion, each through the observer's lag.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Lagged {
    /// The part of the model's friction the observer was not told, lagged, N·m.
    untold_nm: f64,
    /// The measured acceleration, lagged, rad/s².
    accel_rad_s2: f64,
    /// The share of the lag's memory spent below the stiction velocity.
    slow_share: f64,
}

/// The previous sample's inputs (forgotten at a gap in the samples).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Previous {
    untold_nm: f64,
    qd_rad_s: f64,
}

/// The external-torque estimator of one joint (see [the module](super)).
#[derive(Debug, Clone, PartialEq)]
pub struct ExternalTorque {
    model: CoulombViscous,
    inertia_margin_kg_m2: f64,
    stiction_velocity_rad_s: f64,
    lagged: Option<Lagged>,
    prev: Option<Previous>,
}

impl ExternalTorque {
    /// An estimator with the friction `model`, allowing for `inertia_margin_kg_m2` of inertia
    /// the rigid-body model lacks and static friction below `stiction_velocity_rad_s`.
    pub fn new(
        model: CoulombViscous,
        inertia_margin_kg_m2: f64,
        stiction_velocity_rad_s: f64,
    ) -> Self {
        ExternalTorque {
            model,
            inertia_margin_kg_m2,
            stiction_velocity_rad_s,
            lagged: None,
            prev: None,
        }
    }

    /// One sample `dt_s` after the previous one, with the observer's gain `k_mu_per_s` over
    /// it, the measured `qd_rad_s`, the observer's new `estimate_nm` and the friction it was
    /// told beforehand, `told_nm` (the law's total friction minus the estimate: `f̂(q̇)` in
    /// `model+observer`, zero otherwise). The first sample after [`new`](Self::new) or
    /// [`restart`](Self::restart) only starts the lags, as the observer's first update does.
    pub fn step(
        &mut self,
        dt_s: f64,
        k_mu_per_s: f64,
        qd_rad_s: f64,
        estimate_nm: f64,
        told_nm: f64,
    ) -> Estimate {
        let untold_nm = self.model.torque_nm(qd_rad_s) - told_nm;
        let slow = if qd_rad_s.abs() < self.stiction_velocity_rad_s {
            1.0
        } else {
            0.0
        };
        let lagged = match (self.lagged, self.prev) {
            (Some(lagged), Some(prev)) if dt_s.is_finite() && dt_s > 0.0 => {
                // The observer's own discrete lag over the measured step.
                let g = (-k_mu_per_s * dt_s).exp();
                let follow = |old: f64, new: f64| g * old + (1.0 - g) * new;
                Lagged {
                    untold_nm: follow(lagged.untold_nm, 0.5 * (untold_nm + prev.untold_nm)),
                    accel_rad_s2: follow(lagged.accel_rad_s2, (qd_rad_s - prev.qd_rad_s) / dt_s),
                    slow_share: follow(lagged.slow_share, slow),
                }
            }
            (Some(lagged), _) => lagged,
            (None, _) => Lagged {
                untold_nm,
                accel_rad_s2: 0.0,
                slow_share: slow,
            },
        };
        self.lagged = Some(lagged);
        self.prev = Some(Previous {
            untold_nm,
            qd_rad_s,
        });
        Estimate {
            torque_nm: lagged.untold_nm - estimate_nm,
            allowance_nm: self.inertia_margin_kg_m2 * lagged.accel_rad_s2.abs()
                + 2.0 * self.model.coulomb_nm * lagged.slow_share,
        }
    }

    /// A gap in the samples: the lags hold, and the next sample only starts the differences
    /// again (the observer forgets its momentum the same way).
    pub fn restart(&mut self) {
        self.prev = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT_S: f64 = 1e-3;
    const K_MU_PER_S: f64 = 100.0;

    /// The observer's estimate of a constant-speed joint's friction `r_nm`, through its lag
    /// from `r0_nm`, `k` samples on.
    fn lag(r0_nm: f64, r_nm: f64, k: u32) -> f64 {
        r_nm + (r0_nm - r_nm) * (-K_MU_PER_S * DT_S * f64::from(k)).exp()
    }

    #[test]
    fn friction_the_model_explains_is_no_external_torque_in_either_mode() {
        let model = CoulombViscous::new(2.5, 1.0);
        let mut observer_mode = ExternalTorque::new(model, 0.0, 0.1);
        let mut residual_mode = ExternalTorque::new(model, 0.0, 0.1);
        let v = 0.7;
        for _ in 0..50 {
            // `observer`: r is the friction; `model+observer`: r is what the model misses (0).
            let a = observer_mode.step(DT_S, K_MU_PER_S, v, model.torque_nm(v), 0.0);
            let b = residual_mode.step(DT_S, K_MU_PER_S, v, 0.0, model.torque_nm(v));
            assert!(a.torque_nm.abs() < 1e-12 && b.torque_nm.abs() < 1e-12);
            assert_eq!((a.allowance_nm, b.allowance_nm), (0.0, 0.0));
        }
    }

    #[test]
    fn a_coulomb_reversal_the_observer_lags_is_no_push() {
        // The joint reverses from +0.5 to −0.5 rad/s between two samples: f̂ jumps by 2·F_c at
        // once, the observer's estimate follows through its lag; the lagged model with it.
        let model = CoulombViscous::new(2.5, 0.0);
        let mut e = ExternalTorque::new(model, 0.0, 0.0);
        e.step(DT_S, K_MU_PER_S, 0.5, 2.5, 0.0);
        let mut worst: f64 = 0.0;
        for k in 1..60 {
            // The observer's update over an interval with the friction at its mean.
            let r = lag(2.5, -2.5, k);
            let out = e.step(DT_S, K_MU_PER_S, -0.5, r, 0.0);
            worst = worst.max(out.torque_nm.abs());
        }
        // Unlagged, the model would read 5 N·m of push at the reversal.
        assert!(worst < 0.15 * 5.0, "{worst} N·m");
    }

    #[test]
    fn a_push_reads_with_its_sign_through_the_lag() {
        let model = CoulombViscous::new(2.5, 1.0);
        let mut e = ExternalTorque::new(model, 0.0, 0.1);
        let v = 0.5;
        e.step(DT_S, K_MU_PER_S, v, model.torque_nm(v), 0.0);
        let mut last = None;
        for k in 1..=100 {
            // A −2 N·m push (against the motion): the observer sees the friction grow by 2.
            let r = model.torque_nm(v) + lag(0.0, 2.0, k);
            last = Some(e.step(DT_S, K_MU_PER_S, v, r, 0.0));
        }
        let last = last.unwrap();
        assert!((last.torque_nm + 2.0).abs() < 1e-3, "{last:?}");
    }

    #[test]
    fn missing_inertia_and_stiction_are_allowed_for() {
        let model = CoulombViscous::new(2.5, 1.0);
        let mut e = ExternalTorque::new(model, 0.2, 0.1);
        // Accelerating at 10 rad/s² from 0.5 rad/s for 100 ms: allowance → 0.2·10 N·m.
        let mut out = e.step(DT_S, K_MU_PER_S, 0.5, 0.0, 0.0);
        for k in 1..=100 {
            out = e.step(DT_S, K_MU_PER_S, 0.5 + 10.0 * DT_S * f64::from(k), 0.0, 0.0);
        }
        assert!((out.allowance_nm - 2.0).abs() < 1e-3, "{out:?}");
        // At rest the Coulomb model cannot tell which way the static friction acts.
        let mut still = ExternalTorque::new(model, 0.2, 0.1);
        for _ in 0..100 {
            out = still.step(DT_S, K_MU_PER_S, 0.0, 1.0, 0.0);
        }
        assert!((out.allowance_nm - 5.0).abs() < 1e-9, "{out:?}");
        assert!(out.excess_nm() < 0.0);
    }

    #[test]
    fn a_gap_holds_the_lags_and_starts_the_differences_again() {
        let model = CoulombViscous::new(2.5, 1.0);
        let mut e = ExternalTorque::new(model, 1.0, 0.1);
        e.step(DT_S, K_MU_PER_S, 0.5, model.torque_nm(0.5), 0.0);
        e.step(DT_S, K_MU_PER_S, 0.5, model.torque_nm(0.5), 0.0);
        e.restart();
        // 0.5 rad/s later, after the gap: no acceleration is read into it.
        let out = e.step(DT_S, K_MU_PER_S, 1.0, model.torque_nm(0.5), 0.0);
        assert_eq!(out.allowance_nm, 0.0);
        assert!(out.torque_nm.abs() < 1e-12);
    }
}
