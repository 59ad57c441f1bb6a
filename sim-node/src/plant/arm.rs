//! An arm of rigid geared joints: any rigid-body model sized at run time (the closed-form
//! planar arm, an arm from URDF) with, per joint, motor-side LuGre and link-side Stribeck
//! friction, a first-order current loop, an encoder with PLL and current noise.

use std::sync::Arc;

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::clock::SubStepClock;
use super::config::{
    ConfigError, FrictionConfig, IntegrationConfig, SensorsConfig, finite, invalid, non_negative,
    positive, validate_link_friction, validate_lugre, validate_sensors,
};
use super::drive::{CurrentLoop, Encoder, VelocityPll};
use super::friction::{LinkFriction, LuGre};
use super::implicit::solve_velocity;
use super::signals::{Sensors, Truth};
use canjoint_dynamics::ArmModel;

/// Sweeps of the nonlinear Gauss–Seidel velocity solve; it contracts by about
/// `A_ik²/(A_ii·A_kk)` (≈ 0.1 for the default arms) per sweep, so this is never reached.
const MAX_SWEEPS: usize = 50;

/// The temperatures an arm joint reports: it has no thermal model.
const AMBIENT_C: f64 = 25.0;

/// One joint's drive, gear and friction (link-side units, like [`super::PlantConfig`]).
/// Its rotor inertia is in the arm's model. The link friction has no load term here
/// (`τ_load = 0`): the arm's masses are in the model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmJointConfig {
    /// Gear ratio `N`, > 0. Default 50.
    pub gear_ratio: f64,
    /// Torque constant, motor-side N·m/A, > 0. Default 0.1.
    pub kt_nm_per_a: f64,
    /// Gear efficiency in (0, 1]. Default 0.9.
    pub efficiency: f64,
    /// Current limit, A, > 0. Default 20.
    pub current_max_a: f64,
    /// Current loop time constant, s, ≥ 0. Default 2e-4.
    pub current_loop_tau_s: f64,
    /// The joint's motor-side LuGre and link-side friction, link-side units. The arm has no
    /// thermal model or bearing load, so the link friction's `load_coefficient` and
    /// `viscous_temperature_coefficient_per_k` have no effect here.
    pub friction: FrictionConfig,
    /// The joint's motor encoder, velocity PLL and current noise.
    pub sensors: SensorsConfig,
    /// How the drive sits on the joint: `1`, or `-1` when its positive turns move the joint
    /// the other way. Default 1.
    pub direction: f64,
    /// The joint angle when the drive reads zero, rad. Default 0.
    pub zero_offset_rad: f64,
}

impl Default for ArmJointConfig {
    fn default() -> Self {
        ArmJointConfig {
            gear_ratio: 50.0,
            kt_nm_per_a: 0.1,
            efficiency: 0.9,
            current_max_a: 20.0,
            current_loop_tau_s: 2.0e-4,
            friction: FrictionConfig::default(),
            sensors: SensorsConfig::default(),
            direction: 1.0,
            zero_offset_rad: 0.0,
        }
    }
}

impl ArmJointConfig {
    /// Checks every value; `key` prefixes the names in the error, e.g. `joints[1]`.
    pub fn validate(&self, key: &str) -> Result<(), ConfigError> {
        let key = |name: &str| format!("{key}.{name}");
        positive(&key("gear_ratio"), self.gear_ratio)?;
        positive(&key("kt_nm_per_a"), self.kt_nm_per_a)?;
        positive(&key("efficiency"), self.efficiency)?;
        if self.efficiency > 1.0 {
            return Err(invalid(
                &key("efficiency"),
                self.efficiency,
                "must be in (0, 1]",
            ));
        }
        positive(&key("current_max_a"), self.current_max_a)?;
        non_negative(&key("current_loop_tau_s"), self.current_loop_tau_s)?;
        validate_lugre(&key("friction.motor"), &self.friction.motor)?;
        validate_link_friction(&key("friction.link"), &self.friction.link)?;
        if self.direction != 1.0 && self.direction != -1.0 {
            return Err(invalid(
                &key("direction"),
                self.direction,
                "must be 1 or -1",
            ));
        }
        finite(&key("zero_offset_rad"), self.zero_offset_rad)?;
        validate_sensors(&key("sensors"), &self.sensors)
    }

    /// Link torque per ampere `η·N·K_t`, N·m/A.
    pub fn torque_per_amp_nm_per_a(&self) -> f64 {
        self.efficiency * self.gear_ratio * self.kt_nm_per_a
    }
}

#[derive(Debug, Clone)]
struct JointState {
    torque_per_amp_nm_per_a: f64,
    gear_ratio: f64,
    noise_std_a: f64,
    current: CurrentLoop,
    lugre: LuGre,
    link_friction: LinkFriction,
    encoder: Encoder,
    pll: VelocityPll,
    measured_rad: f64,
    iq_noise_a: f64,
    tau_f_motor_nm: f64,
    tau_f_link_nm: f64,
    tau_external_nm: f64,
}

impl JointState {
    fn new(j: &ArmJointConfig, h_s: f64) -> Self {
        JointState {
            torque_per_amp_nm_per_a: j.efficiency * j.gear_ratio * j.kt_nm_per_a,
            gear_ratio: j.gear_ratio,
            noise_std_a: j.sensors.current_noise_std_a,
            current: CurrentLoop::new(j.current_max_a, j.current_loop_tau_s, h_s),
            lugre: LuGre::new(j.friction.motor.clone()),
            link_friction: LinkFriction::new(j.friction.link.clone(), j.gear_ratio, 0.0, 0.0),
            encoder: Encoder::new(j.sensors.encoder_bits),
            pll: VelocityPll::new(j.sensors.velocity_filter_bandwidth_hz),
            measured_rad: 0.0,
            iq_noise_a: 0.0,
            tau_f_motor_nm: 0.0,
            tau_f_link_nm: 0.0,
            tau_external_nm: 0.0,
        }
    }

    fn friction_nm(&self, v_rad_s: f64, h_s: f64) -> f64 {
        self.lugre.evaluate(v_rad_s, h_s).force_nm + self.link_friction.torque_nm(v_rad_s)
    }

    fn tau_m_nm(&self) -> f64 {
        self.torque_per_amp_nm_per_a * self.current.iq_a()
    }

    fn tau_f_total_nm(&self) -> f64 {
        self.tau_f_motor_nm + self.tau_f_link_nm
    }
}

/// Rigid geared joints driving a rigid-body model.
///
/// Integrator, per sub-step `h`: current loops exactly; then backward Euler in the velocity with
/// the smooth forces explicit and the (diagonal) friction implicit,
/// `(M(q)+B)·(q̇⁺ − q̇)/h = τ_m − C(q,q̇)·q̇ − g(q) + τ_ext − τ_f(q̇⁺)`, solved by nonlinear
/// Gauss–Seidel over the joints with the scalar bracketed solve of a single joint; then
/// `q⁺ = q + h·q̇⁺`.
#[derive(Debug)]
pub struct ArmPlant {
    model: Arc<dyn ArmModel>,
    clock: SubStepClock,
    configs: Vec<ArmJointConfig>,
    joints: Vec<JointState>,
    q_rad: DVector<f64>,
    qd_rad_s: DVector<f64>,
    rng: ChaCha8Rng,
}

impl ArmPlant {
    /// Validates the joints (one per model joint) and builds the arm at rest at `q = 0`.
    pub fn new(
        model: Arc<dyn ArmModel>,
        joints: &[ArmJointConfig],
        integration: &IntegrationConfig,
        seed: u64,
    ) -> Result<Self, ConfigError> {
        if joints.len() != model.dof() {
            return Err(invalid(
                "joints",
                joints.len(),
                &format!(
                    "the arm's model has {} joints: give one entry each",
                    model.dof()
                ),
            ));
        }
        for (i, j) in joints.iter().enumerate() {
            j.validate(&format!("joints[{i}]"))?;
        }
        integration.validate()?;
        let n = model.dof();
        let inertia = model
            .terms(&DVector::zeros(n), &DVector::zeros(n))
            .total_inertia;
        if inertia.cholesky().is_none() {
            return Err(invalid(
                "model",
                "M(0) + B",
                "must be positive definite (check masses, inertias and rotor inertias)",
            ));
        }
        let clock = SubStepClock::new(integration.rate_hz());
        let h_s = clock.h_s();
        let mut plant = ArmPlant {
            joints: joints.iter().map(|j| JointState::new(j, h_s)).collect(),
            configs: joints.to_vec(),
            model,
            clock,
            q_rad: DVector::zeros(n),
            qd_rad_s: DVector::zeros(n),
            rng: ChaCha8Rng::seed_from_u64(seed),
        };
        plant.place(&vec![0.0; n], &vec![0.0; n]);
        Ok(plant)
    }

    /// Joint `joint`'s motor and sensors, for its drive.
    pub fn drive_params(&self, joint: usize) -> super::driven::DriveParams {
        let j = &self.configs[joint];
        super::driven::DriveParams {
            kt_nm_per_a: j.kt_nm_per_a,
            torque_per_amp_nm_per_a: j.torque_per_amp_nm_per_a(),
            current_max_a: j.current_max_a,
            encoder_bits: j.sensors.encoder_bits,
            velocity_bandwidth_hz: j.sensors.velocity_filter_bandwidth_hz,
            gear_ratio: j.gear_ratio,
            direction: j.direction,
            zero_offset_rad: j.zero_offset_rad,
        }
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Joint `joint`'s q-axis current setpoint, A (clamped to its ±I_max; non-finite means 0).
    pub fn set_current_command_a(&mut self, joint: usize, current_a: f64) {
        if let Some(j) = self.joints.get_mut(joint) {
            j.current.set_command_a(current_a);
        }
    }

    /// The bandwidth of joint `joint`'s velocity estimate (its encoder's PLL) now, Hz.
    pub fn velocity_bandwidth_hz(&self, joint: usize) -> f64 {
        self.joints[joint].pll.bandwidth_hz()
    }

    /// Joint `joint`'s velocity estimate (its encoder's PLL) retuned to `bandwidth_hz` as it
    /// runs, if that is finite, > 0 and stable at the arm's sub-step; returns whether it was.
    pub fn set_velocity_bandwidth_hz(&mut self, joint: usize, bandwidth_hz: f64) -> bool {
        let h_s = self.clock.h_s();
        self.joints
            .get_mut(joint)
            .is_some_and(|j| j.pll.set_bandwidth_hz(bandwidth_hz, h_s))
    }

    /// Disturbance torques at the links, N·m (non-finite means 0), one per joint.
    pub fn set_external_torque_nm(&mut self, torque_nm: &[f64]) {
        for (joint, torque_nm) in self.joints.iter_mut().zip(torque_nm) {
            joint.tau_external_nm = if torque_nm.is_finite() {
                *torque_nm
            } else {
                0.0
            };
        }
    }

    /// Places the arm at `q_rad` moving at `qd_rad_s` (bristles relaxed, PLLs locked).
    pub fn set_state(&mut self, q_rad: &[f64], qd_rad_s: &[f64]) -> Result<(), ConfigError> {
        let n = self.dof();
        for (name, values) in [("q_rad", q_rad), ("qd_rad_s", qd_rad_s)] {
            if values.len() != n {
                return Err(invalid(name, values.len(), &format!("needs {n} values")));
            }
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return Err(invalid(
                    &format!("{name}[{i}]"),
                    values[i],
                    "must be a finite number",
                ));
            }
        }
        self.place(q_rad, qd_rad_s);
        Ok(())
    }

    fn place(&mut self, q_rad: &[f64], qd_rad_s: &[f64]) {
        self.q_rad = DVector::from_column_slice(q_rad);
        self.qd_rad_s = DVector::from_column_slice(qd_rad_s);
        for (i, joint) in self.joints.iter_mut().enumerate() {
            joint.lugre.set_z_rad(0.0);
            joint.measured_rad = joint.encoder.read_rad(joint.gear_ratio * q_rad[i]);
            joint
                .pll
                .reset(joint.measured_rad, joint.gear_ratio * qd_rad_s[i]);
        }
    }

    /// Advances by `dt_s` on the fixed sub-step grid of `1/integration.rate_hz` (whole
    /// sub-steps only, the remainder carried to the next call, as [`super::Plant::step`]).
    /// A non-finite or non-positive `dt_s` only redraws the current noise.
    pub fn step(&mut self, dt_s: f64) {
        for _ in 0..self.clock.advance(dt_s) {
            self.substep();
        }
        for joint in &mut self.joints {
            let noise: f64 = self.rng.sample(StandardNormal);
            joint.iq_noise_a = noise * joint.noise_std_a;
        }
    }

    fn substep(&mut self) {
        let h_s = self.clock.h_s();
        let n = self.dof();
        for joint in &mut self.joints {
            joint.current.step();
        }
        let terms = self.model.terms(&self.q_rad, &self.qd_rad_s);
        let tau_m = DVector::from_fn(n, |i, _| self.joints[i].tau_m_nm());
        let tau_ext = DVector::from_fn(n, |i, _| self.joints[i].tau_external_nm);
        let force = tau_m - &terms.coriolis_qd_nm - &terms.gravity_nm + tau_ext;
        let mobility = inverse_spd(terms.total_inertia);
        let v_free = &self.qd_rad_s + h_s * &mobility * force;
        for (i, joint) in self.joints.iter_mut().enumerate() {
            joint.link_friction.set_position_rad(self.q_rad[i]);
        }
        let v = self.solve_friction(&mobility, &v_free, h_s);
        for (i, joint) in self.joints.iter_mut().enumerate() {
            let lugre_step = joint.lugre.evaluate(v[i], h_s);
            joint.tau_f_motor_nm = lugre_step.force_nm;
            joint.tau_f_link_nm = joint.link_friction.torque_nm(v[i]);
            joint.lugre.commit(lugre_step);
        }
        self.q_rad += h_s * &v;
        self.qd_rad_s = v;
        for (i, joint) in self.joints.iter_mut().enumerate() {
            joint.measured_rad = joint.encoder.read_rad(joint.gear_ratio * self.q_rad[i]);
            joint.pll.update(joint.measured_rad, h_s);
        }
    }

    /// Solves `A·(v − v_free)/h + F(v) = 0` with `F` diagonal, by nonlinear Gauss–Seidel on
    /// `v = v_free − h·A⁻¹·F(v)`: joint `i` solves `(v_i − w_i)/(h·A⁻¹_ii) + F_i(v_i) = 0` with
    /// `w_i = v_free_i − h·Σ_k≠i A⁻¹_ik·F_k` and the other joints' friction from their latest
    /// solve, warm-started from the previous sub-step's friction. Sliding joints (small
    /// `∂F/∂v`) are nearly decoupled this way and converge in one or two sweeps.
    fn solve_friction(
        &self,
        mobility: &DMatrix<f64>,
        v_free: &DVector<f64>,
        h_s: f64,
    ) -> DVector<f64> {
        let n = self.dof();
        let mut friction_nm: Vec<f64> =
            self.joints.iter().map(JointState::tau_f_total_nm).collect();
        let mut v = v_free.clone();
        for _ in 0..MAX_SWEEPS {
            let previous = v.clone();
            for i in 0..n {
                let coupled: f64 = (0..n)
                    .filter(|&k| k != i)
                    .map(|k| mobility[(i, k)] * friction_nm[k])
                    .sum();
                let w = v_free[i] - h_s * coupled;
                let inertia_over_h = 1.0 / (h_s * mobility[(i, i)]);
                let joint = &self.joints[i];
                v[i] = solve_velocity(inertia_over_h, w, |vi| joint.friction_nm(vi, h_s));
                friction_nm[i] = inertia_over_h * (w - v[i]);
            }
            if (&v - previous).amax() <= 1e-13 * (1.0 + v.amax()) {
                break;
            }
        }
        v
    }

    /// Plant time, s: the sum of every `dt` stepped so far.
    pub fn time_s(&self) -> f64 {
        self.clock.time_s()
    }

    /// The sub-step rate it integrates at, Hz.
    pub fn rate_hz(&self) -> f64 {
        1.0 / self.clock.h_s()
    }

    /// The true rigid-body model.
    pub fn model(&self) -> &dyn ArmModel {
        self.model.as_ref()
    }

    /// What joint `joint`'s drive measures now, at the last sub-step (temperatures: ambient;
    /// supply: not modelled, zero).
    pub fn sensors(&self, joint: usize) -> Sensors {
        let j = &self.joints[joint];
        Sensors {
            t_s: self.time_s(),
            motor_pos_rad: j.measured_rad,
            motor_vel_rad_s: j.pll.vel_rad_s(),
            link_pos_rad: j.measured_rad / j.gear_ratio,
            link_vel_rad_s: j.pll.vel_rad_s() / j.gear_ratio,
            iq_measured_a: j.current.iq_a() + j.iq_noise_a,
            iq_setpoint_a: j.current.setpoint_a(),
            motor_temperature_c: AMBIENT_C,
            fet_temperature_c: AMBIENT_C,
            bus_voltage_v: 0.0,
            bus_current_a: 0.0,
        }
    }

    /// Ground truth of joint `joint` now, at the last sub-step, for scoring.
    pub fn truth(&self, joint: usize) -> Truth {
        let j = &self.joints[joint];
        Truth {
            t_s: self.time_s(),
            q_rad: self.q_rad[joint],
            qd_rad_s: self.qd_rad_s[joint],
            theta_rad: self.q_rad[joint],
            theta_dot_rad_s: self.qd_rad_s[joint],
            iq_a: j.current.iq_a(),
            tau_m_nm: j.tau_m_nm(),
            tau_f_motor_nm: j.tau_f_motor_nm,
            tau_f_link_nm: j.tau_f_link_nm,
            tau_f_total_nm: j.tau_f_total_nm(),
            // A payload is part of the arm's model.
            payload_kg: 0.0,
            tau_external_nm: j.tau_external_nm,
        }
    }
}

/// `A⁻¹` of the symmetric positive definite `A` (checked at construction; at a pose where it
/// is not, which a physical arm never reaches, the diagonal's inverse keeps the step finite).
fn inverse_spd(a: DMatrix<f64>) -> DMatrix<f64> {
    match a.clone().cholesky() {
        Some(c) => c.inverse(),
        None => DMatrix::from_diagonal(&a.diagonal().map(|d| 1.0 / d.max(1e-9))),
    }
}
