//! The controller's input stage, after the firmware's: how the host's inputs (Set_Input_Pos,
//! Set_Input_Vel, Set_Input_Torque) become the setpoints of the cascade, by input mode.
//!
//! | input mode | setpoints |
//! |---|---|
//! | PASSTHROUGH (1) | the inputs, as they are |
//! | POS_FILTER (3) | a critically damped second-order filter of the input position at `input_filter_bandwidth` ω (`accel = ω²·(pos_in − pos) + 2ω·(vel_in − vel)`, velocity and position integrated from it); the filtered velocity is the velocity feed-forward and `accel·inertia` the torque feed-forward (the input torque is not used) |
//! | VEL_RAMP (2) | the velocity setpoint moves toward the input velocity at `vel_ramp_rate` at most; `accel·inertia` is the torque feed-forward |
//! | INACTIVE (0) | unchanged: the inputs are ignored |
//! | any other | none: the axis disarms (fw 0.6 BAD_CONFIG, fw 0.5 CONTROLLER_FAILED with the controller error INVALID_INPUT_MODE), as the firmware's controller fails on an input mode it does not run |
//!
//! The filter's bandwidth is capped at a quarter of the loop's rate, as the firmware caps it,
//! to keep the discrete filter stable.

use canjoint_protocol::odrive::InputMode;

use super::controller::Tuning;

/// A position, velocity and torque in ODrive units (turn, turn/s, motor-side N·m): what the
/// host sets, and the setpoints the input stage makes of them. As in the firmware one variable
/// serves as setpoint and feed-forward: `vel_turn_s` is the velocity setpoint in VELOCITY mode
/// and the feed-forward in POSITION mode; `torque_nm` likewise.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Targets {
    pub pos_turn: f64,
    pub vel_turn_s: f64,
    pub torque_nm: f64,
}

/// The input stage's state: the setpoints it last produced.
#[derive(Debug, Clone, Default)]
pub struct InputStage {
    setpoints: Targets,
}

impl InputStage {
    /// Starts from rest at `pos_turn` (on arming, and on a change of mode): no jump.
    pub fn reset(&mut self, pos_turn: f64) {
        self.setpoints = Targets {
            pos_turn,
            ..Targets::default()
        };
    }

    /// One update over `dt_s` in `mode`: the cascade's setpoints, or `None` for an input mode
    /// the firmware does not run.
    pub fn update(
        &mut self,
        mode: InputMode,
        inputs: &Targets,
        tuning: &Tuning,
        dt_s: f64,
    ) -> Option<Targets> {
        let sp = &mut self.setpoints;
        match mode {
            InputMode::Inactive => {}
            InputMode::Passthrough => *sp = *inputs,
            InputMode::VelRamp => {
                let most = (tuning.vel_ramp_rate_turn_s2 * dt_s).abs();
                let step = (inputs.vel_turn_s - sp.vel_turn_s).clamp(-most, most);
                sp.vel_turn_s += step;
                sp.torque_nm = step / dt_s * tuning.inertia_nm_per_turn_s2;
            }
            InputMode::PosFilter => {
                let omega = tuning.input_filter_bandwidth_per_s.min(0.25 / dt_s);
                let accel = omega * omega * (inputs.pos_turn - sp.pos_turn)
                    + 2.0 * omega * (inputs.vel_turn_s - sp.vel_turn_s);
                sp.vel_turn_s += dt_s * accel;
                sp.pos_turn += dt_s * sp.vel_turn_s;
                sp.torque_nm = accel * tuning.inertia_nm_per_turn_s2;
            }
            _ => return None,
        }
        Some(*sp)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::node_config::ControllerConfig;

    fn tuning() -> Tuning {
        Tuning {
            input_filter_bandwidth_per_s: 20.0,
            vel_ramp_rate_turn_s2: 10.0,
            inertia_nm_per_turn_s2: 0.01,
            ..Tuning::from_config(&ControllerConfig::default(), 20.0)
        }
    }

    #[test]
    fn the_position_filter_is_critically_damped_and_feeds_velocity_and_torque_forward() {
        let (dt_s, t) = (1.0 / 8000.0, tuning());
        let mut stage = InputStage::default();
        let step = Targets {
            pos_turn: 1.0,
            ..Targets::default()
        };
        let mut trace = Vec::new();
        for _ in 0..8000 {
            trace.push(stage.update(InputMode::PosFilter, &step, &t, dt_s).unwrap());
        }
        // The critically damped step response 1 − (1 + ωt)·e^(−ωt), without overshoot.
        for (k, sp) in trace.iter().enumerate().step_by(400) {
            let wt = 20.0 * (k + 1) as f64 * dt_s;
            let exact = 1.0 - (1.0 + wt) * (-wt).exp();
            assert!(
                (sp.pos_turn - exact).abs() < 2e-3,
                "{k}: {} vs {exact}",
                sp.pos_turn
            );
        }
        assert!(trace.iter().all(|sp| sp.pos_turn <= 1.0 + 1e-9));
        // The velocity feed-forward is the filtered trajectory's slope, the torque its
        // acceleration times the inertia.
        for w in trace.windows(2).skip(100).step_by(500) {
            let slope = (w[1].pos_turn - w[0].pos_turn) / dt_s;
            assert!((w[1].vel_turn_s - slope).abs() < 1e-9);
            let accel = (w[1].vel_turn_s - w[0].vel_turn_s) / dt_s;
            assert!((w[1].torque_nm - 0.01 * accel).abs() < 1e-9);
        }
        assert!(trace[0].torque_nm > 0.0 && trace[4000].torque_nm < 0.0);
    }

    #[test]
    fn the_velocity_ramp_keeps_its_rate_and_passthrough_and_inactive_do_as_named() {
        let (dt_s, t) = (1.0 / 8000.0, tuning());
        let mut stage = InputStage::default();
        let fast = Targets {
            vel_turn_s: 2.0,
            torque_nm: 0.3,
            ..Targets::default()
        };
        let mut sp = Targets::default();
        for _ in 0..800 {
            sp = stage.update(InputMode::VelRamp, &fast, &t, dt_s).unwrap();
        }
        // 10 turn/s² for 0.1 s.
        assert!((sp.vel_turn_s - 1.0).abs() < 1e-9, "{}", sp.vel_turn_s);
        assert!((sp.torque_nm - 10.0 * 0.01).abs() < 1e-9);
        let held = stage.update(InputMode::Inactive, &Targets::default(), &t, dt_s);
        assert_eq!(held, Some(sp));
        let through = stage.update(InputMode::Passthrough, &fast, &t, dt_s);
        assert_eq!(through, Some(fast));
        for mode in [
            InputMode::TrapTraj,
            InputMode::TorqueRamp,
            InputMode::Mirror,
            InputMode::MixChannels,
            InputMode::Tuning,
            InputMode::Unknown(42),
        ] {
            assert_eq!(stage.update(mode, &fast, &t, dt_s), None, "{mode:?}");
        }
    }
}
