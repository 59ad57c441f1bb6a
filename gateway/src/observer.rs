//! The virtual friction sensor: a total-momentum observer for `N` joints.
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
//! Per joint, with the measured time `T_k = t_k − t_{k−1}` between the two samples,
//! `γ_k = e^{−K_μ·T_k}` and `u = τ_m + w`, `w = Cᵀq̇ − g`:
//!
//! ```text
//! r_k = γ_k·r_{k−1} + (1 − γ_k)·(ū_k − (p_k − p_{k−1}) / T_k),   ū_k = τ_m,k + (w_k + w_{k−1}) / 2
//! ```
//!
//! This is the exact solution of `ṙ = K_μ(τ_f − r)` over the interval when the friction seen
//! in it, `u − ṗ`, is taken as its mean `ū_k − Δp/T_k`. `T_k` is the time the samples were
//! taken, not the loop's nominal period: after a lost or late sample the momentum change
//! spans two periods, and dividing it by one would put a false friction of `Δp/T` into the
//! estimate. The drive holds its current
//! over the period, so the torque measured at `k` already is the period mean of `τ_m`; the
//! model terms `w` vary continuously and are averaged by the trapezoid rule, which removes the
//! `≈ T/2·ẇ` error of using `w_k` alone (tens of mN·m on a fast-swinging arm in gravity).
//!
//! Why this form: it is stable for every `K_μ·T_k > 0` (`0 < γ < 1`, each estimate is a convex
//! combination of the last one and the new sample), and — unlike backward Euler, whose pole
//! `1/(1+K_μT)` stretches the time constant to `T/ln(1+K_μT)` (14 % slower at `K_μT = 0.3`) —
//! its step response has exactly the time constant `1/K_μ` at the sample instants, so the
//! `tune` ladder compares true bandwidths. For `K_μT ≫ 1` it tends to the raw inverse-dynamics
//! friction `ū_k − Δp/T`.
//!
//! Take `q`, `q̇` and `i_q` of the same cycle: a skew `d` between them adds about `d·τ̇_m` of
//! error.

use nalgebra::SVector;

use crate::model::RigidBodyModel;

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
    /// An observer with gains `k_mu_per_s` (1/s, one per joint).
    pub fn new(k_mu_per_s: SVector<f64, N>) -> Result<Self, ObserverError> {
        validate_gains(&k_mu_per_s)?;
        Ok(Self {
            k_mu_per_s,
            residual_nm: SVector::zeros(),
            prev: None,
        })
    }

    /// Advances by `dt_s`, the measured time since the previous sample, with this sample's
    /// measurements, and returns the friction estimate `r_k` in N·m (→ `+τ_f`).
    ///
    /// The first update after [`new`](Self::new) or [`reset`](Self::reset) only records the
    /// momentum and returns the held estimate (zero after a reset), so there is no start-up
    /// spike. An input with a non-finite value, or a `dt_s` that is not a finite number > 0,
    /// leaves the estimate unchanged and restarts the momentum difference at the next valid
    /// input; detecting bad measurements (and faulting) is the caller's job.
    pub fn update<M: RigidBodyModel<N>>(
        &mut self,
        model: &M,
        input: &ObserverInput<N>,
        dt_s: f64,
    ) -> SVector<f64, N> {
        if !input.is_finite() {
            self.prev = None;
            return self.residual_nm;
        }
        let momentum = Self::momentum(model, input);
        let model_torque_nm = model.coriolis_transpose_qd_nm(&input.q_rad, &input.qd_rad_s)
            - model.gravity_nm(&input.q_rad);
        self.update_terms(&momentum, &model_torque_nm, &input.tau_m_nm, dt_s)
    }

    /// The same step as [`update`](Self::update) with the momentum `p` (N·m·s) and the model
    /// torque `w = Cᵀq̇ − g` (N·m) computed by the caller: a coupled arm computes them for all
    /// its joints at once and steps one observer per joint with its own entries. Non-finite
    /// values or `dt_s` are handled as in [`update`](Self::update).
    pub fn update_terms(
        &mut self,
        momentum: &SVector<f64, N>,
        model_torque_nm: &SVector<f64, N>,
        tau_m_nm: &SVector<f64, N>,
        dt_s: f64,
    ) -> SVector<f64, N> {
        let finite = |v: &SVector<f64, N>| v.iter().all(|x| x.is_finite());
        if !(finite(momentum) && finite(model_torque_nm) && finite(tau_m_nm)) {
            self.prev = None;
            return self.residual_nm;
        }
        let now = Previous {
            momentum: *momentum,
            model_torque_nm: *model_torque_nm,
        };
        match self.prev {
            Some(prev) if dt_s.is_finite() && dt_s > 0.0 => {
                let mean_u_nm = tau_m_nm + 0.5 * (now.model_torque_nm + prev.model_torque_nm);
                let seen_nm = mean_u_nm - (now.momentum - prev.momentum) / dt_s;
                for j in 0..N {
                    let g = (-self.k_mu_per_s[j] * dt_s).exp();
                    self.residual_nm[j] = g * self.residual_nm[j] + (1.0 - g) * seen_nm[j];
                }
            }
            _ => {}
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

    /// Forgets the stored momentum but keeps the estimate: the next update only records the
    /// momentum (e.g. after a gap in the samples too long to difference across).
    pub fn restart(&mut self) {
        self.prev = None;
    }

    /// Adds `shift_nm` to the estimate (when what it estimates changes by a known amount, e.g.
    /// from total friction to a model's residual).
    pub fn shift_estimate(&mut self, shift_nm: &SVector<f64, N>) {
        if shift_nm.iter().all(|x| x.is_finite()) {
            self.residual_nm += shift_nm;
        }
    }

    /// The observer gains in 1/s.
    pub fn k_mu_per_s(&self) -> SVector<f64, N> {
        self.k_mu_per_s
    }

    /// Changes the gains (e.g. K_μ scheduling) without disturbing the estimate.
    pub fn set_k_mu(&mut self, k_mu_per_s: SVector<f64, N>) -> Result<(), ObserverError> {
        validate_gains(&k_mu_per_s)?;
        self.k_mu_per_s = k_mu_per_s;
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
