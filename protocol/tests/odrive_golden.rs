//! Golden vectors for ODrive CANSimple, written from the protocol tables by hand.

use canjoint_protocol::candump::{frame_text, parse_frame_text};
use canjoint_protocol::odrive::{
    self, AxisErrorV05, AxisErrorV06, AxisState, Body, CmdId, ControlMode, Heartbeat, InputMode,
    Message, ProcedureResult, Profile, RebootAction,
};
use canjoint_protocol::{CanId, Frame, ProtocolError};

fn text(profile: Profile, node: u8, msg: &Message) -> String {
    frame_text(&odrive::encode(profile, node, msg).unwrap()).to_string()
}

fn decode(profile: Profile, frame: &str) -> Result<odrive::Decoded, ProtocolError> {
    odrive::decode(profile, &parse_frame_text(frame).unwrap())
}

fn message(profile: Profile, frame: &str) -> Message {
    match decode(profile, frame).unwrap().body {
        Body::Message(msg) => msg,
        Body::Request => panic!("{frame} decoded as a request"),
    }
}

#[test]
fn set_input_torque_node_1() {
    for profile in Profile::ALL {
        assert_eq!(
            text(profile, 1, &Message::SetInputTorque { torque_nm: 1.0 }),
            "02E#0000803F"
        );
    }
    let decoded = decode(Profile::Fw06, "02E#0000803F").unwrap();
    assert_eq!((decoded.node_id, decoded.cmd), (1, CmdId::SetInputTorque));
}

#[test]
fn encoder_estimates_node_1() {
    let msg = Message::EncoderEstimates {
        pos_turn: 1.25,
        vel_turn_s: -3.5,
    };
    assert_eq!(text(Profile::Fw06, 1, &msg), "029#0000A03F000060C0");
    assert_eq!(message(Profile::Fw05, "029#0000A03F000060C0"), msg);
}

#[test]
fn set_input_pos_scales_feed_forwards_by_a_thousandth() {
    let msg = Message::SetInputPos {
        pos_turn: 2.0,
        vel_ff_turn_s: 1.5,
        torque_ff_nm: -0.25,
    };
    // 1500 = 0x05DC, -250 = 0xFF06, little-endian.
    assert_eq!(text(Profile::Fw06, 1, &msg), "02C#00000040DC0506FF");
    assert_eq!(message(Profile::Fw06, "02C#00000040DC0506FF"), msg);
    let too_fast = Message::SetInputPos {
        pos_turn: 0.0,
        vel_ff_turn_s: 40.0,
        torque_ff_nm: 0.0,
    };
    assert!(matches!(
        odrive::encode(Profile::Fw06, 1, &too_fast),
        Err(ProtocolError::ValueOutOfRange {
            field: "vel_ff_turn_s",
            ..
        })
    ));
}

#[test]
fn heartbeat_fw06() {
    let mut hb = Heartbeat::new(AxisState::ClosedLoopControl);
    hb.axis_error = AxisErrorV06::WATCHDOG_TIMER_EXPIRED.bits();
    hb.procedure_result = ProcedureResult::Disarmed;
    hb.trajectory_done = true;
    // node 3: id 3 << 5 | 1 = 0x061; error, state 8, result 3, done 1, reserved.
    assert_eq!(
        text(Profile::Fw06, 3, &Message::Heartbeat(hb)),
        "061#0000000108030100"
    );
    let Message::Heartbeat(back) = message(Profile::Fw06, "061#0000000108030100") else {
        panic!()
    };
    assert_eq!(back, hb);
    assert_eq!(back.errors_v06(), AxisErrorV06::WATCHDOG_TIMER_EXPIRED);
    assert_eq!(
        odrive::axis_error_names(Profile::Fw06, back.axis_error),
        ["WATCHDOG_TIMER_EXPIRED"]
    );
}

#[test]
fn heartbeat_fw05() {
    let mut hb = Heartbeat::new(AxisState::Idle);
    hb.axis_error = (AxisErrorV05::WATCHDOG_TIMER_EXPIRED | AxisErrorV05::ESTOP_REQUESTED).bits();
    hb.motor_error_flag = true;
    hb.controller_error_flag = true;
    hb.trajectory_done = true;
    // error 0x4800, state 1, motor flag, encoder flag, controller flag | done << 7.
    assert_eq!(
        text(Profile::Fw05, 0, &Message::Heartbeat(hb)),
        "001#0048000001010081"
    );
    let Message::Heartbeat(back) = message(Profile::Fw05, "001#0048000001010081") else {
        panic!()
    };
    assert_eq!(back, hb);
    assert_eq!(
        odrive::axis_error_names(Profile::Fw05, back.axis_error),
        ["WATCHDOG_TIMER_EXPIRED", "ESTOP_REQUESTED"]
    );
}

#[test]
fn short_payloads_real_clients_send() {
    assert_eq!(
        message(Profile::Fw06, "027#08000000"),
        Message::SetAxisState(AxisState::ClosedLoopControl)
    );
    assert_eq!(
        message(Profile::Fw06, "038#01"),
        Message::ClearErrors { identify: true }
    );
    assert_eq!(
        message(Profile::Fw06, "038#"),
        Message::ClearErrors { identify: false }
    );
    assert_eq!(
        message(Profile::Fw05, "038#"),
        Message::ClearErrors { identify: false }
    );
    assert_eq!(
        text(Profile::Fw06, 1, &Message::ClearErrors { identify: false }),
        "038#00"
    );
    assert_eq!(
        text(Profile::Fw05, 1, &Message::ClearErrors { identify: false }),
        "038#"
    );
    assert_eq!(
        text(Profile::Fw06, 1, &Message::SetAxisState(AxisState::Idle)),
        "027#01000000"
    );
}

#[test]
fn too_short_payload_names_message_and_lengths() {
    assert_eq!(
        decode(Profile::Fw06, "02E#0000"),
        Err(ProtocolError::PayloadTooShort {
            message: "Set_Input_Torque",
            expected: 4,
            actual: 2
        })
    );
    assert_eq!(
        decode(Profile::Fw05, "029#0000A03F"),
        Err(ProtocolError::PayloadTooShort {
            message: "Get_Encoder_Estimates",
            expected: 8,
            actual: 4
        })
    );
    assert_eq!(
        decode(Profile::Fw06, "029#"),
        Err(ProtocolError::PayloadTooShort {
            message: "Get_Encoder_Estimates",
            expected: 8,
            actual: 0
        })
    );
    // A fw 0.5 heartbeat's error flags are its last three bytes: without them it is not one.
    for short in ["021#0000000001", "021#00000000010000"] {
        assert_eq!(
            decode(Profile::Fw05, short),
            Err(ProtocolError::PayloadTooShort {
                message: "Heartbeat",
                expected: 8,
                actual: (short.len() - 4) / 2
            }),
            "{short}"
        );
    }
}

#[test]
fn requests() {
    let rtr = odrive::request(Profile::Fw06, 1, CmdId::GetEncoderEstimates).unwrap();
    assert_eq!(frame_text(&rtr).to_string(), "029#R");
    assert_eq!(decode(Profile::Fw06, "029#R").unwrap().body, Body::Request);
    assert_eq!(decode(Profile::Fw06, "029#R8").unwrap().body, Body::Request);
    let empty = odrive::request_empty_data(Profile::Fw05, 2, CmdId::GetError).unwrap();
    assert_eq!(frame_text(&empty).to_string(), "043#");
    let decoded = decode(Profile::Fw05, "043#").unwrap();
    assert_eq!(
        (decoded.node_id, decoded.cmd, decoded.body),
        (2, CmdId::GetError, Body::Request)
    );
    // fw 0.6 takes an empty data frame as a request for Get_Version only (node 3: 0x060).
    let version = odrive::request_empty_data(Profile::Fw06, 3, CmdId::GetVersion).unwrap();
    assert_eq!(frame_text(&version).to_string(), "060#");
    let decoded = decode(Profile::Fw06, "060#").unwrap();
    assert_eq!(
        (decoded.node_id, decoded.cmd, decoded.body),
        (3, CmdId::GetVersion, Body::Request)
    );
    assert!(odrive::request_empty_data(Profile::Fw06, 3, CmdId::GetError).is_err());
    assert!(
        decode(Profile::Fw06, "063#").is_err(),
        "an empty Get_Error is no fw 0.6 request"
    );
    // Zero-length commands stay commands.
    assert_eq!(message(Profile::Fw05, "022#"), Message::Estop);
    // fw 0.6 Enter_DFU_Mode: node 3, cmd 0x1F, no payload. fw 0.5 has no 0x1F.
    assert_eq!(message(Profile::Fw06, "07F#"), Message::EnterDfuMode);
    let dfu = odrive::encode(Profile::Fw06, 3, &Message::EnterDfuMode).unwrap();
    assert_eq!(frame_text(&dfu).to_string(), "07F#");
    assert!(odrive::encode(Profile::Fw05, 3, &Message::EnterDfuMode).is_err());
    assert!(decode(Profile::Fw05, "07F#").is_err());
    assert_eq!(
        message(Profile::Fw05, "036#"),
        Message::Reboot(RebootAction::Reboot)
    );
    assert_eq!(message(Profile::Fw05, "030#"), Message::StartAnticogging);
    assert_eq!(
        odrive::request(Profile::Fw06, 1, CmdId::SetInputTorque),
        Err(ProtocolError::NotRequestable {
            message: "Set_Input_Torque",
            profile: Profile::Fw06
        })
    );
}

#[test]
fn names_differ_by_profile() {
    assert_eq!(CmdId::GetError.name(Profile::Fw06), "Get_Error");
    assert_eq!(CmdId::GetError.name(Profile::Fw05), "Get_Motor_Error");
    assert_eq!(
        CmdId::GetTemperature.name(Profile::Fw05),
        "Get_Sensorless_Estimates"
    );
    assert_eq!(
        Message::MotorError(1).name(Profile::Fw05),
        "Get_Motor_Error"
    );
    assert_eq!(CmdId::from_u8(0x1D), Some(CmdId::GetPowers));
    assert_eq!(CmdId::from_u8(0x08), None);
}

#[test]
fn profile_specific_payloads() {
    let error = Message::Error {
        active_errors: AxisErrorV06::ESTOP_REQUESTED,
        disarm_reason: AxisErrorV06::CURRENT_LIMIT_VIOLATION,
    };
    assert_eq!(text(Profile::Fw06, 1, &error), "023#0000000200100000");
    assert_eq!(
        message(Profile::Fw05, "023#0100000000000080"),
        Message::MotorError(0x8000_0000_0000_0001)
    );
    assert_eq!(
        text(
            Profile::Fw06,
            1,
            &Message::Reboot(RebootAction::SaveConfiguration)
        ),
        "036#01"
    );
    assert_eq!(
        text(Profile::Fw05, 1, &Message::SetLinearCount(-2)),
        "039#FEFFFFFF"
    );
    let modes = Message::SetControllerMode {
        control_mode: ControlMode::TorqueControl,
        input_mode: InputMode::Passthrough,
    };
    assert_eq!(text(Profile::Fw06, 1, &modes), "02B#0100000001000000");
    assert_eq!(
        odrive::encode(Profile::Fw06, 1, &Message::MotorError(0)),
        Err(ProtocolError::MessageNotInProfile {
            message: "Get_Motor_Error",
            profile: Profile::Fw06
        })
    );
    assert!(matches!(
        odrive::encode(
            Profile::Fw05,
            1,
            &Message::Reboot(RebootAction::EnterDfuMode)
        ),
        Err(ProtocolError::Unsupported { .. })
    ));
    // fw 0.5 Get_ADC_Voltage: 1-byte request naming a GPIO, f32 reply.
    assert_eq!(
        message(Profile::Fw05, "03C#03"),
        Message::GetAdcVoltage { gpio: 3 }
    );
    assert_eq!(
        message(Profile::Fw05, "03C#0000404000000000"),
        Message::AdcVoltage { voltage_v: 3.0 }
    );
}

#[test]
fn unknown_values_are_kept() {
    assert_eq!(
        message(Profile::Fw06, "027#63000000"),
        Message::SetAxisState(AxisState::Unknown(99))
    );
    assert_eq!(AxisState::from_raw(99).raw(), 99);
    assert_eq!(
        "closed-loop-control".parse::<AxisState>().unwrap(),
        AxisState::ClosedLoopControl
    );
    assert_eq!(
        "8".parse::<AxisState>().unwrap(),
        AxisState::ClosedLoopControl
    );
    assert_eq!(
        "torque".parse::<ControlMode>().unwrap(),
        ControlMode::TorqueControl
    );
    let err = "sideways".parse::<InputMode>().unwrap_err().to_string();
    assert!(
        err.contains("sideways") && err.contains("PASSTHROUGH"),
        "{err}"
    );
    let err = "odrive-v9".parse::<Profile>().unwrap_err().to_string();
    assert!(err.contains("odrive-v9"), "{err}");
    assert_eq!("odrive-v3".parse::<Profile>().unwrap(), Profile::Fw05);
    assert_eq!(Profile::Fw05.to_string(), "odrive-0.5");
}

#[test]
fn bad_ids_are_typed_errors() {
    let extended = Frame::data(CanId::extended(0x029).unwrap(), &[0; 8]).unwrap();
    assert_eq!(
        odrive::decode(Profile::Fw06, &extended),
        Err(ProtocolError::ExtendedId { id: 0x029 })
    );
    assert_eq!(
        decode(Profile::Fw06, "03E#"),
        Err(ProtocolError::UnknownCommand {
            cmd: 0x1E,
            profile: Profile::Fw06
        })
    );
    assert_eq!(
        decode(Profile::Fw05, "03F#"),
        Err(ProtocolError::UnknownCommand {
            cmd: 0x1F,
            profile: Profile::Fw05
        })
    );
    assert_eq!(
        decode(Profile::Fw06, "02A#0000000000000000"),
        Err(ProtocolError::UnknownCommand {
            cmd: 0x0A,
            profile: Profile::Fw06
        })
    );
    assert_eq!(
        odrive::frame_id(0x40, CmdId::Estop),
        Err(ProtocolError::NodeIdOutOfRange { node_id: 0x40 })
    );
    assert_eq!(
        odrive::frame_id(odrive::UNADDRESSED_NODE, CmdId::Estop).unwrap(),
        CanId::standard(0x7E2).unwrap()
    );
    assert!(matches!(
        odrive::encode(
            Profile::Fw06,
            1,
            &Message::SetInputTorque {
                torque_nm: f32::NAN
            }
        ),
        Err(ProtocolError::NotFinite {
            field: "torque_nm",
            ..
        })
    ));
}
