//! Experiments on an arm (`gateway compare --arm FILE`, `--model planar2`): every joint follows
//! its own sinusoid at once, each starting at rest (a joint-space trajectory), through the
//! joint server on any bus.
//!
//! - **Compensation.** The same motion without compensation and with the coupled observer's:
//!   the RMS velocity error of each joint and the improvement.
//! - **Coupled vs per-joint observers.** On the observer-compensated run, the samples are
//!   replayed through two observers with the same `K_μ`: the coupled one (the arm's model,
//!   what the server ran) and per-joint 1-DOF observers that see each joint alone — its own
//!   inertia `M_ii(q)` and gravity `g_i(q)`, no coupling ([`Decoupled`]). Same motion, same
//!   samples: the difference is the coupling alone.
//! - **K_μ ladder.** The paper's 2-DOF study: friction-estimate accuracy per joint over a
//!   ladder of `K_μ`.

use std::sync::Arc;

use nalgebra::{DVector, Vector1};
use serde::Serialize;

use super::evaluate::tracking_metrics;
use super::run::{LoopOwner, RunResult, RunSpec};
use crate::controller::Compensation;
use crate::metrics::{self, FrictionScore};
use crate::model::{ArmModel, Decoupled};
use crate::observer::MomentumObserver;
use crate::record::CycleRow;
use crate::rig::{Bench, RigError};
use crate::server::TimingReport;
use crate::trajectory::Trajectory;

/// The first second of every run is not scored (the start of the sinusoids).
pub const ARM_SKIP_S: f64 = 1.0;

/// The K_μ ladder of the 2-DOF study, 1/s.
pub const PLANAR2_LADDER_PER_S: [f64; 6] = [5.0, 10.0, 20.0, 50.0, 100.0, 200.0];
/// The 2-DOF study's sinusoids: shoulder and elbow amplitudes, rad.
pub const PLANAR2_AMPLITUDE_RAD: [f64; 2] = [0.5, 0.4];
/// And their frequencies, Hz.
pub const PLANAR2_FREQUENCY_HZ: [f64; 2] = [0.5, 0.8];

/// The joint-space sinusoid: one amplitude and frequency per joint.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ArmMotion {
    /// Amplitudes, rad, per joint.
    pub amplitude_rad: Vec<f64>,
    /// Frequencies, Hz, per joint.
    pub frequency_hz: Vec<f64>,
    /// Duration of each run, s.
    pub duration_s: f64,
}

impl ArmMotion {
    /// The default for `n` joints: 0.2 rad each, at 0.3, 0.4, 0.5, … Hz (no two in step; peak
    /// velocities 0.38–0.63 rad/s for three joints, the paper's low-velocity range), 6 s.
    pub fn default_for(n: usize) -> Self {
        ArmMotion {
            amplitude_rad: vec![0.2; n],
            frequency_hz: (0..n).map(|i| 0.3 + 0.1 * i as f64).collect(),
            duration_s: 6.0,
        }
    }

    fn trajectories(&self) -> Vec<Trajectory> {
        self.amplitude_rad
            .iter()
            .zip(&self.frequency_hz)
            .map(|(&amplitude_rad, &frequency_hz)| Trajectory::SineFromRest {
                amplitude_rad,
                frequency_hz,
            })
            .collect()
    }
}

/// One joint's results.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ArmJointResult {
    /// Node id.
    pub node: u8,
    /// Joint name.
    pub name: String,
    /// RMS velocity error without compensation, rad/s.
    pub rms_vel_none_rad_s: f64,
    /// RMS velocity error with the coupled observer's compensation, rad/s.
    pub rms_vel_observer_rad_s: f64,
    /// `100·(none − observer)/none`, %.
    pub improvement_pct: f64,
    /// The coupled observer's friction estimate against the plant's (sim only).
    pub coupled: Option<FrictionScore>,
    /// Per-joint observers' estimate on the same samples (sim only).
    pub per_joint: Option<FrictionScore>,
}

/// `compare --arm`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ArmReport {
    /// The motion.
    pub motion: ArmMotion,
    /// Observer gain, 1/s.
    pub k_mu_per_s: f64,
    /// Per joint.
    pub joints: Vec<ArmJointResult>,
    /// The loop timing of the run without compensation and of the observer's run.
    pub timing: ArmTiming,
}

/// The loop timing of `compare --arm`'s two runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ArmTiming {
    /// Without compensation.
    pub none: TimingReport,
    /// With the coupled observer's compensation.
    pub observer: TimingReport,
}

fn spec(label: &str, compensation: Compensation, k_mu_per_s: f64, motion: &ArmMotion) -> RunSpec {
    let trajectories = motion.trajectories();
    RunSpec {
        label: label.to_owned(),
        owner: LoopOwner::Gateway(compensation),
        k_mu_per_s,
        reversal_k_mu_per_s: None,
        payload_kg: None,
        trajectory: trajectories[0].clone(),
        per_joint: trajectories,
        impedance: None,
        duration_s: motion.duration_s,
    }
}

fn run_clean(
    bench: &Bench,
    spec: &RunSpec,
    progress: &mut dyn FnMut(&str, f64),
) -> Result<RunResult, RigError> {
    let result = bench.run(spec, None, &mut |t_s| progress(&spec.label, t_s))?;
    match result.fault {
        Some(fault) => Err(RigError::Stopped {
            run: spec.label.clone(),
            fault,
        }),
        None => Ok(result),
    }
}

/// Each joint's rows, in node order, cut to the cycles every joint has.
fn aligned_rows(result: &RunResult, nodes: &[u8]) -> Vec<Vec<CycleRow>> {
    let mut per_joint: Vec<Vec<CycleRow>> = nodes.iter().map(|&n| result.rows_of(n)).collect();
    let n = per_joint.iter().map(Vec::len).min().unwrap_or(0);
    per_joint.iter_mut().for_each(|rows| rows.truncate(n));
    per_joint
}

/// The friction estimates of one observer per joint, stepped with `model`'s momentum and
/// model torque on the recorded samples (absolute positions: the rows' plus their origin).
fn replay(
    model: &dyn ArmModel,
    rows: &[Vec<CycleRow>],
    origins_rad: &[f64],
    k_mu_per_s: f64,
) -> Result<Vec<Vec<f64>>, RigError> {
    let n = rows.len();
    let cycles = rows.first().map_or(0, Vec::len);
    let mut observers = (0..n)
        .map(|_| MomentumObserver::new(Vector1::new(k_mu_per_s)))
        .collect::<Result<Vec<_>, _>>()?;
    let mut estimates = vec![Vec::with_capacity(cycles); n];
    for k in 0..cycles {
        let q = DVector::from_fn(n, |i, _| rows[i][k].q_rad + origins_rad[i]);
        let qd = DVector::from_fn(n, |i, _| rows[i][k].qd_rad_s);
        let terms = model.terms(&q, &qd);
        let momentum = &terms.total_inertia * &qd;
        let model_torque = &terms.coriolis_transpose_qd_nm - &terms.gravity_nm;
        for i in 0..n {
            let dt_s = if k == 0 {
                0.0
            } else {
                rows[i][k].t_s - rows[i][k - 1].t_s
            };
            let r = observers[i].update_terms(
                &Vector1::new(momentum[i]),
                &Vector1::new(model_torque[i]),
                &Vector1::new(rows[i][k].tau_m_nm),
                dt_s,
            );
            estimates[i].push(r[0]);
        }
    }
    Ok(estimates)
}

fn score(rows: &[CycleRow], estimate_nm: &[f64], skip_s: f64) -> Option<FrictionScore> {
    let truth: Vec<f64> = rows.iter().map(|r| r.friction_true_nm).collect();
    if truth.is_empty() || truth.iter().any(|f| !f.is_finite()) {
        return None;
    }
    let t: Vec<f64> = rows.iter().map(|r| r.t_s).collect();
    let vel: Vec<f64> = rows.iter().map(|r| r.qd_true_rad_s).collect();
    Some(metrics::friction_score(
        &t,
        estimate_nm,
        &truth,
        &vel,
        skip_s,
    ))
}

/// The arm's model and joint names from the bench's `[arm]`.
fn arm_of(bench: &Bench) -> Result<(Arc<dyn ArmModel>, Vec<String>), RigError> {
    let arm = bench.config.arm.as_ref().ok_or(RigError::NeedsArm)?;
    let model = arm.model().map_err(RigError::ArmModel)?;
    Ok((model, arm.joints.iter().map(|j| j.name.clone()).collect()))
}

/// Runs `motion` without compensation and with the coupled observer's, and replays the
/// compensated run through coupled and per-joint observers.
pub fn compare_arm(
    bench: &Bench,
    motion: &ArmMotion,
    k_mu_per_s: f64,
    progress: &mut dyn FnMut(&str, f64),
) -> Result<ArmReport, RigError> {
    let (model, names) = arm_of(bench)?;
    if motion.amplitude_rad.len() != names.len() || motion.frequency_hz.len() != names.len() {
        return Err(RigError::ArmMotionLength {
            joints: names.len(),
        });
    }
    let none = run_clean(
        bench,
        &spec("arm-none", Compensation::None, k_mu_per_s, motion),
        progress,
    )?;
    let observer = run_clean(
        bench,
        &spec("arm-observer", Compensation::Observer, k_mu_per_s, motion),
        progress,
    )?;
    let nodes = &bench.node_ids;
    let rows = aligned_rows(&observer, nodes);
    let origins: Vec<f64> = nodes
        .iter()
        .map(|n| {
            observer
                .origins_rad
                .iter()
                .find(|(m, _)| m == n)
                .map_or(0.0, |(_, q)| *q)
        })
        .collect();
    let coupled = replay(model.as_ref(), &rows, &origins, k_mu_per_s)?;
    let per_joint = replay(&Decoupled(Arc::clone(&model)), &rows, &origins, k_mu_per_s)?;
    let skip_s = ARM_SKIP_S.max(5.0 / k_mu_per_s);
    let rms_vel = |result: &RunResult, node: u8| {
        tracking_metrics(&result.rows_of(node), ARM_SKIP_S, k_mu_per_s)
            .map_or(f64::NAN, |m| m.motion.rms_vel_error_rad_s)
    };
    let joints = nodes
        .iter()
        .enumerate()
        .map(|(i, &node)| {
            let (before, after) = (rms_vel(&none, node), rms_vel(&observer, node));
            ArmJointResult {
                node,
                name: names[i].clone(),
                rms_vel_none_rad_s: before,
                rms_vel_observer_rad_s: after,
                improvement_pct: metrics::improvement_pct(before, after),
                coupled: score(&rows[i], &coupled[i], skip_s),
                per_joint: score(&rows[i], &per_joint[i], skip_s),
            }
        })
        .collect();
    Ok(ArmReport {
        motion: motion.clone(),
        k_mu_per_s,
        joints,
        timing: ArmTiming {
            none: none.timing,
            observer: observer.timing,
        },
    })
}

impl ArmReport {
    /// The report as text tables.
    pub fn to_text(&self) -> String {
        let mut out = format!(
            "joint-space sine, A = {:?} rad at f = {:?} Hz, {} s per run (first {ARM_SKIP_S} s skipped), K_μ {} 1/s\n\n{:<12} {:>6} {:>16} {:>16} {:>12}\n",
            self.motion.amplitude_rad,
            self.motion.frequency_hz,
            self.motion.duration_s,
            self.k_mu_per_s,
            "joint",
            "node",
            "RMS vel none",
            "RMS vel observer",
            "improvement"
        );
        for j in &self.joints {
            out += &format!(
                "{:<12} {:>6} {:>12.5} rad/s {:>12.5} rad/s {:>10.1} %\n",
                j.name, j.node, j.rms_vel_none_rad_s, j.rms_vel_observer_rad_s, j.improvement_pct
            );
        }
        if self.joints.iter().all(|j| j.coupled.is_some()) {
            out += &format!(
                "\nfriction estimate vs the plant's, on the observer run's samples\n{:<12} {:>14} {:>16} {:>10}\n",
                "joint", "coupled N·m", "per-joint N·m", "ratio"
            );
            for j in &self.joints {
                if let (Some(c), Some(p)) = (&j.coupled, &j.per_joint) {
                    out += &format!(
                        "{:<12} {:>14.4} {:>16.4} {:>9.2}×\n",
                        j.name,
                        c.rmse_nm,
                        p.rmse_nm,
                        p.rmse_nm / c.rmse_nm
                    );
                }
            }
        }
        out
    }
}

/// One `K_μ` of the ladder.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LadderRung {
    /// K_μ, 1/s.
    pub k_mu_per_s: f64,
    /// The friction estimate per joint.
    pub friction: Vec<Option<FrictionScore>>,
    /// RMS position error per joint, rad.
    pub rms_pos_error_rad: Vec<f64>,
}

/// The `K_μ` ladder of the paper's 2-DOF study (`compare --model planar2`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LadderReport {
    /// The motion.
    pub motion: ArmMotion,
    /// One per K_μ.
    pub ladder: Vec<LadderRung>,
}

/// Runs `motion` with observer compensation for each K_μ of `ladder_per_s`.
pub fn k_mu_ladder(
    bench: &Bench,
    motion: &ArmMotion,
    ladder_per_s: &[f64],
    progress: &mut dyn FnMut(&str, f64),
) -> Result<LadderReport, RigError> {
    arm_of(bench)?;
    let mut ladder = Vec::with_capacity(ladder_per_s.len());
    for &k_mu_per_s in ladder_per_s {
        let label = format!("k-mu-{k_mu_per_s}");
        let result = run_clean(
            bench,
            &spec(&label, Compensation::Observer, k_mu_per_s, motion),
            progress,
        )?;
        let metrics: Vec<_> = bench
            .node_ids
            .iter()
            .map(|&n| tracking_metrics(&result.rows_of(n), ARM_SKIP_S, k_mu_per_s))
            .collect();
        ladder.push(LadderRung {
            k_mu_per_s,
            friction: metrics
                .iter()
                .map(|m| m.and_then(|m| m.observer_friction))
                .collect(),
            rms_pos_error_rad: metrics
                .iter()
                .map(|m| m.map_or(f64::NAN, |m| m.motion.rms_pos_error_rad))
                .collect(),
        });
    }
    Ok(LadderReport {
        motion: motion.clone(),
        ladder,
    })
}

impl LadderReport {
    /// The ladder as a text table.
    pub fn to_text(&self) -> String {
        let n = self.motion.amplitude_rad.len();
        let mut out = format!(
            "joint-space sine, A = {:?} rad at f = {:?} Hz, {} s per K_μ (first {ARM_SKIP_S} s skipped)\n{:>8}",
            self.motion.amplitude_rad, self.motion.frequency_hz, self.motion.duration_s, "K_μ 1/s"
        );
        for i in 1..=n {
            out += &format!(" {:>11} {:>7}", format!("rmse{i} N·m"), format!("norm{i}"));
        }
        for i in 1..=n {
            out += &format!(" {:>13}", format!("rms pos{i} rad"));
        }
        out.push('\n');
        for r in &self.ladder {
            out += &format!("{:>8}", r.k_mu_per_s);
            for f in &r.friction {
                match f {
                    Some(f) => out += &format!(" {:>11.4} {:>7.3}", f.rmse_nm, f.normalised),
                    None => out += &format!(" {:>11} {:>7}", "-", "-"),
                }
            }
            for e in &r.rms_pos_error_rad {
                out += &format!(" {e:>13.6}");
            }
            out.push('\n');
        }
        out
    }
}
