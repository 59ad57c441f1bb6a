//! Axis error bit sets of both firmware generations.

use bitflags::bitflags;

use super::Profile;

bitflags! {
    /// fw 0.6 `ODriveError` (heartbeat axis_error, Get_Error active_errors / disarm_reason).
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
    #[cfg_attr(feature = "serde", derive(serde::Serialize))]
    pub struct AxisErrorV06: u32 {
        const INITIALIZING = 0x1;
        const SYSTEM_LEVEL = 0x2;
        const TIMING_ERROR = 0x4;
        const MISSING_ESTIMATE = 0x8;
        const BAD_CONFIG = 0x10;
        const DRV_FAULT = 0x20;
        const MISSING_INPUT = 0x40;
        const DC_BUS_OVER_VOLTAGE = 0x100;
        const DC_BUS_UNDER_VOLTAGE = 0x200;
        const DC_BUS_OVER_CURRENT = 0x400;
        const DC_BUS_OVER_REGEN_CURRENT = 0x800;
        const CURRENT_LIMIT_VIOLATION = 0x1000;
        const MOTOR_OVER_TEMP = 0x2000;
        const INVERTER_OVER_TEMP = 0x4000;
        const VELOCITY_LIMIT_VIOLATION = 0x8000;
        const POSITION_LIMIT_VIOLATION = 0x1_0000;
        const WATCHDOG_TIMER_EXPIRED = 0x0100_0000;
        const ESTOP_REQUESTED = 0x0200_0000;
        const SPINOUT_DETECTED = 0x0400_0000;
        const BRAKE_RESISTOR_DISARMED = 0x0800_0000;
        const THERMISTOR_DISCONNECTED = 0x1000_0000;
        const CALIBRATION_ERROR = 0x4000_0000;
    }
}

bitflags! {
    /// fw 0.5 (0.5.2 and later) `Axis.Error` (heartbeat axis_error). Motor, encoder and
    /// controller errors have their own words (Get_Motor_Error etc.).
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
    #[cfg_attr(feature = "serde", derive(serde::Serialize))]
    pub struct AxisErrorV05: u32 {
        const INVALID_STATE = 0x1;
        const MOTOR_FAILED = 0x40;
        const SENSORLESS_ESTIMATOR_FAILED = 0x80;
        const ENCODER_FAILED = 0x100;
        const CONTROLLER_FAILED = 0x200;
        const WATCHDOG_TIMER_EXPIRED = 0x800;
        const MIN_ENDSTOP_PRESSED = 0x1000;
        const MAX_ENDSTOP_PRESSED = 0x2000;
        const ESTOP_REQUESTED = 0x4000;
        const HOMING_WITHOUT_ENDSTOP = 0x2_0000;
        const OVER_TEMP = 0x4_0000;
        const UNKNOWN_POSITION = 0x8_0000;
    }
}

/// The names of the bits set in a raw axis error word, in bit order, for `profile`.
/// Bits the profile does not name are left out (see [`unknown_axis_error_bits`]).
pub fn axis_error_names(profile: Profile, raw: u32) -> Vec<&'static str> {
    match profile {
        Profile::Odrive => AxisErrorV06::from_bits_retain(raw)
            .iter_names()
            .map(|(name, _)| name)
            .collect(),
        Profile::OdriveV3 => AxisErrorV05::from_bits_retain(raw)
            .iter_names()
            .map(|(name, _)| name)
            .collect(),
    }
}

/// The bits of a raw axis error word that `profile` has no name for.
pub fn unknown_axis_error_bits(profile: Profile, raw: u32) -> u32 {
    match profile {
        Profile::Odrive => raw & !AxisErrorV06::all().bits(),
        Profile::OdriveV3 => raw & !AxisErrorV05::all().bits(),
    }
}
