//! `compare`: the paper's table. Low- and high-velocity steps and sinusoids, with and without
//! payload, each run with no compensation, the Coulomb + viscous model, the observer, and the
//! drive's own cascaded position controller (what an ODrive user would do instead). The
//! settings are the reference settings of the paper's experiments (a critically damped PD at
//! 10 Hz, 1 kHz, K_μ = 100 1/s): the improvement figures mean something only against a
//! controller a careful user would pick without compensation.

use std::fmt::Write as _;

use serde::Serialize;

use crate::controller::Compensation;
use crate::friction_model::CoulombViscous;
use crate::metrics;
use crate::trajectory::Trajectory;

use super::evaluate::{RunMetrics, step_metrics, tracking_metrics};
use super::external_torque::ExternalTorqueSummary;
use super::run::{LoopOwner, RunSpec};
use crate::metrics::FrictionScore;
use crate::rig::{Bench, RigError};

/// Payload of the paper's payload runs, kg (at the plant's payload arm, 0.3 m by default).
pub const PAYLOAD_KG: f64 = 2.0;
/// Length of a step run, s.
pub const STEP_DURATION_S: f64 = 2.0;
/// Length of a sinusoid run, s.
pub const SINE_DURATION_S: f64 = 6.0;
/// Start of a sinusoid skipped by the metrics, s.
pub const SINE_SKIP_S: f64 = 1.0;

/// One motion of the table.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Motion {
    /// Velocity step from rest (tracked as a position ramp).
    Step {
        /// Step velocity, rad/s.
        vel_rad_s: f64,
    },
    /// Position sinusoid `A·sin(2πft)`.
    Sine {
        /// Amplitude, rad.
        amplitude_rad: f64,
        /// Frequency, Hz.
        frequency_hz: f64,
    },
}

/// One case: a motion and a payload.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CompareCase {
    /// E.g. `sine-low-payload`.
    pub label: String,
    /// `low` or `high` velocity.
    pub band: &'static str,
    /// The motion.
    pub motion: Motion,
    /// Payload, kg.
    pub payload_kg: f64,
}

/// Scheduled observer gain near reversals used by the `observer+` mode, 1/s.
///
/// The observer closes a loop of its own through the joint: with the model's inertia `Ĵ` off
/// from the true `J`, or the motor's `K_t` `1/k` times the one the drive and the gateway use,
/// its estimate carries `(J − Ĵ/k)·q̈`, an acceleration feedback at the observer's bandwidth
/// that the loop's delay (sampling, current loop, the drive's velocity PLL) can make ring.
/// 200 1/s is the largest of 200, 250, 300, 350, 400 and 500 with which no `observer+` run of
/// `compare --mismatch` stops and it keeps ≥ 80 % of its improvement on the sinusoids (every
/// one with the `K_t` error in the motor, those without payload with it in the gateway). 500
/// gains up to 17 points with the right model, and stops with the inertia 20 % and `K_t`
/// 10 % off.
pub const DEFAULT_REVERSAL_K_MU_PER_S: f64 = 200.0;

/// The modes compared, in table order: name, who closes the loop, whether K_μ is scheduled.
/// `observer` is the paper's plain method; `observer+` adds K_μ scheduling near reversals;
/// `model+observer` adds the observer's estimate of what the model misses to the model. The
/// `drive` rows run the same compensations through the drive's own position loop: the drive
/// tracks the reference with its gains, and the compensation goes into its torque feed-forward.
pub const MODES: [(&str, LoopOwner, bool); 10] = [
    ("none", LoopOwner::Gateway(Compensation::None), false),
    ("model", LoopOwner::Gateway(Compensation::Model), false),
    (
        "model+observer",
        LoopOwner::Gateway(Compensation::ModelObserver),
        false,
    ),
    (
        "observer",
        LoopOwner::Gateway(Compensation::Observer),
        false,
    ),
    (
        "observer+",
        LoopOwner::Gateway(Compensation::Observer),
        true,
    ),
    ("drive", LoopOwner::Drive(Compensation::None), false),
    ("drive+model", LoopOwner::Drive(Compensation::Model), false),
    (
        "drive+model+observer",
        LoopOwner::Drive(Compensation::ModelObserver),
        false,
    ),
    (
        "drive+observer",
        LoopOwner::Drive(Compensation::Observer),
        false,
    ),
    (
        "drive+observer+",
        LoopOwner::Drive(Compensation::Observer),
        true,
    ),
];

/// One (case, mode) result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CompareRow {
    /// Case label.
    pub case: String,
    /// `low` / `high`.
    pub band: &'static str,
    /// Payload, kg.
    pub payload_kg: f64,
    /// `none`, `model`, `observer` or `drive`.
    pub mode: &'static str,
    /// Velocity-step 10–90 % rise time, s (steps only).
    pub rise_time_s: Option<f64>,
    /// Rise time saved against `none`, ms (steps only; positive = faster).
    pub rise_time_gain_ms: Option<f64>,
    /// RMS velocity error, rad/s.
    pub rms_vel_error_rad_s: f64,
    /// RMS position error, rad.
    pub rms_pos_error_rad: f64,
    /// 100·(RMS_none − RMS_mode)/RMS_none of the velocity error, %.
    pub vel_improvement_pct: f64,
    /// The same for the position error, %.
    pub pos_improvement_pct: f64,
    /// RMSE of the applied friction compensation vs the true friction, N·m (model / observer).
    pub compensation_rmse_nm: Option<f64>,
    /// RMSE of the observer's estimate vs the true friction, N·m.
    pub observer_rmse_nm: Option<f64>,
    /// RMSE of the Coulomb + viscous model at the measured velocity on the same motion, N·m.
    pub model_estimate_rmse_nm: Option<f64>,
    /// The external-torque estimate and the collision detector over the run.
    pub external_torque: ExternalTorqueSummary,
    /// The fault, if the run stopped early.
    pub fault: Option<String>,
}

/// The whole table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CompareReport {
    /// K_μ of the observer runs, 1/s.
    pub k_mu_per_s: f64,
    /// K_μ near reversals in the `observer+` runs, 1/s.
    pub reversal_k_mu_per_s: f64,
    /// The Coulomb + viscous model used by `model` and `model+observer`.
    pub friction_model: CoulombViscous,
    /// Whether the runs were on the realistic plant (warm, worn, rippled). Where the model
    /// came from (identified on the plain joint, or configured) is the caller's to say.
    pub realistic: bool,
    /// Every row.
    pub rows: Vec<CompareRow>,
}

/// The figures of one run that the table shows.
struct Summary {
    rise_time_s: Option<f64>,
    rms_vel: f64,
    rms_pos: f64,
    observer: Option<FrictionScore>,
    applied: Option<FrictionScore>,
    model: Option<FrictionScore>,
}

impl Summary {
    /// From a run's metrics; `motion` picks (rise time, RMS velocity, RMS position error).
    fn of<M>(
        metrics: Option<RunMetrics<M>>,
        motion: impl Fn(&M) -> (Option<f64>, f64, f64),
    ) -> Self {
        match metrics {
            Some(m) => {
                let (rise_time_s, rms_vel, rms_pos) = motion(&m.motion);
                Summary {
                    rise_time_s,
                    rms_vel,
                    rms_pos,
                    observer: m.observer_friction,
                    applied: m.compensation_friction,
                    model: m.model_friction,
                }
            }
            None => Summary {
                rise_time_s: None,
                rms_vel: f64::NAN,
                rms_pos: f64::NAN,
                observer: None,
                applied: None,
                model: None,
            },
        }
    }
}

/// The paper's cases; `payloads` chooses which payloads are run.
pub fn default_cases(payloads: &[f64]) -> Vec<CompareCase> {
    let motions = [
        ("step-0.05", "low", Motion::Step { vel_rad_s: 0.05 }),
        ("step-0.1", "low", Motion::Step { vel_rad_s: 0.1 }),
        ("step-0.5", "high", Motion::Step { vel_rad_s: 0.5 }),
        ("step-1.0", "high", Motion::Step { vel_rad_s: 1.0 }),
        (
            "sine-low",
            "low",
            Motion::Sine {
                amplitude_rad: 0.1,
                frequency_hz: 0.5,
            },
        ),
        (
            "sine-high",
            "high",
            Motion::Sine {
                amplitude_rad: 0.5,
                frequency_hz: 1.0,
            },
        ),
    ];
    payloads
        .iter()
        .flat_map(|&payload_kg| {
            motions
                .iter()
                .map(move |&(name, band, motion)| CompareCase {
                    label: if payload_kg > 0.0 {
                        format!("{name}-payload")
                    } else {
                        name.to_owned()
                    },
                    band,
                    motion,
                    payload_kg,
                })
        })
        .collect()
}

/// One comparison: the bench, its cases, and what every run of it shares.
#[derive(Debug, Clone, Copy)]
pub struct Comparison<'a> {
    /// Where the runs are made.
    pub bench: &'a Bench,
    /// The motions and payloads, each run in every mode.
    pub cases: &'a [CompareCase],
    /// Observer gain, 1/s.
    pub k_mu_per_s: f64,
    /// The scheduled gain of the `observer+` mode near reversals, 1/s.
    pub reversal_k_mu_per_s: f64,
    /// What the `model` modes compensate with.
    pub friction_model: CoulombViscous,
}

impl Comparison<'_> {
    /// Runs every case in every mode on fresh servers. `on_run` hears each run's number, the
    /// total and its label before it starts. A run that stops on a fault is reported in its
    /// row and the table goes on.
    pub fn run(
        &self,
        on_run: &mut dyn FnMut(usize, usize, &str),
    ) -> Result<CompareReport, RigError> {
        let Comparison {
            bench,
            cases,
            k_mu_per_s,
            reversal_k_mu_per_s,
            friction_model,
        } = *self;
        let mut bench = bench.clone();
        bench.config.friction_model = Some(friction_model);
        let total = cases.len() * MODES.len();
        let mut rows = Vec::with_capacity(total);
        for (i, case) in cases.iter().enumerate() {
            let mut baseline: Option<(f64, f64, Option<f64>)> = None;
            for (j, &(mode, owner, scheduled)) in MODES.iter().enumerate() {
                on_run(
                    i * MODES.len() + j + 1,
                    total,
                    &format!("{} {mode}", case.label),
                );
                let (trajectory, duration_s) = match case.motion {
                    Motion::Step { vel_rad_s } => (
                        Trajectory::VelocityStep {
                            vel_rad_s,
                            ramp_s: 0.0,
                            start_s: 0.0,
                        },
                        STEP_DURATION_S,
                    ),
                    Motion::Sine {
                        amplitude_rad,
                        frequency_hz,
                    } => (
                        Trajectory::Sine {
                            amplitude_rad,
                            frequency_hz,
                        },
                        SINE_DURATION_S,
                    ),
                };
                let spec = RunSpec {
                    label: format!("{}-{mode}", case.label),
                    owner,
                    k_mu_per_s,
                    reversal_k_mu_per_s: scheduled.then_some(reversal_k_mu_per_s),
                    payload_kg: Some(case.payload_kg),
                    trajectory,
                    duration_s,
                    per_joint: Vec::new(),
                    impedance: None,
                };
                let result = bench.run(&spec, None, &mut |_| {})?;
                let s = match case.motion {
                    Motion::Step { vel_rad_s } => {
                        Summary::of(step_metrics(&result.rows, vel_rad_s, k_mu_per_s), |m| {
                            (m.rise_time_s, m.rms_vel_error_rad_s, m.rms_pos_error_rad)
                        })
                    }
                    Motion::Sine { .. } => Summary::of(
                        tracking_metrics(&result.rows, SINE_SKIP_S, k_mu_per_s),
                        |m| (None, m.rms_vel_error_rad_s, m.rms_pos_error_rad),
                    ),
                };
                let (rise_time_s, rms_vel, rms_pos) = (s.rise_time_s, s.rms_vel, s.rms_pos);
                let (base_vel, base_pos, base_rise) =
                    *baseline.get_or_insert((rms_vel, rms_pos, rise_time_s));
                let compensates = owner.compensates();
                rows.push(CompareRow {
                    case: case.label.clone(),
                    band: case.band,
                    payload_kg: case.payload_kg,
                    mode,
                    rise_time_s,
                    rise_time_gain_ms: base_rise.zip(rise_time_s).map(|(b, r)| (b - r) * 1e3),
                    rms_vel_error_rad_s: rms_vel,
                    rms_pos_error_rad: rms_pos,
                    vel_improvement_pct: metrics::improvement_pct(base_vel, rms_vel),
                    pos_improvement_pct: metrics::improvement_pct(base_pos, rms_pos),
                    compensation_rmse_nm: s.applied.filter(|_| compensates).map(|f| f.rmse_nm),
                    observer_rmse_nm: s.observer.map(|f| f.rmse_nm),
                    model_estimate_rmse_nm: s.model.map(|f| f.rmse_nm),
                    external_torque: ExternalTorqueSummary::of(
                        &result.rows,
                        bench.config.collision.min_duration_s,
                    ),
                    fault: result.fault.map(|f| f.to_string()),
                });
            }
        }
        Ok(CompareReport {
            k_mu_per_s,
            reversal_k_mu_per_s,
            friction_model,
            realistic: bench.sim_is_realistic(),
            rows,
        })
    }
}

impl CompareReport {
    /// The table as text.
    pub fn to_text(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "K_μ = {} 1/s (observer+: {} 1/s near reversals); model: F_c = {:.3} N·m, F_v = {:.3} N·m·s/rad{}",
            self.k_mu_per_s,
            self.reversal_k_mu_per_s,
            self.friction_model.coulomb_nm,
            self.friction_model.viscous_nm_s_per_rad,
            if self.realistic {
                "; realistic plant: run 40 K warm, worn, with ripple"
            } else {
                ""
            }
        );
        let _ = writeln!(
            out,
            "{:<20} {:<20} {:>9} {:>9} {:>12} {:>8} {:>11} {:>8} {:>10} {:>10} {:>10}",
            "case",
            "mode",
            "rise ms",
            "gain ms",
            "rms vel",
            "vel %",
            "rms pos",
            "pos %",
            "comp rmse",
            "obs rmse",
            "model est"
        );
        let opt = |v: Option<f64>, scale: f64, prec: usize| {
            v.map_or("-".to_owned(), |x| format!("{:.*}", prec, x * scale))
        };
        for r in &self.rows {
            let _ = writeln!(
                out,
                "{:<20} {:<20} {:>9} {:>9} {:>12.5} {:>8.1} {:>11.6} {:>8.1} {:>10} {:>10} {:>10}{}",
                r.case,
                r.mode,
                opt(r.rise_time_s, 1e3, 1),
                opt(r.rise_time_gain_ms, 1.0, 1),
                r.rms_vel_error_rad_s,
                r.vel_improvement_pct,
                r.rms_pos_error_rad,
                r.pos_improvement_pct,
                opt(r.compensation_rmse_nm, 1.0, 3),
                opt(r.observer_rmse_nm, 1.0, 3),
                opt(r.model_estimate_rmse_nm, 1.0, 3),
                r.fault
                    .as_deref()
                    .map_or(String::new(), |f| format!("  STOPPED: {f}"))
            );
        }
        out
    }
}
