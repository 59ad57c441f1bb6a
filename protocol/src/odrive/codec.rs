//! Payload layouts of every message, both directions.

use super::wire::{Payload, Writer};
use super::{
    AxisErrorV06, AxisState, CmdId, ControlMode, Heartbeat, InputMode, Message, ProcedureResult,
    Profile, RebootAction, Version,
};
use crate::error::ProtocolError;

/// Set_Input_Pos's i16 feed-forward fields count thousandths (0.001 turn/s, 0.001 N·m).
const FF_PER_UNIT: f32 = 1000.0;

/// The payload bytes of `msg` in `profile`. Host commands have their natural length; drive
/// replies are padded to 8 bytes as the firmware sends them.
pub(super) fn encode_payload(profile: Profile, msg: &Message) -> Result<Writer, ProtocolError> {
    if !msg.exists_in(profile) {
        return Err(ProtocolError::MessageNotInProfile {
            message: msg.own_name(),
            profile,
        });
    }
    let w = Writer::new();
    Ok(match *msg {
        Message::Version(v) => w
            .u8(v.protocol_version)
            .u8(v.hw_version_major)
            .u8(v.hw_version_minor)
            .u8(v.hw_version_variant)
            .u8(v.fw_version_major)
            .u8(v.fw_version_minor)
            .u8(v.fw_version_revision)
            .u8(v.fw_version_unreleased),
        Message::Heartbeat(hb) => encode_heartbeat(profile, &hb)?,
        Message::Estop | Message::StartAnticogging | Message::EnterDfuMode => w,
        Message::Error {
            active_errors,
            disarm_reason,
        } => w.u32(active_errors.bits()).u32(disarm_reason.bits()),
        Message::MotorError(word) => w.u64(word),
        Message::RxSdo {
            opcode,
            endpoint_id,
            value,
        } => w.u8(opcode).u16(endpoint_id).u8(0).u32(value),
        Message::TxSdo { endpoint_id, value } => w.u8(0).u16(endpoint_id).u8(0).u32(value),
        Message::EncoderError(word)
        | Message::SensorlessError(word)
        | Message::ControllerError(word) => w.u32(word).pad(),
        Message::Address {
            node_id,
            serial_number,
        } => w.u8(node_id).u48("serial_number", serial_number)?.pad(),
        Message::SetAxisNodeId(node_id) => w.u32(node_id),
        Message::SetAxisState(state) => w.u32(state.raw()),
        Message::EncoderEstimates {
            pos_turn,
            vel_turn_s,
        }
        | Message::SensorlessEstimates {
            pos_turn,
            vel_turn_s,
        } => w.f32("pos_turn", pos_turn)?.f32("vel_turn_s", vel_turn_s)?,
        Message::EncoderCount { shadow, in_cpr } => w.i32(shadow).i32(in_cpr),
        Message::SetControllerMode {
            control_mode,
            input_mode,
        } => w.u32(control_mode.raw()).u32(input_mode.raw()),
        Message::SetInputPos {
            pos_turn,
            vel_ff_turn_s,
            torque_ff_nm,
        } => w
            .f32("pos_turn", pos_turn)?
            .i16_scaled("vel_ff_turn_s", vel_ff_turn_s, FF_PER_UNIT)?
            .i16_scaled("torque_ff_nm", torque_ff_nm, FF_PER_UNIT)?,
        Message::SetInputVel {
            vel_turn_s,
            torque_ff_nm,
        } => w
            .f32("vel_turn_s", vel_turn_s)?
            .f32("torque_ff_nm", torque_ff_nm)?,
        Message::SetInputTorque { torque_nm } => w.f32("torque_nm", torque_nm)?,
        Message::SetLimits {
            vel_limit_turn_s,
            current_limit_a,
        } => w
            .f32("vel_limit_turn_s", vel_limit_turn_s)?
            .f32("current_limit_a", current_limit_a)?,
        Message::SetTrajVelLimit { vel_limit_turn_s } => {
            w.f32("vel_limit_turn_s", vel_limit_turn_s)?
        }
        Message::SetTrajAccelLimits {
            accel_limit_turn_s2,
            decel_limit_turn_s2,
        } => w
            .f32("accel_limit_turn_s2", accel_limit_turn_s2)?
            .f32("decel_limit_turn_s2", decel_limit_turn_s2)?,
        Message::SetTrajInertia {
            inertia_nm_per_turn_s2,
        } => w.f32("inertia_nm_per_turn_s2", inertia_nm_per_turn_s2)?,
        Message::Iq {
            setpoint_a,
            measured_a,
        } => w
            .f32("setpoint_a", setpoint_a)?
            .f32("measured_a", measured_a)?,
        Message::Temperature { fet_c, motor_c } => {
            w.f32("fet_c", fet_c)?.f32("motor_c", motor_c)?
        }
        Message::Reboot(action) => match profile {
            Profile::Fw06 => w.u8(action.raw()),
            Profile::Fw05 if action == RebootAction::Reboot => w,
            Profile::Fw05 => {
                return Err(ProtocolError::Unsupported {
                    what: "a Reboot action other than REBOOT",
                    profile,
                });
            }
        },
        Message::BusVoltageCurrent {
            voltage_v,
            current_a,
        } => w.f32("voltage_v", voltage_v)?.f32("current_a", current_a)?,
        Message::ClearErrors { identify } => match profile {
            Profile::Fw06 => w.u8(u8::from(identify)),
            Profile::Fw05 if !identify => w,
            Profile::Fw05 => {
                return Err(ProtocolError::Unsupported {
                    what: "Clear_Errors with identify",
                    profile,
                });
            }
        },
        Message::SetAbsolutePosition { pos_turn } => w.f32("pos_turn", pos_turn)?,
        Message::SetLinearCount(count) => w.i32(count),
        Message::SetPosGain {
            pos_gain_turn_s_per_turn,
        } => w.f32("pos_gain_turn_s_per_turn", pos_gain_turn_s_per_turn)?,
        Message::SetVelGains {
            vel_gain_nm_s_per_turn,
            vel_integrator_gain_nm_per_turn,
        } => w
            .f32("vel_gain_nm_s_per_turn", vel_gain_nm_s_per_turn)?
            .f32(
                "vel_integrator_gain_nm_per_turn",
                vel_integrator_gain_nm_per_turn,
            )?,
        Message::Torques {
            target_nm,
            estimate_nm,
        } => w
            .f32("target_nm", target_nm)?
            .f32("estimate_nm", estimate_nm)?,
        Message::GetAdcVoltage { gpio } => w.u8(gpio),
        Message::AdcVoltage { voltage_v } => w.f32("voltage_v", voltage_v)?.pad(),
        Message::Powers {
            electrical_w,
            mechanical_w,
        } => w
            .f32("electrical_w", electrical_w)?
            .f32("mechanical_w", mechanical_w)?,
    })
}

fn encode_heartbeat(profile: Profile, hb: &Heartbeat) -> Result<Writer, ProtocolError> {
    let state = u8::try_from(hb.axis_state.raw()).map_err(|_| ProtocolError::ValueOutOfRange {
        field: "axis_state",
        value: f64::from(hb.axis_state.raw()),
        range: "one byte in the heartbeat, 0..=255",
    })?;
    let w = Writer::new().u32(hb.axis_error).u8(state);
    Ok(match profile {
        Profile::Fw06 => w
            .u8(hb.procedure_result.raw())
            .u8(u8::from(hb.trajectory_done))
            .pad(),
        Profile::Fw05 => w
            .u8(u8::from(hb.motor_error_flag))
            .u8(u8::from(hb.encoder_error_flag))
            .u8(u8::from(hb.controller_error_flag) | u8::from(hb.trajectory_done) << 7),
    })
}

/// The message a data frame with command `cmd` carries in `profile`.
pub(super) fn decode_payload(
    profile: Profile,
    cmd: CmdId,
    payload: &[u8],
) -> Result<Message, ProtocolError> {
    let name = cmd.name(profile);
    let need = |n| Payload::need(payload, name, n);
    let v05 = profile == Profile::Fw05;
    Ok(match cmd {
        CmdId::GetVersion => {
            let p = need(8)?;
            Message::Version(Version {
                protocol_version: p.u8(0),
                hw_version_major: p.u8(1),
                hw_version_minor: p.u8(2),
                hw_version_variant: p.u8(3),
                fw_version_major: p.u8(4),
                fw_version_minor: p.u8(5),
                fw_version_revision: p.u8(6),
                fw_version_unreleased: p.u8(7),
            })
        }
        CmdId::Heartbeat => Message::Heartbeat(decode_heartbeat(profile, payload, name)?),
        CmdId::Estop => Message::Estop,
        CmdId::StartAnticogging => Message::StartAnticogging,
        CmdId::EnterDfuMode => Message::EnterDfuMode,
        CmdId::GetError if v05 => Message::MotorError(need(8)?.u64(0)),
        CmdId::GetError => {
            let p = need(8)?;
            Message::Error {
                active_errors: AxisErrorV06::from_bits_retain(p.u32(0)),
                disarm_reason: AxisErrorV06::from_bits_retain(p.u32(4)),
            }
        }
        CmdId::RxSdo if v05 => Message::EncoderError(need(4)?.u32(0)),
        CmdId::RxSdo => {
            let p = need(8)?;
            Message::RxSdo {
                opcode: p.u8(0),
                endpoint_id: p.u16(1),
                value: p.u32(4),
            }
        }
        CmdId::TxSdo if v05 => Message::SensorlessError(need(4)?.u32(0)),
        CmdId::TxSdo => {
            let p = need(8)?;
            Message::TxSdo {
                endpoint_id: p.u16(1),
                value: p.u32(4),
            }
        }
        CmdId::Address if v05 => Message::SetAxisNodeId(need(4)?.u32(0)),
        CmdId::Address => {
            let p = need(7)?;
            Message::Address {
                node_id: p.u8(0),
                serial_number: p.u48(1),
            }
        }
        CmdId::SetAxisState => Message::SetAxisState(AxisState::from_raw(need(4)?.u32(0))),
        CmdId::GetEncoderEstimates => {
            let p = need(8)?;
            Message::EncoderEstimates {
                pos_turn: p.f32(0),
                vel_turn_s: p.f32(4),
            }
        }
        CmdId::GetEncoderCount => {
            let p = need(8)?;
            Message::EncoderCount {
                shadow: p.i32(0),
                in_cpr: p.i32(4),
            }
        }
        CmdId::SetControllerMode => {
            let p = need(8)?;
            Message::SetControllerMode {
                control_mode: ControlMode::from_raw(p.u32(0)),
                input_mode: InputMode::from_raw(p.u32(4)),
            }
        }
        CmdId::SetInputPos => {
            let p = need(8)?;
            Message::SetInputPos {
                pos_turn: p.f32(0),
                vel_ff_turn_s: f32::from(p.i16(4)) / FF_PER_UNIT,
                torque_ff_nm: f32::from(p.i16(6)) / FF_PER_UNIT,
            }
        }
        CmdId::SetInputVel => {
            let p = need(8)?;
            Message::SetInputVel {
                vel_turn_s: p.f32(0),
                torque_ff_nm: p.f32(4),
            }
        }
        CmdId::SetInputTorque => Message::SetInputTorque {
            torque_nm: need(4)?.f32(0),
        },
        CmdId::SetLimits => {
            let p = need(8)?;
            Message::SetLimits {
                vel_limit_turn_s: p.f32(0),
                current_limit_a: p.f32(4),
            }
        }
        CmdId::SetTrajVelLimit => Message::SetTrajVelLimit {
            vel_limit_turn_s: need(4)?.f32(0),
        },
        CmdId::SetTrajAccelLimits => {
            let p = need(8)?;
            Message::SetTrajAccelLimits {
                accel_limit_turn_s2: p.f32(0),
                decel_limit_turn_s2: p.f32(4),
            }
        }
        CmdId::SetTrajInertia => Message::SetTrajInertia {
            inertia_nm_per_turn_s2: need(4)?.f32(0),
        },
        CmdId::GetIq => {
            let p = need(8)?;
            Message::Iq {
                setpoint_a: p.f32(0),
                measured_a: p.f32(4),
            }
        }
        CmdId::GetTemperature if v05 => {
            let p = need(8)?;
            Message::SensorlessEstimates {
                pos_turn: p.f32(0),
                vel_turn_s: p.f32(4),
            }
        }
        CmdId::GetTemperature => {
            let p = need(8)?;
            Message::Temperature {
                fet_c: p.f32(0),
                motor_c: p.f32(4),
            }
        }
        CmdId::Reboot if v05 || payload.is_empty() => Message::Reboot(RebootAction::Reboot),
        CmdId::Reboot => Message::Reboot(RebootAction::from_raw(need(1)?.u8(0))),
        CmdId::GetBusVoltageCurrent => {
            let p = need(8)?;
            Message::BusVoltageCurrent {
                voltage_v: p.f32(0),
                current_a: p.f32(4),
            }
        }
        CmdId::ClearErrors => Message::ClearErrors {
            identify: !v05 && payload.first().is_some_and(|b| *b != 0),
        },
        CmdId::SetAbsolutePosition if v05 => Message::SetLinearCount(need(4)?.i32(0)),
        CmdId::SetAbsolutePosition => Message::SetAbsolutePosition {
            pos_turn: need(4)?.f32(0),
        },
        CmdId::SetPosGain => Message::SetPosGain {
            pos_gain_turn_s_per_turn: need(4)?.f32(0),
        },
        CmdId::SetVelGains => {
            let p = need(8)?;
            Message::SetVelGains {
                vel_gain_nm_s_per_turn: p.f32(0),
                vel_integrator_gain_nm_per_turn: p.f32(4),
            }
        }
        // fw 0.5 Get_ADC_Voltage: the host's request names a GPIO in one byte; the reply is an f32.
        CmdId::GetTorques if v05 && payload.len() < 4 => Message::GetAdcVoltage {
            gpio: need(1)?.u8(0),
        },
        CmdId::GetTorques if v05 => Message::AdcVoltage {
            voltage_v: need(4)?.f32(0),
        },
        CmdId::GetTorques => {
            let p = need(8)?;
            Message::Torques {
                target_nm: p.f32(0),
                estimate_nm: p.f32(4),
            }
        }
        CmdId::GetPowers if v05 => Message::ControllerError(need(4)?.u32(0)),
        CmdId::GetPowers => {
            let p = need(8)?;
            Message::Powers {
                electrical_w: p.f32(0),
                mechanical_w: p.f32(4),
            }
        }
    })
}

fn decode_heartbeat(
    profile: Profile,
    payload: &[u8],
    name: &'static str,
) -> Result<Heartbeat, ProtocolError> {
    // fw 0.5 sends all 8 bytes, its three error flags last (a shorter frame would read as
    // "no error"); fw 0.6 needs the procedure result and done flag, byte 7 is reserved.
    let needed = match profile {
        Profile::Fw06 => 7,
        Profile::Fw05 => 8,
    };
    let p = Payload::need(payload, name, needed)?;
    let mut hb = Heartbeat::new(AxisState::from_raw(u32::from(p.u8(4))));
    hb.axis_error = p.u32(0);
    match profile {
        Profile::Fw06 => {
            hb.procedure_result = ProcedureResult::from_raw(p.u8(5));
            hb.trajectory_done = p.u8(6) & 1 != 0;
        }
        Profile::Fw05 => {
            hb.motor_error_flag = p.u8(5) & 1 != 0;
            hb.encoder_error_flag = p.u8(6) & 1 != 0;
            hb.controller_error_flag = p.u8(7) & 1 != 0;
            hb.trajectory_done = p.u8(7) & 0x80 != 0;
        }
    }
    Ok(hb)
}
