//! The virtual friction sensor: a total-momentum observer for `N` joints (design.md §3).
//!
//! Summing the link and motor equations cancels the unmeasured joint torque, so the total
//! momentum `p = M(q)·q̇ + B·θ̇` obeys
//!
//! ```text
//! ṗ = τ_m + C(q,q̇)ᵀ·q̇ − g(q) − τ_f          (τ_f: total friction, motor + link side)
//! ```
//!
//! and the residual `ṙ = K_μ·(τ_f − r)` is a first-order low-pass of each joint's friction with
//! cut-off `K_μ/2π`. It needs no acceleration, no inverse inertia and no torque sensor; anything
//! the model leaves out (payload error, `K_t` error, external torque) also lands in `r`.
//!
//! # Discrete form
//!
//! Per joint, with `γ = e^{−K_μ·T}` and `u = τ_m + w`, `w = Cᵀq̇ − g`:
//!
//! ```text
//! r_k = γ·r_{k−1} + (1 − γ)·(ū_k − (p_k − p_{k−1}) / T),   ū_k = τ_m,k + (w_k + w_{k−1}) / 2
//! ```
//!
//! This is the exact solution of `ṙ = K_μ(τ_f − r)` over one period when the friction seen in
//! that period, `u − ṗ`, is taken as its period mean `ū_k − Δp/T`. The drive holds its current
//! over the period, so the torque measured at `k` already is the period mean of `τ_m`; the
//! model terms `w` vary continuously and are averaged by the trapezoid rule, which removes the
//! `≈ T/2·ẇ` error of using `w_k` alone (tens of mN·m on a fast-swinging arm in gravity).
//!
//! Why this form: it is stable for every `K_μ·T > 0` (`0 < γ < 1`, each estimate is a convex
//! combination of the last one and the new sample), and — unlike backward Euler, whose pole
//! `1/(1+K_μT)` stretches the time constant to `T/ln(1+K_μT)` (14 % slower at `K_μT = 0.3`) —
//! its step response has exactly the time constant `1/K_μ` at the sample instants, so the
//! `tune` ladder compares true bandwidths. For `K_μT ≫ 1` it tends to the raw inverse-dynamics
//! friction `ū_k − Δp/T`.
//!
//! Take `q`, `q̇` and `i_q` of the same cycle: a skew `d` between them adds about `d·τ̇_m` of
//! error.

use nalgebra::SVector;

use crate::dynamics::RigidBodyModel;

/// Invalid observer configuration; the message names the parameter.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ObserverError {
    /// An observer gain is not a finite number > 0.
    #[error("observer: k_mu_per_s[{joint}] must be a finite number > 0, got {value}")]
    KMuNotPositive {
        /// Joint index.
        joint: usize,
        /// The offending gain in 1/s.
        value: f64,
    },
    /// The sample period is not a finite number > 0.
    #[error("observer: period_s must be a finite number > 0, got {value}")]
    PeriodNotPositive {
        /// The offending period in s.
        value: f64,
    },
}

/// One cycle's measurements, all link side and taken in the same cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObserverInput<const N: usize> {
    /// Link angle `q` in rad.
    pub q_rad: SVector<f64, N>,
    /// Link velocity `q̇` in rad/s.
    pub qd_rad_s: SVector<f64, N>,
    /// Motor velocity reflected to the link, `θ̇ = θ̇_motor / N`, from a second (motor-side)
    /// encoder. With it the momentum is `p = M(q)·q̇ + B·θ̇`; without it the joint is taken as
    /// rigid, `p = (M(q) + B)·q̇`.
    pub theta_dot_rad_s: Option<SVector<f64, N>>,
    /// Link-side motor torque `τ_m = η·N·K_t·i_q` in N·m (from the measured current).
    pub tau_m_nm: SVector<f64, N>,
}

impl<const N: usize> ObserverInput<N> {
    fn is_finite(&self) -> bool {
        let finite = |v: &SVector<f64, N>| v.iter().all(|x| x.is_finite());
        finite(&self.q_rad)
            && finite(&self.qd_rad_s)
            && finite(&self.tau_m_nm)
            && self.theta_dot_rad_s.as_ref().is_none_or(finite)
    }
}

/// Total-momentum friction observer with one gain `K_μ` per joint.
///
/// The estimate converges to `+τ_f`, the friction torque opposing motion, so adding it to the
/// command compensates friction.
#[derive(Debug, Clone, PartialEq)]
pub struct MomentumObserver<const N: usize> {
    k_mu_per_s: SVector<f64, N>,
    period_s: f64,
    /// `γ = e^{−K_μ·T}` per joint.
    gamma: SVector<f64, N>,
    residual_nm: SVector<f64, N>,
    /// Momentum `p` and model torque `w = Cᵀq̇ − g` of the previous valid update; `None` until
    /// the first one after `new`/`reset`.
    prev: Option<Previous<N>>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Previous<const N: usize> {
    momentum: SVector<f64, N>,
    model_torque_nm: SVector<f64, N>,
}

impl<const N: usize> MomentumObserver<N> {
    /// An observer with gains `k_mu_per_s` (1/s, one per joint) stepped every `period_s`.
    pub fn new(k_mu_per_s: SVector<f64, N>, period_s: f64) -> Result<Self, ObserverError> {
        if !(period_s.is_finite() && period_s > 0.0) {
            return Err(ObserverError::PeriodNotPositive { value: period_s });
        }
        validate_gains(&k_mu_per_s)?;
        Ok(Self {
            k_mu_per_s,
            period_s,
            gamma: gammas(&k_mu_per_s, period_s),
            residual_nm: SVector::zeros(),
            prev: None,
        })
    }

    /// Advances one period with this cycle's measurements and returns the friction estimate
    /// `r_k` in N·m (→ `+τ_f`).
    ///
    /// The first update after [`new`](Self::new) or [`reset`](Self::reset) only records the
    /// momentum and returns the held estimate (zero after a reset), so there is no start-up
    /// spike. An input with a non-finite value leaves the estimate unchanged and restarts the
    /// momentum difference at the next valid input; detecting bad measurements (and faulting)
    /// is the caller's job.
    pub fn update<M: RigidBodyModel<N>>(
        &mut self,
        model: &M,
        input: &ObserverInput<N>,
    ) -> SVector<f64, N> {
        if !input.is_finite() {
            self.prev = None;
            return self.residual_nm;
        }
        let now = Previous {
            momentum: Self::momentum(model, input),
            model_torque_nm: model.coriolis_transpose_qd_nm(&input.q_rad, &input.qd_rad_s)
                - model.gravity_nm(&input.q_rad),
        };
        if let Some(prev) = self.prev {
            let mean_u_nm = input.tau_m_nm + 0.5 * (now.model_torque_nm + prev.model_torque_nm);
            let seen_nm = mean_u_nm - (now.momentum - prev.momentum) / self.period_s;
            for j in 0..N {
                let g = self.gamma[j];
                self.residual_nm[j] = g * self.residual_nm[j] + (1.0 - g) * seen_nm[j];
            }
        }
        self.prev = Some(now);
        self.residual_nm
    }

    /// Total momentum `p` in N·m·s for these measurements.
    pub fn momentum<M: RigidBodyModel<N>>(model: &M, input: &ObserverInput<N>) -> SVector<f64, N> {
        match &input.theta_dot_rad_s {
            None => model.total_inertia(&input.q_rad) * input.qd_rad_s,
            Some(theta_dot) => {
                model.mass_matrix(&input.q_rad) * input.qd_rad_s
                    + model.rotor_inertia().component_mul(theta_dot)
            }
        }
    }

    /// The current friction estimate in N·m (the last value [`update`](Self::update) returned).
    pub fn estimate_nm(&self) -> SVector<f64, N> {
        self.residual_nm
    }

    /// Clears the estimate and the stored momentum: the next update re-initialises.
    pub fn reset(&mut self) {
        self.residual_nm = SVector::zeros();
        self.prev = None;
    }

    /// The observer gains in 1/s.
    pub fn k_mu_per_s(&self) -> SVector<f64, N> {
        self.k_mu_per_s
    }

    /// The sample period in s.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// Changes the gains (e.g. K_μ scheduling) without disturbing the estimate.
    pub fn set_k_mu(&mut self, k_mu_per_s: SVector<f64, N>) -> Result<(), ObserverError> {
        validate_gains(&k_mu_per_s)?;
        self.k_mu_per_s = k_mu_per_s;
        self.gamma = gammas(&k_mu_per_s, self.period_s);
        Ok(())
    }
}

fn validate_gains<const N: usize>(k_mu_per_s: &SVector<f64, N>) -> Result<(), ObserverError> {
    match k_mu_per_s.iter().position(|k| !(k.is_finite() && *k > 0.0)) {
        Some(joint) => Err(ObserverError::KMuNotPositive {
            joint,
            value: k_mu_per_s[joint],
        }),
        None => Ok(()),
    }
}

fn gammas<const N: usize>(k_mu_per_s: &SVector<f64, N>, period_s: f64) -> SVector<f64, N> {
    k_mu_per_s.map(|k| (-k * period_s).exp())
}
