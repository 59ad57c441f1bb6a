//! Inverse-dynamics (computed-torque) joint controller with friction compensation
//! (the paper's controller):
//!
//! ```text
//! τ_cmd = M̂(q)·(q̈_d + K_D·ė + K_P·e + K_I·∫e) + Ĉ(q,q̇)·q̇ + ĝ(q) + τ̂_f,   e = q_d − q
//! τ_out = τ_cmd clamped at ±τ_max (link side)
//! ```
//!
//! Everything is link-side torque: turning it into a drive's units (current, motor-side N·m)
//! is the drive session's job.
//!
//! `M̂ = M + B` is the total inertia (link plus reflected rotor). The friction term `τ̂_f` comes
//! from [`InverseDynamicsController::friction_compensation_nm`]: zero, the observer's estimate
//! of the previous cycle, or the identified Coulomb + viscous model.
//!
//! # One control cycle
//!
//! Read `q`, `q̇`, `i_q` of the same instant; the observer turns them into the friction the
//! joint saw while the previous command was held; the controller adds it to this cycle's
//! command:
//!
//! ```
//! use canjoint_gateway::controller::{Compensation, Gains, InverseDynamicsController, Reference};
//! use canjoint_gateway::model::SingleJoint;
//! use canjoint_gateway::observer::{MomentumObserver, ObserverInput};
//! use nalgebra::Vector1;
//!
//! let joint = SingleJoint {
//!     link_inertia_kg_m2: 0.05,
//!     rotor_inertia_kg_m2: 0.25,
//!     link_mass_kg: 1.0,
//!     link_com_m: 0.15,
//!     payload_kg: 0.0,
//!     payload_arm_m: 0.3,
//!     gravity_m_s2: 0.0,
//! };
//! let dt_s = 1e-3; // measured time since the previous sample
//! let mut observer = MomentumObserver::new(Vector1::new(100.0)).unwrap();
//! let mut controller = InverseDynamicsController::new(
//!     [Gains::critically_damped(10.0)],
//!     Vector1::new(90.0),
//!     Compensation::Observer,
//!     None,
//! )
//! .unwrap();
//!
//! // Measurements of this cycle (link side) and the reference.
//! let (q_rad, qd_rad_s, tau_m_nm) = (Vector1::new(0.1), Vector1::new(0.5), Vector1::new(2.7));
//! let reference = Reference {
//!     q_rad: Vector1::new(0.1),
//!     qd_rad_s: Vector1::new(0.5),
//!     qdd_rad_s2: Vector1::new(0.0),
//! };
//! let estimate_nm = observer.update(
//!     &joint,
//!     &ObserverInput {
//!         q_rad,
//!         qd_rad_s,
//!         theta_dot_rad_s: None,
//!         tau_m_nm,
//!     },
//!     dt_s,
//! );
//! let friction_nm = controller.friction_compensation_nm(&estimate_nm, &reference);
//! let torque_nm = controller
//!     .update(&joint, &reference, &q_rad, &qd_rad_s, &friction_nm, dt_s)
//!     .map(|out| out.torque_nm)
//!     // A non-finite measurement: command zero torque (and fault the axis).
//!     .unwrap_or_else(|_| Vector1::zeros());
//! assert!(torque_nm[0].abs() <= 90.0);
//! ```

use std::f64::consts::TAU;
use std::fmt;
use std::str::FromStr;

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use crate::friction_model::{CoulombViscous, FitError};
use crate::model::RigidBodyModel;

/// Which friction term the controller adds
/// (`--compensation none|observer|model|model+observer`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Compensation {
    /// No friction compensation.
    #[default]
    None,
    /// The total-momentum observer's estimate of the previous cycle.
    Observer,
    /// The identified Coulomb + viscous model at the desired velocity.
    Model,
    /// The model at the desired velocity plus the observer's estimate of what the model
    /// misses: the observer sees `τ_m − f̂(q̇)` instead of `τ_m`, so its residual converges to
    /// `τ_f − f̂(q̇)`, the friction the model does not explain (warm-up, wear, load, ripple),
    /// and the command adds `f̂(q̇_d) + r`. The model carries the fast part at reversals,
    /// without the observer's lag; the observer carries the slow departures.
    #[serde(rename = "model+observer")]
    ModelObserver,
}

impl Compensation {
    /// Every mode, in the order the CLI lists them.
    pub const ALL: [Compensation; 4] = [
        Compensation::None,
        Compensation::Observer,
        Compensation::Model,
        Compensation::ModelObserver,
    ];

    /// The CLI/config spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Compensation::None => "none",
            Compensation::Observer => "observer",
            Compensation::Model => "model",
            Compensation::ModelObserver => "model+observer",
        }
    }

    /// Whether the mode needs an identified friction model.
    pub fn needs_friction_model(self) -> bool {
        matches!(self, Compensation::Model | Compensation::ModelObserver)
    }

    /// Whether the mode adds a friction term at all.
    pub fn compensates(self) -> bool {
        self != Compensation::None
    }
}

impl fmt::Display for Compensation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// An unknown compensation name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown compensation `{0}` (expected none, observer, model or model+observer)")]
pub struct ParseCompensationError(pub String);

impl FromStr for Compensation {
    type Err = ParseCompensationError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Compensation::ALL
            .into_iter()
            .find(|c| c.as_str() == s)
            .ok_or_else(|| ParseCompensationError(s.to_owned()))
    }
}

/// Who closes a joint's position loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PositionLoop {
    /// The gateway: its inverse-dynamics law sends a torque each cycle.
    #[default]
    Gateway,
    /// The drive's own position controller (ODrive's cascade, a MIT motor's PD) tracks the
    /// reference; the gateway sends it the velocity and the torque feed-forward, the model
    /// torque plus the friction compensation.
    Drive,
}

impl PositionLoop {
    /// The name used in configuration and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            PositionLoop::Gateway => "gateway",
            PositionLoop::Drive => "drive",
        }
    }
}

/// An unknown position-loop name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown position loop `{0}` (expected gateway or drive)")]
pub struct ParsePositionLoopError(pub String);

impl FromStr for PositionLoop {
    type Err = ParsePositionLoopError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        [PositionLoop::Gateway, PositionLoop::Drive]
            .into_iter()
            .find(|l| l.as_str() == s)
            .ok_or_else(|| ParsePositionLoopError(s.to_owned()))
    }
}

/// Feedback gains of one joint, acting on the position error (the PD part is scaled by the
/// total inertia, so these are in 1/s², 1/s and 1/s³).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gains {
    /// Position gain `K_P` in 1/s².
    pub kp_per_s2: f64,
    /// Velocity gain `K_D` in 1/s.
    pub kd_per_s: f64,
    /// Integral gain `K_I` in 1/s³ (default 0).
    #[serde(default)]
    pub ki_per_s3: f64,
}

impl Gains {
    /// Critically damped PD at `bandwidth_hz`: `ω = 2πf`, `K_P = ω²`, `K_D = 2ω`, `K_I = 0`.
    /// 10 Hz gives `K_P ≈ 3948`, `K_D ≈ 126` (the paper experiments' reference settings).
    pub fn critically_damped(bandwidth_hz: f64) -> Gains {
        let omega = TAU * bandwidth_hz;
        Gains {
            kp_per_s2: omega * omega,
            kd_per_s: 2.0 * omega,
            ki_per_s3: 0.0,
        }
    }

    fn validate(&self, joint: usize) -> Result<(), ControllerError> {
        for (key, value) in [
            ("kp_per_s2", self.kp_per_s2),
            ("kd_per_s", self.kd_per_s),
            ("ki_per_s3", self.ki_per_s3),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ControllerError::InvalidGain { joint, key, value });
            }
        }
        Ok(())
    }
}

/// The desired motion of `N` joints, link side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference<const N: usize> {
    /// Desired angle `q_d` in rad.
    pub q_rad: SVector<f64, N>,
    /// Desired velocity `q̇_d` in rad/s.
    pub qd_rad_s: SVector<f64, N>,
    /// Desired acceleration `q̈_d` in rad/s².
    pub qdd_rad_s2: SVector<f64, N>,
}

impl<const N: usize> Reference<N> {
    /// Hold the angle `q_rad` at rest.
    pub fn hold(q_rad: SVector<f64, N>) -> Self {
        Self {
            q_rad,
            qd_rad_s: SVector::zeros(),
            qdd_rad_s2: SVector::zeros(),
        }
    }
}

/// The commanded acceleration of one cycle, from [`InverseDynamicsController::demand`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Demand<const N: usize> {
    /// `q̈_d + K_D·ė + K_P·e + K_I·∫e`, rad/s².
    pub accel_rad_s2: SVector<f64, N>,
    err_rad: SVector<f64, N>,
    integral_candidate: SVector<f64, N>,
}

/// One cycle's command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerOutput<const N: usize> {
    /// Requested link torque `τ_cmd` in N·m, before the clamp.
    pub tau_cmd_nm: SVector<f64, N>,
    /// The link torque to command in N·m: `τ_cmd` clamped at the torque limit.
    pub torque_nm: SVector<f64, N>,
    /// Whether each joint's torque was clamped.
    pub saturated: [bool; N],
    /// The friction compensation `τ̂_f` included in `tau_cmd_nm`, in N·m.
    pub tau_comp_nm: SVector<f64, N>,
}

/// Invalid controller configuration or input; the message names the key or input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControllerError {
    /// A gain is negative or not finite.
    #[error("controller: gains[{joint}].{key} must be a finite number >= 0, got {value}")]
    InvalidGain {
        /// Joint index.
        joint: usize,
        /// Gain name.
        key: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A torque limit is not a finite number > 0.
    #[error("controller: torque_limit_nm[{joint}] must be a finite number > 0, got {value}")]
    InvalidTorqueLimit {
        /// Joint index.
        joint: usize,
        /// The offending value.
        value: f64,
    },
    /// A model-based compensation was chosen without a friction model.
    #[error("controller: compensation `{0}` needs a friction model (run `identify` first)")]
    MissingFrictionModel(Compensation),
    /// A friction model parameter is invalid.
    #[error("controller: friction_model[{joint}]: {source}")]
    InvalidFrictionModel {
        /// Joint index.
        joint: usize,
        /// What is wrong.
        #[source]
        source: FitError,
    },
    /// An input or the computed torque is NaN or infinite: the caller must not send a command.
    #[error("controller: {what}[{joint}] is not finite")]
    NonFinite {
        /// Which quantity, e.g. `qd_rad_s`.
        what: &'static str,
        /// Joint index.
        joint: usize,
    },
    /// The time step is not a finite number > 0.
    #[error("controller: dt_s must be a finite number > 0, got {value}")]
    InvalidPeriod {
        /// The offending value.
        value: f64,
    },
}

/// Computed-torque controller for `N` joints with friction compensation and a clamped,
/// anti-windup integral.
#[derive(Debug, Clone, PartialEq)]
pub struct InverseDynamicsController<const N: usize> {
    gains: [Gains; N],
    torque_limit_nm: SVector<f64, N>,
    friction_term: FrictionTerm<N>,
    /// `∫e dt` in rad·s, per joint.
    integral_rad_s: SVector<f64, N>,
}

impl<const N: usize> InverseDynamicsController<N> {
    /// A controller with per-joint gains (pass `[gains; N]` to share them) and link-side torque
    /// limits. `friction_model` is required for [`Compensation::Model`] and ignored otherwise
    /// (but validated whenever given).
    pub fn new(
        gains: [Gains; N],
        torque_limit_nm: SVector<f64, N>,
        compensation: Compensation,
        friction_model: Option<[CoulombViscous; N]>,
    ) -> Result<Self, ControllerError> {
        for (joint, g) in gains.iter().enumerate() {
            g.validate(joint)?;
        }
        if let Some(joint) = torque_limit_nm
            .iter()
            .position(|t| !(t.is_finite() && *t > 0.0))
        {
            return Err(ControllerError::InvalidTorqueLimit {
                joint,
                value: torque_limit_nm[joint],
            });
        }
        let friction_term = FrictionTerm::new(compensation, friction_model)?;
        Ok(Self {
            gains,
            torque_limit_nm,
            friction_term,
            integral_rad_s: SVector::zeros(),
        })
    }

    /// The friction term `τ̂_f` to pass to [`update`](Self::update), per the compensation mode:
    /// `none` → 0; `observer` → `observer_estimate_nm` (the estimate of the previous cycle);
    /// `model` → `f̂(q̇_d) = F_c·tanh(q̇_d/ε) + F_v·q̇_d`; `model+observer` →
    /// `f̂(q̇_d) + observer_estimate_nm` (the observer then estimates the model's residual, see
    /// [`observer_torque_nm`](Self::observer_torque_nm)).
    ///
    /// The model is evaluated at the *desired* velocity `q̇_d`, not the measured one: it is
    /// noise-free (no chatter of `±F_c` around rest), it leads at reversals and at break-away
    /// instead of waiting for the joint to move, and it keeps the model out of the feedback
    /// loop. This is the usual choice for model-based friction feed-forward.
    pub fn friction_compensation_nm(
        &self,
        observer_estimate_nm: &SVector<f64, N>,
        reference: &Reference<N>,
    ) -> SVector<f64, N> {
        match &self.friction_term {
            FrictionTerm::None => SVector::zeros(),
            FrictionTerm::Observer => *observer_estimate_nm,
            FrictionTerm::Model(models) => model_torque(models, &reference.qd_rad_s),
            FrictionTerm::Residual(models) => {
                model_torque(models, &reference.qd_rad_s) + observer_estimate_nm
            }
        }
    }

    /// The motor torque the observer is to see for a measured `tau_m_nm` at the measured
    /// velocity `qd_rad_s`: `τ_m` itself, or for `model+observer` `τ_m − f̂(q̇)`, so that the
    /// observer's estimate converges to the friction the model misses, `τ_f − f̂(q̇)`.
    pub fn observer_torque_nm(
        &self,
        tau_m_nm: &SVector<f64, N>,
        qd_rad_s: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        tau_m_nm - self.observed_model_nm(qd_rad_s)
    }

    /// The total friction the observer's `estimate_nm` stands for at the measured `qd_rad_s`:
    /// the estimate itself, or for `model+observer` `f̂(q̇) + r`.
    pub fn total_friction_estimate_nm(
        &self,
        estimate_nm: &SVector<f64, N>,
        qd_rad_s: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        estimate_nm + self.observed_model_nm(qd_rad_s)
    }

    /// The part of the friction the observer is told beforehand: `f̂(q̇)` in `model+observer`,
    /// zero otherwise.
    fn observed_model_nm(&self, qd_rad_s: &SVector<f64, N>) -> SVector<f64, N> {
        match &self.friction_term {
            FrictionTerm::Residual(models) => model_torque(models, qd_rad_s),
            FrictionTerm::None | FrictionTerm::Observer | FrictionTerm::Model(_) => {
                SVector::zeros()
            }
        }
    }

    /// One control cycle: the command for measured `q_rad`, `qd_rad_s` against `reference`,
    /// adding `friction_estimate_nm` (from
    /// [`friction_compensation_nm`](Self::friction_compensation_nm)). `dt_s` is the measured
    /// time since the previous cycle's sample (it integrates the position error).
    ///
    /// Anti-windup: a joint's integral does not grow while its torque is clamped in the
    /// direction its error pushes. A non-finite input or result is an error and changes no
    /// state; the caller must then command zero torque.
    pub fn update<M: RigidBodyModel<N>>(
        &mut self,
        model: &M,
        reference: &Reference<N>,
        q_rad: &SVector<f64, N>,
        qd_rad_s: &SVector<f64, N>,
        friction_estimate_nm: &SVector<f64, N>,
        dt_s: f64,
    ) -> Result<ControllerOutput<N>, ControllerError> {
        let demand = self.demand(reference, q_rad, qd_rad_s, dt_s)?;
        let model_torque_nm = model.total_inertia(q_rad) * demand.accel_rad_s2
            + model.coriolis_matrix(q_rad, qd_rad_s) * qd_rad_s
            + model.gravity_nm(q_rad);
        self.apply(&demand, &model_torque_nm, friction_estimate_nm)
    }

    /// The first half of [`update`](Self::update): the commanded acceleration
    /// `q̈_d + K_D·ė + K_P·e + K_I·∫e` (no state changes). A coupled arm takes every joint's
    /// before it computes the model torque `M̂·q̈_cmd + Ĉ·q̇ + ĝ` for all of them.
    pub fn demand(
        &self,
        reference: &Reference<N>,
        q_rad: &SVector<f64, N>,
        qd_rad_s: &SVector<f64, N>,
        dt_s: f64,
    ) -> Result<Demand<N>, ControllerError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(ControllerError::InvalidPeriod { value: dt_s });
        }
        for (what, v) in [
            ("reference.q_rad", &reference.q_rad),
            ("reference.qd_rad_s", &reference.qd_rad_s),
            ("reference.qdd_rad_s2", &reference.qdd_rad_s2),
            ("q_rad", q_rad),
            ("qd_rad_s", qd_rad_s),
        ] {
            check_finite(what, v)?;
        }
        let err_rad = reference.q_rad - q_rad;
        let err_rad_s = reference.qd_rad_s - qd_rad_s;
        let integral_candidate = SVector::<f64, N>::from_fn(|j, _| {
            if self.gains[j].ki_per_s3 > 0.0 {
                self.integral_rad_s[j] + err_rad[j] * dt_s
            } else {
                0.0
            }
        });
        let accel_rad_s2 = SVector::<f64, N>::from_fn(|j, _| {
            let g = &self.gains[j];
            reference.qdd_rad_s2[j]
                + g.kd_per_s * err_rad_s[j]
                + g.kp_per_s2 * err_rad[j]
                + g.ki_per_s3 * integral_candidate[j]
        });
        Ok(Demand {
            accel_rad_s2,
            err_rad,
            integral_candidate,
        })
    }

    /// The second half of [`update`](Self::update): adds the friction term to the model
    /// torque for `demand`, clamps, and keeps the integral unless that winds it up.
    pub fn apply(
        &mut self,
        demand: &Demand<N>,
        model_torque_nm: &SVector<f64, N>,
        friction_estimate_nm: &SVector<f64, N>,
    ) -> Result<ControllerOutput<N>, ControllerError> {
        check_finite("friction_estimate_nm", friction_estimate_nm)?;
        let tau_cmd_nm = model_torque_nm + friction_estimate_nm;
        let (torque_nm, saturated) = self.clamp(&tau_cmd_nm)?;
        for j in 0..N {
            let winding_up = saturated[j] && tau_cmd_nm[j] * demand.err_rad[j] > 0.0;
            if !winding_up {
                self.integral_rad_s[j] = demand.integral_candidate[j];
            }
        }
        Ok(ControllerOutput {
            tau_cmd_nm,
            torque_nm,
            saturated,
            tau_comp_nm: *friction_estimate_nm,
        })
    }

    /// `tau_cmd_nm` clamped at the torque limits, and which joints were clamped. A non-finite
    /// torque is an error.
    pub fn clamp(
        &self,
        tau_cmd_nm: &SVector<f64, N>,
    ) -> Result<(SVector<f64, N>, [bool; N]), ControllerError> {
        check_finite("tau_cmd_nm", tau_cmd_nm)?;
        let mut saturated = [false; N];
        let torque_nm = SVector::<f64, N>::from_fn(|j, _| {
            let limit_nm = self.torque_limit_nm[j];
            saturated[j] = tau_cmd_nm[j].abs() > limit_nm;
            tau_cmd_nm[j].clamp(-limit_nm, limit_nm)
        });
        Ok((torque_nm, saturated))
    }

    /// Switches the compensation mode while running (the integral is kept); `model` and
    /// `model+observer` need `friction_model`. On an error nothing changes. Into or out of
    /// `model+observer` the observer's estimate changes meaning (total friction or the model's
    /// residual): shift it by what
    /// [`total_friction_estimate_nm`](Self::total_friction_estimate_nm) adds before and after.
    pub fn set_compensation(
        &mut self,
        compensation: Compensation,
        friction_model: Option<[CoulombViscous; N]>,
    ) -> Result<(), ControllerError> {
        self.friction_term = FrictionTerm::new(compensation, friction_model)?;
        Ok(())
    }

    /// Clears the integral.
    pub fn reset(&mut self) {
        self.integral_rad_s = SVector::zeros();
    }

    /// The integral of the position error, `∫e dt`, in rad·s.
    pub fn integral_rad_s(&self) -> SVector<f64, N> {
        self.integral_rad_s
    }

    /// The compensation mode.
    pub fn compensation(&self) -> Compensation {
        match self.friction_term {
            FrictionTerm::None => Compensation::None,
            FrictionTerm::Observer => Compensation::Observer,
            FrictionTerm::Model(_) => Compensation::Model,
            FrictionTerm::Residual(_) => Compensation::ModelObserver,
        }
    }

    /// The per-joint gains.
    pub fn gains(&self) -> &[Gains; N] {
        &self.gains
    }

    /// The per-joint link torque limits in N·m.
    pub fn torque_limit_nm(&self) -> SVector<f64, N> {
        self.torque_limit_nm
    }

    /// The friction model, when the compensation uses one.
    pub fn friction_model(&self) -> Option<&[CoulombViscous; N]> {
        match &self.friction_term {
            FrictionTerm::Model(models) | FrictionTerm::Residual(models) => Some(models),
            FrictionTerm::None | FrictionTerm::Observer => None,
        }
    }
}

/// The compensation mode together with the data it needs.
#[derive(Debug, Clone, PartialEq)]
enum FrictionTerm<const N: usize> {
    None,
    Observer,
    Model([CoulombViscous; N]),
    Residual([CoulombViscous; N]),
}

impl<const N: usize> FrictionTerm<N> {
    fn new(
        compensation: Compensation,
        friction_model: Option<[CoulombViscous; N]>,
    ) -> Result<Self, ControllerError> {
        for (joint, m) in friction_model.iter().flatten().enumerate() {
            m.validate()
                .map_err(|source| ControllerError::InvalidFrictionModel { joint, source })?;
        }
        match (compensation, friction_model) {
            (Compensation::None, _) => Ok(FrictionTerm::None),
            (Compensation::Observer, _) => Ok(FrictionTerm::Observer),
            (Compensation::Model, Some(models)) => Ok(FrictionTerm::Model(models)),
            (Compensation::ModelObserver, Some(models)) => Ok(FrictionTerm::Residual(models)),
            (mode @ (Compensation::Model | Compensation::ModelObserver), None) => {
                Err(ControllerError::MissingFrictionModel(mode))
            }
        }
    }
}

/// `f̂(q̇)` of each joint's model.
fn model_torque<const N: usize>(
    models: &[CoulombViscous; N],
    qd_rad_s: &SVector<f64, N>,
) -> SVector<f64, N> {
    SVector::from_fn(|j, _| models[j].torque_nm(qd_rad_s[j]))
}

fn check_finite<const N: usize>(
    what: &'static str,
    v: &SVector<f64, N>,
) -> Result<(), ControllerError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(joint) => Err(ControllerError::NonFinite { what, joint }),
        None => Ok(()),
    }
}
