//! CANSimple command ids (the low 5 bits of the 11-bit identifier).

use super::Profile;

/// A CANSimple command id. Variants carry the fw 0.6 names; [`CmdId::name`] gives each
/// profile's own name (e.g. 0x03 is `Get_Error` in fw 0.6 and `Get_Motor_Error` in fw 0.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[repr(u8)]
pub enum CmdId {
    GetVersion = 0x00,
    Heartbeat = 0x01,
    Estop = 0x02,
    GetError = 0x03,
    RxSdo = 0x04,
    TxSdo = 0x05,
    Address = 0x06,
    SetAxisState = 0x07,
    GetEncoderEstimates = 0x09,
    /// fw 0.5 only.
    GetEncoderCount = 0x0A,
    SetControllerMode = 0x0B,
    SetInputPos = 0x0C,
    SetInputVel = 0x0D,
    SetInputTorque = 0x0E,
    SetLimits = 0x0F,
    /// fw 0.5 only.
    StartAnticogging = 0x10,
    SetTrajVelLimit = 0x11,
    SetTrajAccelLimits = 0x12,
    SetTrajInertia = 0x13,
    GetIq = 0x14,
    GetTemperature = 0x15,
    Reboot = 0x16,
    GetBusVoltageCurrent = 0x17,
    ClearErrors = 0x18,
    SetAbsolutePosition = 0x19,
    SetPosGain = 0x1A,
    SetVelGains = 0x1B,
    GetTorques = 0x1C,
    GetPowers = 0x1D,
}

/// Every command id, in numeric order.
const ALL: [CmdId; 29] = [
    CmdId::GetVersion,
    CmdId::Heartbeat,
    CmdId::Estop,
    CmdId::GetError,
    CmdId::RxSdo,
    CmdId::TxSdo,
    CmdId::Address,
    CmdId::SetAxisState,
    CmdId::GetEncoderEstimates,
    CmdId::GetEncoderCount,
    CmdId::SetControllerMode,
    CmdId::SetInputPos,
    CmdId::SetInputVel,
    CmdId::SetInputTorque,
    CmdId::SetLimits,
    CmdId::StartAnticogging,
    CmdId::SetTrajVelLimit,
    CmdId::SetTrajAccelLimits,
    CmdId::SetTrajInertia,
    CmdId::GetIq,
    CmdId::GetTemperature,
    CmdId::Reboot,
    CmdId::GetBusVoltageCurrent,
    CmdId::ClearErrors,
    CmdId::SetAbsolutePosition,
    CmdId::SetPosGain,
    CmdId::SetVelGains,
    CmdId::GetTorques,
    CmdId::GetPowers,
];

impl CmdId {
    /// Every command id, in numeric order.
    pub const ALL: &'static [CmdId] = &ALL;

    /// The command with this 5-bit id, if any profile defines it.
    pub fn from_u8(raw: u8) -> Option<CmdId> {
        ALL.into_iter().find(|c| *c as u8 == raw)
    }

    /// The raw 5-bit id.
    pub const fn raw(self) -> u8 {
        self as u8
    }

    /// True if `profile` defines this command (0x00 is CANopen NMT in fw 0.5; 0x0A and 0x10 are fw 0.5 only).
    pub const fn exists_in(self, profile: Profile) -> bool {
        match self {
            CmdId::GetVersion => matches!(profile, Profile::Odrive),
            CmdId::GetEncoderCount | CmdId::StartAnticogging => {
                matches!(profile, Profile::OdriveV3)
            }
            _ => true,
        }
    }

    /// True for a Get_* command that the host asks for with a remote frame (or, fw 0.5, an empty data frame).
    pub const fn is_requestable(self, profile: Profile) -> bool {
        match profile {
            Profile::Odrive => matches!(
                self,
                CmdId::GetVersion
                    | CmdId::GetError
                    | CmdId::Address
                    | CmdId::GetEncoderEstimates
                    | CmdId::GetIq
                    | CmdId::GetTemperature
                    | CmdId::GetBusVoltageCurrent
                    | CmdId::GetTorques
                    | CmdId::GetPowers
            ),
            // 0x1C Get_ADC_Voltage is asked for with a data frame carrying the GPIO number.
            Profile::OdriveV3 => matches!(
                self,
                CmdId::GetError
                    | CmdId::RxSdo
                    | CmdId::TxSdo
                    | CmdId::GetEncoderEstimates
                    | CmdId::GetEncoderCount
                    | CmdId::GetIq
                    | CmdId::GetTemperature
                    | CmdId::GetBusVoltageCurrent
                    | CmdId::GetPowers
            ),
        }
    }

    /// The message name used by `profile`'s documentation. A command that `profile` lacks
    /// gets the other profile's name (the only meaning that id has).
    pub const fn name(self, profile: Profile) -> &'static str {
        let v05 = matches!(profile, Profile::OdriveV3);
        match self {
            CmdId::GetVersion if v05 => "CANopen_NMT",
            CmdId::GetVersion => "Get_Version",
            CmdId::Heartbeat => "Heartbeat",
            CmdId::Estop => "Estop",
            CmdId::GetError if v05 => "Get_Motor_Error",
            CmdId::GetError => "Get_Error",
            CmdId::RxSdo if v05 => "Get_Encoder_Error",
            CmdId::RxSdo => "RxSdo",
            CmdId::TxSdo if v05 => "Get_Sensorless_Error",
            CmdId::TxSdo => "TxSdo",
            CmdId::Address if v05 => "Set_Axis_Node_ID",
            CmdId::Address => "Address",
            CmdId::SetAxisState => "Set_Axis_State",
            CmdId::GetEncoderEstimates => "Get_Encoder_Estimates",
            CmdId::GetEncoderCount => "Get_Encoder_Count",
            CmdId::SetControllerMode => "Set_Controller_Mode",
            CmdId::SetInputPos => "Set_Input_Pos",
            CmdId::SetInputVel => "Set_Input_Vel",
            CmdId::SetInputTorque => "Set_Input_Torque",
            CmdId::SetLimits => "Set_Limits",
            CmdId::StartAnticogging => "Start_Anticogging",
            CmdId::SetTrajVelLimit => "Set_Traj_Vel_Limit",
            CmdId::SetTrajAccelLimits => "Set_Traj_Accel_Limits",
            CmdId::SetTrajInertia => "Set_Traj_Inertia",
            CmdId::GetIq => "Get_Iq",
            CmdId::GetTemperature if v05 => "Get_Sensorless_Estimates",
            CmdId::GetTemperature => "Get_Temperature",
            CmdId::Reboot => "Reboot",
            CmdId::GetBusVoltageCurrent => "Get_Bus_Voltage_Current",
            CmdId::ClearErrors => "Clear_Errors",
            CmdId::SetAbsolutePosition if v05 => "Set_Linear_Count",
            CmdId::SetAbsolutePosition => "Set_Absolute_Position",
            CmdId::SetPosGain => "Set_Pos_Gain",
            CmdId::SetVelGains => "Set_Vel_Gains",
            CmdId::GetTorques if v05 => "Get_ADC_Voltage",
            CmdId::GetTorques => "Get_Torques",
            CmdId::GetPowers if v05 => "Get_Controller_Error",
            CmdId::GetPowers => "Get_Powers",
        }
    }
}
