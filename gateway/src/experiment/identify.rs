//! `identify`: Coulomb + viscous friction by least squares from constant-velocity plateaus
//! (the paper's baseline model). At a settled plateau the motor torque balances friction, so
//! each plateau gives one (velocity, torque) sample; the fit is `τ = F_c·sgn(v) + F_v·v`.
//! Over the same run it measures the noise of the external-torque estimate with the fitted
//! model, from which the collision detector's default threshold comes
//! ([`ExternalTorqueNoise::threshold_nm`]).

use serde::Serialize;

use crate::collision::ExternalTorqueNoise;
use crate::controller::Compensation;
use crate::friction_model::{CoulombViscous, FitError, fit_coulomb_viscous};
use crate::trajectory::{Trajectory, TrajectoryError};

use super::external_torque::identification_noise;
use super::run::{LoopOwner, RunResult, RunSpec};
use crate::rig::{Bench, RigError};
use crate::server::supervisor::reference_grace_s;
use crate::session::Fault;

/// Plateau velocities used by default, rad/s (each visited in both directions).
pub const DEFAULT_PLATEAUS_RAD_S: [f64; 6] = [0.1, 0.2, 0.5, 1.0, 2.0, 3.0];
/// Dwell on each plateau, s; the second half is averaged.
pub const DEFAULT_DWELL_S: f64 = 1.5;
/// Transition between plateaus, s.
const RAMP_S: f64 = 0.3;

/// One plateau's averaged sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlateauSample {
    /// Commanded plateau velocity, rad/s.
    pub vel_cmd_rad_s: f64,
    /// Mean measured velocity over the settled window, rad/s.
    pub vel_rad_s: f64,
    /// Mean motor torque over the settled window, N·m.
    pub torque_nm: f64,
}

/// What `identify` found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IdentifyReport {
    /// The fitted model.
    pub model: CoulombViscous,
    /// The plateau samples behind it.
    pub samples: Vec<PlateauSample>,
    /// RMS of the fit residuals, N·m.
    pub residual_rms_nm: f64,
    /// The external-torque estimate's noise over the run, with the fitted model.
    pub noise: ExternalTorqueNoise,
}

/// Why identification failed.
#[derive(Debug, thiserror::Error)]
pub enum IdentifyError {
    /// The run could not start.
    #[error(transparent)]
    Rig(#[from] RigError),
    /// The run stopped early.
    #[error("identification run stopped: {0}")]
    Stopped(Fault),
    /// The plateaus make no trajectory.
    #[error("identification: {0}")]
    Trajectory(TrajectoryError),
    /// The plateaus' samples fit no model.
    #[error("identification: {0}")]
    Fit(FitError),
}

/// Run the plateau trajectory (`+v, −v` for each speed) with the plain controller (no
/// compensation) and fit the model.
pub fn identify(
    bench: &Bench,
    plateaus_rad_s: &[f64],
    dwell_s: f64,
) -> Result<IdentifyReport, IdentifyError> {
    let trajectory = Trajectory::identification(plateaus_rad_s, dwell_s, RAMP_S, 0.5 * dwell_s);
    trajectory.validate().map_err(IdentifyError::Trajectory)?;
    let duration_s = trajectory.duration_hint_s();
    let windows = trajectory.plateau_windows();
    let spec = RunSpec {
        label: "identify".to_owned(),
        owner: LoopOwner::Gateway(Compensation::None),
        k_mu_per_s: bench.config.control.k_mu_per_s,
        reversal_k_mu_per_s: None,
        payload_kg: None,
        trajectory,
        duration_s,
        per_joint: Vec::new(),
        impedance: None,
    };
    let RunResult { rows, fault, .. } = bench.run(&spec, None, &mut |_| {})?;
    if let Some(fault) = fault {
        return Err(IdentifyError::Stopped(fault));
    }
    let samples: Vec<PlateauSample> = windows
        .iter()
        .filter_map(|&(t0, t1, vel_cmd_rad_s)| {
            let in_window: Vec<_> = rows.iter().filter(|r| r.t_s >= t0 && r.t_s < t1).collect();
            if in_window.is_empty() {
                return None;
            }
            let n = in_window.len() as f64;
            Some(PlateauSample {
                vel_cmd_rad_s,
                vel_rad_s: in_window.iter().map(|r| r.qd_rad_s).sum::<f64>() / n,
                torque_nm: in_window.iter().map(|r| r.tau_m_nm).sum::<f64>() / n,
            })
        })
        .collect();
    let pairs: Vec<(f64, f64)> = samples.iter().map(|s| (s.vel_rad_s, s.torque_nm)).collect();
    let model = fit_coulomb_viscous(&pairs).map_err(IdentifyError::Fit)?;
    let residual_rms_nm = (pairs
        .iter()
        .map(|&(v, tau)| {
            let fit = model.coulomb_nm * v.signum() + model.viscous_nm_s_per_rad * v;
            (tau - fit).powi(2)
        })
        .sum::<f64>()
        / pairs.len().max(1) as f64)
        .sqrt();
    let first: Vec<_> = rows
        .iter()
        .filter(|r| r.node == bench.first_node())
        .copied()
        .collect();
    let noise = identification_noise(
        &first,
        model,
        spec.k_mu_per_s,
        &bench.config.collision,
        bench.config.model.total_inertia_kg_m2(),
        reference_grace_s(bench.config.control.bandwidth_hz),
    );
    Ok(IdentifyReport {
        model,
        samples,
        residual_rms_nm,
        noise,
    })
}

impl IdentifyReport {
    /// The `[friction_model]` and `[external_torque_noise]` sections for a gateway config
    /// file (the second makes the collision detector's default threshold).
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        #[derive(Serialize)]
        struct File<'a> {
            friction_model: &'a CoulombViscous,
            external_torque_noise: &'a ExternalTorqueNoise,
        }
        Ok(format!(
            "# Written by `gateway identify`: Coulomb + viscous fit over {} plateaus, residual RMS {:.4} N·m;\n\
             # the external-torque estimate's noise over the run (collision threshold {:.3} N·m unless [collision] threshold_nm says otherwise).\n{}",
            self.samples.len(),
            self.residual_rms_nm,
            self.noise.threshold_nm(),
            toml::to_string(&File {
                friction_model: &self.model,
                external_torque_noise: &self.noise,
            })?
        ))
    }
}
