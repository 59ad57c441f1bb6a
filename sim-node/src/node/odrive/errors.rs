//! The axis's latched errors, kept profile-neutral and reported in each firmware's words.
//!
//! | error | fw 0.6 axis error | fw 0.5 axis error (+ sub-error word) |
//! |---|---|---|
//! | motor over temperature | MOTOR_OVER_TEMP | MOTOR_FAILED (motor MOTOR_THERMISTOR_OVER_TEMP 0x2_0000) |
//! | FET over temperature | INVERTER_OVER_TEMP | MOTOR_FAILED (motor FET_THERMISTOR_OVER_TEMP 0x4_0000) |
//! | DC bus over/under voltage | DC_BUS_OVER_VOLTAGE / DC_BUS_UNDER_VOLTAGE | MOTOR_FAILED (motor SYSTEM_LEVEL 0x100_0000) |
//! | over current | CURRENT_LIMIT_VIOLATION | MOTOR_FAILED (motor CURRENT_LIMIT_VIOLATION 0x1000) |
//! | overspeed | VELOCITY_LIMIT_VIOLATION | CONTROLLER_FAILED (controller OVERSPEED 0x1) |
//! | watchdog | WATCHDOG_TIMER_EXPIRED | WATCHDOG_TIMER_EXPIRED |
//! | Estop | ESTOP_REQUESTED | ESTOP_REQUESTED |
//! | failed motor calibration | CALIBRATION_ERROR | MOTOR_FAILED (motor PHASE_RESISTANCE_OUT_OF_RANGE 0x1) |
//! | input mode not run | BAD_CONFIG (the sim's choice: fw 0.6 names no error of its own for it) | CONTROLLER_FAILED (controller INVALID_INPUT_MODE 0x2) |

use canjoint_protocol::odrive::{AxisErrorV05, AxisErrorV06, Profile};

use crate::faults::DriveErrorKind;

/// One latched axis error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AxisFault {
    /// An injected drive error (`--fault drive-error=KIND`): temperature, bus voltage or
    /// current.
    Drive(DriveErrorKind),
    /// In closed loop, the motor velocity estimate exceeded `vel_limit_tolerance` times the
    /// velocity limit (configured, or set by Set_Limits), with `enable_overspeed_error` on.
    Overspeed,
    /// No frame reached the armed axis within the watchdog timeout.
    Watchdog,
    /// The host sent Estop.
    Estop,
    /// A motor calibration failed (`--fault calibration-fails`).
    Calibration,
    /// In closed loop with an input mode the controller does not run (only PASSTHROUGH,
    /// POS_FILTER, VEL_RAMP and INACTIVE are emulated).
    InvalidInputMode,
}

/// fw 0.5 motor error bits this emulation raises (`Motor.Error`, fw 0.5.2+).
const V05_MOTOR_PHASE_RESISTANCE_OUT_OF_RANGE: u64 = 0x1;
const V05_MOTOR_CURRENT_LIMIT_VIOLATION: u64 = 0x1000;
const V05_MOTOR_THERMISTOR_OVER_TEMP: u64 = 0x2_0000;
const V05_FET_THERMISTOR_OVER_TEMP: u64 = 0x4_0000;
const V05_MOTOR_SYSTEM_LEVEL: u64 = 0x100_0000;
/// fw 0.5 `Controller.Error.OVERSPEED`.
const V05_CONTROLLER_OVERSPEED: u32 = 0x1;
/// fw 0.5 `Controller.Error.INVALID_INPUT_MODE`.
const V05_CONTROLLER_INVALID_INPUT_MODE: u32 = 0x2;

impl AxisFault {
    const ALL: [AxisFault; 10] = [
        AxisFault::Drive(DriveErrorKind::MotorOverTemp),
        AxisFault::Drive(DriveErrorKind::FetOverTemp),
        AxisFault::Drive(DriveErrorKind::OverVoltage),
        AxisFault::Drive(DriveErrorKind::UnderVoltage),
        AxisFault::Drive(DriveErrorKind::OverCurrent),
        AxisFault::Overspeed,
        AxisFault::Watchdog,
        AxisFault::Estop,
        AxisFault::Calibration,
        AxisFault::InvalidInputMode,
    ];

    fn bit(self) -> u16 {
        1 << AxisFault::ALL.iter().position(|f| *f == self).unwrap_or(0)
    }

    fn v06(self) -> AxisErrorV06 {
        match self {
            AxisFault::Drive(DriveErrorKind::MotorOverTemp) => AxisErrorV06::MOTOR_OVER_TEMP,
            AxisFault::Drive(DriveErrorKind::FetOverTemp) => AxisErrorV06::INVERTER_OVER_TEMP,
            AxisFault::Drive(DriveErrorKind::OverVoltage) => AxisErrorV06::DC_BUS_OVER_VOLTAGE,
            AxisFault::Drive(DriveErrorKind::UnderVoltage) => AxisErrorV06::DC_BUS_UNDER_VOLTAGE,
            AxisFault::Drive(DriveErrorKind::OverCurrent) => AxisErrorV06::CURRENT_LIMIT_VIOLATION,
            AxisFault::Overspeed => AxisErrorV06::VELOCITY_LIMIT_VIOLATION,
            AxisFault::Watchdog => AxisErrorV06::WATCHDOG_TIMER_EXPIRED,
            AxisFault::Estop => AxisErrorV06::ESTOP_REQUESTED,
            AxisFault::Calibration => AxisErrorV06::CALIBRATION_ERROR,
            AxisFault::InvalidInputMode => AxisErrorV06::BAD_CONFIG,
        }
    }

    fn v05(self) -> AxisErrorV05 {
        match self {
            AxisFault::Drive(_) | AxisFault::Calibration => AxisErrorV05::MOTOR_FAILED,
            AxisFault::Overspeed | AxisFault::InvalidInputMode => AxisErrorV05::CONTROLLER_FAILED,
            AxisFault::Watchdog => AxisErrorV05::WATCHDOG_TIMER_EXPIRED,
            AxisFault::Estop => AxisErrorV05::ESTOP_REQUESTED,
        }
    }

    fn v05_motor(self) -> u64 {
        match self {
            AxisFault::Drive(DriveErrorKind::MotorOverTemp) => V05_MOTOR_THERMISTOR_OVER_TEMP,
            AxisFault::Drive(DriveErrorKind::FetOverTemp) => V05_FET_THERMISTOR_OVER_TEMP,
            AxisFault::Drive(DriveErrorKind::OverVoltage | DriveErrorKind::UnderVoltage) => {
                V05_MOTOR_SYSTEM_LEVEL
            }
            AxisFault::Drive(DriveErrorKind::OverCurrent) => V05_MOTOR_CURRENT_LIMIT_VIOLATION,
            AxisFault::Calibration => V05_MOTOR_PHASE_RESISTANCE_OUT_OF_RANGE,
            _ => 0,
        }
    }
}

/// A set of latched axis errors.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FaultSet(u16);

impl FaultSet {
    /// Latches `fault` (idempotent).
    pub(crate) fn insert(&mut self, fault: AxisFault) {
        self.0 |= fault.bit();
    }

    /// True when no error is latched.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// True when `fault` is latched.
    pub fn contains(self, fault: AxisFault) -> bool {
        self.0 & fault.bit() != 0
    }

    fn iter(self) -> impl Iterator<Item = AxisFault> {
        AxisFault::ALL
            .into_iter()
            .filter(move |f| self.contains(*f))
    }

    /// The heartbeat's axis error word in `profile`.
    pub fn axis_error(self, profile: Profile) -> u32 {
        match profile {
            Profile::Fw06 => self
                .iter()
                .fold(AxisErrorV06::empty(), |w, f| w | f.v06())
                .bits(),
            Profile::Fw05 => self
                .iter()
                .fold(AxisErrorV05::empty(), |w, f| w | f.v05())
                .bits(),
        }
    }

    /// fw 0.6 error bits.
    pub fn v06(self) -> AxisErrorV06 {
        AxisErrorV06::from_bits_retain(self.axis_error(Profile::Fw06))
    }

    /// fw 0.5 motor error word (Get_Motor_Error).
    pub fn v05_motor_error(self) -> u64 {
        self.iter().fold(0, |w, f| w | f.v05_motor())
    }

    /// fw 0.5 controller error word (Get_Controller_Error).
    pub fn v05_controller_error(self) -> u32 {
        let bit = |fault, word| if self.contains(fault) { word } else { 0 };
        bit(AxisFault::Overspeed, V05_CONTROLLER_OVERSPEED)
            | bit(
                AxisFault::InvalidInputMode,
                V05_CONTROLLER_INVALID_INPUT_MODE,
            )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn words_per_profile() {
        let mut set = FaultSet::default();
        assert!(set.is_empty());
        set.insert(AxisFault::Watchdog);
        assert_eq!(set.axis_error(Profile::Fw06), 0x0100_0000);
        assert_eq!(set.axis_error(Profile::Fw05), 0x800);
        set.insert(AxisFault::Estop);
        assert_eq!(set.axis_error(Profile::Fw06), 0x0300_0000);
        assert_eq!(set.axis_error(Profile::Fw05), 0x4800);
        set.insert(AxisFault::Drive(DriveErrorKind::MotorOverTemp));
        assert_eq!(set.v06(), AxisErrorV06::from_bits_retain(0x0300_2000));
        assert_eq!(set.axis_error(Profile::Fw05), 0x4840);
        assert_eq!(set.v05_motor_error(), 0x2_0000);
        assert_eq!(set.v05_controller_error(), 0);
        set.insert(AxisFault::Overspeed);
        assert_eq!(set.v05_controller_error(), 1);
        set.insert(AxisFault::InvalidInputMode);
        assert_eq!(set.v05_controller_error(), 3);
        assert!(set.v06().contains(AxisErrorV06::BAD_CONFIG));
    }
}
