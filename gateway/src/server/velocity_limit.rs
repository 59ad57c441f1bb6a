//! Keeping the joint within its velocity limit, not only stopping it once it is past it.
//! The supervisor stops a run whose measured velocity exceeds `[limits] velocity_rad_s`, but
//! by then the joint is faster still: the drive's velocity estimate lags the true velocity,
//! and the stop takes a feedback age and a period to act. At full torque that overshoot was
//! 3 % of the limit, and a tracking overshoot at a velocity jump 6 % (measured on the embedded
//! sim: `sine --amplitude 0.3 --frequency 1` with `[limits] velocity_rad_s = 2`). So every torque command
//! is bounded near the limit: in the direction of motion it may only exceed the friction by
//! what brings the joint to the limit over [`LOOKAHEAD_PERIODS`] loop periods,
//!
//! `τ·s ≤ max(0, r·s) + J·(v_max − |q̇| − s·(τ₋ − r)·d/J)/h`,   `s = sgn q̇`,
//!
//! with `r` the friction estimate, `J` the joint's inertia, `h` the look-ahead, and the last
//! `d` = [`LAG_PERIODS`] periods of the previous command `τ₋` added to the measured velocity:
//! what the joint gained since the drive measured it. Braking is never bounded. Far from the
//! limit the bound is far above any torque the drive has, so it changes nothing there.
//!
//! ```
//! use canjoint_gateway::server::VelocityLimit;
//!
//! let limit = VelocityLimit::new(2.0, 0.3, 1000.0, 0.0);
//! // At 1 rad/s, coasting, the bound is 0.3·1/0.003 = 100 N·m beyond the friction.
//! assert_eq!(limit.bound_nm(50.0, 1.0, 0.0, 2.0, 2.0), 50.0);
//! // At 1.99 rad/s only 1 N·m beyond the 2 N·m of friction is left; braking is untouched.
//! assert!((limit.bound_nm(50.0, 1.99, 0.0, 2.0, 2.0) - 3.0).abs() < 1e-9);
//! assert_eq!(limit.bound_nm(-50.0, 1.99, 0.0, 2.0, 2.0), -50.0);
//! // After 47 N·m beyond the friction the joint is 0.47 rad/s ahead of its measurement,
//! // past the limit already: no more push.
//! assert_eq!(limit.bound_nm(50.0, 1.7, 0.0, 2.0, 49.0), 0.0);
//! ```

/// Loop periods over which the joint may reach the limit: the drive's velocity estimate lags
/// about one, the feedback's age and the next command one more.
pub const LOOKAHEAD_PERIODS: f64 = 3.0;

/// Loop periods by which the measured velocity lags the joint's: the sample's age and the
/// drive's velocity estimate.
pub const LAG_PERIODS: f64 = 3.0;

/// The velocity limit's torque bound for one joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityLimit {
    limit_rad_s: f64,
    inertia_kg_m2: f64,
    lookahead_s: f64,
    lag_s: f64,
}

impl VelocityLimit {
    /// The bound for a joint limited to `limit_rad_s` with inertia `inertia_kg_m2`, in a loop
    /// at `rate_hz`, whose drive applies a torque command `torque_lag_s` late (a filter on it).
    pub fn new(limit_rad_s: f64, inertia_kg_m2: f64, rate_hz: f64, torque_lag_s: f64) -> Self {
        VelocityLimit {
            limit_rad_s,
            inertia_kg_m2,
            lookahead_s: LOOKAHEAD_PERIODS / rate_hz + torque_lag_s,
            lag_s: LAG_PERIODS / rate_hz + torque_lag_s,
        }
    }

    /// `torque_nm` bounded at the measured velocity `qd_rad_s`, with the friction estimate
    /// `friction_nm` (positive along the motion when it opposes it, as the observer estimates
    /// it) and the previous command `last_nm`. `resolution_rad_s` is the measurement's step
    /// (a MIT reply's 12 bits): the joint may be that much faster than it reads.
    pub fn bound_nm(
        &self,
        torque_nm: f64,
        qd_rad_s: f64,
        resolution_rad_s: f64,
        friction_nm: f64,
        last_nm: f64,
    ) -> f64 {
        if qd_rad_s == 0.0 || !qd_rad_s.is_finite() {
            return torque_nm;
        }
        let s = qd_rad_s.signum();
        let gained_rad_s = (s * (last_nm - friction_nm) * self.lag_s / self.inertia_kg_m2).max(0.0);
        let headroom_rad_s = self.limit_rad_s - qd_rad_s.abs() - resolution_rad_s - gained_rad_s;
        let most_nm = ((friction_nm * s).max(0.0)
            + self.inertia_kg_m2 * headroom_rad_s / self.lookahead_s)
            .max(0.0);
        if torque_nm * s > most_nm {
            s * most_nm
        } else {
            torque_nm
        }
    }
}
