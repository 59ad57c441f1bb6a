//! The ODrive controller cascade in ODrive units (turns, turn/s, motor-side N·m), after
//! `Controller::update` of the firmware: position P → velocity PI → torque on the setpoints of
//! the input stage ([`super::input`]), with their feed-forwards, the velocity limit, the
//! torque-mode velocity limit and the torque limit. The estimates it acts on are the drive's:
//! the encoder's position and the velocity of its PLL (`[plant.sensors]`
//! `velocity_filter_bandwidth_hz`, `axis0.config.encoder_bandwidth` over SDO), never the
//! plant's true velocity.

use canjoint_protocol::odrive::ControlMode;

use super::input::Targets;
use crate::node_config::ControllerConfig;

/// Gains and limits, changed at run time by Set_Pos_Gain, Set_Vel_Gains, Set_Limits,
/// Set_Traj_Inertia and over SDO.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tuning {
    pub pos_gain_turn_s_per_turn: f64,
    pub vel_gain_nm_s_per_turn: f64,
    pub vel_integrator_gain_nm_per_turn: f64,
    pub vel_limit_turn_s: f64,
    pub current_limit_a: f64,
    /// POS_FILTER's bandwidth, 1/s.
    pub input_filter_bandwidth_per_s: f64,
    /// VEL_RAMP's rate, turn/s².
    pub vel_ramp_rate_turn_s2: f64,
    /// The load inertia the input stage's torque feed-forward assumes, N·m/(turn/s²).
    pub inertia_nm_per_turn_s2: f64,
}

impl Tuning {
    /// The configured gains; `current_max_a` when no current limit is configured.
    pub fn from_config(config: &ControllerConfig, current_max_a: f64) -> Self {
        Tuning {
            pos_gain_turn_s_per_turn: config.pos_gain_turn_s_per_turn,
            vel_gain_nm_s_per_turn: config.vel_gain_nm_s_per_turn,
            vel_integrator_gain_nm_per_turn: config.vel_integrator_gain_nm_per_turn,
            vel_limit_turn_s: config.vel_limit_turn_s,
            current_limit_a: config.current_limit_a.unwrap_or(current_max_a),
            input_filter_bandwidth_per_s: config.input_filter_bandwidth_per_s,
            vel_ramp_rate_turn_s2: config.vel_ramp_rate_turn_s2,
            inertia_nm_per_turn_s2: config.inertia_nm_per_turn_s2,
        }
    }
}

/// One controller update's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    /// Torque setpoint after all limits, motor-side N·m.
    pub torque_nm: f64,
    /// |vel| exceeded tolerance · vel_limit (the overspeed error).
    pub overspeed: bool,
}

/// The cascaded controller with its velocity integrator.
#[derive(Debug, Clone)]
pub struct Controller {
    integrator_nm: f64,
    torque_mode_vel_limit: bool,
    overspeed_error: bool,
    vel_limit_tolerance: f64,
}

impl Controller {
    pub fn new(config: &ControllerConfig) -> Self {
        Controller {
            integrator_nm: 0.0,
            torque_mode_vel_limit: config.enable_torque_mode_vel_limit,
            overspeed_error: config.enable_overspeed_error,
            vel_limit_tolerance: config.vel_limit_tolerance,
        }
    }

    /// Clears the velocity integrator (on arming and on a mode change).
    pub fn reset(&mut self) {
        self.integrator_nm = 0.0;
    }

    /// One update over `dt_s` on the `setpoints` from the estimates `pos_turn`, `vel_turn_s`.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        mode: ControlMode,
        setpoints: &Targets,
        tuning: &Tuning,
        kt_nm_per_a: f64,
        pos_turn: f64,
        vel_turn_s: f64,
        dt_s: f64,
    ) -> Output {
        if !(pos_turn.is_finite() && vel_turn_s.is_finite()) {
            // No estimate to act on (a plant that diverged): command nothing.
            self.reset();
            return Output {
                torque_nm: 0.0,
                overspeed: false,
            };
        }
        let vel_limit = tuning.vel_limit_turn_s;
        let vel_des = match mode {
            ControlMode::PositionControl => {
                setpoints.vel_turn_s
                    + tuning.pos_gain_turn_s_per_turn * (setpoints.pos_turn - pos_turn)
            }
            _ => setpoints.vel_turn_s,
        }
        .clamp(-vel_limit, vel_limit);
        let closed_velocity_loop = matches!(
            mode,
            ControlMode::PositionControl | ControlMode::VelocityControl
        );
        let vel_error = vel_des - vel_turn_s;
        let mut torque_nm = setpoints.torque_nm;
        if closed_velocity_loop {
            torque_nm += tuning.vel_gain_nm_s_per_turn * vel_error + self.integrator_nm;
        } else if self.torque_mode_vel_limit {
            // Firmware `limitVel`: the torque that would drive |vel| past the limit is cut.
            let gain = tuning.vel_gain_nm_s_per_turn;
            torque_nm = torque_nm.clamp(
                (-vel_limit - vel_turn_s) * gain,
                (vel_limit - vel_turn_s) * gain,
            );
        }
        let torque_limit_nm = tuning.current_limit_a * kt_nm_per_a;
        let limited_nm = torque_nm.clamp(-torque_limit_nm, torque_limit_nm);
        if closed_velocity_loop {
            if limited_nm != torque_nm {
                // Firmware anti-windup: decay the integrator while the output saturates.
                self.integrator_nm *= 0.99;
            } else {
                self.integrator_nm += tuning.vel_integrator_gain_nm_per_turn * dt_s * vel_error;
            }
        }
        let overspeed =
            self.overspeed_error && vel_turn_s.abs() > self.vel_limit_tolerance * vel_limit;
        Output {
            torque_nm: if limited_nm.is_finite() {
                limited_nm
            } else {
                0.0
            },
            overspeed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn estimates_that_are_not_numbers_command_nothing() {
        let mut c = Controller::new(&ControllerConfig {
            enable_torque_mode_vel_limit: true,
            ..ControllerConfig::default()
        });
        let inputs = Targets {
            torque_nm: 1.0,
            ..Targets::default()
        };
        for mode in [ControlMode::TorqueControl, ControlMode::PositionControl] {
            let out = c.update(mode, &inputs, &tuning(), 0.08, 0.0, f64::NAN, 1e-3);
            assert_eq!(out.torque_nm, 0.0, "{mode:?}");
            let out = c.update(mode, &inputs, &tuning(), 0.08, f64::NAN, 0.0, 1e-3);
            assert_eq!(out.torque_nm, 0.0, "{mode:?}");
        }
    }

    fn tuning() -> Tuning {
        Tuning::from_config(&ControllerConfig::default(), 20.0)
    }

    #[test]
    fn torque_mode_passes_through_and_clamps() {
        let mut c = Controller::new(&ControllerConfig::default());
        let inputs = Targets {
            torque_nm: 0.5,
            ..Targets::default()
        };
        let out = c.update(
            ControlMode::TorqueControl,
            &inputs,
            &tuning(),
            0.1,
            0.0,
            0.0,
            1e-4,
        );
        assert_eq!(out.torque_nm, 0.5);
        let big = Targets {
            torque_nm: 5.0,
            ..Targets::default()
        };
        assert_eq!(
            c.update(
                ControlMode::TorqueControl,
                &big,
                &tuning(),
                0.1,
                0.0,
                0.0,
                1e-4
            )
            .torque_nm,
            2.0
        );
    }

    #[test]
    fn torque_mode_velocity_limit_cuts_torque_near_the_limit() {
        let mut c = Controller::new(&ControllerConfig::default());
        let inputs = Targets {
            torque_nm: 1.0,
            ..Targets::default()
        };
        let near = c.update(
            ControlMode::TorqueControl,
            &inputs,
            &tuning(),
            0.1,
            0.0,
            49.0,
            1e-4,
        );
        assert!(
            (near.torque_nm - 1.0 / 6.0).abs() < 1e-12,
            "{}",
            near.torque_nm
        );
        let over = c.update(
            ControlMode::TorqueControl,
            &inputs,
            &tuning(),
            0.1,
            0.0,
            51.0,
            1e-4,
        );
        assert!(over.torque_nm < 0.0 && !over.overspeed);
        assert!(
            c.update(
                ControlMode::TorqueControl,
                &inputs,
                &tuning(),
                0.1,
                0.0,
                61.0,
                1e-4
            )
            .overspeed
        );
    }

    #[test]
    fn position_mode_is_p_then_pi() {
        let mut c = Controller::new(&ControllerConfig::default());
        let inputs = Targets {
            pos_turn: 0.01,
            ..Targets::default()
        };
        let out = c.update(
            ControlMode::PositionControl,
            &inputs,
            &tuning(),
            0.1,
            0.0,
            0.0,
            1e-3,
        );
        // vel_des = 20·0.01 = 0.2 turn/s → torque = 0.2/6 (integrator starts at zero)
        assert!((out.torque_nm - 0.2 / 6.0).abs() < 1e-12);
        let again = c.update(
            ControlMode::PositionControl,
            &inputs,
            &tuning(),
            0.1,
            0.0,
            0.0,
            1e-3,
        );
        assert!((again.torque_nm - (0.2 / 6.0 + 0.2 / 3.0 * 1e-3)).abs() < 1e-12);
    }
}
