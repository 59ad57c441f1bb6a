//! The single-joint plant: rigid (default) or elastic, with its drive's sensors.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::clock::SubStepClock;
use super::config::{ConfigError, PlantConfig, invalid, non_negative};
use super::disturbance::{Disturbance, total_nm};
use super::drive::{CurrentLoop, Encoder, VelocityPll};
use super::friction::{LinkFriction, LuGre};
use super::implicit::solve_velocity;
use super::signals::{Sensors, Truth};
use super::thermal::Thermal;
use canjoint_dynamics::SingleJoint;

/// The joint's spring-damper and link encoder when it is elastic.
#[derive(Debug, Clone)]
struct Elastic {
    stiffness_nm_per_rad: f64,
    damping_nm_s_per_rad: f64,
    encoder: Encoder,
    pll: VelocityPll,
    measured_rad: f64,
}

/// A simulated joint: motor, current loop, gear, link, payload, motor-side LuGre and link-side
/// Stribeck friction, encoders, PLL, current noise and temperatures, and a wall to run into.
///
/// Integration, per sub-step `h = 1/integration.rate_hz`: the current loop is advanced exactly,
/// then each body's velocity by backward Euler with its friction implicit and the smooth forces
/// (motor torque, gravity, spring, external torque, the wall's) from the start of the sub-step, then the
/// positions by `q⁺ = q + h·q̇⁺` (semi-implicit Euler), then the sensors. A rigid joint is one
/// body of inertia `M + B` carrying both frictions; an elastic joint is a link body `M` with the
/// link friction and a motor body `B` with the LuGre friction, coupled by `τ_J`.
#[derive(Debug, Clone)]
pub struct Plant {
    config: PlantConfig,
    model: SingleJoint,
    torque_per_amp_nm_per_a: f64,
    clock: SubStepClock,
    current: CurrentLoop,
    lugre: LuGre,
    link_friction: LinkFriction,
    thermal: Thermal,
    q_rad: f64,
    qd_rad_s: f64,
    theta_rad: f64,
    theta_dot_rad_s: f64,
    tau_external_nm: f64,
    /// The configured disturbance profile's torque at the last sub-step, N·m.
    disturbance_nm: f64,
    /// The wall's torque on the link at the last sub-step, N·m (`[contact]`).
    contact_nm: f64,
    tau_f_motor_nm: f64,
    tau_f_link_nm: f64,
    motor_encoder: Encoder,
    motor_pll: VelocityPll,
    motor_measured_rad: f64,
    elastic: Option<Elastic>,
    rng: ChaCha8Rng,
    iq_noise_a: f64,
    bus_current_a: f64,
}

impl Plant {
    /// Validates `config` and builds the plant at rest at `q = 0`; `seed` fixes the noise.
    pub fn new(config: PlantConfig, seed: u64) -> Result<Plant, ConfigError> {
        config.validate()?;
        let clock = SubStepClock::new(config.integration.rate_hz());
        let h_s = clock.h_s();
        let elastic = config.elastic.as_ref().map(|e| Elastic {
            stiffness_nm_per_rad: e.stiffness_nm_per_rad,
            damping_nm_s_per_rad: e.damping_nm_s_per_rad,
            encoder: Encoder::new(e.link_encoder_bits),
            pll: VelocityPll::new(config.sensors.velocity_filter_bandwidth_hz),
            measured_rad: 0.0,
        });
        let mut plant = Plant {
            model: config.single_joint_model(),
            torque_per_amp_nm_per_a: config.true_torque_per_amp_nm_per_a(),
            clock,
            current: CurrentLoop::new(
                config.motor.current_max_a,
                config.motor.current_loop_tau_s,
                h_s,
            ),
            lugre: LuGre::new(config.friction.motor.clone()),
            link_friction: LinkFriction::new(
                config.friction.link.clone(),
                config.joint.gear_ratio,
                config.friction_load_nm(),
                config.thermal.start_rise_k,
            ),
            thermal: Thermal::new(config.thermal.clone()),
            q_rad: 0.0,
            qd_rad_s: 0.0,
            theta_rad: 0.0,
            theta_dot_rad_s: 0.0,
            tau_external_nm: 0.0,
            disturbance_nm: 0.0,
            contact_nm: 0.0,
            tau_f_motor_nm: 0.0,
            tau_f_link_nm: 0.0,
            motor_encoder: Encoder::new(config.sensors.encoder_bits),
            motor_pll: VelocityPll::new(config.sensors.velocity_filter_bandwidth_hz),
            motor_measured_rad: 0.0,
            elastic,
            rng: ChaCha8Rng::seed_from_u64(seed),
            iq_noise_a: 0.0,
            bus_current_a: 0.0,
            config,
        };
        plant.reset_to_state(0.0, 0.0);
        Ok(plant)
    }

    /// Sets the q-axis current setpoint, A (clamped to ±I_max; non-finite means 0).
    pub fn set_current_command_a(&mut self, current_a: f64) {
        self.current.set_command_a(current_a);
    }

    /// Advances the plant by `dt_s` on its fixed sub-step grid of `1/integration.rate_hz`:
    /// only whole sub-steps are integrated and the remainder is carried to the next call, so
    /// the result does not depend on how the time is split into calls. A non-finite or
    /// non-positive `dt_s` only redraws the current noise.
    pub fn step(&mut self, dt_s: f64) {
        for _ in 0..self.clock.advance(dt_s) {
            self.substep();
        }
        let noise: f64 = self.rng.sample(StandardNormal);
        self.iq_noise_a = noise * self.config.sensors.current_noise_std_a;
    }

    fn substep(&mut self) {
        let h_s = self.clock.h_s();
        self.current.step();
        let tau_m_nm = self.tau_m_nm();
        let gravity_nm = self.model.gravity_moment_nm() * self.q_rad.sin();
        self.disturbance_nm = total_nm(&self.config.disturbance, self.clock.time_s());
        self.contact_nm = self
            .config
            .contact
            .as_ref()
            .map_or(0.0, |wall| wall.torque_nm(self.q_rad, self.qd_rad_s));
        let external_nm = self.tau_external_nm + self.disturbance_nm + self.contact_nm;
        match &self.elastic {
            None => self.rigid_substep(tau_m_nm - gravity_nm + external_nm, h_s),
            Some(e) => {
                let tau_j_nm = e.stiffness_nm_per_rad * (self.theta_rad - self.q_rad)
                    + e.damping_nm_s_per_rad * (self.theta_dot_rad_s - self.qd_rad_s);
                self.elastic_substep(
                    tau_j_nm - gravity_nm + external_nm,
                    tau_m_nm - tau_j_nm,
                    h_s,
                );
            }
        }
        self.update_sensors(h_s);
        self.update_power(h_s);
    }

    /// One body `M + B` with both frictions, `force_nm` the smooth torque on it.
    fn rigid_substep(&mut self, force_nm: f64, h_s: f64) {
        let inertia = self.model.total_inertia_kg_m2();
        self.link_friction.set_position_rad(self.q_rad);
        let (lugre, link) = (&self.lugre, &self.link_friction);
        let v = solve_velocity(
            inertia / h_s,
            self.qd_rad_s + h_s * force_nm / inertia,
            |v| lugre.evaluate(v, h_s).force_nm + link.torque_nm(v),
        );
        let lugre_step = lugre.evaluate(v, h_s);
        self.tau_f_motor_nm = lugre_step.force_nm;
        self.tau_f_link_nm = link.torque_nm(v);
        self.lugre.commit(lugre_step);
        self.qd_rad_s = v;
        self.theta_dot_rad_s = v;
        self.q_rad += h_s * v;
        self.theta_rad = self.q_rad;
    }

    /// Link body `M` (link friction) and motor body `B` (LuGre), each under its smooth torque.
    fn elastic_substep(&mut self, link_force_nm: f64, motor_force_nm: f64, h_s: f64) {
        let link_inertia = self.model.link_side_inertia_kg_m2();
        self.link_friction.set_position_rad(self.q_rad);
        let link = &self.link_friction;
        let qd = solve_velocity(
            link_inertia / h_s,
            self.qd_rad_s + h_s * link_force_nm / link_inertia,
            |v| link.torque_nm(v),
        );
        self.tau_f_link_nm = link.torque_nm(qd);
        let rotor = self.model.rotor_inertia_kg_m2;
        let lugre = &self.lugre;
        let theta_dot = solve_velocity(
            rotor / h_s,
            self.theta_dot_rad_s + h_s * motor_force_nm / rotor,
            |v| lugre.evaluate(v, h_s).force_nm,
        );
        let lugre_step = lugre.evaluate(theta_dot, h_s);
        self.tau_f_motor_nm = lugre_step.force_nm;
        self.lugre.commit(lugre_step);
        self.qd_rad_s = qd;
        self.theta_dot_rad_s = theta_dot;
        self.q_rad += h_s * qd;
        self.theta_rad += h_s * theta_dot;
    }

    fn update_sensors(&mut self, h_s: f64) {
        self.motor_measured_rad = self
            .motor_encoder
            .read_rad(self.config.joint.gear_ratio * self.theta_rad);
        self.motor_pll.update(self.motor_measured_rad, h_s);
        if let Some(e) = &mut self.elastic {
            e.measured_rad = e.encoder.read_rad(self.q_rad);
            e.pll.update(e.measured_rad, h_s);
        }
    }

    fn update_power(&mut self, h_s: f64) {
        let iq_a = self.current.iq_a();
        let copper_w = 1.5 * self.config.motor.phase_resistance_ohm * iq_a * iq_a;
        let fet_w = self.thermal.fet_loss_w(iq_a);
        let friction_w = (self.tau_f_motor_nm * self.theta_dot_rad_s
            + self.tau_f_link_nm * self.qd_rad_s)
            .max(0.0);
        let shaft_w = self.config.motor.kt_nm_per_a
            * self.config.motor.kt_true_factor
            * self.kt_thermal_factor()
            * iq_a
            * self.config.joint.gear_ratio
            * self.theta_dot_rad_s;
        self.bus_current_a = (shaft_w + copper_w + fet_w) / self.config.motor.bus_voltage_v;
        self.thermal.step(copper_w + friction_w, fet_w, h_s);
        self.link_friction
            .set_temperature_rise_k(self.thermal.motor_rise_k());
    }

    fn tau_m_nm(&self) -> f64 {
        self.torque_per_amp_nm_per_a * self.kt_thermal_factor() * self.current.iq_a()
    }

    /// The true K_t's factor at the motor's temperature now: `max(0, 1 + α·ΔT)`, `ΔT` above
    /// ambient, where K_t is the configured one.
    fn kt_thermal_factor(&self) -> f64 {
        let alpha = self.config.motor.kt_temperature_coefficient_per_k;
        (1.0 + alpha * self.thermal.motor_rise_k()).max(0.0)
    }

    /// Plant time, s: the sum of every `dt` stepped so far.
    pub fn time_s(&self) -> f64 {
        self.clock.time_s()
    }

    /// What the drive measures now.
    pub fn sensors(&self) -> Sensors {
        let n = self.config.joint.gear_ratio;
        let (link_pos_rad, link_vel_rad_s) = match &self.elastic {
            Some(e) => (e.measured_rad, e.pll.vel_rad_s()),
            None => (self.motor_measured_rad / n, self.motor_pll.vel_rad_s() / n),
        };
        Sensors {
            t_s: self.time_s(),
            motor_pos_rad: self.motor_measured_rad,
            motor_vel_rad_s: self.motor_pll.vel_rad_s(),
            link_pos_rad,
            link_vel_rad_s,
            iq_measured_a: self.current.iq_a() + self.iq_noise_a,
            iq_setpoint_a: self.current.setpoint_a(),
            motor_temperature_c: self.thermal.motor_c(),
            fet_temperature_c: self.thermal.fet_c(),
            bus_voltage_v: self.config.motor.bus_voltage_v,
            bus_current_a: self.bus_current_a,
        }
    }

    /// Ground truth now.
    pub fn truth(&self) -> Truth {
        Truth {
            t_s: self.time_s(),
            q_rad: self.q_rad,
            qd_rad_s: self.qd_rad_s,
            theta_rad: self.theta_rad,
            theta_dot_rad_s: self.theta_dot_rad_s,
            iq_a: self.current.iq_a(),
            tau_m_nm: self.tau_m_nm(),
            tau_f_motor_nm: self.tau_f_motor_nm,
            tau_f_link_nm: self.tau_f_link_nm,
            tau_f_total_nm: self.tau_f_motor_nm + self.tau_f_link_nm,
            payload_kg: self.config.joint.payload_kg,
            tau_external_nm: self.tau_external_nm + self.disturbance_nm + self.contact_nm,
        }
    }

    /// Changes the payload (inertia, gravity and the link friction's load term); velocities are kept.
    pub fn set_payload_kg(&mut self, payload_kg: f64) -> Result<(), ConfigError> {
        non_negative("joint.payload_kg", payload_kg)?;
        let mut config = self.config.clone();
        config.joint.payload_kg = payload_kg;
        config.validate()?;
        self.model = config.single_joint_model();
        self.link_friction.set_load_nm(config.friction_load_nm());
        self.config = config;
        Ok(())
    }

    /// The bandwidth of the drive's velocity estimate (the motor encoder's PLL) now, Hz.
    pub fn velocity_bandwidth_hz(&self) -> f64 {
        self.motor_pll.bandwidth_hz()
    }

    /// The drive's velocity estimate (the motor encoder's PLL) retuned to `bandwidth_hz` as it
    /// runs, if that is finite, > 0 and stable at the plant's sub-step; returns whether it was.
    pub fn set_velocity_bandwidth_hz(&mut self, bandwidth_hz: f64) -> bool {
        self.motor_pll
            .set_bandwidth_hz(bandwidth_hz, self.clock.h_s())
    }

    /// Adds a component to the disturbance profile (`disturbance`, on the plant's clock).
    pub fn add_disturbance(&mut self, disturbance: Disturbance) {
        self.config.disturbance.push(disturbance);
    }

    /// Disturbance torque at the link, N·m (positive accelerates `q` positively); non-finite means 0.
    pub fn set_external_torque_nm(&mut self, torque_nm: f64) {
        self.tau_external_nm = if torque_nm.is_finite() {
            torque_nm
        } else {
            0.0
        };
    }

    pub(crate) fn config(&self) -> &PlantConfig {
        &self.config
    }

    /// Places the joint at rest at `q_rad` (motor aligned, bristles relaxed, PLLs locked).
    pub fn reset_to(&mut self, q_rad: f64) {
        self.reset_to_state(q_rad, 0.0);
    }

    /// Places the joint at `q_rad` moving at `qd_rad_s` (motor aligned, bristles relaxed, PLLs locked).
    /// Non-finite values are rejected with an error naming them.
    pub fn set_state(&mut self, q_rad: f64, qd_rad_s: f64) -> Result<(), ConfigError> {
        for (key, value) in [("q_rad", q_rad), ("qd_rad_s", qd_rad_s)] {
            if !value.is_finite() {
                return Err(invalid(key, value, "must be a finite number"));
            }
        }
        self.reset_to_state(q_rad, qd_rad_s);
        Ok(())
    }

    fn reset_to_state(&mut self, q_rad: f64, qd_rad_s: f64) {
        let q_rad = if q_rad.is_finite() { q_rad } else { 0.0 };
        let n = self.config.joint.gear_ratio;
        (
            self.q_rad,
            self.qd_rad_s,
            self.theta_rad,
            self.theta_dot_rad_s,
        ) = (q_rad, qd_rad_s, q_rad, qd_rad_s);
        self.lugre.set_z_rad(0.0);
        self.motor_measured_rad = self.motor_encoder.read_rad(n * q_rad);
        self.motor_pll.reset(self.motor_measured_rad, n * qd_rad_s);
        if let Some(e) = &mut self.elastic {
            e.measured_rad = e.encoder.read_rad(q_rad);
            e.pll.reset(e.measured_rad, qd_rad_s);
        }
    }
}
