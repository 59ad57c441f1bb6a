//! The mode and fault registers' values, with their names.

use std::fmt;

/// The moteus operating mode (register 0x000).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    /// 0: stopped; writing it also clears a fault and the timeout latch.
    Stopped,
    /// 1: faulted (the fault register says why).
    Fault,
    /// 2–4: preparing to run (the code is kept).
    Preparing(u8),
    /// 5: raw PWM.
    Pwm,
    /// 6: voltage.
    Voltage,
    /// 7: voltage FOC.
    VoltageFoc,
    /// 8: voltage d/q.
    VoltageDq,
    /// 9: current (q/d current commands, 0x01C/0x01D).
    Current,
    /// 10: position (the gateway's position, impedance and torque commands).
    Position,
    /// 11: the watchdog expired; latched until a stop.
    Timeout,
    /// 12: zero velocity.
    ZeroVelocity,
    /// 13: stay within bounds.
    StayWithin,
    /// 14: measuring inductance.
    MeasureInductance,
    /// 15: brake (phases shorted).
    Brake,
    /// A code this crate does not know.
    Other(u8),
}

impl Mode {
    /// The mode of a register value.
    pub fn from_code(code: u8) -> Self {
        match code {
            0 => Mode::Stopped,
            1 => Mode::Fault,
            2..=4 => Mode::Preparing(code),
            5 => Mode::Pwm,
            6 => Mode::Voltage,
            7 => Mode::VoltageFoc,
            8 => Mode::VoltageDq,
            9 => Mode::Current,
            10 => Mode::Position,
            11 => Mode::Timeout,
            12 => Mode::ZeroVelocity,
            13 => Mode::StayWithin,
            14 => Mode::MeasureInductance,
            15 => Mode::Brake,
            other => Mode::Other(other),
        }
    }

    /// The register value.
    pub fn code(self) -> u8 {
        match self {
            Mode::Stopped => 0,
            Mode::Fault => 1,
            Mode::Preparing(code) | Mode::Other(code) => code,
            Mode::Pwm => 5,
            Mode::Voltage => 6,
            Mode::VoltageFoc => 7,
            Mode::VoltageDq => 8,
            Mode::Current => 9,
            Mode::Position => 10,
            Mode::Timeout => 11,
            Mode::ZeroVelocity => 12,
            Mode::StayWithin => 13,
            Mode::MeasureInductance => 14,
            Mode::Brake => 15,
        }
    }

    /// The mode's name, lower case (`position`, `timeout`, …).
    pub fn name(self) -> &'static str {
        match self {
            Mode::Stopped => "stopped",
            Mode::Fault => "fault",
            Mode::Preparing(_) => "preparing",
            Mode::Pwm => "pwm",
            Mode::Voltage => "voltage",
            Mode::VoltageFoc => "voltage-foc",
            Mode::VoltageDq => "voltage-dq",
            Mode::Current => "current",
            Mode::Position => "position",
            Mode::Timeout => "timeout",
            Mode::ZeroVelocity => "zero-velocity",
            Mode::StayWithin => "stay-within",
            Mode::MeasureInductance => "measure-inductance",
            Mode::Brake => "brake",
            Mode::Other(_) => "unknown",
        }
    }
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({})", self.name(), self.code())
    }
}

/// The fault register (0x00F): 0, a fault (codes 32–50; the drive is in [`Mode::Fault`]), or
/// the code of a limit that is holding the output back (96–103).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Fault {
    /// 0: nothing wrong.
    None,
    /// 32–50: a fault, with its name where this crate knows it.
    Fault(u8),
    /// 96–103: a limit is active (not a fault).
    LimitActive(u8),
    /// Any other code.
    Other(u8),
}

/// The names of the fault codes from 32 on, in the firmware's error list.
const FAULT_NAMES: [&str; 15] = [
    "calibration fault",
    "motor driver fault",
    "over voltage",
    "encoder fault",
    "motor not configured",
    "PWM cycle overrun",
    "over temperature",
    "start outside limit",
    "under voltage",
    "config changed",
    "theta invalid",
    "position invalid",
    "driver enable fault",
    "stop position deprecated",
    "timing violation",
];

impl Fault {
    /// The fault of a register value.
    pub fn from_code(code: u8) -> Self {
        match code {
            0 => Fault::None,
            32..=50 => Fault::Fault(code),
            96..=103 => Fault::LimitActive(code),
            other => Fault::Other(other),
        }
    }

    /// The register value.
    pub fn code(self) -> u8 {
        match self {
            Fault::None => 0,
            Fault::Fault(code) | Fault::LimitActive(code) | Fault::Other(code) => code,
        }
    }

    /// True for a fault code (32–50).
    pub fn is_fault(self) -> bool {
        matches!(self, Fault::Fault(_))
    }

    /// The fault's name (`"under voltage"`), or what kind of code it is.
    pub fn name(self) -> &'static str {
        match self {
            Fault::None => "none",
            Fault::Fault(code) => FAULT_NAMES
                .get(usize::from(code - 32))
                .copied()
                .unwrap_or("fault"),
            Fault::LimitActive(_) => "limit active",
            Fault::Other(_) => "unknown",
        }
    }
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({})", self.name(), self.code())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_round_trips_and_has_a_name() {
        for code in 0..=255u8 {
            assert_eq!(Mode::from_code(code).code(), code);
            assert_eq!(Fault::from_code(code).code(), code);
            assert!(!Fault::from_code(code).name().is_empty());
        }
        assert_eq!(Mode::from_code(11).to_string(), "timeout (11)");
        assert_eq!(Fault::from_code(40).to_string(), "under voltage (40)");
        assert_eq!(Fault::from_code(33).name(), "motor driver fault");
        assert_eq!(Fault::from_code(48).name(), "fault");
        assert!(Fault::from_code(39).is_fault());
        assert!(!Fault::from_code(97).is_fault());
    }
}
