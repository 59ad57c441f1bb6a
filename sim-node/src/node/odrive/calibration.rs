//! The axis's calibration procedures, in simulated time. A requested calibration state runs
//! as a sequence of phases, each reported as the axis state while it lasts, as the firmware
//! reports them: `FULL_CALIBRATION_SEQUENCE` is `MOTOR_CALIBRATION` then
//! `ENCODER_OFFSET_CALIBRATION`. The motor does not turn in the emulation. With the fault
//! `calibration-fails` the motor calibration ends in PHASE_RESISTANCE_OUT_OF_RANGE, the
//! firmware's finding for a motor that is not connected.

use canjoint_protocol::odrive::{AxisState, Profile};

use crate::node_config::NodeConfig;

/// One calibration procedure under way.
#[derive(Debug, Clone)]
pub(super) struct Calibration {
    /// Each phase with the node time it ends at, in order.
    phases: Vec<(AxisState, f64)>,
    fails: bool,
}

/// What the procedure is doing at a time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Progress {
    /// In this phase.
    Running(AxisState),
    /// Done, every phase passed.
    Succeeded,
    /// The motor calibration failed.
    Failed,
}

impl Calibration {
    /// The procedure for `requested` starting at `now_s`, or `None` where `requested` is no
    /// calibration of `profile`.
    pub(super) fn start(
        requested: AxisState,
        profile: Profile,
        config: &NodeConfig,
        fails: bool,
        now_s: f64,
    ) -> Option<Calibration> {
        let motor = (AxisState::MotorCalibration, config.motor_calibration_s);
        let encoder = |state| (state, config.encoder_calibration_s);
        let steps: Vec<(AxisState, f64)> = match requested {
            AxisState::FullCalibrationSequence => {
                vec![motor, encoder(AxisState::EncoderOffsetCalibration)]
            }
            AxisState::MotorCalibration => vec![motor],
            AxisState::EncoderOffsetCalibration
            | AxisState::EncoderIndexSearch
            | AxisState::EncoderDirFind
            | AxisState::EncoderHallPolarityCalibration
            | AxisState::EncoderHallPhaseCalibration => vec![encoder(requested)],
            AxisState::AnticoggingCalibration if profile == Profile::Fw06 => {
                vec![encoder(requested)]
            }
            _ => return None,
        };
        let mut end_s = now_s;
        let phases = steps
            .into_iter()
            .map(|(state, duration_s)| {
                end_s += duration_s;
                (state, end_s)
            })
            .collect();
        Some(Calibration { phases, fails })
    }

    /// Where the procedure is at `now_s`.
    pub(super) fn progress(&self, now_s: f64) -> Progress {
        for &(state, end_s) in &self.phases {
            if now_s < end_s {
                return Progress::Running(state);
            }
            if self.fails && state == AxisState::MotorCalibration {
                return Progress::Failed;
            }
        }
        if self.fails
            && !self
                .phases
                .iter()
                .any(|(s, _)| *s == AxisState::MotorCalibration)
        {
            // A procedure without a motor phase still needs a calibrated motor.
            return Progress::Failed;
        }
        Progress::Succeeded
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_sequence_runs_its_phases_in_order_and_can_fail_in_the_first() {
        let config = NodeConfig::default();
        let (motor_s, encoder_s) = (config.motor_calibration_s, config.encoder_calibration_s);
        let full = AxisState::FullCalibrationSequence;
        let c = Calibration::start(full, Profile::Fw06, &config, false, 10.0).unwrap();
        assert_eq!(
            c.progress(10.0),
            Progress::Running(AxisState::MotorCalibration)
        );
        assert_eq!(
            c.progress(10.0 + motor_s + 1e-6),
            Progress::Running(AxisState::EncoderOffsetCalibration)
        );
        assert_eq!(c.progress(10.0 + motor_s + encoder_s), Progress::Succeeded);
        let failing = Calibration::start(full, Profile::Fw05, &config, true, 0.0).unwrap();
        assert_eq!(failing.progress(motor_s), Progress::Failed);
    }

    #[test]
    fn other_states_and_fw_0_5_anticogging_are_no_calibration() {
        let config = NodeConfig::default();
        for (state, profile) in [
            (AxisState::ClosedLoopControl, Profile::Fw06),
            (AxisState::Idle, Profile::Fw06),
            (AxisState::AnticoggingCalibration, Profile::Fw05),
        ] {
            assert!(Calibration::start(state, profile, &config, false, 0.0).is_none());
        }
    }
}
