//! Every message of each profile survives encode → decode over its fields' full ranges.

use canjoint_protocol::odrive::{
    self, AxisErrorV06, AxisState, Body, ControlMode, Heartbeat, InputMode, Message,
    ProcedureResult, Profile, RebootAction, Version,
};
use proptest::prelude::*;
use proptest::strategy::Union;

fn f() -> impl Strategy<Value = f32> + Clone {
    any::<f32>().prop_filter("finite", |x| x.is_finite())
}

/// A Set_Input_Pos feed-forward as the wire carries it: i16 thousandths.
fn ff() -> impl Strategy<Value = f32> + Clone {
    any::<i16>().prop_map(|raw| f32::from(raw) / 1000.0)
}

fn heartbeat(profile: Profile) -> BoxedStrategy<Message> {
    (any::<u32>(), any::<u8>(), any::<u8>(), any::<[bool; 4]>())
        .prop_map(move |(axis_error, state, result, flags)| {
            let mut hb = Heartbeat::new(AxisState::from_raw(u32::from(state)));
            hb.axis_error = axis_error;
            hb.trajectory_done = flags[0];
            match profile {
                Profile::Fw06 => hb.procedure_result = ProcedureResult::from_raw(result),
                Profile::Fw05 => {
                    hb.motor_error_flag = flags[1];
                    hb.encoder_error_flag = flags[2];
                    hb.controller_error_flag = flags[3];
                }
            }
            Message::Heartbeat(hb)
        })
        .boxed()
}

fn common() -> Vec<BoxedStrategy<Message>> {
    vec![
        Just(Message::Estop).boxed(),
        any::<u32>()
            .prop_map(|s| Message::SetAxisState(AxisState::from_raw(s)))
            .boxed(),
        (f(), f())
            .prop_map(|(pos_turn, vel_turn_s)| Message::EncoderEstimates {
                pos_turn,
                vel_turn_s,
            })
            .boxed(),
        (any::<u32>(), any::<u32>())
            .prop_map(|(c, i)| Message::SetControllerMode {
                control_mode: ControlMode::from_raw(c),
                input_mode: InputMode::from_raw(i),
            })
            .boxed(),
        (f(), ff(), ff())
            .prop_map(
                |(pos_turn, vel_ff_turn_s, torque_ff_nm)| Message::SetInputPos {
                    pos_turn,
                    vel_ff_turn_s,
                    torque_ff_nm,
                },
            )
            .boxed(),
        (f(), f())
            .prop_map(|(vel_turn_s, torque_ff_nm)| Message::SetInputVel {
                vel_turn_s,
                torque_ff_nm,
            })
            .boxed(),
        f().prop_map(|torque_nm| Message::SetInputTorque { torque_nm })
            .boxed(),
        (f(), f())
            .prop_map(|(vel_limit_turn_s, current_limit_a)| Message::SetLimits {
                vel_limit_turn_s,
                current_limit_a,
            })
            .boxed(),
        f().prop_map(|vel_limit_turn_s| Message::SetTrajVelLimit { vel_limit_turn_s })
            .boxed(),
        (f(), f())
            .prop_map(|(a, d)| Message::SetTrajAccelLimits {
                accel_limit_turn_s2: a,
                decel_limit_turn_s2: d,
            })
            .boxed(),
        f().prop_map(|inertia_nm_per_turn_s2| Message::SetTrajInertia {
            inertia_nm_per_turn_s2,
        })
        .boxed(),
        (f(), f())
            .prop_map(|(setpoint_a, measured_a)| Message::Iq {
                setpoint_a,
                measured_a,
            })
            .boxed(),
        (f(), f())
            .prop_map(|(voltage_v, current_a)| Message::BusVoltageCurrent {
                voltage_v,
                current_a,
            })
            .boxed(),
        f().prop_map(|pos_gain_turn_s_per_turn| Message::SetPosGain {
            pos_gain_turn_s_per_turn,
        })
        .boxed(),
        (f(), f())
            .prop_map(|(g, i)| Message::SetVelGains {
                vel_gain_nm_s_per_turn: g,
                vel_integrator_gain_nm_per_turn: i,
            })
            .boxed(),
    ]
}

fn v06() -> BoxedStrategy<Message> {
    let mut all = common();
    all.extend([
        heartbeat(Profile::Fw06),
        Just(Message::EnterDfuMode).boxed(),
        any::<[u8; 8]>()
            .prop_map(|b| {
                Message::Version(Version {
                    protocol_version: b[0],
                    hw_version_major: b[1],
                    hw_version_minor: b[2],
                    hw_version_variant: b[3],
                    fw_version_major: b[4],
                    fw_version_minor: b[5],
                    fw_version_revision: b[6],
                    fw_version_unreleased: b[7],
                })
            })
            .boxed(),
        (any::<u32>(), any::<u32>())
            .prop_map(|(a, d)| Message::Error {
                active_errors: AxisErrorV06::from_bits_retain(a),
                disarm_reason: AxisErrorV06::from_bits_retain(d),
            })
            .boxed(),
        (any::<u8>(), any::<u16>(), any::<u32>())
            .prop_map(|(opcode, endpoint_id, value)| Message::RxSdo {
                opcode,
                endpoint_id,
                value,
            })
            .boxed(),
        (any::<u16>(), any::<u32>())
            .prop_map(|(endpoint_id, value)| Message::TxSdo { endpoint_id, value })
            .boxed(),
        (any::<u8>(), 0u64..1 << 48)
            .prop_map(|(node_id, serial_number)| Message::Address {
                node_id,
                serial_number,
            })
            .boxed(),
        (f(), f())
            .prop_map(|(fet_c, motor_c)| Message::Temperature { fet_c, motor_c })
            .boxed(),
        any::<u8>()
            .prop_map(|a| Message::Reboot(RebootAction::from_raw(a)))
            .boxed(),
        any::<bool>()
            .prop_map(|identify| Message::ClearErrors { identify })
            .boxed(),
        f().prop_map(|pos_turn| Message::SetAbsolutePosition { pos_turn })
            .boxed(),
        (f(), f())
            .prop_map(|(target_nm, estimate_nm)| Message::Torques {
                target_nm,
                estimate_nm,
            })
            .boxed(),
        (f(), f())
            .prop_map(|(electrical_w, mechanical_w)| Message::Powers {
                electrical_w,
                mechanical_w,
            })
            .boxed(),
    ]);
    Union::new(all).boxed()
}

fn v05() -> BoxedStrategy<Message> {
    let mut all = common();
    all.extend([
        heartbeat(Profile::Fw05),
        any::<u64>().prop_map(Message::MotorError).boxed(),
        any::<u32>().prop_map(Message::EncoderError).boxed(),
        any::<u32>().prop_map(Message::SensorlessError).boxed(),
        any::<u32>().prop_map(Message::SetAxisNodeId).boxed(),
        (any::<i32>(), any::<i32>())
            .prop_map(|(shadow, in_cpr)| Message::EncoderCount { shadow, in_cpr })
            .boxed(),
        Just(Message::StartAnticogging).boxed(),
        (f(), f())
            .prop_map(|(pos_turn, vel_turn_s)| Message::SensorlessEstimates {
                pos_turn,
                vel_turn_s,
            })
            .boxed(),
        Just(Message::Reboot(RebootAction::Reboot)).boxed(),
        Just(Message::ClearErrors { identify: false }).boxed(),
        any::<i32>().prop_map(Message::SetLinearCount).boxed(),
        any::<u8>()
            .prop_map(|gpio| Message::GetAdcVoltage { gpio })
            .boxed(),
        f().prop_map(|voltage_v| Message::AdcVoltage { voltage_v })
            .boxed(),
        any::<u32>().prop_map(Message::ControllerError).boxed(),
    ]);
    Union::new(all).boxed()
}

fn round_trip(profile: Profile, node_id: u8, msg: Message) -> Result<(), TestCaseError> {
    prop_assert!(msg.exists_in(profile));
    let frame =
        odrive::encode(profile, node_id, &msg).map_err(|e| TestCaseError::fail(e.to_string()))?;
    prop_assert!(!frame.is_remote());
    let decoded =
        odrive::decode(profile, &frame).map_err(|e| TestCaseError::fail(e.to_string()))?;
    prop_assert_eq!(decoded.node_id, node_id);
    prop_assert_eq!(decoded.cmd, msg.cmd());
    prop_assert_eq!(decoded.body, Body::Message(msg));
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn fw06_messages_round_trip(node_id in 0u8..=0x3F, msg in v06()) {
        round_trip(Profile::Fw06, node_id, msg)?;
    }

    #[test]
    fn fw05_messages_round_trip(node_id in 0u8..=0x3F, msg in v05()) {
        round_trip(Profile::Fw05, node_id, msg)?;
    }

    #[test]
    fn other_profile_only_messages_are_refused(msg in v06()) {
        if !msg.exists_in(Profile::Fw05) {
            prop_assert!(odrive::encode(Profile::Fw05, 1, &msg).is_err());
        }
    }
}
