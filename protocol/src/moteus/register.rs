//! The moteus registers a gateway uses, and how each quantity is scaled into int8, int16 and
//! int32 values (f32 values carry the quantity unscaled).
//!
//! An integer value is the quantity divided by the scale of its type, truncated toward zero,
//! in f64 as the moteus Python library computes it (the firmware divides in f32, so a value
//! within rounding of a step may land one step apart there). The most negative integer of
//! each type means NaN ("unset": for the position command, hold the current position), and
//! values are limited to ±the type's maximum. The mode and fault registers are plain integers.

use super::multiplex::{Raw, Resolution};
use crate::error::ProtocolError;

/// A register number.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u16)]
pub enum Register {
    /// The operating mode ([`super::Mode`]); written first in every command.
    Mode = 0x000,
    /// Measured position, rev.
    Position = 0x001,
    /// Measured velocity, rev/s.
    Velocity = 0x002,
    /// Torque, N·m: the firmware's estimate from the measured q current and its torque
    /// constant.
    Torque = 0x003,
    /// Measured q-axis current, A.
    QCurrent = 0x004,
    /// Measured d-axis current, A.
    DCurrent = 0x005,
    /// Bus voltage, V.
    Voltage = 0x00D,
    /// Board temperature, °C.
    Temperature = 0x00E,
    /// Fault code ([`super::Fault`]).
    Fault = 0x00F,
    /// Commanded q-axis current in current mode, A.
    CommandQCurrent = 0x01C,
    /// Commanded d-axis current in current mode, A.
    CommandDCurrent = 0x01D,
    /// Position command, rev (NaN: hold the current position).
    CommandPosition = 0x020,
    /// Velocity command, rev/s.
    CommandVelocity = 0x021,
    /// Feedforward torque, N·m.
    CommandFeedforwardTorque = 0x022,
    /// Scale of the configured kp (1.0 by default).
    CommandKpScale = 0x023,
    /// Scale of the configured kd (1.0 by default).
    CommandKdScale = 0x024,
    /// Largest torque in this command, N·m (NaN: the configured limit).
    CommandMaxTorque = 0x025,
    /// Stop position, rev (deprecated by the firmware).
    CommandStopPosition = 0x026,
    /// Watchdog timeout of this command, s (0: `servo.default_timeout_s`; NaN: none).
    CommandTimeout = 0x027,
    /// Velocity limit of the trajectory, rev/s.
    CommandVelocityLimit = 0x028,
    /// Acceleration limit of the trajectory, rev/s² (NaN: configured; negative: none).
    CommandAccelLimit = 0x029,
}

/// What a register holds, which fixes its integer scales.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// A plain integer (mode, fault).
    Integer,
    /// Revolutions.
    Position,
    /// Revolutions per second.
    Velocity,
    /// Revolutions per second squared.
    Accel,
    /// N·m.
    Torque,
    /// A.
    Current,
    /// V.
    Voltage,
    /// °C.
    Temperature,
    /// Seconds.
    Time,
    /// A unitless scale (kp / kd scale, PWM): full scale 1.
    Scale,
}

impl Register {
    /// The register number.
    pub fn number(self) -> u32 {
        self as u32
    }

    /// What it holds.
    pub fn quantity(self) -> Quantity {
        use Register::*;
        match self {
            Mode | Fault => Quantity::Integer,
            Position | CommandPosition | CommandStopPosition => Quantity::Position,
            Velocity | CommandVelocity | CommandVelocityLimit => Quantity::Velocity,
            Torque | CommandFeedforwardTorque | CommandMaxTorque => Quantity::Torque,
            QCurrent | DCurrent | CommandQCurrent | CommandDCurrent => Quantity::Current,
            Voltage => Quantity::Voltage,
            Temperature => Quantity::Temperature,
            CommandKpScale | CommandKdScale => Quantity::Scale,
            CommandTimeout => Quantity::Time,
            CommandAccelLimit => Quantity::Accel,
        }
    }
}

impl Quantity {
    /// The value of one step of an integer type (1 for f32, which is unscaled).
    pub fn step(self, resolution: Resolution) -> f64 {
        let [i8, i16, i32] = match self {
            Quantity::Integer => [1.0, 1.0, 1.0],
            Quantity::Position => [0.01, 0.0001, 0.00001],
            Quantity::Velocity => [0.1, 0.00025, 0.00001],
            Quantity::Accel => [0.05, 0.001, 0.00001],
            Quantity::Torque => [0.5, 0.01, 0.001],
            Quantity::Voltage => [0.5, 0.1, 0.001],
            Quantity::Current | Quantity::Temperature => [1.0, 0.1, 0.001],
            Quantity::Time => [0.01, 0.001, 0.000001],
            Quantity::Scale => [1.0 / 127.0, 1.0 / 32767.0, 1.0 / 2147483647.0],
        };
        match resolution {
            Resolution::Int8 => i8,
            Resolution::Int16 => i16,
            Resolution::Int32 => i32,
            Resolution::F32 => 1.0,
        }
    }

    /// The largest magnitude an integer type carries (f32: any finite value).
    pub fn max(self, resolution: Resolution) -> f64 {
        top(resolution) * self.step(resolution)
    }

    /// `value` as a wire value; NaN becomes the type's NaN code. Fails (naming `field`) for an
    /// infinity, or a value beyond the type's range.
    pub fn encode(
        self,
        field: &'static str,
        value: f64,
        resolution: Resolution,
    ) -> Result<Raw, ProtocolError> {
        if value.is_infinite() {
            return Err(ProtocolError::NotFinite {
                field,
                value: value as f32,
            });
        }
        let step = self.step(resolution);
        let scaled = value / step;
        if scaled.abs() > top(resolution) {
            let max = self.max(resolution);
            return Err(ProtocolError::ValueOutOfBounds {
                field,
                value,
                min: -max,
                max,
            });
        }
        Ok(match resolution {
            Resolution::F32 => Raw::F32(value as f32),
            _ if value.is_nan() => match resolution {
                Resolution::Int8 => Raw::I8(i8::MIN),
                Resolution::Int16 => Raw::I16(i16::MIN),
                _ => Raw::I32(i32::MIN),
            },
            Resolution::Int8 => Raw::I8(scaled as i8),
            Resolution::Int16 => Raw::I16(scaled as i16),
            Resolution::Int32 => Raw::I32(scaled as i32),
        })
    }

    /// A wire value in the quantity's unit; the NaN codes give NaN (except for plain integers).
    pub fn decode(self, raw: Raw) -> f64 {
        let nan_code = matches!(
            raw,
            Raw::I8(i8::MIN) | Raw::I16(i16::MIN) | Raw::I32(i32::MIN)
        );
        if nan_code && self != Quantity::Integer {
            return f64::NAN;
        }
        let (value, resolution) = match raw {
            Raw::I8(v) => (f64::from(v), Resolution::Int8),
            Raw::I16(v) => (f64::from(v), Resolution::Int16),
            Raw::I32(v) => (f64::from(v), Resolution::Int32),
            Raw::F32(v) => (f64::from(v), Resolution::F32),
        };
        value * self.step(resolution)
    }
}

/// The largest integer of a type, in steps (f32: the largest finite f32).
fn top(resolution: Resolution) -> f64 {
    match resolution {
        Resolution::Int8 => f64::from(i8::MAX),
        Resolution::Int16 => f64::from(i16::MAX),
        Resolution::Int32 => f64::from(i32::MAX),
        Resolution::F32 => f64::from(f32::MAX),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalings_truncate_toward_zero_in_f64() {
        let q = Quantity::Velocity;
        // 0.5 / 0.00025 is 2000 in f64 (1999 in the firmware's f32).
        assert_eq!(
            q.encode("v", 0.5, Resolution::Int16).unwrap(),
            Raw::I16(2000)
        );
        assert_eq!(
            q.encode("v", -0.00049, Resolution::Int16).unwrap(),
            Raw::I16(-1)
        );
        assert_eq!(
            Quantity::Torque
                .encode("t", 0.29, Resolution::Int16)
                .unwrap(),
            Raw::I16(28)
        );
        assert_eq!(
            Quantity::Scale
                .encode("kp", 1.0, Resolution::Int16)
                .unwrap(),
            Raw::I16(32767)
        );
        assert_eq!(
            Quantity::Position
                .encode("p", f64::NAN, Resolution::Int8)
                .unwrap(),
            Raw::I8(-128)
        );
        assert!(Quantity::Position.decode(Raw::I32(i32::MIN)).is_nan());
        assert_eq!(Quantity::Integer.decode(Raw::I8(-128)), -128.0);
        assert_eq!(Quantity::Torque.decode(Raw::I16(-144)), -1.44);
        assert_eq!(Quantity::Voltage.decode(Raw::I8(24)), 12.0);
    }

    #[test]
    fn out_of_range_names_the_field() {
        let err = Quantity::Position
            .encode("position_rev", 3.3, Resolution::Int16)
            .unwrap_err();
        let ProtocolError::ValueOutOfBounds {
            field, value, max, ..
        } = err.clone()
        else {
            panic!("{err:?}")
        };
        assert_eq!((field, value), ("position_rev", 3.3));
        assert!((max - 3.2767).abs() < 1e-12);
        assert!(err.to_string().contains("position_rev = 3.3"), "{err}");
        assert!(matches!(
            Quantity::Torque.encode("t", f64::INFINITY, Resolution::F32),
            Err(ProtocolError::NotFinite { field: "t", .. })
        ));
        assert!(Quantity::Torque.encode("t", 1e39, Resolution::F32).is_err());
    }
}
