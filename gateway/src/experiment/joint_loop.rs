//! One joint's per-cycle computation: reference, observer, friction compensation, inverse
//! dynamics. Sans-IO: it takes the cycle's feedback and returns the drive command and the
//! row to record; the run loop around it owns the bus.

use nalgebra::Vector1;

use canjoint_sim::dynamics::SingleJoint;

use crate::controller::{
    Compensation, ControllerError, Gains, InverseDynamicsController, Reference,
};
use crate::friction_model::CoulombViscous;
use crate::observer::{MomentumObserver, ObserverError, ObserverInput};
use crate::session::{DriveCommand, JointFeedback};
use crate::trajectory::Trajectory;
use crate::units::DriveUnits;

use super::record::CycleRow;

/// Reference speeds below this count as rest for K_μ scheduling, rad/s.
const VEL_ZERO_RAD_S: f64 = 1e-9;

/// Who closes the position loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoopOwner {
    /// The gateway: inverse dynamics with the chosen compensation, torque passthrough.
    Gateway(Compensation),
    /// The drive's own cascaded position controller with velocity and torque feed-forwards
    /// (what an ODrive user does instead); the observer still runs, for scoring.
    Drive,
}

/// Settings of a joint loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLoopConfig {
    /// Who closes the loop and how friction is compensated.
    pub owner: LoopOwner,
    /// The controller's and observer's model.
    pub model: SingleJoint,
    /// Drive units.
    pub units: DriveUnits,
    /// PD(+I) gains.
    pub gains: Gains,
    /// Current limit, A.
    pub current_limit_a: f64,
    /// Observer gain K_μ, 1/s.
    pub k_mu_per_s: f64,
    /// K_μ scheduling: this larger gain within `reversal_window_s` of a reversal or start of
    /// the reference velocity, where friction jumps and a low-pass estimate lags most.
    pub reversal_k_mu_per_s: Option<f64>,
    /// Half width of the scheduling window, s.
    pub reversal_window_s: f64,
    /// Use the link encoder, where given, for the dual-encoder total momentum.
    pub dual_encoder: bool,
    /// Loop period, s.
    pub period_s: f64,
    /// Coulomb + viscous parameters (needed for `model` compensation).
    pub friction_model: Option<CoulombViscous>,
}

/// Why a joint loop cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum JointLoopError {
    /// Invalid observer settings.
    #[error(transparent)]
    Observer(#[from] ObserverError),
    /// Invalid controller settings.
    #[error(transparent)]
    Controller(#[from] ControllerError),
}

/// The per-cycle computation of one joint following a trajectory.
#[derive(Debug, Clone)]
pub struct JointLoop {
    config: JointLoopConfig,
    trajectory: Trajectory,
    duration_s: f64,
    observer: MomentumObserver<1>,
    controller: InverseDynamicsController<1>,
    start: Option<(f64, f64)>,
}

impl JointLoop {
    /// A loop that follows `trajectory` for `duration_s`, starting at the first feedback's
    /// time and position.
    pub fn new(
        config: JointLoopConfig,
        trajectory: Trajectory,
        duration_s: f64,
    ) -> Result<Self, JointLoopError> {
        let compensation = match config.owner {
            LoopOwner::Gateway(c) => c,
            LoopOwner::Drive => Compensation::None,
        };
        Ok(JointLoop {
            observer: MomentumObserver::new(Vector1::new(config.k_mu_per_s), config.period_s)?,
            controller: InverseDynamicsController::new(
                [config.gains],
                [config.units],
                Vector1::new(config.current_limit_a),
                compensation,
                config.friction_model.map(|m| [m]),
            )?,
            config,
            trajectory,
            duration_s,
            start: None,
        })
    }

    /// Seconds since the trajectory started (0 before the first cycle).
    pub fn elapsed_s(&self, t_s: f64) -> f64 {
        self.start.map_or(0.0, |(t0, _)| t_s - t0)
    }

    /// Whether the trajectory is complete at bus time `t_s`.
    pub fn is_done(&self, t_s: f64) -> bool {
        self.elapsed_s(t_s) >= self.duration_s()
    }

    /// The trajectory's length, s.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// The gain for this cycle when scheduling is on: the reversal gain if the reference
    /// velocity has a different sign (or is zero on one side) `reversal_window_s` before and
    /// after `t_rel_s`, the base gain otherwise.
    fn scheduled_k_mu(&self, t_rel_s: f64) -> Option<f64> {
        let k_reversal = self.config.reversal_k_mu_per_s?;
        let w = self.config.reversal_window_s;
        let sign = |t: f64| {
            let v = self.trajectory.reference(t).qd_rad_s[0];
            if v > VEL_ZERO_RAD_S {
                1
            } else if v < -VEL_ZERO_RAD_S {
                -1
            } else {
                0
            }
        };
        Some(if sign(t_rel_s - w) != sign(t_rel_s + w) {
            k_reversal
        } else {
            self.config.k_mu_per_s
        })
    }

    /// One cycle: the command to send and the row to record. The trajectory is taken
    /// relative to the first cycle's position, so the joint never jumps to an absolute zero.
    /// `link_encoder` is a second encoder's (q rad, q̇ rad/s) at the link, if the bus has one.
    pub fn cycle(
        &mut self,
        feedback: &JointFeedback,
        link_encoder: Option<(f64, f64)>,
    ) -> Result<(DriveCommand, CycleRow), JointLoopError> {
        let (t0_s, q0_rad) = *self.start.get_or_insert((feedback.t_s, feedback.q_rad));
        let t_rel_s = feedback.t_s - t0_s;
        let mut reference: Reference<1> = self.trajectory.reference(t_rel_s);
        reference.q_rad[0] += q0_rad;

        let q = Vector1::new(feedback.q_rad);
        let qd = Vector1::new(feedback.qd_rad_s);
        if let Some(k_mu_per_s) = self.scheduled_k_mu(t_rel_s) {
            self.observer.set_k_mu(Vector1::new(k_mu_per_s))?;
        }
        let tau_m_nm = Vector1::new(feedback.tau_m_nm);
        let observer_input = match link_encoder.filter(|_| self.config.dual_encoder) {
            Some((q_link_rad, qd_link_rad_s)) => ObserverInput {
                q_rad: Vector1::new(q_link_rad),
                qd_rad_s: Vector1::new(qd_link_rad_s),
                theta_dot_rad_s: Some(qd),
                tau_m_nm,
            },
            None => ObserverInput {
                q_rad: q,
                qd_rad_s: qd,
                theta_dot_rad_s: None,
                tau_m_nm,
            },
        };
        let estimate = self.observer.update(&self.config.model, &observer_input);
        let compensation = self
            .controller
            .friction_compensation_nm(&estimate, &reference);
        let out = self.controller.update(
            &self.config.model,
            &reference,
            &q,
            &qd,
            &compensation,
            self.config.period_s,
        )?;
        let units = &self.config.units;
        let torque_nm = units.link_torque_from_current_nm(out.current_cmd_a[0]);
        let command = match self.config.owner {
            LoopOwner::Gateway(_) => DriveCommand::Torque { torque_nm },
            LoopOwner::Drive => DriveCommand::Position {
                q_rad: reference.q_rad[0],
                qd_rad_s: reference.qd_rad_s[0],
                torque_ff_nm: self.config.model.total_inertia_kg_m2() * reference.qdd_rad_s2[0],
            },
        };
        let row = CycleRow {
            node: 0,
            t_s: t_rel_s,
            q_ref_rad: reference.q_rad[0] - q0_rad,
            qd_ref_rad_s: reference.qd_rad_s[0],
            q_rad: feedback.q_rad - q0_rad,
            qd_rad_s: feedback.qd_rad_s,
            iq_measured_a: feedback.iq_measured_a.unwrap_or(f64::NAN),
            tau_m_nm: feedback.tau_m_nm,
            tau_cmd_nm: out.tau_cmd_nm[0],
            current_cmd_a: out.current_cmd_a[0],
            saturated: out.saturated[0],
            friction_est_nm: estimate[0],
            friction_comp_nm: compensation[0],
            friction_model_nm: self
                .config
                .friction_model
                .map_or(f64::NAN, |m| m.torque_nm(feedback.qd_rad_s)),
            friction_true_nm: f64::NAN,
            qd_true_rad_s: f64::NAN,
        };
        Ok((command, row))
    }
}
