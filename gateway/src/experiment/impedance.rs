//! `impedance`: the joint holds a virtual spring–damper around where it starts, with the
//! friction compensated, and on the embedded sim the run is scored against the push the
//! plant received ([`crate::metrics::impedance`]).
//!
//! Three ways to compensate:
//! - `none`;
//! - `model`: the Coulomb + viscous model from `identify`, at the measured velocity;
//! - `observer`: the same model form, fitted to the momentum observer's friction estimate over
//!   a short free sinusoid just before ([`learn_friction`]). The observer cannot compensate
//!   during contact itself (it would hold the push as well), but it measures the joint's
//!   friction as it is now, warm or worn, where `identify` measured it once.

use serde::Serialize;

use crate::controller::Compensation;
use crate::friction_model::{CoulombViscous, fit_coulomb_viscous};
use crate::impedance::Impedance;
use crate::metrics::{ImpedanceMetrics, ImpedanceMetricsError, ImpedanceSeries, impedance_metrics};
use crate::model::RigidBodyModel;
use crate::record::{CycleRecord, CycleRow, RecordWriter};
use crate::trajectory::Trajectory;

use super::identify::IdentifyError;
use super::run::{LoopOwner, RunResult, RunSpec};
use crate::rig::{Bench, RigError};

/// The free motion the observer learns the friction on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FrictionLearning {
    /// Position amplitude of the sinusoid, rad.
    pub amplitude_rad: f64,
    /// Its frequency, Hz.
    pub frequency_hz: f64,
    /// How long, s; the first second is not used (the observer settles).
    pub duration_s: f64,
}

impl Default for FrictionLearning {
    /// ±0.5 rad at 0.4 Hz (peak 1.26 rad/s) for 4 s.
    fn default() -> Self {
        FrictionLearning {
            amplitude_rad: 0.5,
            frequency_hz: 0.4,
            duration_s: 4.0,
        }
    }
}

/// The push `gateway impedance` gives the embedded sim's joint when none is asked for (sim
/// time): from rest a ramp of 2 N·m/s to 4 N·m from 1 s (it breaks the joint away), then
/// from 4 s a sinusoid of 4 N·m at 0.25 Hz around that.
#[cfg(feature = "sim")]
pub fn default_push() -> Vec<canjoint_sim::plant::Disturbance> {
    use canjoint_sim::plant::Disturbance;
    vec![
        Disturbance::Ramp {
            at_s: 1.0,
            rate_nm_per_s: 2.0,
            max_nm: 4.0,
        },
        Disturbance::Sine {
            amplitude_nm: 4.0,
            frequency_hz: 0.25,
            at_s: 4.0,
        },
    ]
}

/// Samples slower than this are not fitted: near reversals the estimate lags the jump, rad/s.
const LEARN_MIN_SPEED_RAD_S: f64 = 0.1;
/// The start of the learning run that is not fitted, s.
const LEARN_SKIP_S: f64 = 1.0;

/// What the observer learned.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LearnedFriction {
    /// The fitted model.
    pub model: CoulombViscous,
    /// The samples it was fitted to.
    pub samples: usize,
}

/// Runs the free sinusoid `learning` with observer compensation and fits Coulomb + viscous
/// to the observer's estimate against the measured velocity. Nothing may push the joint
/// meanwhile (the estimate would include the push).
pub fn learn_friction(
    bench: &Bench,
    learning: &FrictionLearning,
    k_mu_per_s: f64,
    progress: &mut dyn FnMut(f64),
) -> Result<LearnedFriction, IdentifyError> {
    let spec = RunSpec {
        label: "learn".to_owned(),
        owner: LoopOwner::Gateway(Compensation::Observer),
        k_mu_per_s,
        reversal_k_mu_per_s: None,
        payload_kg: None,
        trajectory: Trajectory::Sine {
            amplitude_rad: learning.amplitude_rad,
            frequency_hz: learning.frequency_hz,
        },
        duration_s: learning.duration_s,
        per_joint: Vec::new(),
        impedance: None,
    };
    let RunResult { rows, fault, .. } = bench.run(&spec, None, progress)?;
    if let Some(fault) = fault {
        return Err(IdentifyError::Stopped(fault));
    }
    let pairs: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.t_s >= LEARN_SKIP_S && r.qd_rad_s.abs() >= LEARN_MIN_SPEED_RAD_S)
        .map(|r| (r.qd_rad_s, r.friction_est_nm))
        .collect();
    let model = fit_coulomb_viscous(&pairs).map_err(IdentifyError::Fit)?;
    Ok(LearnedFriction {
        model,
        samples: pairs.len(),
    })
}

/// Holds `law` around the start for `duration_s` with `compensation` (`none` or `model`, the
/// bench's friction model), rows to `csv` as they come.
pub fn run_impedance(
    bench: &Bench,
    law: Impedance,
    duration_s: f64,
    compensation: Compensation,
    csv: Option<&RecordWriter<CycleRecord>>,
    progress: &mut dyn FnMut(f64),
) -> Result<RunResult, RigError> {
    bench.run(
        &impedance_spec(bench, law, duration_s, compensation),
        csv,
        progress,
    )
}

/// The run of [`run_impedance`], for [`Bench::check`] before anything else moves the joint.
pub fn impedance_spec(
    bench: &Bench,
    law: Impedance,
    duration_s: f64,
    compensation: Compensation,
) -> RunSpec {
    RunSpec {
        label: "impedance".to_owned(),
        owner: LoopOwner::new(bench.config.control.position_loop, compensation),
        k_mu_per_s: bench.config.control.k_mu_per_s,
        reversal_k_mu_per_s: None,
        payload_kg: None,
        trajectory: Trajectory::Hold,
        duration_s,
        per_joint: Vec::new(),
        impedance: Some(law),
    }
}

/// One joint's rows as an impedance series: displacement from the rest position (the rows'
/// reference, else the start), the true velocity where known (else the measured one), and the
/// true push.
pub fn impedance_series(rows: &[CycleRow]) -> ImpedanceSeries {
    ImpedanceSeries {
        t_s: rows.iter().map(|r| r.t_s).collect(),
        x_rad: rows
            .iter()
            .map(|r| {
                if r.q_ref_rad.is_finite() {
                    r.q_rad - r.q_ref_rad
                } else {
                    r.q_rad
                }
            })
            .collect(),
        vel_rad_s: rows
            .iter()
            .map(|r| {
                if r.qd_true_rad_s.is_finite() {
                    r.qd_true_rad_s
                } else {
                    r.qd_rad_s
                }
            })
            .collect(),
        external_nm: rows.iter().map(|r| r.tau_ext_true_nm).collect(),
    }
}

/// Scores one joint's rows against `law`, with the inertia of the bench's joint model.
pub fn score_impedance(
    bench: &Bench,
    node: u8,
    rows: &[CycleRow],
    law: Impedance,
) -> Result<ImpedanceMetrics, ImpedanceMetricsError> {
    let config = crate::rig::server_config(&bench.config, &bench.node_ids, false);
    let inertia_kg_m2 = config
        .joints
        .iter()
        .find(|j| j.node_id == node)
        .map_or(f64::NAN, |j| {
            j.model.total_inertia(&nalgebra::Vector1::zeros())[(0, 0)]
        });
    impedance_metrics(
        &impedance_series(rows),
        law.stiffness_nm_per_rad,
        law.damping_nm_s_per_rad,
        inertia_kg_m2.is_finite().then_some(inertia_kg_m2),
    )
}
