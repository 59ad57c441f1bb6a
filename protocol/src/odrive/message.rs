//! Typed CANSimple messages of both profiles, in the drive's own units
//! (turns, turn/s, motor-side N·m, A, V, °C, W).

use super::{
    AxisErrorV05, AxisErrorV06, AxisState, CmdId, ControlMode, InputMode, ProcedureResult, Profile,
    RebootAction,
};

/// The cyclic status message (0x01).
///
/// One struct for both profiles: fw 0.6 fills `procedure_result`; fw 0.5 fills the three
/// `*_error_flag`s. The encoder writes only the fields of the chosen profile and the decoder
/// leaves the other profile's fields at their defaults (`Success`, `false`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct Heartbeat {
    /// Raw axis error word; see [`Heartbeat::errors_v06`] / [`Heartbeat::errors_v05`].
    pub axis_error: u32,
    /// Current axis state (one byte on the wire).
    pub axis_state: AxisState,
    /// fw 0.6: result of the last procedure (calibration etc.).
    pub procedure_result: ProcedureResult,
    /// Trajectory done (fw 0.6 byte 6 bit 0; fw 0.5 byte 7 bit 7).
    pub trajectory_done: bool,
    /// fw 0.5: motor error word is non-zero.
    pub motor_error_flag: bool,
    /// fw 0.5: encoder error word is non-zero.
    pub encoder_error_flag: bool,
    /// fw 0.5: controller error word is non-zero.
    pub controller_error_flag: bool,
}

impl Heartbeat {
    /// A heartbeat with no errors in `axis_state`, trajectory not done.
    pub const fn new(axis_state: AxisState) -> Self {
        Heartbeat {
            axis_error: 0,
            axis_state,
            procedure_result: ProcedureResult::Success,
            trajectory_done: false,
            motor_error_flag: false,
            encoder_error_flag: false,
            controller_error_flag: false,
        }
    }

    /// The axis error word read as fw 0.6 `ODriveError` bits.
    pub const fn errors_v06(&self) -> AxisErrorV06 {
        AxisErrorV06::from_bits_retain(self.axis_error)
    }

    /// The axis error word read as fw 0.5 `Axis.Error` bits.
    pub const fn errors_v05(&self) -> AxisErrorV05 {
        AxisErrorV05::from_bits_retain(self.axis_error)
    }
}

/// fw 0.6 Get_Version payload (0x00).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct Version {
    /// CANSimple protocol version.
    pub protocol_version: u8,
    /// Hardware version, major part.
    pub hw_version_major: u8,
    /// Hardware version, minor part.
    pub hw_version_minor: u8,
    /// Hardware variant.
    pub hw_version_variant: u8,
    /// Firmware version, major part.
    pub fw_version_major: u8,
    /// Firmware version, minor part.
    pub fw_version_minor: u8,
    /// Firmware version, revision part.
    pub fw_version_revision: u8,
    /// Non-zero for an unreleased (development) firmware build.
    pub fw_version_unreleased: u8,
}

impl Version {
    /// A released firmware `fw` (major, minor, revision) on hardware `hw` (major, minor,
    /// variant), CANSimple protocol version 2.
    pub const fn released(fw: [u8; 3], hw: [u8; 3]) -> Self {
        Version {
            protocol_version: 2,
            hw_version_major: hw[0],
            hw_version_minor: hw[1],
            hw_version_variant: hw[2],
            fw_version_major: fw[0],
            fw_version_minor: fw[1],
            fw_version_revision: fw[2],
            fw_version_unreleased: 0,
        }
    }

    /// The firmware version as `major.minor.revision`, `-dev` added for an unreleased build.
    pub fn firmware(&self) -> String {
        let dev = if self.fw_version_unreleased != 0 {
            "-dev"
        } else {
            ""
        };
        format!(
            "{}.{}.{}{dev}",
            self.fw_version_major, self.fw_version_minor, self.fw_version_revision
        )
    }

    /// The hardware version as `major.minor.variant`.
    pub fn hardware(&self) -> String {
        format!(
            "{}.{}.{}",
            self.hw_version_major, self.hw_version_minor, self.hw_version_variant
        )
    }
}

/// One CANSimple message of either profile (the payload of a data frame).
///
/// Which profile a variant belongs to is in its doc; [`Message::exists_in`] tells.
/// The same command id carries the request (RTR) and the reply; see [`super::Body`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub enum Message {
    /// 0x00, fw 0.6.
    Version(Version),
    /// 0x01, both.
    Heartbeat(Heartbeat),
    /// 0x02, both; no payload.
    Estop,
    /// 0x1F, fw 0.6; no payload: restart into the bootloader (firmware update).
    EnterDfuMode,
    /// 0x03, fw 0.6 Get_Error reply.
    Error {
        /// The errors active now.
        active_errors: AxisErrorV06,
        /// The errors that caused the last disarm.
        disarm_reason: AxisErrorV06,
    },
    /// 0x03, fw 0.5 Get_Motor_Error reply (raw motor error word).
    #[cfg_attr(feature = "serde", serde(serialize_with = "named::motor_error"))]
    MotorError(u64),
    /// 0x04, fw 0.6 SDO request (opcode 0 read, 1 write).
    RxSdo {
        /// 0 read, 1 write.
        opcode: u8,
        /// The endpoint to access.
        endpoint_id: u16,
        /// The raw 32-bit value to write (ignored by a read).
        value: u32,
    },
    /// 0x05, fw 0.6 SDO reply.
    TxSdo {
        /// The endpoint that was read.
        endpoint_id: u16,
        /// Its raw 32-bit value.
        value: u32,
    },
    /// 0x04, fw 0.5 Get_Encoder_Error reply.
    #[cfg_attr(feature = "serde", serde(serialize_with = "named::encoder_error"))]
    EncoderError(u32),
    /// 0x05, fw 0.5 Get_Sensorless_Error reply.
    #[cfg_attr(feature = "serde", serde(serialize_with = "named::sensorless_error"))]
    SensorlessError(u32),
    /// 0x06, fw 0.6: node id and 48-bit serial number (reply, or set node id by serial).
    Address {
        /// The node id.
        node_id: u8,
        /// The 48-bit serial number.
        serial_number: u64,
    },
    /// 0x06, fw 0.5 Set_Axis_Node_ID.
    #[cfg_attr(feature = "serde", serde(serialize_with = "named::node_id"))]
    SetAxisNodeId(u32),
    /// 0x07, both.
    #[cfg_attr(feature = "serde", serde(serialize_with = "named::axis_state"))]
    SetAxisState(AxisState),
    /// 0x09, both.
    EncoderEstimates {
        /// Position estimate, turns.
        pos_turn: f32,
        /// Velocity estimate, turn/s.
        vel_turn_s: f32,
    },
    /// 0x0A, fw 0.5.
    EncoderCount {
        /// Shadow count: the accumulated (unwrapped) encoder count.
        shadow: i32,
        /// The count within one revolution (`0..cpr`).
        in_cpr: i32,
    },
    /// 0x0B, both.
    SetControllerMode {
        /// What the controller regulates.
        control_mode: ControlMode,
        /// How the input setpoints are filtered.
        input_mode: InputMode,
    },
    /// 0x0C, both; the feed-forwards travel as i16 × 0.001.
    SetInputPos {
        /// Position setpoint, turns.
        pos_turn: f32,
        /// Velocity feed-forward, turn/s (0.001 steps).
        vel_ff_turn_s: f32,
        /// Torque feed-forward, motor-side N·m (0.001 steps).
        torque_ff_nm: f32,
    },
    /// 0x0D, both.
    SetInputVel {
        /// Velocity setpoint, turn/s.
        vel_turn_s: f32,
        /// Torque feed-forward, motor-side N·m.
        torque_ff_nm: f32,
    },
    /// 0x0E, both.
    SetInputTorque {
        /// Torque setpoint, motor-side N·m.
        torque_nm: f32,
    },
    /// 0x0F, both.
    SetLimits {
        /// Velocity limit, turn/s.
        vel_limit_turn_s: f32,
        /// Motor current limit, A.
        current_limit_a: f32,
    },
    /// 0x10, fw 0.5; no payload.
    StartAnticogging,
    /// 0x11, both.
    SetTrajVelLimit {
        /// Trajectory velocity limit, turn/s.
        vel_limit_turn_s: f32,
    },
    /// 0x12, both.
    SetTrajAccelLimits {
        /// Trajectory acceleration limit, turn/s².
        accel_limit_turn_s2: f32,
        /// Trajectory deceleration limit, turn/s².
        decel_limit_turn_s2: f32,
    },
    /// 0x13, both.
    SetTrajInertia {
        /// Load inertia, N·m/(turn/s²).
        inertia_nm_per_turn_s2: f32,
    },
    /// 0x14, both.
    Iq {
        /// Iq setpoint, A.
        setpoint_a: f32,
        /// Measured Iq, A.
        measured_a: f32,
    },
    /// 0x15, fw 0.6.
    Temperature {
        /// FET (inverter) temperature, °C.
        fet_c: f32,
        /// Motor temperature, °C.
        motor_c: f32,
    },
    /// 0x15, fw 0.5.
    SensorlessEstimates {
        /// Sensorless position estimate, turns.
        pos_turn: f32,
        /// Sensorless velocity estimate, turn/s.
        vel_turn_s: f32,
    },
    /// 0x16, both (fw 0.5 sends no payload and only knows `Reboot`).
    #[cfg_attr(feature = "serde", serde(serialize_with = "named::action"))]
    Reboot(RebootAction),
    /// 0x17, both.
    BusVoltageCurrent {
        /// DC bus voltage, V.
        voltage_v: f32,
        /// DC bus current, A.
        current_a: f32,
    },
    /// 0x18, both (fw 0.5 sends no payload: `identify` is false).
    ClearErrors {
        /// fw 0.6: also start identify (the drive blinks its LED).
        identify: bool,
    },
    /// 0x19, fw 0.6.
    SetAbsolutePosition {
        /// The position to assign to where the axis is now, turns.
        pos_turn: f32,
    },
    /// 0x19, fw 0.5 (encoder counts).
    #[cfg_attr(feature = "serde", serde(serialize_with = "named::linear_count"))]
    SetLinearCount(i32),
    /// 0x1A, both.
    SetPosGain {
        /// Position gain, (turn/s)/turn.
        pos_gain_turn_s_per_turn: f32,
    },
    /// 0x1B, both.
    SetVelGains {
        /// Velocity gain, N·m/(turn/s).
        vel_gain_nm_s_per_turn: f32,
        /// Velocity integrator gain, N·m/turn.
        vel_integrator_gain_nm_per_turn: f32,
    },
    /// 0x1C, fw 0.6.
    Torques {
        /// Torque target, motor-side N·m.
        target_nm: f32,
        /// Torque estimate, motor-side N·m.
        estimate_nm: f32,
    },
    /// 0x1C, fw 0.5 request (a 1-byte data frame naming the GPIO).
    GetAdcVoltage {
        /// The GPIO number to read.
        gpio: u8,
    },
    /// 0x1C, fw 0.5 reply.
    AdcVoltage {
        /// The GPIO's voltage, V.
        voltage_v: f32,
    },
    /// 0x1D, fw 0.6.
    Powers {
        /// Electrical input power, W.
        electrical_w: f32,
        /// Mechanical output power, W.
        mechanical_w: f32,
    },
    /// 0x1D, fw 0.5 Get_Controller_Error reply.
    #[cfg_attr(feature = "serde", serde(serialize_with = "named::controller_error"))]
    ControllerError(u32),
}

/// Which profiles define a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scope {
    Both,
    V06,
    V05,
}

impl Message {
    /// The command id this message travels under.
    pub const fn cmd(&self) -> CmdId {
        match self {
            Message::Version(_) => CmdId::GetVersion,
            Message::Heartbeat(_) => CmdId::Heartbeat,
            Message::Estop => CmdId::Estop,
            Message::EnterDfuMode => CmdId::EnterDfuMode,
            Message::Error { .. } | Message::MotorError(_) => CmdId::GetError,
            Message::RxSdo { .. } | Message::EncoderError(_) => CmdId::RxSdo,
            Message::TxSdo { .. } | Message::SensorlessError(_) => CmdId::TxSdo,
            Message::Address { .. } | Message::SetAxisNodeId(_) => CmdId::Address,
            Message::SetAxisState(_) => CmdId::SetAxisState,
            Message::EncoderEstimates { .. } => CmdId::GetEncoderEstimates,
            Message::EncoderCount { .. } => CmdId::GetEncoderCount,
            Message::SetControllerMode { .. } => CmdId::SetControllerMode,
            Message::SetInputPos { .. } => CmdId::SetInputPos,
            Message::SetInputVel { .. } => CmdId::SetInputVel,
            Message::SetInputTorque { .. } => CmdId::SetInputTorque,
            Message::SetLimits { .. } => CmdId::SetLimits,
            Message::StartAnticogging => CmdId::StartAnticogging,
            Message::SetTrajVelLimit { .. } => CmdId::SetTrajVelLimit,
            Message::SetTrajAccelLimits { .. } => CmdId::SetTrajAccelLimits,
            Message::SetTrajInertia { .. } => CmdId::SetTrajInertia,
            Message::Iq { .. } => CmdId::GetIq,
            Message::Temperature { .. } | Message::SensorlessEstimates { .. } => {
                CmdId::GetTemperature
            }
            Message::Reboot(_) => CmdId::Reboot,
            Message::BusVoltageCurrent { .. } => CmdId::GetBusVoltageCurrent,
            Message::ClearErrors { .. } => CmdId::ClearErrors,
            Message::SetAbsolutePosition { .. } | Message::SetLinearCount(_) => {
                CmdId::SetAbsolutePosition
            }
            Message::SetPosGain { .. } => CmdId::SetPosGain,
            Message::SetVelGains { .. } => CmdId::SetVelGains,
            Message::Torques { .. }
            | Message::GetAdcVoltage { .. }
            | Message::AdcVoltage { .. } => CmdId::GetTorques,
            Message::Powers { .. } | Message::ControllerError(_) => CmdId::GetPowers,
        }
    }

    const fn scope(&self) -> Scope {
        match self {
            Message::Version(_)
            | Message::Error { .. }
            | Message::RxSdo { .. }
            | Message::TxSdo { .. }
            | Message::Address { .. }
            | Message::Temperature { .. }
            | Message::SetAbsolutePosition { .. }
            | Message::Torques { .. }
            | Message::Powers { .. }
            | Message::EnterDfuMode => Scope::V06,
            Message::MotorError(_)
            | Message::EncoderError(_)
            | Message::SensorlessError(_)
            | Message::SetAxisNodeId(_)
            | Message::EncoderCount { .. }
            | Message::StartAnticogging
            | Message::SensorlessEstimates { .. }
            | Message::SetLinearCount(_)
            | Message::GetAdcVoltage { .. }
            | Message::AdcVoltage { .. }
            | Message::ControllerError(_) => Scope::V05,
            _ => Scope::Both,
        }
    }

    /// True if `profile` defines this message.
    pub const fn exists_in(&self, profile: Profile) -> bool {
        match self.scope() {
            Scope::Both => true,
            Scope::V06 => matches!(profile, Profile::Fw06),
            Scope::V05 => matches!(profile, Profile::Fw05),
        }
    }

    /// The documented name of this message's command id in `profile`
    /// (`cmd().name(profile)`; e.g. `Get_Encoder_Estimates`).
    pub const fn name(&self, profile: Profile) -> &'static str {
        self.cmd().name(profile)
    }

    /// The name in the profile that defines it (fw 0.6 for messages of both).
    pub const fn own_name(&self) -> &'static str {
        match self.scope() {
            Scope::V05 => self.name(Profile::Fw05),
            Scope::Both | Scope::V06 => self.name(Profile::Fw06),
        }
    }
}

/// A decoded CANSimple frame: who it is for/from, which command, and what it carries.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct Decoded {
    /// The node id (identifier bits 10..5).
    pub node_id: u8,
    /// The command id (identifier bits 4..0).
    pub cmd: CmdId,
    /// A request, or the message carried.
    pub body: Body,
}

/// What a CANSimple frame carries.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub enum Body {
    /// A request for a Get_* message: a remote frame, or (fw 0.5) an empty data frame.
    Request,
    /// A message with its payload.
    Message(Message),
}

/// Serializes tuple variants as one-entry maps so every message's fields are a JSON object
/// with unit-carrying keys.
#[cfg(feature = "serde")]
mod named {
    use serde::Serializer;
    use serde::ser::SerializeMap;

    use crate::odrive::{AxisState, RebootAction};

    fn entry<S: Serializer, T: serde::Serialize>(
        serializer: S,
        key: &'static str,
        value: &T,
    ) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(1))?;
        map.serialize_entry(key, value)?;
        map.end()
    }

    macro_rules! named {
        ($($fn_name:ident: $ty:ty;)+) => {
            $(pub fn $fn_name<S: Serializer>(value: &$ty, serializer: S) -> Result<S::Ok, S::Error> {
                entry(serializer, stringify!($fn_name), value)
            })+
        };
    }

    named! {
        motor_error: u64;
        encoder_error: u32;
        sensorless_error: u32;
        controller_error: u32;
        node_id: u32;
        axis_state: AxisState;
        action: RebootAction;
        linear_count: i32;
    }
}
