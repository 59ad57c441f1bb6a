//! One joint's collision sensing in the server: the external-torque estimate from its
//! observer and friction model, and the detector with its reaction (see
//! [`crate::collision`]). Sans-IO: one step per cycle with a new sample.

use crate::collision::{
    CollisionConfig, CollisionDetector, CollisionEvent, Estimate, ExternalTorque, Reaction,
};
use crate::controller::Compensation;
use crate::friction_model::CoulombViscous;

use super::joint::JointConfig;

/// What the collision sensing of one cycle gives the joint's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct CollisionOut {
    /// `τ̂_ext`, N·m, where the joint has a friction model.
    pub external_torque_nm: Option<f64>,
    /// `|τ̂_ext|` beyond its allowance, N·m, where the sample is watched (whether or not the
    /// detector is on: what its threshold would be compared with).
    pub excess_nm: Option<f64>,
    /// A collision raised at this sample.
    pub raised: Option<CollisionEvent>,
}

/// One joint's external-torque estimate and detector.
#[derive(Debug, Clone)]
pub(crate) struct JointCollision {
    node: u8,
    reaction: Reaction,
    estimate: Option<ExternalTorque>,
    detector: Option<CollisionDetector>,
    /// The last collision raised (published until the next one).
    last: Option<CollisionEvent>,
}

impl JointCollision {
    /// The sensing of a joint with `config`: an estimate where it has a friction model, a
    /// detector where `config.collision` has a threshold too.
    pub(crate) fn new(config: &JointConfig) -> Self {
        let CollisionConfig {
            threshold_nm,
            min_duration_s,
            reaction,
            inertia_margin,
            stiction_velocity_rad_s,
        } = config.collision;
        let estimate = config.friction_model.map(|model| {
            ExternalTorque::new(
                model,
                inertia_margin * config.model.total_inertia_kg_m2(),
                stiction_velocity_rad_s,
            )
        });
        JointCollision {
            node: config.node_id,
            reaction,
            detector: threshold_nm
                .filter(|_| estimate.is_some())
                .map(|t| CollisionDetector::new(t, min_duration_s)),
            estimate,
            last: None,
        }
    }

    /// The sample at `t_s`, `dt_s` after the previous one, at `qd_rad_s`, with the observer's
    /// gain in use, its new `estimate_nm` and the friction it was told beforehand (`told_nm`).
    /// `watched`: the joint tracks a motion, past the grace after a jump of its reference.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn step(
        &mut self,
        t_s: f64,
        dt_s: f64,
        k_mu_per_s: f64,
        qd_rad_s: f64,
        estimate_nm: f64,
        told_nm: f64,
        watched: bool,
    ) -> CollisionOut {
        let estimate: Option<Estimate> = self
            .estimate
            .as_mut()
            .map(|e| e.step(dt_s, k_mu_per_s, qd_rad_s, estimate_nm, told_nm));
        let watched = estimate.filter(|_| watched);
        let raised = self.detector.as_mut().and_then(|d| {
            d.step(t_s, watched).map(|d| CollisionEvent {
                node: self.node,
                t_s: d.t_s,
                onset_s: d.onset_s,
                torque_nm: d.torque_nm,
                bound_nm: d.bound_nm,
                reaction: self.reaction,
            })
        });
        if raised.is_some() {
            self.last = raised;
        }
        CollisionOut {
            external_torque_nm: estimate.map(|e| e.torque_nm),
            excess_nm: watched.map(|e| e.excess_nm()),
            raised,
        }
    }

    /// The last collision raised on this joint.
    pub(crate) fn last(&self) -> Option<CollisionEvent> {
        self.last
    }

    /// A gap in the samples (see [`ExternalTorque::restart`]).
    pub(crate) fn restart(&mut self) {
        if let Some(e) = &mut self.estimate {
            e.restart();
        }
    }
}

/// A floating joint's friction compensation: the friction model at the measured `qd_rad_s`
/// unless the compensation is `none`. Never the observer's estimate: it holds the contact's
/// torque too, and would push back against it.
pub(crate) fn float_friction_nm(
    compensation: Compensation,
    model: Option<CoulombViscous>,
    qd_rad_s: f64,
) -> f64 {
    match (compensation, model) {
        (Compensation::None, _) | (_, None) => 0.0,
        (_, Some(model)) => model.torque_nm(qd_rad_s),
    }
}
