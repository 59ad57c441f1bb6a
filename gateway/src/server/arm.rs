//! The joints' rigid-body model in the loop: every cycle, once each joint has its sample and
//! its commanded acceleration, the model is evaluated once for all joints, and each joint gets
//! its entries back: its total momentum and model torque for its observer, and its share of
//! `M̂(q)·q̈_cmd + Ĉ(q,q̇)·q̇ + ĝ(q)` for its command. Joints side by side are the same code
//! with a block-diagonal model, so an arm's coupling costs nothing to the rest of the loop.

use std::fmt;
use std::sync::Arc;

use nalgebra::DVector;

use crate::model::{ArmModel, BlockDiagonal};

use super::ServerError;
use super::joint::JointConfig;

/// An arm model shared by a server's joints, in their order (equal when it is the same model).
#[derive(Clone)]
pub struct SharedArm(pub Arc<dyn ArmModel>);

impl fmt::Debug for SharedArm {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.fmt(f)
    }
}

impl PartialEq for SharedArm {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

/// What one joint brings to the cycle's model evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct ArmInput {
    /// Position and velocity the controller acts on, rad and rad/s.
    pub q_rad: f64,
    pub qd_rad_s: f64,
    /// Position and velocity of the observer's momentum (a link encoder where there is one).
    pub q_observed_rad: f64,
    pub qd_observed_rad_s: f64,
    /// Motor-side velocity reflected to the link, with a second encoder.
    pub theta_dot_rad_s: Option<f64>,
    /// The commanded acceleration, rad/s² (0 for a joint that tracks nothing).
    pub accel_rad_s2: f64,
}

/// One joint's entries of the model evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct JointTerms {
    /// Total momentum `p_i = Σ_j M_ij·q̇_j + B_i·θ̇_i`, N·m·s.
    pub momentum_nm_s: f64,
    /// `(Cᵀq̇ − g)_i`, N·m.
    pub model_torque_nm: f64,
    /// `(M̂·q̈_cmd + Ĉ·q̇ + ĝ)_i`, N·m.
    pub command_torque_nm: f64,
}

/// The loop's model: the configured arm, or the joints' own models side by side.
#[derive(Debug, Clone)]
pub(crate) struct Arm {
    model: Arc<dyn ArmModel>,
}

impl Arm {
    /// `arm` when given (it must have one entry per joint), else each joint's own model.
    pub(crate) fn new(
        arm: Option<&SharedArm>,
        joints: &[JointConfig],
    ) -> Result<Self, ServerError> {
        let model = match arm {
            Some(SharedArm(model)) => {
                if model.dof() != joints.len() {
                    return Err(ServerError::ArmJoints {
                        model_joints: model.dof(),
                        joints: joints.len(),
                    });
                }
                Arc::clone(model)
            }
            None => Arc::new(BlockDiagonal::new(
                joints
                    .iter()
                    .map(|j| Box::new(j.model) as Box<dyn ArmModel>)
                    .collect(),
            )),
        };
        Ok(Arm { model })
    }

    /// Every joint's terms at `inputs` (one per joint).
    pub(crate) fn terms(&self, inputs: &[ArmInput]) -> Vec<JointTerms> {
        let n = inputs.len();
        let column = |f: fn(&ArmInput) -> f64| DVector::from_iterator(n, inputs.iter().map(f));
        let (q, qd) = (column(|i| i.q_rad), column(|i| i.qd_rad_s));
        let accel = column(|i| i.accel_rad_s2);
        let control = self.model.terms(&q, &qd);
        let command =
            &control.total_inertia * accel + &control.coriolis_qd_nm + &control.gravity_nm;
        let (q_obs, qd_obs) = (
            column(|i| i.q_observed_rad),
            column(|i| i.qd_observed_rad_s),
        );
        let dual = inputs.iter().any(|i| i.theta_dot_rad_s.is_some());
        let (momentum, model_torque) = if !dual && q_obs == q && qd_obs == qd {
            (
                &control.total_inertia * &qd,
                &control.coriolis_transpose_qd_nm - &control.gravity_nm,
            )
        } else {
            let observed = self.model.terms(&q_obs, &qd_obs);
            let rotor = self.model.rotor_inertia();
            let motor = DVector::from_iterator(
                n,
                inputs
                    .iter()
                    .map(|i| i.theta_dot_rad_s.unwrap_or(i.qd_observed_rad_s)),
            );
            let link = observed.total_inertia - nalgebra::DMatrix::from_diagonal(&rotor);
            (
                link * &qd_obs + rotor.component_mul(&motor),
                observed.coriolis_transpose_qd_nm - observed.gravity_nm,
            )
        };
        (0..n)
            .map(|i| JointTerms {
                momentum_nm_s: momentum[i],
                model_torque_nm: model_torque[i],
                command_torque_nm: command[i],
            })
            .collect()
    }
}
