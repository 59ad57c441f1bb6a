//! Enumerations carried in CANSimple payloads. Each keeps unknown raw values
//! (`Unknown(raw)`) so that decoding never fails on a value a newer firmware adds.

use std::fmt;
use std::str::FromStr;

use crate::error::ProtocolError;

/// Defines a wire enum with `from_raw`, `raw`, `name`, `Display`, `FromStr` (name in any
/// case with `-` or `_`, an alias, or a decimal/`0x` number) and, with `serde`, `Serialize`
/// (the name, or the number when unknown).
macro_rules! wire_enum {
    (
        $(#[$meta:meta])*
        $name:ident: $raw:ty, $kind:literal {
            $( $(#[$vmeta:meta])* $variant:ident = $value:literal => $text:literal $(| $alias:literal)*, )+
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $name {
            $( $(#[$vmeta])* $variant, )+
            /// A raw value this crate has no name for (always built by `from_raw`).
            Unknown($raw),
        }

        impl $name {
            /// Every named member.
            pub const KNOWN: &'static [$name] = &[$($name::$variant),+];

            /// The member for a raw wire value; unknown values are kept.
            pub const fn from_raw(raw: $raw) -> Self {
                match raw {
                    $( $value => $name::$variant, )+
                    other => $name::Unknown(other),
                }
            }

            /// The raw wire value.
            pub const fn raw(self) -> $raw {
                match self {
                    $( $name::$variant => $value, )+
                    $name::Unknown(raw) => raw,
                }
            }

            /// The firmware's name for a known member.
            pub const fn name(self) -> Option<&'static str> {
                match self {
                    $( $name::$variant => Some($text), )+
                    $name::Unknown(_) => None,
                }
            }

            fn from_name(normalized: &str) -> Option<Self> {
                match normalized {
                    $( $text $(| $alias)* => Some($name::$variant), )+
                    _ => None,
                }
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                match self.name() {
                    Some(text) => f.write_str(text),
                    None => write!(f, "{}", self.raw()),
                }
            }
        }

        impl FromStr for $name {
            type Err = ProtocolError;

            fn from_str(s: &str) -> Result<Self, Self::Err> {
                let normalized = s.trim().to_ascii_uppercase().replace('-', "_");
                if let Some(member) = $name::from_name(&normalized) {
                    return Ok(member);
                }
                parse_number(s.trim()).and_then(|n| <$raw>::try_from(n).ok()).map($name::from_raw).ok_or_else(|| {
                    ProtocolError::UnknownName {
                        kind: $kind,
                        value: s.to_owned(),
                        expected: [$($text),+].join(", ") + " or a number",
                    }
                })
            }
        }

        #[cfg(feature = "serde")]
        impl serde::Serialize for $name {
            fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
                match self.name() {
                    Some(text) => serializer.serialize_str(text),
                    None => serializer.serialize_u64(u64::from(self.raw())),
                }
            }
        }
    };
}

/// Parses a decimal or `0x`-prefixed hexadecimal number.
fn parse_number(s: &str) -> Option<u64> {
    match s.strip_prefix("0x").or_else(|| s.strip_prefix("0X")) {
        Some(hex) => u64::from_str_radix(hex, 16).ok(),
        None => s.parse().ok(),
    }
}

wire_enum! {
    /// `Axis.AxisState` (the same numbers in fw 0.5 and 0.6; 5 was fw 0.4's sensorless control).
    AxisState: u32, "axis state" {
        Undefined = 0 => "UNDEFINED",
        Idle = 1 => "IDLE",
        StartupSequence = 2 => "STARTUP_SEQUENCE",
        FullCalibrationSequence = 3 => "FULL_CALIBRATION_SEQUENCE" | "FULL_CALIBRATION",
        MotorCalibration = 4 => "MOTOR_CALIBRATION",
        EncoderIndexSearch = 6 => "ENCODER_INDEX_SEARCH",
        EncoderOffsetCalibration = 7 => "ENCODER_OFFSET_CALIBRATION",
        ClosedLoopControl = 8 => "CLOSED_LOOP_CONTROL" | "CLOSED_LOOP",
        LockinSpin = 9 => "LOCKIN_SPIN",
        EncoderDirFind = 10 => "ENCODER_DIR_FIND",
        Homing = 11 => "HOMING",
        EncoderHallPolarityCalibration = 12 => "ENCODER_HALL_POLARITY_CALIBRATION",
        EncoderHallPhaseCalibration = 13 => "ENCODER_HALL_PHASE_CALIBRATION",
        /// fw 0.6 only.
        AnticoggingCalibration = 14 => "ANTICOGGING_CALIBRATION",
    }
}

wire_enum! {
    /// `Controller.ControlMode`.
    ControlMode: u32, "control mode" {
        VoltageControl = 0 => "VOLTAGE_CONTROL" | "VOLTAGE",
        TorqueControl = 1 => "TORQUE_CONTROL" | "TORQUE",
        VelocityControl = 2 => "VELOCITY_CONTROL" | "VELOCITY",
        PositionControl = 3 => "POSITION_CONTROL" | "POSITION",
    }
}

wire_enum! {
    /// `Controller.InputMode`.
    InputMode: u32, "input mode" {
        Inactive = 0 => "INACTIVE",
        Passthrough = 1 => "PASSTHROUGH",
        VelRamp = 2 => "VEL_RAMP",
        PosFilter = 3 => "POS_FILTER",
        MixChannels = 4 => "MIX_CHANNELS",
        TrapTraj = 5 => "TRAP_TRAJ",
        TorqueRamp = 6 => "TORQUE_RAMP",
        Mirror = 7 => "MIRROR",
        Tuning = 8 => "TUNING",
    }
}

wire_enum! {
    /// fw 0.6 `ProcedureResult`, reported in the heartbeat after a state request.
    ProcedureResult: u8, "procedure result" {
        Success = 0 => "SUCCESS",
        Busy = 1 => "BUSY",
        Cancelled = 2 => "CANCELLED",
        Disarmed = 3 => "DISARMED",
        NoResponse = 4 => "NO_RESPONSE",
        PolePairCprMismatch = 5 => "POLE_PAIR_CPR_MISMATCH",
        PhaseResistanceOutOfRange = 6 => "PHASE_RESISTANCE_OUT_OF_RANGE",
        PhaseInductanceOutOfRange = 7 => "PHASE_INDUCTANCE_OUT_OF_RANGE",
        UnbalancedPhases = 8 => "UNBALANCED_PHASES",
        InvalidMotorType = 9 => "INVALID_MOTOR_TYPE",
        IllegalHallState = 10 => "ILLEGAL_HALL_STATE",
        Timeout = 11 => "TIMEOUT",
        HomingWithoutEndstop = 12 => "HOMING_WITHOUT_ENDSTOP",
        InvalidState = 13 => "INVALID_STATE",
        NotCalibrated = 14 => "NOT_CALIBRATED",
        NotConverging = 15 => "NOT_CONVERGING",
    }
}

wire_enum! {
    /// fw 0.6 Reboot action byte (fw 0.5's Reboot has no payload and always reboots).
    RebootAction: u8, "reboot action" {
        Reboot = 0 => "REBOOT",
        SaveConfiguration = 1 => "SAVE_CONFIGURATION" | "SAVE",
        EraseConfiguration = 2 => "ERASE_CONFIGURATION" | "ERASE",
        EnterDfuMode = 3 => "ENTER_DFU_MODE" | "DFU",
    }
}
