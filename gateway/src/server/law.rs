//! One joint's observer and control law in scalars. The server runs one of each per joint (an
//! arm's coupling is in [`arm`](super::arm)); the observer and controller are generic over the
//! number of joints, and this is the one place where a joint's scalars become their
//! one-element vectors and back.

use nalgebra::Vector1;

use crate::controller::{
    Compensation, ControllerError, Demand, InverseDynamicsController, Reference,
};
use crate::friction_model::CoulombViscous;
use crate::observer::{MomentumObserver, ObserverError};

use super::joint::{JointConfig, JointError, ReferenceState};

impl From<Reference<1>> for ReferenceState {
    fn from(r: Reference<1>) -> Self {
        ReferenceState {
            q_rad: r.q_rad[0],
            qd_rad_s: r.qd_rad_s[0],
            qdd_rad_s2: r.qdd_rad_s2[0],
        }
    }
}

impl ReferenceState {
    /// Hold `q_rad` at rest.
    pub(crate) fn hold(q_rad: f64) -> Self {
        ReferenceState {
            q_rad,
            qd_rad_s: 0.0,
            qdd_rad_s2: 0.0,
        }
    }

    fn vector(&self) -> Reference<1> {
        Reference {
            q_rad: Vector1::new(self.q_rad),
            qd_rad_s: Vector1::new(self.qd_rad_s),
            qdd_rad_s2: Vector1::new(self.qdd_rad_s2),
        }
    }
}

/// A cycle's commanded acceleration, from [`JointLaw::demand`], for [`JointLaw::apply`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Acceleration(Demand<1>);

impl Acceleration {
    /// The commanded acceleration, rad/s².
    pub(crate) fn rad_s2(&self) -> f64 {
        self.0.accel_rad_s2[0]
    }
}

/// The law's torque for one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LawTorque {
    /// Asked for, before the clamp, N·m.
    pub tau_cmd_nm: f64,
    /// After the clamp, N·m.
    pub torque_nm: f64,
    /// Whether it was clamped.
    pub saturated: bool,
}

/// A joint's total-momentum observer and inverse-dynamics law.
#[derive(Debug, Clone)]
pub(crate) struct JointLaw {
    observer: MomentumObserver<1>,
    controller: InverseDynamicsController<1>,
}

impl JointLaw {
    /// The law of a joint with `config` whose drive delivers at most `torque_limit_nm` (a drive
    /// that closes the loop itself gets the compensation in its torque feed-forward).
    pub(crate) fn new(config: &JointConfig, torque_limit_nm: f64) -> Result<Self, JointError> {
        Ok(JointLaw {
            controller: InverseDynamicsController::new(
                [config.gains],
                Vector1::new(torque_limit_nm),
                config.compensation,
                config.friction_model.map(|m| [m]),
            )?,
            observer: MomentumObserver::new(Vector1::new(config.k_mu_per_s))?,
        })
    }

    /// The observer's estimate, N·m.
    pub(crate) fn estimate_nm(&self) -> f64 {
        self.observer.estimate_nm()[0]
    }

    /// The observer gain in use, 1/s (the one place it is held).
    pub(crate) fn k_mu_per_s(&self) -> f64 {
        self.observer.k_mu_per_s()[0]
    }

    /// Changes the observer gain without disturbing the estimate.
    pub(crate) fn set_k_mu(&mut self, k_mu_per_s: f64) -> Result<(), ObserverError> {
        self.observer.set_k_mu(Vector1::new(k_mu_per_s))
    }

    /// The observer forgets its momentum (a gap in the samples); the estimate stays.
    pub(crate) fn restart(&mut self) {
        self.observer.restart();
    }

    /// The commanded acceleration towards `reference` at the measured `q_rad`, `qd_rad_s`,
    /// `dt_s` after the previous sample.
    pub(crate) fn demand(
        &self,
        reference: &ReferenceState,
        q_rad: f64,
        qd_rad_s: f64,
        dt_s: f64,
    ) -> Result<Acceleration, ControllerError> {
        self.controller
            .demand(
                &reference.vector(),
                &Vector1::new(q_rad),
                &Vector1::new(qd_rad_s),
                dt_s,
            )
            .map(Acceleration)
    }

    /// Steps the observer with the joint's momentum and model torque (from the model
    /// evaluation) and the measured motor torque at `qd_rad_s`, `dt_s` after the previous
    /// sample; the new estimate, N·m.
    pub(crate) fn observe(
        &mut self,
        momentum_nm_s: f64,
        model_torque_nm: f64,
        tau_m_nm: f64,
        qd_rad_s: f64,
        dt_s: f64,
    ) -> f64 {
        let tau_observed_nm = self
            .controller
            .observer_torque_nm(&Vector1::new(tau_m_nm), &Vector1::new(qd_rad_s));
        self.observer.update_terms(
            &Vector1::new(momentum_nm_s),
            &Vector1::new(model_torque_nm),
            &tau_observed_nm,
            dt_s,
        )[0]
    }

    /// The friction compensation for `reference` with the observer's `estimate_nm`, N·m.
    pub(crate) fn friction_compensation_nm(
        &self,
        estimate_nm: f64,
        reference: &ReferenceState,
    ) -> f64 {
        self.controller
            .friction_compensation_nm(&Vector1::new(estimate_nm), &reference.vector())[0]
    }

    /// The total friction the observer's `estimate_nm` stands for at `qd_rad_s`, N·m.
    pub(crate) fn total_friction_nm(&self, estimate_nm: f64, qd_rad_s: f64) -> f64 {
        self.controller
            .total_friction_estimate_nm(&Vector1::new(estimate_nm), &Vector1::new(qd_rad_s))[0]
    }

    /// `tau_cmd_nm` clamped at the torque limit.
    pub(crate) fn clamp(&self, tau_cmd_nm: f64) -> Result<LawTorque, ControllerError> {
        let (torque_nm, saturated) = self.controller.clamp(&Vector1::new(tau_cmd_nm))?;
        Ok(LawTorque {
            tau_cmd_nm,
            torque_nm: torque_nm[0],
            saturated: saturated[0],
        })
    }

    /// The command for `acceleration`: the model torque plus the compensation, clamped (the
    /// integral keeps its step unless that winds it up).
    pub(crate) fn apply(
        &mut self,
        acceleration: &Acceleration,
        model_torque_nm: f64,
        compensation_nm: f64,
    ) -> Result<LawTorque, ControllerError> {
        let out = self.controller.apply(
            &acceleration.0,
            &Vector1::new(model_torque_nm),
            &Vector1::new(compensation_nm),
        )?;
        Ok(LawTorque {
            tau_cmd_nm: out.tau_cmd_nm[0],
            torque_nm: out.torque_nm[0],
            saturated: out.saturated[0],
        })
    }

    /// Switches the compensation to `mode` at the measured `qd_rad_s`; the estimate keeps
    /// standing for the same friction across the switch.
    pub(crate) fn set_compensation(
        &mut self,
        mode: Compensation,
        friction_model: Option<CoulombViscous>,
        qd_rad_s: f64,
    ) -> Result<(), ControllerError> {
        let qd = Vector1::new(qd_rad_s);
        let residual = self.observer.estimate_nm();
        let total = self.controller.total_friction_estimate_nm(&residual, &qd);
        self.controller
            .set_compensation(mode, friction_model.map(|m| [m]))?;
        let shift = self.controller.observer_torque_nm(&total, &qd) - residual;
        self.observer.shift_estimate(&shift);
        Ok(())
    }
}
