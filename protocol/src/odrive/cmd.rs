//! CANSimple command ids (the low 5 bits of the 11-bit identifier).

use super::Profile;

/// A CANSimple command id. Variants carry the fw 0.6 names; [`CmdId::name`] gives each
/// profile's own name (e.g. 0x03 is `Get_Error` in fw 0.6 and `Get_Motor_Error` in fw 0.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[repr(u8)]
pub enum CmdId {
    /// Get_Version (drive → host, on request): protocol, hardware and firmware versions.
    /// fw 0.5: CANopen NMT, not decoded.
    GetVersion = 0x00,
    /// Heartbeat (drive → host, cyclic): axis error, axis state and status flags.
    Heartbeat = 0x01,
    /// Estop (host → drive): no payload; disarms the axis.
    Estop = 0x02,
    /// Get_Error (drive → host, on request): active errors and disarm reason.
    /// fw 0.5 Get_Motor_Error: the u64 motor error word.
    GetError = 0x03,
    /// RxSdo (host → drive): read or write an endpoint.
    /// fw 0.5 Get_Encoder_Error (drive → host, on request): the u32 encoder error word.
    RxSdo = 0x04,
    /// TxSdo (drive → host): the value of an endpoint read with RxSdo.
    /// fw 0.5 Get_Sensorless_Error (drive → host, on request): the u32 sensorless error word.
    TxSdo = 0x05,
    /// Address (drive → host on request; host → drive to set the node id by serial number).
    /// fw 0.5 Set_Axis_Node_ID (host → drive): u32 new node id.
    Address = 0x06,
    /// Set_Axis_State (host → drive): u32 requested axis state.
    SetAxisState = 0x07,
    /// Get_Encoder_Estimates (drive → host): f32 position in turns, f32 velocity in turn/s.
    GetEncoderEstimates = 0x09,
    /// Get_Encoder_Count (drive → host, on request), fw 0.5 only: i32 shadow count and
    /// count in CPR.
    GetEncoderCount = 0x0A,
    /// Set_Controller_Mode (host → drive): u32 control mode, u32 input mode.
    SetControllerMode = 0x0B,
    /// Set_Input_Pos (host → drive): f32 position in turns, i16 velocity and torque
    /// feed-forwards in 0.001 turn/s and 0.001 N·m.
    SetInputPos = 0x0C,
    /// Set_Input_Vel (host → drive): f32 velocity in turn/s, f32 torque feed-forward in N·m.
    SetInputVel = 0x0D,
    /// Set_Input_Torque (host → drive): f32 torque in motor-side N·m.
    SetInputTorque = 0x0E,
    /// Set_Limits (host → drive): f32 velocity limit in turn/s, f32 current limit in A.
    SetLimits = 0x0F,
    /// Start_Anticogging (host → drive), fw 0.5 only: no payload.
    StartAnticogging = 0x10,
    /// Set_Traj_Vel_Limit (host → drive): f32 trajectory velocity limit in turn/s.
    SetTrajVelLimit = 0x11,
    /// Set_Traj_Accel_Limits (host → drive): f32 acceleration and deceleration limits in turn/s².
    SetTrajAccelLimits = 0x12,
    /// Set_Traj_Inertia (host → drive): f32 inertia in N·m/(turn/s²).
    SetTrajInertia = 0x13,
    /// Get_Iq (drive → host, on request): f32 Iq setpoint and measured Iq in A.
    GetIq = 0x14,
    /// Get_Temperature (drive → host, on request): f32 FET and motor temperatures in °C.
    /// fw 0.5 Get_Sensorless_Estimates: f32 position in turns, f32 velocity in turn/s.
    GetTemperature = 0x15,
    /// Reboot (host → drive): u8 reboot action (fw 0.5: no payload, always reboots).
    Reboot = 0x16,
    /// Get_Bus_Voltage_Current (drive → host, on request): f32 bus voltage in V, current in A.
    GetBusVoltageCurrent = 0x17,
    /// Clear_Errors (host → drive): u8 identify flag (fw 0.5: no payload).
    ClearErrors = 0x18,
    /// Set_Absolute_Position (host → drive): f32 position in turns.
    /// fw 0.5 Set_Linear_Count: i32 encoder count.
    SetAbsolutePosition = 0x19,
    /// Set_Pos_Gain (host → drive): f32 position gain in (turn/s)/turn.
    SetPosGain = 0x1A,
    /// Set_Vel_Gains (host → drive): f32 velocity gain in N·m/(turn/s), f32 integrator gain
    /// in N·m/turn.
    SetVelGains = 0x1B,
    /// Get_Torques (drive → host, on request): f32 torque target and estimate in N·m.
    /// fw 0.5 Get_ADC_Voltage: u8 GPIO number (host → drive), f32 voltage in V (drive → host).
    GetTorques = 0x1C,
    /// Get_Powers (drive → host, on request): f32 electrical and mechanical power in W.
    /// fw 0.5 Get_Controller_Error: the u32 controller error word.
    GetPowers = 0x1D,
    /// Enter_DFU_Mode (host → drive), fw 0.6 only: no payload; the drive restarts into its
    /// bootloader for a firmware update.
    EnterDfuMode = 0x1F,
}

/// Every command id, in numeric order.
const ALL: [CmdId; 30] = [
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
    CmdId::EnterDfuMode,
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

    /// True if `profile` defines this command (0x00 is CANopen NMT in fw 0.5 and 0x1F is fw 0.6
    /// only; 0x0A and 0x10 are fw 0.5 only).
    pub const fn exists_in(self, profile: Profile) -> bool {
        match self {
            CmdId::GetVersion | CmdId::EnterDfuMode => matches!(profile, Profile::Fw06),
            CmdId::GetEncoderCount | CmdId::StartAnticogging => {
                matches!(profile, Profile::Fw05)
            }
            _ => true,
        }
    }

    /// True for a Get_* command that the host asks for with a remote frame (or, fw 0.5, an empty data frame).
    pub const fn is_requestable(self, profile: Profile) -> bool {
        match profile {
            Profile::Fw06 => matches!(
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
            Profile::Fw05 => matches!(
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

    /// True for a message the host sends with data to change the drive (setpoints, state,
    /// modes, limits, gains, SDO writes): everything but the drive's own messages and the
    /// Get_* replies. On a bus with one master, only that master sends these.
    pub const fn sent_by_host(self, profile: Profile) -> bool {
        match profile {
            Profile::Fw06 => !matches!(
                self,
                CmdId::GetVersion
                    | CmdId::Heartbeat
                    | CmdId::GetError
                    | CmdId::TxSdo
                    | CmdId::GetEncoderEstimates
                    | CmdId::GetIq
                    | CmdId::GetTemperature
                    | CmdId::GetBusVoltageCurrent
                    | CmdId::GetTorques
                    | CmdId::GetPowers
            ),
            Profile::Fw05 => !(matches!(self, CmdId::Heartbeat) || self.is_requestable(profile)),
        }
    }

    /// The message name used by `profile`'s documentation. A command that `profile` lacks
    /// gets the other profile's name (the only meaning that id has).
    pub const fn name(self, profile: Profile) -> &'static str {
        let v05 = matches!(profile, Profile::Fw05);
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
            CmdId::EnterDfuMode => "Enter_DFU_Mode",
        }
    }
}
