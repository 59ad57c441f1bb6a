//! Axis error bit sets of both firmware generations.

use bitflags::bitflags;

use super::Profile;

bitflags! {
    /// fw 0.6 `ODriveError` (heartbeat axis_error, Get_Error active_errors / disarm_reason).
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
    #[cfg_attr(feature = "serde", derive(serde::Serialize))]
    pub struct AxisErrorV06: u32 {
        /// The system is initializing or reconfiguring.
        const INITIALIZING = 0x1;
        /// An unexpected system-level error (firmware fault).
        const SYSTEM_LEVEL = 0x2;
        /// An internal timing requirement was violated.
        const TIMING_ERROR = 0x4;
        /// A needed position, velocity or phase estimate was missing or invalid.
        const MISSING_ESTIMATE = 0x8;
        /// The configuration is invalid or incomplete.
        const BAD_CONFIG = 0x10;
        /// The gate driver reported a fault.
        const DRV_FAULT = 0x20;
        /// No setpoint input was received (or its source stopped).
        const MISSING_INPUT = 0x40;
        /// The DC bus voltage went above its limit.
        const DC_BUS_OVER_VOLTAGE = 0x100;
        /// The DC bus voltage went below its limit.
        const DC_BUS_UNDER_VOLTAGE = 0x200;
        /// Too much current was drawn from the DC bus.
        const DC_BUS_OVER_CURRENT = 0x400;
        /// Too much current was fed back into the DC bus.
        const DC_BUS_OVER_REGEN_CURRENT = 0x800;
        /// The motor current exceeded its limit.
        const CURRENT_LIMIT_VIOLATION = 0x1000;
        /// The motor temperature exceeded its limit.
        const MOTOR_OVER_TEMP = 0x2000;
        /// The inverter (FET) temperature exceeded its limit.
        const INVERTER_OVER_TEMP = 0x4000;
        /// The velocity exceeded its limit.
        const VELOCITY_LIMIT_VIOLATION = 0x8000;
        /// The position left its allowed range.
        const POSITION_LIMIT_VIOLATION = 0x1_0000;
        /// The axis watchdog timer expired.
        const WATCHDOG_TIMER_EXPIRED = 0x0100_0000;
        /// An emergency stop was requested.
        const ESTOP_REQUESTED = 0x0200_0000;
        /// A spinout was detected (electrical and mechanical power disagree).
        const SPINOUT_DETECTED = 0x0400_0000;
        /// The brake resistor was disarmed.
        const BRAKE_RESISTOR_DISARMED = 0x0800_0000;
        /// An enabled thermistor is disconnected.
        const THERMISTOR_DISCONNECTED = 0x1000_0000;
        /// A calibration failed (see the procedure result).
        const CALIBRATION_ERROR = 0x4000_0000;
    }
}

bitflags! {
    /// fw 0.5 (0.5.2 and later) `Axis.Error` (heartbeat axis_error). Motor, encoder and
    /// controller errors have their own words (Get_Motor_Error etc.).
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
    #[cfg_attr(feature = "serde", derive(serde::Serialize))]
    pub struct AxisErrorV05: u32 {
        /// An invalid state was requested.
        const INVALID_STATE = 0x1;
        /// The motor reported an error (see Get_Motor_Error).
        const MOTOR_FAILED = 0x40;
        /// The sensorless estimator reported an error (see Get_Sensorless_Error).
        const SENSORLESS_ESTIMATOR_FAILED = 0x80;
        /// The encoder reported an error (see Get_Encoder_Error).
        const ENCODER_FAILED = 0x100;
        /// The controller reported an error (see Get_Controller_Error).
        const CONTROLLER_FAILED = 0x200;
        /// The axis watchdog timer expired.
        const WATCHDOG_TIMER_EXPIRED = 0x800;
        /// The min endstop was pressed.
        const MIN_ENDSTOP_PRESSED = 0x1000;
        /// The max endstop was pressed.
        const MAX_ENDSTOP_PRESSED = 0x2000;
        /// An emergency stop was requested.
        const ESTOP_REQUESTED = 0x4000;
        /// Homing was requested without the min endstop enabled.
        const HOMING_WITHOUT_ENDSTOP = 0x2_0000;
        /// The motor or inverter temperature exceeded its limit.
        const OVER_TEMP = 0x4_0000;
        /// The position is not known yet.
        const UNKNOWN_POSITION = 0x8_0000;
    }
}

bitflags! {
    /// fw 0.5 (0.5.2 and later) `Motor.Error` (Get_Motor_Error, 0x03), behind the axis error
    /// MOTOR_FAILED.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
    #[cfg_attr(feature = "serde", derive(serde::Serialize))]
    pub struct MotorErrorV05: u64 {
        /// Motor calibration measured a phase resistance out of range.
        const PHASE_RESISTANCE_OUT_OF_RANGE = 0x1;
        /// Motor calibration measured a phase inductance out of range.
        const PHASE_INDUCTANCE_OUT_OF_RANGE = 0x2;
        /// The gate driver chip reported a fault.
        const DRV_FAULT = 0x8;
        /// The control loop missed its deadline.
        const CONTROL_DEADLINE_MISSED = 0x10;
        /// The modulation magnitude exceeded its limit.
        const MODULATION_MAGNITUDE = 0x80;
        /// A current sensor saturated.
        const CURRENT_SENSE_SATURATION = 0x400;
        /// The motor current exceeded its limit.
        const CURRENT_LIMIT_VIOLATION = 0x1000;
        /// The modulation came out NaN.
        const MODULATION_IS_NAN = 0x1_0000;
        /// The motor thermistor is over temperature.
        const MOTOR_THERMISTOR_OVER_TEMP = 0x2_0000;
        /// The FET thermistor is over temperature.
        const FET_THERMISTOR_OVER_TEMP = 0x4_0000;
        /// A timer update was missed.
        const TIMER_UPDATE_MISSED = 0x8_0000;
        /// No current measurement was available.
        const CURRENT_MEASUREMENT_UNAVAILABLE = 0x10_0000;
        /// The motor's controller failed.
        const CONTROLLER_FAILED = 0x20_0000;
        /// The DC bus current was out of range.
        const I_BUS_OUT_OF_RANGE = 0x40_0000;
        /// The brake resistor was disarmed.
        const BRAKE_RESISTOR_DISARMED = 0x80_0000;
        /// A system-level error (bus voltage, …) disarmed the motor.
        const SYSTEM_LEVEL = 0x100_0000;
        /// Bad timing.
        const BAD_TIMING = 0x200_0000;
        /// The phase estimate is unknown.
        const UNKNOWN_PHASE_ESTIMATE = 0x400_0000;
        /// The phase velocity is unknown.
        const UNKNOWN_PHASE_VEL = 0x800_0000;
        /// The torque is unknown.
        const UNKNOWN_TORQUE = 0x1000_0000;
        /// The current command is unknown.
        const UNKNOWN_CURRENT_COMMAND = 0x2000_0000;
        /// The current measurement is unknown.
        const UNKNOWN_CURRENT_MEASUREMENT = 0x4000_0000;
        /// The bus voltage is unknown.
        const UNKNOWN_VBUS_VOLTAGE = 0x8000_0000;
        /// The voltage command is unknown.
        const UNKNOWN_VOLTAGE_COMMAND = 0x1_0000_0000;
        /// The gains are unknown.
        const UNKNOWN_GAINS = 0x2_0000_0000;
        /// The controller is still initialising.
        const CONTROLLER_INITIALIZING = 0x4_0000_0000;
        /// Motor calibration found the phases unbalanced.
        const UNBALANCED_PHASES = 0x8_0000_0000;
    }
}

/// The names of the bits set in a fw 0.5 motor error word, in bit order; unnamed bits as one
/// `0x…` entry.
pub fn motor_error_names_v05(raw: u64) -> Vec<String> {
    let known = MotorErrorV05::from_bits_retain(raw);
    let mut names: Vec<String> = known.iter_names().map(|(n, _)| n.to_owned()).collect();
    let unknown = raw & !MotorErrorV05::all().bits();
    if unknown != 0 {
        names.push(format!("0x{unknown:X}"));
    }
    names
}

/// The names of the bits set in a raw axis error word, in bit order, for `profile`.
/// Bits the profile does not name are left out (see [`unknown_axis_error_bits`]).
pub fn axis_error_names(profile: Profile, raw: u32) -> Vec<&'static str> {
    match profile {
        Profile::Fw06 => AxisErrorV06::from_bits_retain(raw)
            .iter_names()
            .map(|(name, _)| name)
            .collect(),
        Profile::Fw05 => AxisErrorV05::from_bits_retain(raw)
            .iter_names()
            .map(|(name, _)| name)
            .collect(),
    }
}

/// The bits of a raw axis error word that `profile` has no name for.
pub fn unknown_axis_error_bits(profile: Profile, raw: u32) -> u32 {
    match profile {
        Profile::Fw06 => raw & !AxisErrorV06::all().bits(),
        Profile::Fw05 => raw & !AxisErrorV05::all().bits(),
    }
}
