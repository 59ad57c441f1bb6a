//! Reference trajectories of one joint in link-side rad, rad/s and rad/s².
//!
//! Every trajectory starts from `q = 0` at `t = 0`; the caller adds the joint's starting angle.
//! Before `t = 0` every trajectory holds `q = 0` at rest.

use std::f64::consts::{PI, TAU};

use nalgebra::Vector1;
use serde::{Deserialize, Serialize};

use crate::controller::Reference;

/// How long a step experiment records after the step is complete, in s.
pub const STEP_RECORD_S: f64 = 1.0;
/// The start of a sinusoid the metrics skip (the observer and loop settling), in s.
pub const SINE_SKIP_S: f64 = 1.0;
/// Periods of a sinusoid recorded after [`SINE_SKIP_S`].
pub const SINE_RECORD_PERIODS: f64 = 5.0;
/// How long [`Trajectory::Hold`] suggests to record, in s.
pub const HOLD_RECORD_S: f64 = 1.0;

/// A 1-DOF reference.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Trajectory {
    /// A velocity step from rest to `vel_rad_s` at `start_s`, tracked as the position ramp
    /// `q_d = ∫v_d dt`. `ramp_s > 0` ramps the velocity linearly (constant `q̈_d = v/ramp_s`);
    /// `ramp_s = 0` is an ideal step, whose impulsive `q̈_d` is left out (the position loop sees
    /// the velocity error jump instead).
    VelocityStep {
        /// Final velocity in rad/s.
        vel_rad_s: f64,
        /// Duration of the velocity ramp in s (0 = ideal step).
        ramp_s: f64,
        /// Time of the step in s.
        start_s: f64,
    },
    /// The position sinusoid `q_d = A·sin(2πft)`; the velocity amplitude is `2πfA`, reached
    /// at once at `t = 0` (metrics skip the first [`SINE_SKIP_S`]).
    Sine {
        /// Amplitude `A` in rad.
        amplitude_rad: f64,
        /// Frequency `f` in Hz.
        frequency_hz: f64,
    },
    /// The sinusoid that starts at rest, `q_d = A·(1 − cos 2πft)`: it swings between 0 and `2A`
    /// with the velocity amplitude `2πfA`, and its velocity does not jump at `t = 0` (an arm's
    /// joints then start together without a jolt through the coupling).
    SineFromRest {
        /// Amplitude `A` in rad.
        amplitude_rad: f64,
        /// Frequency `f` in Hz.
        frequency_hz: f64,
    },
    /// Constant-velocity plateaus for friction identification: from rest, each velocity in
    /// turn is reached by a raised-cosine velocity blend of `ramp_s` (continuous `q̈_d`) and held
    /// for `dwell_s`; a final blend returns to rest. The first `settle_s` of each dwell are left
    /// out of [`plateau_windows`](Trajectory::plateau_windows) for the loop to settle.
    Plateaus {
        /// Plateau velocities in rad/s, in order.
        velocities_rad_s: Vec<f64>,
        /// Time at each velocity in s.
        dwell_s: f64,
        /// Duration of each transition in s.
        ramp_s: f64,
        /// Start of each dwell excluded from its window, in s.
        settle_s: f64,
    },
    /// A smooth move by `delta_rad` in `duration_s`: raised-cosine velocity blends over the
    /// first and the last quarter, constant velocity between; at rest afterwards.
    Move {
        /// Distance to move, rad (signed).
        delta_rad: f64,
        /// Time for the move, s.
        duration_s: f64,
    },
    /// Hold `q = 0`.
    Hold,
}

/// The largest reference values of a trajectory, for the checks before any motion.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Peaks {
    /// Largest |q̇_d|, rad/s.
    pub vel_rad_s: f64,
    /// Largest |q̈_d|, rad/s².
    pub accel_rad_s2: f64,
    /// Largest jump of q̇_d (an ideal step, the start of a sinusoid), rad/s.
    pub vel_jump_rad_s: f64,
}

/// An invalid trajectory parameter; the message names it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    /// A parameter is out of its range.
    #[error("trajectory: `{key}` must be {expected}, got {}", canjoint_protocol::Shortest(*value))]
    OutOfRange {
        /// Parameter name.
        key: &'static str,
        /// The allowed range in words.
        expected: &'static str,
        /// The offending value.
        value: f64,
    },
    /// No plateau velocities were given.
    #[error("trajectory: `velocities_rad_s` must not be empty")]
    NoPlateaus,
}

impl Trajectory {
    /// Plateaus `+v₁, −v₁, +v₂, −v₂, …` for identifying Coulomb + viscous friction (both
    /// directions at every speed, so the joint ends near where it started).
    pub fn identification(speeds_rad_s: &[f64], dwell_s: f64, ramp_s: f64, settle_s: f64) -> Self {
        Trajectory::Plateaus {
            velocities_rad_s: speeds_rad_s.iter().flat_map(|v| [*v, -*v]).collect(),
            dwell_s,
            ramp_s,
            settle_s,
        }
    }

    /// Checks every parameter; the error names the offending key.
    pub fn validate(&self) -> Result<(), TrajectoryError> {
        match self {
            Trajectory::VelocityStep {
                vel_rad_s,
                ramp_s,
                start_s,
            } => {
                check("vel_rad_s", *vel_rad_s, "finite and non-zero", |v| {
                    v.is_finite() && v != 0.0
                })?;
                check("ramp_s", *ramp_s, "finite and >= 0", non_negative)?;
                check("start_s", *start_s, "finite and >= 0", non_negative)
            }
            Trajectory::Sine {
                amplitude_rad,
                frequency_hz,
            }
            | Trajectory::SineFromRest {
                amplitude_rad,
                frequency_hz,
            } => {
                check("amplitude_rad", *amplitude_rad, "finite and > 0", positive)?;
                check("frequency_hz", *frequency_hz, "finite and > 0", positive)
            }
            Trajectory::Plateaus {
                velocities_rad_s,
                dwell_s,
                ramp_s,
                settle_s,
            } => {
                if velocities_rad_s.is_empty() {
                    return Err(TrajectoryError::NoPlateaus);
                }
                for v in velocities_rad_s {
                    check("velocities_rad_s", *v, "finite", f64::is_finite)?;
                }
                check("dwell_s", *dwell_s, "finite and > 0", positive)?;
                check("ramp_s", *ramp_s, "finite and >= 0", non_negative)?;
                check("settle_s", *settle_s, "in [0, dwell_s)", |s| {
                    non_negative(s) && s < *dwell_s
                })
            }
            Trajectory::Move {
                delta_rad,
                duration_s,
            } => {
                check("delta_rad", *delta_rad, "finite", f64::is_finite)?;
                check("duration_s", *duration_s, "finite and > 0", positive)
            }
            Trajectory::Hold => Ok(()),
        }
    }

    /// The largest reference velocity, acceleration and velocity jump (call after
    /// [`validate`](Self::validate)).
    pub fn peaks(&self) -> Peaks {
        match self {
            Trajectory::VelocityStep {
                vel_rad_s, ramp_s, ..
            } => Peaks {
                vel_rad_s: vel_rad_s.abs(),
                accel_rad_s2: if *ramp_s > 0.0 {
                    vel_rad_s.abs() / ramp_s
                } else {
                    0.0
                },
                vel_jump_rad_s: if *ramp_s > 0.0 { 0.0 } else { vel_rad_s.abs() },
            },
            Trajectory::Sine {
                amplitude_rad,
                frequency_hz,
            } => sine_peaks(*amplitude_rad, *frequency_hz, true),
            Trajectory::SineFromRest {
                amplitude_rad,
                frequency_hz,
            } => sine_peaks(*amplitude_rad, *frequency_hz, false),
            Trajectory::Plateaus {
                velocities_rad_s,
                ramp_s,
                ..
            } => {
                let mut from = 0.0_f64;
                let mut peaks = Peaks::default();
                for &to in velocities_rad_s.iter().chain(std::iter::once(&0.0)) {
                    let dv = (to - from).abs();
                    peaks.vel_rad_s = peaks.vel_rad_s.max(to.abs());
                    if *ramp_s > 0.0 {
                        peaks.accel_rad_s2 = peaks.accel_rad_s2.max(0.5 * dv * PI / ramp_s);
                    } else {
                        peaks.vel_jump_rad_s = peaks.vel_jump_rad_s.max(dv);
                    }
                    from = to;
                }
                peaks
            }
            Trajectory::Move {
                delta_rad,
                duration_s,
            } => {
                let (blend_s, cruise_rad_s) = move_profile(*delta_rad, *duration_s);
                Peaks {
                    vel_rad_s: cruise_rad_s.abs(),
                    accel_rad_s2: 0.5 * cruise_rad_s.abs() * PI / blend_s,
                    vel_jump_rad_s: 0.0,
                }
            }
            Trajectory::Hold => Peaks::default(),
        }
    }

    /// The desired `(q, q̇, q̈)` at `t_s`.
    pub fn reference(&self, t_s: f64) -> Reference<1> {
        let (q, v, a) = if t_s <= 0.0 {
            (0.0, 0.0, 0.0)
        } else {
            match self {
                Trajectory::VelocityStep {
                    vel_rad_s,
                    ramp_s,
                    start_s,
                } => velocity_step(*vel_rad_s, *ramp_s, t_s - start_s),
                Trajectory::Sine {
                    amplitude_rad,
                    frequency_hz,
                } => {
                    let w = TAU * frequency_hz;
                    let (s, c) = (w * t_s).sin_cos();
                    (
                        amplitude_rad * s,
                        amplitude_rad * w * c,
                        -amplitude_rad * w * w * s,
                    )
                }
                Trajectory::SineFromRest {
                    amplitude_rad,
                    frequency_hz,
                } => {
                    let w = TAU * frequency_hz;
                    let (s, c) = (w * t_s).sin_cos();
                    (
                        amplitude_rad * (1.0 - c),
                        amplitude_rad * w * s,
                        amplitude_rad * w * w * c,
                    )
                }
                Trajectory::Plateaus {
                    velocities_rad_s,
                    dwell_s,
                    ramp_s,
                    ..
                } => plateaus(velocities_rad_s, *dwell_s, *ramp_s, t_s),
                Trajectory::Move {
                    delta_rad,
                    duration_s,
                } => move_to(*delta_rad, *duration_s, t_s),
                Trajectory::Hold => (0.0, 0.0, 0.0),
            }
        };
        Reference {
            q_rad: Vector1::new(q),
            qd_rad_s: Vector1::new(v),
            qdd_rad_s2: Vector1::new(a),
        }
    }

    /// A sensible experiment length in s: a step plus [`STEP_RECORD_S`]; [`SINE_SKIP_S`] plus
    /// [`SINE_RECORD_PERIODS`] periods; the whole plateau sequence back to rest;
    /// [`HOLD_RECORD_S`] for a hold.
    pub fn duration_hint_s(&self) -> f64 {
        match self {
            Trajectory::VelocityStep {
                ramp_s, start_s, ..
            } => start_s + ramp_s + STEP_RECORD_S,
            Trajectory::Sine { frequency_hz, .. }
            | Trajectory::SineFromRest { frequency_hz, .. } => {
                SINE_SKIP_S + SINE_RECORD_PERIODS / frequency_hz
            }
            Trajectory::Plateaus {
                velocities_rad_s,
                dwell_s,
                ramp_s,
                ..
            } => velocities_rad_s.len() as f64 * (ramp_s + dwell_s) + ramp_s,
            Trajectory::Move { duration_s, .. } => *duration_s,
            Trajectory::Hold => HOLD_RECORD_S,
        }
    }

    /// The settled part of each plateau as `(t_start_s, t_end_s, vel_rad_s)`; empty for
    /// trajectories other than [`Trajectory::Plateaus`].
    pub fn plateau_windows(&self) -> Vec<(f64, f64, f64)> {
        match self {
            Trajectory::Plateaus {
                velocities_rad_s,
                dwell_s,
                ramp_s,
                settle_s,
            } => velocities_rad_s
                .iter()
                .enumerate()
                .map(|(i, v)| {
                    let dwell_start_s = i as f64 * (ramp_s + dwell_s) + ramp_s;
                    (dwell_start_s + settle_s, dwell_start_s + dwell_s, *v)
                })
                .collect(),
            _ => Vec::new(),
        }
    }
}

fn velocity_step(vel_rad_s: f64, ramp_s: f64, since_step_s: f64) -> (f64, f64, f64) {
    if since_step_s <= 0.0 {
        (0.0, 0.0, 0.0)
    } else if since_step_s < ramp_s {
        let acc = vel_rad_s / ramp_s;
        (
            0.5 * acc * since_step_s * since_step_s,
            acc * since_step_s,
            acc,
        )
    } else {
        (vel_rad_s * (since_step_s - 0.5 * ramp_s), vel_rad_s, 0.0)
    }
}

/// Walks the plateau sequence (blend, dwell, blend, dwell, …, final blend to rest).
fn plateaus(velocities_rad_s: &[f64], dwell_s: f64, ramp_s: f64, t_s: f64) -> (f64, f64, f64) {
    let (mut start_s, mut q, mut from) = (0.0, 0.0, 0.0);
    let targets = velocities_rad_s.iter().copied().chain(std::iter::once(0.0));
    for (i, to) in targets.enumerate() {
        if t_s < start_s + ramp_s {
            let (dq, v, a) = blend(from, to, ramp_s, t_s - start_s);
            return (q + dq, v, a);
        }
        q += 0.5 * (from + to) * ramp_s;
        start_s += ramp_s;
        if i == velocities_rad_s.len() {
            break;
        }
        if t_s < start_s + dwell_s {
            return (q + to * (t_s - start_s), to, 0.0);
        }
        q += to * dwell_s;
        start_s += dwell_s;
        from = to;
    }
    (q, 0.0, 0.0)
}

/// The blend time and cruise velocity of a move by `delta_rad` in `duration_s`.
fn move_profile(delta_rad: f64, duration_s: f64) -> (f64, f64) {
    let blend_s = 0.25 * duration_s;
    (blend_s, delta_rad / (duration_s - blend_s))
}

/// A move: blend up, cruise, blend down, rest.
fn move_to(delta_rad: f64, duration_s: f64, t_s: f64) -> (f64, f64, f64) {
    let (blend_s, v) = move_profile(delta_rad, duration_s);
    let cruise_end_s = duration_s - blend_s;
    if t_s < blend_s {
        blend(0.0, v, blend_s, t_s)
    } else if t_s < cruise_end_s {
        (0.5 * v * blend_s + v * (t_s - blend_s), v, 0.0)
    } else if t_s < duration_s {
        let (dq, vel, acc) = blend(v, 0.0, blend_s, t_s - cruise_end_s);
        (
            0.5 * v * blend_s + v * (cruise_end_s - blend_s) + dq,
            vel,
            acc,
        )
    } else {
        (delta_rad, 0.0, 0.0)
    }
}

/// Raised-cosine velocity blend from `from` to `to` over `ramp_s`, `tau_s` into it:
/// displacement, velocity, acceleration.
fn blend(from: f64, to: f64, ramp_s: f64, tau_s: f64) -> (f64, f64, f64) {
    let dv = to - from;
    let (s, c) = (PI * tau_s / ramp_s).sin_cos();
    (
        from * tau_s + 0.5 * dv * (tau_s - ramp_s / PI * s),
        from + 0.5 * dv * (1.0 - c),
        0.5 * dv * PI / ramp_s * s,
    )
}

fn non_negative(x: f64) -> bool {
    x.is_finite() && x >= 0.0
}

fn positive(x: f64) -> bool {
    x.is_finite() && x > 0.0
}

fn check(
    key: &'static str,
    value: f64,
    expected: &'static str,
    ok: impl Fn(f64) -> bool,
) -> Result<(), TrajectoryError> {
    if ok(value) {
        Ok(())
    } else {
        Err(TrajectoryError::OutOfRange {
            key,
            expected,
            value,
        })
    }
}

/// A sinusoid's peaks; `jumps` when it starts at its peak velocity rather than from rest.
fn sine_peaks(amplitude_rad: f64, frequency_hz: f64, jumps: bool) -> Peaks {
    let w = TAU * frequency_hz;
    let vel_rad_s = amplitude_rad.abs() * w;
    Peaks {
        vel_rad_s,
        accel_rad_s2: vel_rad_s * w,
        vel_jump_rad_s: if jumps { vel_rad_s } else { 0.0 },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `q` must be the integral of `q̇` and, where `q̈` is continuous (`smooth`), `q̇` the
    /// integral of `q̈` (midpoint rule).
    fn assert_consistent(traj: &Trajectory, end_s: f64, smooth: bool) {
        let dt = 1e-4;
        let mut prev = traj.reference(0.0);
        let mut t = 0.0;
        while t < end_s {
            let mid = traj.reference(t + 0.5 * dt);
            let next = traj.reference(t + dt);
            let dq = next.q_rad[0] - prev.q_rad[0];
            let dv = next.qd_rad_s[0] - prev.qd_rad_s[0];
            assert!(
                (dq - mid.qd_rad_s[0] * dt).abs() < 1e-7,
                "{traj:?} q at {t}"
            );
            if smooth && t > dt {
                assert!(
                    (dv - mid.qdd_rad_s2[0] * dt).abs() < 1e-6,
                    "{traj:?} v at {t}"
                );
            }
            prev = next;
            t += dt;
        }
    }

    #[test]
    fn velocity_step_is_a_position_ramp() {
        let step = Trajectory::VelocityStep {
            vel_rad_s: 0.5,
            ramp_s: 0.0,
            start_s: 0.1,
        };
        assert_eq!(step.reference(0.05).q_rad[0], 0.0);
        let r = step.reference(1.1);
        assert!((r.q_rad[0] - 0.5).abs() < 1e-12);
        assert_eq!(r.qd_rad_s[0], 0.5);
        assert_eq!(r.qdd_rad_s2[0], 0.0);
        assert!((step.duration_hint_s() - 1.1).abs() < 1e-12);

        let ramped = Trajectory::VelocityStep {
            vel_rad_s: -1.0,
            ramp_s: 0.02,
            start_s: 0.1,
        };
        let mid = ramped.reference(0.11);
        assert!((mid.qd_rad_s[0] + 0.5).abs() < 1e-9);
        assert!((mid.qdd_rad_s2[0] + 50.0).abs() < 1e-9);
        assert!((ramped.reference(1.12).q_rad[0] + 1.01).abs() < 1e-9);
        assert_consistent(&ramped, 0.3, false);
    }

    #[test]
    fn sine_is_a_position_sinusoid() {
        let sine = Trajectory::Sine {
            amplitude_rad: 0.5,
            frequency_hz: 1.0,
        };
        let quarter = sine.reference(0.25);
        assert!((quarter.q_rad[0] - 0.5).abs() < 1e-12);
        assert!(quarter.qd_rad_s[0].abs() < 1e-12);
        assert!((quarter.qdd_rad_s2[0] + 0.5 * TAU * TAU).abs() < 1e-9);
        assert!((sine.reference(1e-9).qd_rad_s[0] - 0.5 * TAU).abs() < 1e-6);
        assert_eq!(sine.duration_hint_s(), 6.0);
        assert_consistent(&sine, 1.0, true);
    }

    #[test]
    fn plateaus_hold_each_velocity_and_end_at_rest() {
        let traj = Trajectory::identification(&[0.1, 0.5], 1.0, 0.2, 0.3);
        assert_eq!(traj.validate(), Ok(()));
        let windows = traj.plateau_windows();
        assert_eq!(windows.len(), 4);
        for (start_s, end_s, vel) in &windows {
            assert!((end_s - start_s - 0.7).abs() < 1e-12);
            for t in [*start_s, 0.5 * (start_s + end_s), end_s - 1e-9] {
                let r = traj.reference(t);
                assert!((r.qd_rad_s[0] - vel).abs() < 1e-12, "t {t}");
                assert_eq!(r.qdd_rad_s2[0], 0.0);
            }
        }
        assert_eq!(
            windows.iter().map(|w| w.2).collect::<Vec<_>>(),
            vec![0.1, -0.1, 0.5, -0.5]
        );
        let end_s = traj.duration_hint_s();
        assert!((end_s - (4.0 * 1.2 + 0.2)).abs() < 1e-12);
        let rest = traj.reference(end_s + 1.0);
        assert_eq!((rest.qd_rad_s[0], rest.qdd_rad_s2[0]), (0.0, 0.0));
        // ±v at every speed: back where it started.
        assert!(rest.q_rad[0].abs() < 1e-12);
        assert!((traj.reference(end_s).q_rad[0] - rest.q_rad[0]).abs() < 1e-12);
        assert_consistent(&traj, end_s + 0.1, true);
    }

    #[test]
    fn a_move_arrives_at_rest_and_its_peaks_bound_it() {
        let traj = Trajectory::Move {
            delta_rad: -0.6,
            duration_s: 2.0,
        };
        assert_eq!(traj.validate(), Ok(()));
        assert_consistent(&traj, 2.5, true);
        let end = traj.reference(2.0);
        assert!((end.q_rad[0] + 0.6).abs() < 1e-12 && end.qd_rad_s[0].abs() < 1e-12);
        let peaks = traj.peaks();
        let (mut vel, mut acc) = (0.0f64, 0.0f64);
        for k in 0..=20_000 {
            let r = traj.reference(f64::from(k) * 1e-4);
            vel = vel.max(r.qd_rad_s[0].abs());
            acc = acc.max(r.qdd_rad_s2[0].abs());
        }
        assert!((vel - peaks.vel_rad_s).abs() < 1e-6, "{vel} vs {peaks:?}");
        assert!(
            (acc - peaks.accel_rad_s2).abs() < 1e-3,
            "{acc} vs {peaks:?}"
        );
        assert_eq!(peaks.vel_jump_rad_s, 0.0);
        let sine = Trajectory::Sine {
            amplitude_rad: 0.5,
            frequency_hz: 1.0,
        };
        assert!((sine.peaks().vel_jump_rad_s - PI).abs() < 1e-12);
    }

    #[test]
    fn hold_and_time_before_zero_are_at_rest() {
        let r = Trajectory::Hold.reference(3.0);
        assert_eq!((r.q_rad[0], r.qd_rad_s[0]), (0.0, 0.0));
        let sine = Trajectory::Sine {
            amplitude_rad: 1.0,
            frequency_hz: 2.0,
        };
        assert_eq!(sine.reference(-1.0).q_rad[0], 0.0);
        assert!(Trajectory::Hold.plateau_windows().is_empty());
    }

    #[test]
    fn validate_names_the_key() {
        let bad = [
            (
                Trajectory::Sine {
                    amplitude_rad: 0.1,
                    frequency_hz: 0.0,
                },
                "frequency_hz",
            ),
            (
                Trajectory::VelocityStep {
                    vel_rad_s: f64::NAN,
                    ramp_s: 0.0,
                    start_s: 0.0,
                },
                "vel_rad_s",
            ),
            (
                Trajectory::identification(&[0.1], 1.0, 0.1, 1.0),
                "settle_s",
            ),
            (Trajectory::identification(&[0.1], 1.0, -0.1, 0.0), "ramp_s"),
        ];
        for (traj, key) in bad {
            assert!(
                traj.validate().unwrap_err().to_string().contains(key),
                "{key}"
            );
        }
        assert_eq!(
            Trajectory::identification(&[], 1.0, 0.1, 0.0).validate(),
            Err(TrajectoryError::NoPlateaus)
        );
    }

    #[test]
    fn serialises_with_a_kind_tag() {
        let sine = Trajectory::Sine {
            amplitude_rad: 0.1,
            frequency_hz: 0.5,
        };
        let json = serde_json::to_string(&sine).unwrap();
        assert_eq!(
            json,
            r#"{"kind":"sine","amplitude_rad":0.1,"frequency_hz":0.5}"#
        );
        assert_eq!(serde_json::from_str::<Trajectory>(&json).unwrap(), sine);
    }
}
