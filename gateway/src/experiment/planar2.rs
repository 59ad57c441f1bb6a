//! The paper's 2-DOF simulation (`gateway compare --model planar2`): a planar two-link arm in
//! the simulated plant, both joints tracking sinusoids under inverse dynamics with observer
//! compensation, for a ladder of K_μ. It shows how the friction estimate's accuracy and noise
//! depend on K_μ, including the coupling through M(q) and Cᵀq̇.
//!
//! The arm has no CAN node, so this runs the plant in-process at the control rate: the plant
//! is stepped one period per cycle and read through its sensors, as a drive would.

use nalgebra::Vector2;
use serde::Serialize;

use canjoint_sim::plant::{ConfigError, Planar2Config};

use crate::controller::{Compensation, Gains, InverseDynamicsController, Reference};
use crate::metrics;
use crate::observer::{MomentumObserver, ObserverInput};
use crate::session::DriveUnits;
use crate::trajectory::Trajectory;

/// The default K_μ ladder of the 2-DOF study, 1/s.
pub const PLANAR2_LADDER_PER_S: [f64; 6] = [5.0, 10.0, 20.0, 50.0, 100.0, 200.0];

/// One K_μ's result.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Planar2Rung {
    /// K_μ, 1/s.
    pub k_mu_per_s: f64,
    /// Friction-estimate RMSE per joint, N·m.
    pub rmse_nm: [f64; 2],
    /// RMSE normalised by RMS(τ_f), per joint.
    pub rmse_normalised: [f64; 2],
    /// RMS position tracking error per joint, rad.
    pub rms_pos_error_rad: [f64; 2],
}

/// The study.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Planar2Report {
    /// Sinusoid amplitudes per joint, rad.
    pub amplitude_rad: [f64; 2],
    /// Sinusoid frequencies per joint, Hz.
    pub frequency_hz: [f64; 2],
    /// Duration of each run, s.
    pub duration_s: f64,
    /// One entry per K_μ.
    pub ladder: Vec<Planar2Rung>,
}

/// Why the study could not run.
#[derive(Debug, thiserror::Error)]
pub enum Planar2Error {
    /// The arm configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The controller or observer refused its settings or inputs.
    #[error("{0}")]
    Control(String),
}

/// Run the ladder on the default arm (or `config`), `duration_s` per rung, at `rate_hz`.
pub fn planar2_study(
    config: &Planar2Config,
    ladder_per_s: &[f64],
    bandwidth_hz: f64,
    rate_hz: f64,
    duration_s: f64,
    seed: u64,
) -> Result<Planar2Report, Planar2Error> {
    let amplitude_rad = [0.5, 0.4];
    let frequency_hz = [0.5, 0.8];
    let trajectories = [0, 1].map(|j| Trajectory::Sine {
        amplitude_rad: amplitude_rad[j],
        frequency_hz: frequency_hz[j],
    });
    let units = config.joints.clone().map(|j| DriveUnits {
        gear_ratio: j.gear_ratio,
        kt_nm_per_a: j.kt_nm_per_a,
        efficiency: j.efficiency,
    });
    let torque_limit_nm = Vector2::new(
        units[0].link_torque_from_current_nm(config.joints[0].current_max_a),
        units[1].link_torque_from_current_nm(config.joints[1].current_max_a),
    );
    let period_s = 1.0 / rate_hz;
    let skip_s = 1.0;
    let control = |e: &dyn std::fmt::Display| Planar2Error::Control(e.to_string());
    let mut ladder = Vec::with_capacity(ladder_per_s.len());
    for &k_mu_per_s in ladder_per_s {
        let mut plant = config.plant(seed)?;
        let model = config.arm;
        let mut observer =
            MomentumObserver::new(Vector2::repeat(k_mu_per_s)).map_err(|e| control(&e))?;
        let mut controller = InverseDynamicsController::new(
            [Gains::critically_damped(bandwidth_hz); 2],
            torque_limit_nm,
            Compensation::Observer,
            None,
        )
        .map_err(|e| control(&e))?;
        let cycles = (duration_s * rate_hz).round() as usize;
        let (mut est, mut truth, mut vel, mut t, mut pos_err) = (
            [Vec::new(), Vec::new()],
            [Vec::new(), Vec::new()],
            [Vec::new(), Vec::new()],
            Vec::new(),
            [Vec::new(), Vec::new()],
        );
        for k in 0..cycles {
            let t_s = k as f64 * period_s;
            let s = [plant.sensors(0), plant.sensors(1)];
            let q = Vector2::new(s[0].link_pos_rad, s[1].link_pos_rad);
            let qd = Vector2::new(s[0].link_vel_rad_s, s[1].link_vel_rad_s);
            let tau_m = Vector2::new(
                units[0].link_torque_from_current_nm(s[0].iq_measured_a),
                units[1].link_torque_from_current_nm(s[1].iq_measured_a),
            );
            let r = observer.update(
                &model,
                &ObserverInput {
                    q_rad: q,
                    qd_rad_s: qd,
                    theta_dot_rad_s: None,
                    tau_m_nm: tau_m,
                },
                period_s,
            );
            let refs = trajectories.each_ref().map(|tr| tr.reference(t_s));
            let reference = Reference {
                q_rad: Vector2::new(refs[0].q_rad[0], refs[1].q_rad[0]),
                qd_rad_s: Vector2::new(refs[0].qd_rad_s[0], refs[1].qd_rad_s[0]),
                qdd_rad_s2: Vector2::new(refs[0].qdd_rad_s2[0], refs[1].qdd_rad_s2[0]),
            };
            let comp = controller.friction_compensation_nm(&r, &reference);
            let out = controller
                .update(&model, &reference, &q, &qd, &comp, period_s)
                .map_err(|e| control(&e))?;
            if t_s >= skip_s {
                t.push(t_s);
                for j in 0..2 {
                    let truth_now = plant.truth(j);
                    est[j].push(r[j]);
                    truth[j].push(truth_now.tau_f_total_nm);
                    vel[j].push(truth_now.qd_rad_s);
                    pos_err[j].push(reference.q_rad[j] - truth_now.q_rad);
                }
            }
            for (j, units) in units.iter().enumerate() {
                plant.set_current_command_a(j, units.current_for_link_torque_a(out.torque_nm[j]));
            }
            plant.step(period_s);
        }
        let scores = [0, 1].map(|j| metrics::friction_score(&t, &est[j], &truth[j], &vel[j], 0.0));
        ladder.push(Planar2Rung {
            k_mu_per_s,
            rmse_nm: scores.map(|s| s.rmse_nm),
            rmse_normalised: scores.map(|s| s.normalised),
            rms_pos_error_rad: [metrics::rms(&pos_err[0]), metrics::rms(&pos_err[1])],
        });
    }
    Ok(Planar2Report {
        amplitude_rad,
        frequency_hz,
        duration_s,
        ladder,
    })
}

impl Planar2Report {
    /// The study as a text table.
    pub fn to_text(&self) -> String {
        let mut out = format!(
            "2-DOF planar arm, sinusoids A = {:?} rad at f = {:?} Hz, {} s per K_μ (first 1 s skipped)\n{:>8} {:>14} {:>14} {:>10} {:>10} {:>14} {:>14}\n",
            self.amplitude_rad,
            self.frequency_hz,
            self.duration_s,
            "K_μ 1/s",
            "rmse1 N·m",
            "rmse2 N·m",
            "norm1",
            "norm2",
            "rms pos1 rad",
            "rms pos2 rad"
        );
        for r in &self.ladder {
            out += &format!(
                "{:>8} {:>14.4} {:>14.4} {:>10.3} {:>10.3} {:>14.6} {:>14.6}\n",
                r.k_mu_per_s,
                r.rmse_nm[0],
                r.rmse_nm[1],
                r.rmse_normalised[0],
                r.rmse_normalised[1],
                r.rms_pos_error_rad[0],
                r.rms_pos_error_rad[1]
            );
        }
        out
    }
}
