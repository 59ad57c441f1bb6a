//! How a joint under impedance control feels to whoever pushes it, scored against the push
//! that was applied (known on the simulator):
//!
//! - **apparent stiffness, damping and dry friction**: the least-squares fit of
//!   `τ_ext = K_a·x + D_a·ẋ + J_a·ẍ + F_a·sgn(ẋ)` over the samples where the joint moves
//!   (`x` the displacement from the rest position). `K_a`, `D_a` are what the pusher feels;
//!   `F_a` is the friction left over, the drag felt while moving it;
//! - **felt breakaway torque**: from rest, the push at which the joint first leaves its rest
//!   position by more than [`BREAKAWAY_DISPLACEMENT_RAD`], less the push at which the
//!   commanded spring–damper would have: the extra it takes to get the joint going;
//! - **deviation from the commanded spring–damper**: the displacement against the response
//!   of the ideal `J·ẍ + D·ẋ + K·x = τ_ext` to the same push (`J` the joint's inertia, which
//!   impedance control does not change; where it is not known, as for a client of the joint
//!   server, the fit's apparent inertia `J_a`), RMS and largest.
//!
//! ```
//! use canjoint_gateway::metrics::{ImpedanceSeries, impedance_metrics};
//!
//! // An ideal spring of 20 N·m/rad with 2 N·m·s/rad of damping, pushed by a sinusoid.
//! let (k, d, j) = (20.0, 2.0, 0.3);
//! let (mut x, mut v) = (0.0, 0.0);
//! let mut s = ImpedanceSeries::default();
//! for n in 0..8000 {
//!     let t = n as f64 * 1e-3;
//!     let push = 4.0 * (std::f64::consts::TAU * 0.5 * t).sin();
//!     s.t_s.push(t);
//!     s.x_rad.push(x);
//!     s.vel_rad_s.push(v);
//!     s.external_nm.push(push);
//!     v += (push - k * x - d * v) / j * 1e-3;
//!     x += v * 1e-3;
//! }
//! let m = impedance_metrics(&s, k, d, Some(j)).unwrap();
//! assert!((m.stiffness_nm_per_rad - k).abs() < 0.2);
//! assert!(m.friction_nm.abs() < 0.05);
//! assert!(m.max_abs_deviation_rad < 1e-3);
//! ```

use nalgebra::{Matrix4, Vector4};
use serde::Serialize;

/// The displacement from rest that counts as breaking away, rad (about 260 counts of a
/// 14-bit motor encoder behind a 50:1 gear: far above presliding and noise).
pub const BREAKAWAY_DISPLACEMENT_RAD: f64 = 2e-3;
/// Samples slower than this are left out of the fit (stuck or reversing), rad/s.
pub const MOVING_RAD_S: f64 = 0.02;

/// One joint's run under impedance control, its samples in time order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ImpedanceSeries {
    /// Sample times, s.
    pub t_s: Vec<f64>,
    /// Displacement from the rest position, rad.
    pub x_rad: Vec<f64>,
    /// Velocity, rad/s (the true one on the simulator: the fit differentiates it).
    pub vel_rad_s: Vec<f64>,
    /// The external torque on the link, N·m.
    pub external_nm: Vec<f64>,
}

/// How the joint felt; see the module docs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ImpedanceMetrics {
    /// Apparent stiffness `K_a`, N·m/rad.
    pub stiffness_nm_per_rad: f64,
    /// Apparent damping `D_a`, N·m·s/rad.
    pub damping_nm_s_per_rad: f64,
    /// Apparent inertia `J_a`, kg·m².
    pub inertia_kg_m2: f64,
    /// Dry friction left over while moving `F_a`, N·m.
    pub friction_nm: f64,
    /// Samples in the fit.
    pub moving_samples: usize,
    /// The push it took to get the joint going from rest, N·m (`None`: it was not at rest
    /// and unpushed at the start, or it never moved).
    pub breakaway_nm: Option<f64>,
    /// RMS displacement against the commanded spring–damper's response, rad.
    pub rms_deviation_rad: f64,
    /// Largest displacement against it, rad.
    pub max_abs_deviation_rad: f64,
    /// Largest displacement from rest, rad.
    pub max_abs_displacement_rad: f64,
}

/// Why a run cannot be scored.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ImpedanceMetricsError {
    /// The series are empty, of unequal length, or not finite.
    #[error("impedance metrics: {0}")]
    Series(&'static str),
    /// The push is not known at every sample (only the embedded simulator reports it).
    #[error(
        "impedance metrics: the push on the link is not known (the embedded sim reports it; a real joint would need a torque sensor)"
    )]
    UnknownPush,
    /// Too few moving samples, or a push that does not separate the terms.
    #[error(
        "impedance metrics: the push did not move the joint enough to fit its stiffness and damping ({moving} moving samples)"
    )]
    NotExcited {
        /// Samples faster than [`MOVING_RAD_S`].
        moving: usize,
    },
}

/// Scores `series` against the commanded stiffness `k_nm_per_rad` and damping `d_nm_s_per_rad`
/// of a joint of inertia `inertia_kg_m2` (`None`: not known, the ideal response then takes the
/// fitted apparent inertia).
pub fn impedance_metrics(
    series: &ImpedanceSeries,
    k_nm_per_rad: f64,
    d_nm_s_per_rad: f64,
    inertia_kg_m2: Option<f64>,
) -> Result<ImpedanceMetrics, ImpedanceMetricsError> {
    let s = series;
    let n = s.t_s.len();
    if n < 3 {
        return Err(ImpedanceMetricsError::Series("fewer than 3 samples"));
    }
    if [s.x_rad.len(), s.vel_rad_s.len(), s.external_nm.len()] != [n; 3] {
        return Err(ImpedanceMetricsError::Series("series of unequal length"));
    }
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    if !finite(&s.external_nm) {
        return Err(ImpedanceMetricsError::UnknownPush);
    }
    if !(finite(&s.t_s) && finite(&s.x_rad) && finite(&s.vel_rad_s)) {
        return Err(ImpedanceMetricsError::Series("a sample is not finite"));
    }
    let (mut normal, mut rhs, mut moving) = (Matrix4::zeros(), Vector4::zeros(), 0);
    for i in 1..n - 1 {
        let v = s.vel_rad_s[i];
        let dt_s = s.t_s[i + 1] - s.t_s[i - 1];
        if v.abs() < MOVING_RAD_S || dt_s <= 0.0 {
            continue;
        }
        let accel = (s.vel_rad_s[i + 1] - s.vel_rad_s[i - 1]) / dt_s;
        let phi = Vector4::new(s.x_rad[i], v, accel, v.signum());
        normal += phi * phi.transpose();
        rhs += phi * s.external_nm[i];
        moving += 1;
    }
    let fit = (moving >= 8)
        .then(|| normal.cholesky().map(|c| c.solve(&rhs)))
        .flatten()
        .filter(|x| x.iter().all(|v| v.is_finite()))
        .ok_or(ImpedanceMetricsError::NotExcited { moving })?;
    let inertia_kg_m2 = inertia_kg_m2.unwrap_or(fit[2]);
    let ideal_rad = ideal_response_rad(s, k_nm_per_rad, d_nm_s_per_rad, inertia_kg_m2);
    let deviation: Vec<f64> = s.x_rad.iter().zip(&ideal_rad).map(|(x, i)| x - i).collect();
    Ok(ImpedanceMetrics {
        stiffness_nm_per_rad: fit[0],
        damping_nm_s_per_rad: fit[1],
        inertia_kg_m2: fit[2],
        friction_nm: fit[3],
        moving_samples: moving,
        breakaway_nm: breakaway_nm(s, &ideal_rad),
        rms_deviation_rad: super::rms(&deviation),
        max_abs_deviation_rad: deviation.iter().fold(0.0, |m, e| m.max(e.abs())),
        max_abs_displacement_rad: s.x_rad.iter().fold(0.0, |m, x| m.max(x.abs())),
    })
}

/// The push at which the joint first leaves rest, less the push at which the commanded
/// spring–damper would have (its spring and its inertia's share); `None` if the joint was
/// pushed or away from rest at the start, or never left.
fn breakaway_nm(s: &ImpedanceSeries, ideal_rad: &[f64]) -> Option<f64> {
    if s.external_nm[0].abs() > 1e-9 || s.x_rad[0].abs() > 0.5 * BREAKAWAY_DISPLACEMENT_RAD {
        return None;
    }
    let leaves = |x: &[f64]| x.iter().position(|x| x.abs() > BREAKAWAY_DISPLACEMENT_RAD);
    let (real, ideal) = (leaves(&s.x_rad)?, leaves(ideal_rad)?);
    Some(s.external_nm[real].abs() - s.external_nm[ideal].abs())
}

/// The commanded spring–damper's response `J·ẍ + D·ẋ + K·x = τ_ext` to the same push from the
/// same start (semi-implicit Euler on the sample times).
fn ideal_response_rad(s: &ImpedanceSeries, k: f64, d: f64, inertia_kg_m2: f64) -> Vec<f64> {
    let (mut x, mut v) = (s.x_rad[0], s.vel_rad_s[0]);
    let mut out = Vec::with_capacity(s.t_s.len());
    for i in 0..s.t_s.len() {
        out.push(x);
        if let Some(t_next) = s.t_s.get(i + 1) {
            let h_s = t_next - s.t_s[i];
            v += (s.external_nm[i] - k * x - d * v) / inertia_kg_m2 * h_s;
            x += v * h_s;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A spring–damper with Coulomb friction `f_c` and stiction `f_s` (sticks while the net
    /// torque is below it), pushed by `push(t)`.
    fn simulate(f_c: f64, f_s: f64, push: impl Fn(f64) -> f64) -> ImpedanceSeries {
        let (k, d, j, h) = (20.0, 2.0, 0.3, 1e-4);
        let (mut x, mut v) = (0.0_f64, 0.0_f64);
        let mut s = ImpedanceSeries::default();
        for n in 0..100_000 {
            let t = n as f64 * h;
            let tau = push(t) - k * x - d * v;
            if n % 10 == 0 {
                s.t_s.push(t);
                s.x_rad.push(x);
                s.vel_rad_s.push(v);
                s.external_nm.push(push(t));
            }
            if v == 0.0 && tau.abs() <= f_s {
                continue;
            }
            let friction = if v == 0.0 {
                f_c * tau.signum()
            } else {
                f_c * v.signum()
            };
            let v_next = v + (tau - friction) / j * h;
            v = if v != 0.0 && v_next * v < 0.0 {
                0.0
            } else {
                v_next
            };
            x += v * h;
        }
        s
    }

    #[test]
    fn friction_shows_as_breakaway_and_drag_not_as_stiffness() {
        let ramp_then_sine = |t: f64| {
            let ramp = (2.0 * (t - 0.5)).clamp(0.0, 4.0);
            ramp + if t > 3.0 {
                4.0 * (std::f64::consts::TAU * 0.25 * (t - 3.0)).sin()
            } else {
                0.0
            }
        };
        let m =
            impedance_metrics(&simulate(2.0, 3.0, ramp_then_sine), 20.0, 2.0, Some(0.3)).unwrap();
        assert!((m.stiffness_nm_per_rad - 20.0).abs() < 1.0, "{m:?}");
        assert!((m.friction_nm - 2.0).abs() < 0.2, "{m:?}");
        // Stuck until the push reaches the stiction; the ideal joint was moving at 0.2 N·m.
        let breakaway = m.breakaway_nm.unwrap();
        assert!((2.6..3.0).contains(&breakaway), "{breakaway}");
        assert!(m.max_abs_deviation_rad > 0.05, "{m:?}");

        let free =
            impedance_metrics(&simulate(0.0, 0.0, ramp_then_sine), 20.0, 2.0, Some(0.3)).unwrap();
        assert!(free.breakaway_nm.unwrap().abs() < 0.01, "{free:?}");
        assert!(free.friction_nm.abs() < 0.05, "{free:?}");
        assert!(free.max_abs_deviation_rad < 2e-3, "{free:?}");
    }

    #[test]
    fn an_unknown_inertia_is_taken_from_the_fit() {
        let push = |t: f64| 4.0 * (std::f64::consts::TAU * 0.5 * t).sin();
        let free = impedance_metrics(&simulate(0.0, 0.0, push), 20.0, 2.0, None).unwrap();
        assert!((free.inertia_kg_m2 - 0.3).abs() < 0.03, "{free:?}");
        assert!(free.max_abs_deviation_rad < 2e-3, "{free:?}");
        // A wrong inertia shows as deviation: the fit's is the joint's.
        let wrong = impedance_metrics(&simulate(0.0, 0.0, push), 20.0, 2.0, Some(3.0)).unwrap();
        assert!(
            wrong.max_abs_deviation_rad > 10.0 * free.max_abs_deviation_rad,
            "{wrong:?}"
        );
    }

    #[test]
    fn a_run_without_a_known_push_is_not_scored() {
        let mut s = simulate(2.0, 3.0, |t| 4.0 * t);
        s.external_nm.iter_mut().for_each(|f| *f = f64::NAN);
        assert_eq!(
            impedance_metrics(&s, 20.0, 2.0, Some(0.3)),
            Err(ImpedanceMetricsError::UnknownPush)
        );
    }

    #[test]
    fn a_joint_that_never_moves_cannot_be_fitted() {
        let s = simulate(2.0, 3.0, |_| 1.0);
        assert_eq!(
            impedance_metrics(&s, 20.0, 2.0, Some(0.3)),
            Err(ImpedanceMetricsError::NotExcited { moving: 0 })
        );
    }
}
