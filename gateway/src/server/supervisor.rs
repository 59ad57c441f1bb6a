//! The safety supervisor: every cycle, before a command is computed from a sample, the sample
//! is checked, and every motion is checked before it starts. Nothing from the bus or a client
//! is trusted.
//!
//! Per cycle and joint:
//! - the sample is finite and not pinned at the protocol's range end;
//! - it is physically plausible: the velocity did not change more than the joint can
//!   accelerate in the time between the samples, the position did not jump further than the
//!   velocity explains, the motor torque is within what the drive can deliver and, in torque
//!   control, near what was commanded. The acceleration bound is physical: the larger
//!   measured motor torque of the two samples, plus the friction estimate and a margin for a
//!   change of friction, over 70 % of the model's inertia (capped at
//!   [`Limits::max_accel_rad_s2`]); the velocity may differ from that by the estimate's noise
//!   ([`Limits::velocity_noise_rad_s`]) and two steps of the protocol's resolution;
//! - position and velocity are within the joint's limits;
//! - the sample is not older than the loop's bandwidth tolerates
//!   ([`Limits::max_feedback_age_s`]): a stale sample is skipped, no command is computed from
//!   it, and [`MAX_STALE_SAMPLES`] in a row stop the run (a late wake-up of a process on a
//!   busy machine delays one sample; a slow link delays them all);
//! - the joint follows its reference within the following-error bounds (the velocity bound
//!   waits [`GRACE_OMEGA_TIMES`]`/ω` after a jump of the reference velocity, the time the
//!   loop needs to catch up with it).
//!
//! Before a motion: its peak velocity (a jump included) is within the velocity limit, its peak
//! torque (`M̂·q̈` plus friction) within the torque limit, its duration within
//! [`MAX_DURATION_S`].
//!
//! The delay budget behind [`Limits::max_feedback_age_s`]: the critically damped PD at
//! `f_bw` (`K_P = ω²`, `K_D = 2ω`, `ω = 2π·f_bw`) on the inverse-dynamics double integrator
//! crosses over at `ω_c = √(2+√5)·ω ≈ 2.06·ω` with 76° of phase margin. A total delay `d`
//! (feedback age, half a period of sample-and-hold, about 0.2 ms of current loop) costs
//! `ω_c·d`; keeping 30° leaves `d ≤ 0.808 rad / ω_c ≈ 0.0625 / f_bw`. The loop rate must be
//! at least [`MIN_RATE_PER_BANDWIDTH`] times the bandwidth, so that sampling takes at most
//! 40 % of that budget.

use canjoint_protocol::Shortest;
use serde::{Deserialize, Serialize};

use crate::impedance::Impedance;
use crate::model::SingleJoint;
use crate::session::{Excess, Fault, JointFeedback};
use crate::trajectory::Peaks;

/// Stale samples in a row that end the run: a delay that persists, not a scheduling hiccup.
pub const MAX_STALE_SAMPLES: u32 = 3;
/// The loop rate must be at least this many times the control bandwidth.
pub const MIN_RATE_PER_BANDWIDTH: f64 = 20.0;
/// Longest motion a command may ask for, s (one day).
pub const MAX_DURATION_S: f64 = 86_400.0;
/// The velocity following-error check waits this many `1/ω` after a reference velocity jump.
pub const GRACE_OMEGA_TIMES: f64 = 5.0;
/// How long the velocity following-error check (and the collision detector) waits after a
/// jump of the reference velocity in a loop of `bandwidth_hz`: [`GRACE_OMEGA_TIMES`]`/ω`, s.
pub fn reference_grace_s(bandwidth_hz: f64) -> f64 {
    GRACE_OMEGA_TIMES / (std::f64::consts::TAU * bandwidth_hz)
}
/// Delay of the drive's current loop counted in the budget, s.
pub(crate) const CURRENT_LOOP_DELAY_S: f64 = 0.2e-3;
/// How far a sample's bus stamp may lie from the instant its position was taken (queueing on
/// the wire, the drive's own latency), s: at speed, the position check allows for it.
const STAMP_UNCERTAINTY_S: f64 = 0.5e-3;
/// Position noise allowed beyond what the velocity explains, rad.
const POSITION_NOISE_RAD: f64 = 1e-3;
/// How much the friction may change between two samples beyond its estimate (a Coulomb
/// reversal, a payload touching down), N·m.
const FRICTION_CHANGE_NM: f64 = 3.0;
/// The smallest plausible inertia as a share of the model's.
const INERTIA_SHARE: f64 = 0.7;
/// Motor torque above the limit that still counts as a measurement (noise, overshoot), ×.
const TORQUE_MARGIN: f64 = 1.5;
/// How far the measured motor torque may lie outside the span of the recent torque commands:
/// a fixed part (current noise, friction of the rotor) plus a share of the command (K_t and
/// efficiency errors), N·m and ×.
const TRACKING_MARGIN_NM: f64 = 3.0;
const TRACKING_SHARE: f64 = 0.2;

/// The largest total delay the loop tolerates at `bandwidth_hz`, s (30° phase margin).
pub fn delay_budget_s(bandwidth_hz: f64) -> f64 {
    let omega_c = (2.0 + 5.0_f64.sqrt()).sqrt() * std::f64::consts::TAU * bandwidth_hz;
    (76.345_f64 - 30.0).to_radians() / omega_c
}

/// A joint's bounds (`[limits]`; per joint in `[[joint]]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Limits {
    /// Allowed position range `[min, max]`, rad (default: none, a continuous joint).
    #[serde(deserialize_with = "min_max")]
    pub position_rad: Option<[f64; 2]>,
    /// Largest |velocity|, rad/s.
    pub velocity_rad_s: f64,
    /// Largest |position reference − position|, rad.
    pub following_error_rad: f64,
    /// Largest |velocity reference − velocity|, rad/s.
    pub following_error_rad_s: f64,
    /// Oldest feedback sample a command may be computed from, s (default: from the
    /// bandwidth and rate, see the module docs).
    pub max_feedback_age_s: Option<f64>,
    /// Largest plausible |acceleration|, rad/s² (default: 3 × the torque limit over the
    /// model's inertia). Below it, the bound is what the measured torque and the friction can
    /// do to the joint (see the module docs).
    pub max_accel_rad_s2: Option<f64>,
    /// Noise of the drive's velocity estimate between two samples, beyond what the joint's
    /// acceleration explains, rad/s. Raise it for a noisy estimate.
    pub velocity_noise_rad_s: f64,
}

/// `[min, max]`: exactly two numbers (serde's fixed-size arrays would ignore a third).
fn min_max<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<[f64; 2]>, D::Error> {
    let values = Vec::<f64>::deserialize(d)?;
    match values[..] {
        [min, max] => Ok(Some([min, max])),
        _ => Err(serde::de::Error::custom(format!(
            "position_rad must be [min, max], two values, not {}",
            values.len()
        ))),
    }
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            position_rad: None,
            velocity_rad_s: 10.0,
            following_error_rad: 0.05,
            following_error_rad_s: 1.0,
            max_feedback_age_s: None,
            max_accel_rad_s2: None,
            velocity_noise_rad_s: 0.02,
        }
    }
}

pub use super::refused::MotionRefused;

/// A loop rate below [`MIN_RATE_PER_BANDWIDTH`] × its control bandwidth (see [`check_rate`]).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error(
    "rate {shown_rate_hz} Hz is too low for the {shown_bandwidth_hz} Hz control bandwidth: a sampled loop needs at least {min} × the bandwidth = {shown_min_rate_hz} Hz to stay stable",
    min = MIN_RATE_PER_BANDWIDTH, shown_rate_hz = Shortest(*.rate_hz), shown_bandwidth_hz = Shortest(*.bandwidth_hz), shown_min_rate_hz = Shortest(*.min_rate_hz))]
pub struct RateTooLow {
    /// The loop rate, Hz.
    pub rate_hz: f64,
    /// The control bandwidth, Hz.
    pub bandwidth_hz: f64,
    /// The lowest rate for that bandwidth, Hz.
    pub min_rate_hz: f64,
}

/// Checks the rule every law of the gateway keeps: a loop at `rate_hz` renders at most
/// `rate_hz /` [`MIN_RATE_PER_BANDWIDTH`] of control bandwidth. A rate or bandwidth that is
/// not a number fails too. The message starts with `rate …`: a command line prefixes its
/// option's dashes (`--rate 10 Hz is too low for the 10 Hz control bandwidth: …`).
pub fn check_rate(rate_hz: f64, bandwidth_hz: f64) -> Result<(), RateTooLow> {
    let min_rate_hz = MIN_RATE_PER_BANDWIDTH * bandwidth_hz;
    if rate_hz >= min_rate_hz {
        Ok(())
    } else {
        Err(RateTooLow {
            rate_hz,
            bandwidth_hz,
            min_rate_hz,
        })
    }
}

/// A joint's sample and the one before it: the one place a joint's time step is computed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleStep {
    /// The sample before.
    pub prev: JointFeedback,
    /// The time from its stamp to the new sample's, s.
    pub dt_s: f64,
}

impl SampleStep {
    /// The step from `prev` to `fb`.
    pub fn new(prev: JointFeedback, fb: &JointFeedback) -> Self {
        SampleStep {
            prev,
            dt_s: fb.t_s - prev.t_s,
        }
    }
}

/// The resolved bounds of one joint, with the stale samples in a row (the one thing the checks
/// remember between cycles; the previous sample is the caller's, see [`SampleStep`]).
#[derive(Debug, Clone)]
pub struct Supervisor {
    node_id: u8,
    limits: Limits,
    max_age_s: f64,
    max_accel_rad_s2: f64,
    torque_limit_nm: f64,
    inertia_kg_m2: f64,
    rate_hz: f64,
    period_s: f64,
    gravity_nm: f64,
    grace_s: f64,
    grace_until_s: f64,
    stale_in_a_row: u32,
}

/// Whether a sample may be used (see [`Supervisor::check_age`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Freshness {
    /// Within the feedback-age bound.
    Fresh,
    /// Too old: skip it.
    Stale,
}

impl Supervisor {
    /// Bounds for joint `node_id` with `limits`, a loop at `rate_hz` and `bandwidth_hz`, a
    /// drive torque limit and the joint's model (its total inertia, and its gravity moment as
    /// the most that gravity can add to the drive's torque).
    pub fn new(
        node_id: u8,
        limits: Limits,
        rate_hz: f64,
        bandwidth_hz: f64,
        torque_limit_nm: f64,
        model: &SingleJoint,
    ) -> Self {
        let inertia_kg_m2 = model.total_inertia_kg_m2();
        let max_age_s = limits.max_feedback_age_s.unwrap_or_else(|| {
            (delay_budget_s(bandwidth_hz) - 0.5 / rate_hz - CURRENT_LOOP_DELAY_S).max(0.0)
        });
        let max_accel_rad_s2 = limits
            .max_accel_rad_s2
            .unwrap_or(3.0 * torque_limit_nm / inertia_kg_m2);
        Supervisor {
            node_id,
            limits,
            max_age_s,
            max_accel_rad_s2,
            torque_limit_nm,
            inertia_kg_m2,
            rate_hz,
            period_s: 1.0 / rate_hz,
            gravity_nm: model.gravity_moment_nm().abs(),
            grace_s: reference_grace_s(bandwidth_hz),
            grace_until_s: f64::NEG_INFINITY,
            stale_in_a_row: 0,
        }
    }

    /// The feedback age limit in use, s.
    pub fn max_feedback_age_s(&self) -> f64 {
        self.max_age_s
    }

    /// Start the count of stale samples again (after a gap, e.g. the drives were idle).
    pub fn restart(&mut self) {
        self.stale_in_a_row = 0;
    }

    fn implausible(&self, what: &'static str, value: f64, limit: f64, unit: &'static str) -> Fault {
        Fault::Implausible(Excess {
            node_id: self.node_id,
            what,
            value,
            limit,
            unit,
        })
    }

    fn limit(&self, what: &'static str, value: f64, limit: f64, unit: &'static str) -> Fault {
        Fault::Limit(Excess {
            node_id: self.node_id,
            what,
            value,
            limit,
            unit,
        })
    }

    /// The largest acceleration the joint can make between `prev` and `fb`: what the larger
    /// of their motor torques plus the friction (its estimate and a margin for its change)
    /// can do to the smallest plausible inertia, never above [`Limits::max_accel_rad_s2`].
    fn accel_bound_rad_s2(
        &self,
        fb: &JointFeedback,
        prev: &JointFeedback,
        friction_est_nm: f64,
        commanded_nm: f64,
    ) -> f64 {
        let torque_nm = fb.tau_m_nm.abs().max(prev.tau_m_nm.abs()).max(commanded_nm)
            + friction_est_nm.abs()
            + FRICTION_CHANGE_NM
            + self.gravity_nm;
        let model_rad_s2 = torque_nm / (INERTIA_SHARE * self.inertia_kg_m2);
        self.max_accel_rad_s2.min(model_rad_s2)
    }

    /// Checks one sample, and against the previous one where `step` gives it (with the
    /// friction the observer estimated last, and the largest torque commanded that may have
    /// acted between them, which a sample taken only at the ends of a burst does not show).
    pub fn check_sample(
        &self,
        fb: &JointFeedback,
        step: Option<&SampleStep>,
        friction_est_nm: f64,
        commanded_nm: f64,
    ) -> Result<(), Fault> {
        for (what, value) in [
            ("feedback position", fb.q_rad),
            ("feedback velocity", fb.qd_rad_s),
            ("feedback torque", fb.tau_m_nm),
        ] {
            if !value.is_finite() {
                return Err(Fault::NonFinite { what, value });
            }
        }
        if let Some(what) = fb.pinned {
            return Err(self.implausible(
                match what {
                    "position" => "position at the protocol's range end",
                    _ => "velocity at the protocol's range end",
                },
                if what == "position" {
                    fb.q_rad
                } else {
                    fb.qd_rad_s
                },
                if what == "position" {
                    fb.q_rad.abs()
                } else {
                    fb.qd_rad_s.abs()
                },
                if what == "position" { "rad" } else { "rad/s" },
            ));
        }
        let torque_bound = TORQUE_MARGIN * self.torque_limit_nm + 1.0;
        if fb.tau_m_nm.abs() > torque_bound {
            return Err(self.implausible("motor torque", fb.tau_m_nm, torque_bound, "N·m"));
        }
        if let Some(&SampleStep { prev, dt_s }) = step {
            // Receive stamps are not sampling times: frames held up on the way (a busy host, a
            // socketcand server, a USB adapter) arrive late, then in a burst, each still one
            // drive period of motion after the one before, and the loop takes the newest. So
            // the time between two samples is taken to lie between the stamps' gap and the
            // drive periods of the samples since the previous one, whichever is shorter, and
            // the other; motion that fits some time in that span is plausible.
            let dt_s = dt_s.max(0.0);
            let drive_s = f64::from(fb.samples_since.max(1)) * self.period_s;
            let (h_lo_s, h_hi_s) = (dt_s.min(drive_s), dt_s.max(drive_s));
            let accel_rad_s2 = self.accel_bound_rad_s2(fb, &prev, friction_est_nm, commanded_nm);
            let dv = (fb.qd_rad_s - prev.qd_rad_s).abs();
            let dv_allowed = accel_rad_s2 * h_hi_s
                + self.limits.velocity_noise_rad_s
                + 2.0 * fb.vel_resolution_rad_s;
            if dv > dv_allowed {
                return Err(self.implausible(
                    "velocity change (limits.velocity_noise_rad_s allows for a noisy estimate)",
                    dv,
                    dv_allowed,
                    "rad/s",
                ));
            }
            let mean_rad_s = 0.5 * (fb.qd_rad_s + prev.qd_rad_s);
            let (a, b) = (mean_rad_s * h_lo_s, mean_rad_s * h_hi_s);
            let moved = fb.q_rad - prev.q_rad;
            let jump = (a.min(b) - moved).max(moved - a.max(b)).max(0.0);
            let allowed = 0.5 * accel_rad_s2 * h_hi_s * h_hi_s
                + self.limits.velocity_noise_rad_s * h_hi_s
                + fb.qd_rad_s.abs().max(prev.qd_rad_s.abs()) * STAMP_UNCERTAINTY_S
                + POSITION_NOISE_RAD;
            if jump > allowed {
                return Err(self.implausible("position jump", jump, allowed, "rad"));
            }
        }
        // A reading one step of the protocol's resolution above the limit may be a joint at it.
        if fb.qd_rad_s.abs() > self.limits.velocity_rad_s + fb.vel_resolution_rad_s {
            return Err(self.limit(
                "velocity",
                fb.qd_rad_s,
                self.limits.velocity_rad_s.copysign(fb.qd_rad_s),
                "rad/s",
            ));
        }
        if let Some([lo, hi]) = self.limits.position_rad {
            if fb.q_rad < lo {
                return Err(self.limit("position", fb.q_rad, lo, "rad"));
            }
            if fb.q_rad > hi {
                return Err(self.limit("position", fb.q_rad, hi, "rad"));
            }
        }
        Ok(())
    }

    /// Whether a sample used at `now_s` is fresh enough to compute a command from. A stale
    /// one is skipped (the drive holds the last command one period longer, which the loop
    /// absorbs); [`MAX_STALE_SAMPLES`] in a row, a delay that persists, is a fault.
    pub fn check_age(&mut self, fb: &JointFeedback, now_s: f64) -> Result<Freshness, Fault> {
        let age_s = now_s - fb.t_s;
        if age_s <= self.max_age_s {
            self.stale_in_a_row = 0;
            return Ok(Freshness::Fresh);
        }
        self.stale_in_a_row += 1;
        if self.stale_in_a_row >= MAX_STALE_SAMPLES {
            return Err(Fault::FeedbackAge {
                node_id: self.node_id,
                age_ms: age_s * 1e3,
                limit_ms: self.max_age_s * 1e3,
            });
        }
        Ok(Freshness::Stale)
    }

    /// In torque control: the measured motor torque must lie within the span of the recent
    /// `commands` (the drive moves between them: it may not have applied the newest yet), widened
    /// by a margin.
    pub fn check_torque_tracking(&self, tau_m_nm: f64, commands_nm: &[f64]) -> Result<(), Fault> {
        let lowest = commands_nm.iter().copied().fold(f64::INFINITY, f64::min);
        let highest = commands_nm
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        // The distance outside the commands' span, and the margin at that edge.
        let (away_nm, edge_nm) = if tau_m_nm < lowest {
            (lowest - tau_m_nm, lowest)
        } else if tau_m_nm > highest {
            (tau_m_nm - highest, highest)
        } else {
            return Ok(());
        };
        let margin_nm = TRACKING_MARGIN_NM + TRACKING_SHARE * edge_nm.abs();
        if away_nm > margin_nm {
            return Err(self.implausible(
                "motor torque away from the recent commands",
                away_nm,
                margin_nm,
                "N·m",
            ));
        }
        Ok(())
    }

    /// A setpoint for the drive's own position loop: the drive drives the joint wherever it
    /// is sent, so the reference it gets must lie within the position range, its velocity
    /// within the velocity limit.
    pub fn check_setpoint(&self, q_rad: f64, qd_rad_s: f64) -> Result<(), Fault> {
        if qd_rad_s.abs() > self.limits.velocity_rad_s {
            return Err(self.limit(
                "velocity setpoint",
                qd_rad_s,
                self.limits.velocity_rad_s.copysign(qd_rad_s),
                "rad/s",
            ));
        }
        if let Some([lo, hi]) = self.limits.position_rad {
            if q_rad < lo {
                return Err(self.limit("position setpoint", q_rad, lo, "rad"));
            }
            if q_rad > hi {
                return Err(self.limit("position setpoint", q_rad, hi, "rad"));
            }
        }
        Ok(())
    }

    /// Tells the supervisor that the reference velocity jumped at `t_s`.
    pub fn reference_jumped(&mut self, t_s: f64) {
        self.grace_until_s = t_s + self.grace_s;
    }

    /// Whether `t_s` is within the grace after the last jump of the reference velocity.
    pub fn in_grace(&self, t_s: f64) -> bool {
        t_s < self.grace_until_s
    }

    /// Checks how well the joint follows its reference.
    pub fn check_following(
        &self,
        fb: &JointFeedback,
        q_ref_rad: f64,
        qd_ref_rad_s: f64,
    ) -> Result<(), Fault> {
        let e_rad = (q_ref_rad - fb.q_rad).abs();
        if e_rad > self.limits.following_error_rad {
            return Err(Fault::FollowingError(Excess {
                node_id: self.node_id,
                what: "position",
                value: e_rad,
                limit: self.limits.following_error_rad,
                unit: "rad",
            }));
        }
        let e_rad_s = (qd_ref_rad_s - fb.qd_rad_s).abs();
        if fb.t_s >= self.grace_until_s && e_rad_s > self.limits.following_error_rad_s {
            return Err(Fault::FollowingError(Excess {
                node_id: self.node_id,
                what: "velocity",
                value: e_rad_s,
                limit: self.limits.following_error_rad_s,
                unit: "rad/s",
            }));
        }
        Ok(())
    }

    /// Checks a motion's peaks and duration before it starts (`friction_nm`: the friction
    /// the torque budget keeps in reserve).
    pub fn check_motion(
        &self,
        peaks: &Peaks,
        duration_s: f64,
        friction_nm: f64,
    ) -> Result<(), MotionRefused> {
        let l = &self.limits;
        if !(duration_s.is_finite() && duration_s > 0.0 && duration_s <= MAX_DURATION_S) {
            return Err(MotionRefused::DurationOutOfRange { duration_s });
        }
        if !(peaks.vel_rad_s.is_finite() && peaks.vel_rad_s <= l.velocity_rad_s) {
            return Err(MotionRefused::VelocityOverLimit {
                vel_rad_s: peaks.vel_rad_s,
                limit_rad_s: l.velocity_rad_s,
            });
        }
        let torque_nm = self.inertia_kg_m2 * peaks.accel_rad_s2 + friction_nm + self.gravity_nm;
        if !(torque_nm.is_finite() && torque_nm <= self.torque_limit_nm) {
            return Err(MotionRefused::PeakTorqueOverLimit {
                torque_nm,
                accel_rad_s2: peaks.accel_rad_s2,
                limit_nm: self.torque_limit_nm,
            });
        }
        Ok(())
    }

    /// Checks that the loop can render a spring–damper on this joint: the rule that holds for
    /// every law of the gateway ([`check_rate`]), with the spring–damper's bandwidth on the
    /// joint's inertia. Beyond it the sampled loop goes unstable and chatters at the limit.
    pub fn check_impedance(&self, law: &Impedance) -> Result<(), MotionRefused> {
        let bandwidth_hz = law.bandwidth_hz(self.inertia_kg_m2);
        if check_rate(self.rate_hz, bandwidth_hz).is_ok() {
            return Ok(());
        }
        let max_bandwidth_hz = self.rate_hz / MIN_RATE_PER_BANDWIDTH;
        let omega = std::f64::consts::TAU * max_bandwidth_hz;
        Err(MotionRefused::ImpedanceTooStiff {
            stiffness_nm_per_rad: law.stiffness_nm_per_rad,
            damping_nm_s_per_rad: law.damping_nm_s_per_rad,
            bandwidth_hz,
            inertia_kg_m2: self.inertia_kg_m2,
            rate_hz: self.rate_hz,
            max_bandwidth_hz,
            max_stiffness_nm_per_rad: self.inertia_kg_m2 * omega * omega,
            max_damping_nm_s_per_rad: self.inertia_kg_m2 * omega,
        })
    }

    /// Checks a torque setpoint.
    pub fn check_torque(&self, torque_nm: f64) -> Result<(), MotionRefused> {
        if torque_nm.is_finite() && torque_nm.abs() <= self.torque_limit_nm {
            Ok(())
        } else {
            Err(MotionRefused::TorqueOverLimit {
                torque_nm,
                limit_nm: self.torque_limit_nm,
            })
        }
    }

    /// Checks a position setpoint against the present reference (or position).
    pub fn check_position_step(&self, from_rad: f64, to_rad: f64) -> Result<(), MotionRefused> {
        if !to_rad.is_finite() {
            return Err(MotionRefused::PositionNotANumber { q_rad: to_rad });
        }
        if let Some([lo, hi]) = self.limits.position_rad {
            if !(lo..=hi).contains(&to_rad) {
                return Err(MotionRefused::PositionOutOfRange {
                    q_rad: to_rad,
                    min_rad: lo,
                    max_rad: hi,
                });
            }
        }
        let step = (to_rad - from_rad).abs();
        if step > self.limits.following_error_rad {
            return Err(MotionRefused::PositionStepTooLarge {
                q_rad: to_rad,
                step_rad: step,
                limit_rad: self.limits.following_error_rad,
            });
        }
        Ok(())
    }

    /// Checks where a motion that starts at `from_rad` and moves by up to `span_rad` ends up.
    pub fn check_range(&self, from_rad: f64, span: (f64, f64)) -> Result<(), MotionRefused> {
        if let Some([lo, hi]) = self.limits.position_rad {
            let (min, max) = (from_rad + span.0, from_rad + span.1);
            if min < lo || max > hi {
                return Err(MotionRefused::OutsideRange {
                    reach_min_rad: min,
                    reach_max_rad: max,
                    min_rad: lo,
                    max_rad: hi,
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn supervisor() -> Supervisor {
        Supervisor::new(
            3,
            Limits::default(),
            1000.0,
            10.0,
            90.0,
            &crate::model::bench_joint(),
        )
    }

    /// A supervisor fed samples in a row, as a joint feeds it: each good sample is the next
    /// one's previous.
    struct InARow {
        supervisor: Supervisor,
        prev: Option<JointFeedback>,
    }

    impl InARow {
        fn check_sample(
            &mut self,
            fb: &JointFeedback,
            friction_est_nm: f64,
            commanded_nm: f64,
        ) -> Result<(), Fault> {
            let step = self.prev.map(|prev| SampleStep::new(prev, fb));
            self.supervisor
                .check_sample(fb, step.as_ref(), friction_est_nm, commanded_nm)?;
            self.prev = Some(*fb);
            Ok(())
        }
    }

    impl std::ops::Deref for InARow {
        type Target = Supervisor;
        fn deref(&self) -> &Supervisor {
            &self.supervisor
        }
    }

    impl std::ops::DerefMut for InARow {
        fn deref_mut(&mut self) -> &mut Supervisor {
            &mut self.supervisor
        }
    }

    fn in_a_row() -> InARow {
        InARow {
            supervisor: supervisor(),
            prev: None,
        }
    }

    fn assert_implausible(err: &Fault, wanted: &str) {
        assert!(
            matches!(err, Fault::Implausible(Excess { what, .. }) if *what == wanted),
            "{err}"
        );
    }

    fn sample(t_s: f64, q_rad: f64, qd_rad_s: f64) -> JointFeedback {
        JointFeedback {
            t_s,
            rx_s: t_s,
            q_rad,
            qd_rad_s,
            tau_m_nm: 2.0,
            ..JointFeedback::default()
        }
    }

    #[test]
    fn a_drive_loop_setpoint_beyond_the_position_range_or_the_velocity_limit_is_a_fault() {
        let mut s = supervisor();
        s.limits.position_rad = Some([-1.0, 1.0]);
        s.check_setpoint(0.9, 9.9).unwrap();
        for (q_rad, qd_rad_s, what) in [
            (1.1, 0.0, "position setpoint"),
            (-1.1, 0.0, "position setpoint"),
            (0.0, -10.5, "velocity setpoint"),
        ] {
            let e = s.check_setpoint(q_rad, qd_rad_s).unwrap_err();
            assert!(
                matches!(e, Fault::Limit(Excess { what: w, node_id: 3, .. }) if w == what),
                "{e}"
            );
        }
    }

    #[test]
    fn a_rate_below_twenty_times_the_bandwidth_is_refused_naming_both_and_the_minimum() {
        check_rate(200.0, 10.0).unwrap();
        let e = check_rate(100.0, 10.0).unwrap_err();
        assert_eq!(
            e,
            RateTooLow {
                rate_hz: 100.0,
                bandwidth_hz: 10.0,
                min_rate_hz: 200.0
            }
        );
        assert_eq!(
            e.to_string(),
            "rate 100 Hz is too low for the 10 Hz control bandwidth: a sampled loop needs at least 20 × the bandwidth = 200 Hz to stay stable"
        );
        assert!(check_rate(f64::NAN, 10.0).is_err());
        assert!(check_rate(1000.0, f64::NAN).is_err());
    }

    #[test]
    fn the_delay_budget_keeps_thirty_degrees_of_margin() {
        // 0.0625 / f_bw, to three digits.
        assert!((delay_budget_s(10.0) - 6.25e-3).abs() < 0.05e-3);
        assert!((supervisor().max_feedback_age_s() - 5.55e-3).abs() < 0.05e-3);
    }

    #[test]
    fn a_smooth_motion_passes_and_a_corrupted_sample_does_not() {
        let mut s = in_a_row();
        for k in 0..100 {
            let t = f64::from(k) * 1e-3;
            s.check_sample(&sample(t, 0.5 * t, 0.5), 2.0, 0.0).unwrap();
        }
        let err = s
            .check_sample(&sample(0.1, 3.9e9, 0.5), 2.0, 0.0)
            .unwrap_err();
        assert_implausible(&err, "position jump");
        // 2 N·m of motor torque and 2 N·m of friction (+3 of margin) move 0.7 × 0.3 kg·m² by
        // at most 33 rad/s²: 0.033 rad/s in 1 ms, plus 0.02 of noise.
        let err = s
            .check_sample(&sample(0.1, 0.05, 0.56), 2.0, 0.0)
            .unwrap_err();
        assert!(
            matches!(
                err,
                Fault::Implausible(Excess { what, value, limit, .. })
                    if what.starts_with("velocity change")
                        && (value - 0.06).abs() < 1e-9
                        && (limit - 0.0533).abs() < 1e-3
            ),
            "{err}"
        );
        // 20 N·m can do it.
        let mut pushed = sample(0.1, 0.05, 0.56);
        pushed.tau_m_nm = 20.0;
        s.check_sample(&pushed, 2.0, 0.0).unwrap();
        let mut torque = sample(0.101, 0.0503, 0.56);
        torque.tau_m_nm = 1e6;
        let err = s.check_sample(&torque, 2.0, 0.0).unwrap_err();
        assert_implausible(&err, "motor torque");
    }

    /// Drive samples 1 ms apart at 0.58 rad/s, stamped as they arrived: on time, then held up
    /// for 4.9 ms and delivered as a burst 0.35, 0.16 and 0.16 ms apart (as a socketcand
    /// server in a VM delivered them). `jump` is added to the position of the burst's second
    /// sample.
    fn burst_after_a_gap(jump_rad: f64) -> Result<(), Fault> {
        let mut s = in_a_row();
        let v = 0.58;
        let stamps_s = [
            0.001, 0.002, 0.003, 0.0079, 0.00825, 0.00841, 0.00857, 0.0096,
        ];
        for (k, t_s) in stamps_s.into_iter().enumerate() {
            let mut q_rad = v * 1e-3 * (k as f64 + 1.0);
            if k == 4 {
                q_rad += jump_rad;
            }
            s.check_sample(&sample(t_s, q_rad, v), 2.0, 0.0)?;
        }
        Ok(())
    }

    #[test]
    fn a_burst_after_a_gap_is_no_fault_but_a_real_jump_in_it_is() {
        burst_after_a_gap(0.0).unwrap();
        let err = burst_after_a_gap(0.005).unwrap_err();
        assert_implausible(&err, "position jump");
    }

    #[test]
    fn the_measured_torque_must_lie_near_the_span_of_the_recent_commands() {
        let s = supervisor();
        // A step has just begun: the drive still applies the earlier commands.
        s.check_torque_tracking(0.1, &[6.4, 0.0, 0.0, 0.0]).unwrap();
        s.check_torque_tracking(3.0, &[6.4, 0.0, 0.0, 0.0]).unwrap();
        // A drive that disarmed shows zero against four commands of 6 N·m: 6 away, 4.2 allowed.
        let err = s.check_torque_tracking(0.0, &[6.0; 4]).unwrap_err();
        assert!(
            matches!(err, Fault::Implausible(Excess { value, limit, .. }) if value == 6.0 && (limit - 4.2).abs() < 1e-12),
            "{err}"
        );
        assert!(
            s.check_torque_tracking(100.0, &[6.4, 0.0, 0.0, 0.0])
                .is_err()
        );
        assert!(s.check_torque_tracking(-3.1, &[0.0; 4]).is_err());
    }

    #[test]
    fn limits_age_and_following_error_name_their_bound() {
        let mut s = in_a_row();
        let err = s
            .check_sample(&sample(0.0, 0.0, 12.0), 0.0, 0.0)
            .unwrap_err();
        assert_eq!(
            err.to_string(),
            "node 3: velocity = 12 rad/s is outside the limit 10 rad/s"
        );
        // A sample 10 ms old (5.55 ms allowed) is skipped; three in a row are a fault, and a
        // fresh one in between starts the count again.
        let old = sample(0.0, 0.0, 0.0);
        assert_eq!(s.check_age(&old, 0.01).unwrap(), Freshness::Stale);
        assert_eq!(s.check_age(&old, 0.01).unwrap(), Freshness::Stale);
        assert_eq!(s.check_age(&old, 0.001).unwrap(), Freshness::Fresh);
        assert_eq!(s.check_age(&old, 0.01).unwrap(), Freshness::Stale);
        assert_eq!(s.check_age(&old, 0.01).unwrap(), Freshness::Stale);
        let err = s.check_age(&old, 0.01).unwrap_err();
        assert!(matches!(err, Fault::FeedbackAge { .. }), "{err}");
        let fb = sample(1.0, 0.0, 0.0);
        s.check_following(&fb, 0.04, 0.9).unwrap();
        assert!(s.check_following(&fb, 0.06, 0.0).is_err());
        assert!(s.check_following(&fb, 0.0, 1.1).is_err());
        s.reference_jumped(0.99);
        s.check_following(&fb, 0.0, 6.0).unwrap();
    }

    #[test]
    fn motions_beyond_the_limits_are_refused_before_they_start() {
        let s = supervisor();
        let fast = Peaks {
            vel_rad_s: 100.0,
            ..Peaks::default()
        };
        let err = s.check_motion(&fast, 3.0, 2.5).unwrap_err().to_string();
        assert!(
            err.contains("peak velocity 100 rad/s") && err.contains("limit 10 rad/s"),
            "{err}"
        );
        // A value far out of range reads in its shortest form, not as 300 digits.
        let absurd = Peaks {
            vel_rad_s: 1e300,
            ..Peaks::default()
        };
        let err = s.check_motion(&absurd, 3.0, 2.5).unwrap_err().to_string();
        assert!(err.contains("peak velocity 1e300 rad/s"), "{err}");
        let hard = Peaks {
            vel_rad_s: 1.0,
            accel_rad_s2: 1000.0,
            vel_jump_rad_s: 0.0,
        };
        assert!(s.check_motion(&hard, 3.0, 2.5).is_err());
        assert!(s.check_motion(&Peaks::default(), 1e9, 0.0).is_err());
        assert!(s.check_motion(&Peaks::default(), 3.0, 0.0).is_ok());
        assert!(s.check_torque(1e40).is_err());
        assert!(s.check_position_step(0.0, 0.5).is_err());
    }
}
