//! The drive's side of the RobStride / CyberGear protocol, for an emulated motor: a host's
//! frame read as what it asks for ([`decode_request`]), and the frames the motor answers with
//! ([`encode_feedback`], [`encode_read_reply`], [`encode_get_id_reply`],
//! [`encode_fault_report`]).
//!
//! Operation control is decoded with the inverse of the manuals' mapping over the model's
//! ranges (`x = u·(max − min)/65535 + min`, in f32); feedback is encoded with the manuals'
//! mapping, clamped to the ranges, so that the host side's [`super::decode_feedback`] reads it
//! back within one step.

use super::frame::{Control, FaultReport, Feedback, MotorMode, RsId, frame, kind};
use super::param::ParamValue;
use crate::error::ProtocolError;
use crate::frame::Frame;
use crate::mit::{MitRanges, float_to_uint, uint_to_float};

/// The target byte of a get-id reply.
pub const GET_ID_REPLY_TARGET: u8 = 0xFE;

/// What a host's frame asks the motor for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Request {
    /// Type 0: the motor's id and MCU UID.
    GetId,
    /// Type 1: operation control.
    Control(Control),
    /// Type 3: enable (run).
    Enable,
    /// Type 4: stop (reset mode), clearing the faults if asked (data byte 0 = 1).
    Stop {
        /// Clear the latched faults too.
        clear_faults: bool,
    },
    /// Type 6 with data byte 0 = 1: the present position becomes the mechanical zero.
    SetZero,
    /// Type 17: read a parameter.
    ReadParam {
        /// The parameter's index.
        index: u16,
    },
    /// Type 18: write a parameter to RAM.
    WriteParam {
        /// The parameter's index.
        index: u16,
        /// Its value, little-endian, as the frame carries it (bytes 4–7).
        value: [u8; 4],
    },
    /// Type 22 with data `01 … 08`: save the parameters (RobStride; on a CyberGear type 22
    /// sets the baud rate).
    Save,
    /// A type this codec does not read (set CAN id, baud rate, active report, protocol, a
    /// set-zero without its data byte).
    Other {
        /// The communication type.
        kind: u8,
    },
}

/// A host's frame as the motor reads it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HostFrame {
    /// The motor it is addressed to (id bits 0–7).
    pub motor_id: u8,
    /// The host's id (id bits 8–15); `None` for operation control, whose bits 8–23 carry the
    /// torque.
    pub host_id: Option<u8>,
    /// What it asks.
    pub request: Request,
}

/// The request in a host's frame, operation control scaled to `ranges`. Fails for an 11-bit
/// id, a remote frame, or a payload that is not 8 bytes.
pub fn decode_request(frame: &Frame, ranges: &MitRanges) -> Result<HostFrame, ProtocolError> {
    if frame.is_remote() {
        return Err(ProtocolError::UnexpectedRemote {
            message: "a RobStride request",
        });
    }
    let id = RsId::of(frame)?;
    let d: [u8; 8] = frame
        .payload()
        .try_into()
        .map_err(|_| ProtocolError::BadLength {
            message: "a RobStride request",
            expected: "8",
            actual: frame.payload().len(),
        })?;
    let word = |i: usize| u16::from_be_bytes([d[2 * i], d[2 * i + 1]]);
    let r = ranges;
    let request = match id.kind {
        kind::GET_ID => Request::GetId,
        kind::CONTROL => Request::Control(Control {
            pos_rad: uint_to_float(word(0), -r.p_max_rad, r.p_max_rad, 16),
            vel_rad_s: uint_to_float(word(1), -r.v_max_rad_s, r.v_max_rad_s, 16),
            kp: uint_to_float(word(2), 0.0, r.kp_max, 16),
            kd: uint_to_float(word(3), 0.0, r.kd_max, 16),
            torque_ff_nm: uint_to_float(id.data, -r.t_max_nm, r.t_max_nm, 16),
        }),
        kind::ENABLE => Request::Enable,
        kind::STOP => Request::Stop {
            clear_faults: d[0] == 1,
        },
        kind::SET_ZERO if d[0] == 1 => Request::SetZero,
        kind::READ_PARAM => Request::ReadParam {
            index: u16::from_le_bytes([d[0], d[1]]),
        },
        kind::WRITE_PARAM => Request::WriteParam {
            index: u16::from_le_bytes([d[0], d[1]]),
            value: [d[4], d[5], d[6], d[7]],
        },
        kind::SAVE if d == [1, 2, 3, 4, 5, 6, 7, 8] => Request::Save,
        other => Request::Other { kind: other },
    };
    Ok(HostFrame {
        motor_id: id.target,
        host_id: (id.kind != kind::CONTROL).then_some(id.data as u8),
        request,
    })
}

/// The value a write carries, read as `kind`'s type.
pub fn write_value(kind: super::ParamType, value: [u8; 4]) -> ParamValue {
    ParamValue::read(kind, value)
}

fn mode_code(mode: MotorMode) -> u16 {
    match mode {
        MotorMode::Reset => 0,
        MotorMode::Calibration => 1,
        MotorMode::Run => 2,
        MotorMode::Unknown => 3,
    }
}

/// A feedback frame (type 2): motor id, fault bits and mode in the id, position, velocity and
/// torque mapped onto `ranges` (clamped), the temperature in tenths of a degree (clamped to
/// 0–6553.5 °C).
pub fn encode_feedback(feedback: &Feedback, ranges: &MitRanges) -> Result<Frame, ProtocolError> {
    let f = feedback;
    let r = ranges;
    let data =
        u16::from(f.motor_id) | u16::from(f.faults.bits() & 0x3F) << 8 | mode_code(f.mode) << 14;
    let words = [
        float_to_uint(f.pos_rad, -r.p_max_rad, r.p_max_rad, 16),
        float_to_uint(f.vel_rad_s, -r.v_max_rad_s, r.v_max_rad_s, 16),
        float_to_uint(f.torque_nm, -r.t_max_nm, r.t_max_nm, 16),
        // `as` saturates, and NaN gives 0.
        (f.temperature_c * 10.0).round() as u16,
    ];
    let mut payload = [0u8; 8];
    for (chunk, word) in payload.chunks_exact_mut(2).zip(words) {
        chunk.copy_from_slice(&word.to_be_bytes());
    }
    frame(kind::FEEDBACK, data, f.host_id, &payload)
}

/// The reply to a parameter read (type 17) from `motor_id` to `host_id`: the value, or status
/// 1 (failed) with a zero value for `None`.
pub fn encode_read_reply(
    motor_id: u8,
    host_id: u8,
    index: u16,
    value: Option<ParamValue>,
) -> Result<Frame, ProtocolError> {
    let status: u16 = if value.is_some() { 0 } else { 1 };
    let [lo, hi] = index.to_le_bytes();
    let [a, b, c, d] = value.map_or([0; 4], ParamValue::bytes);
    frame(
        kind::READ_PARAM,
        u16::from(motor_id) | status << 8,
        host_id,
        &[lo, hi, 0, 0, a, b, c, d],
    )
}

/// The reply to get-id (type 0): the motor id in bits 8–15, [`GET_ID_REPLY_TARGET`] as the
/// target, the 64-bit MCU UID as the data.
pub fn encode_get_id_reply(motor_id: u8, uid: [u8; 8]) -> Result<Frame, ProtocolError> {
    frame(kind::GET_ID, u16::from(motor_id), GET_ID_REPLY_TARGET, &uid)
}

/// A fault report (type 21): the fault and warning words, little-endian.
pub fn encode_fault_report(report: &FaultReport) -> Result<Frame, ProtocolError> {
    let mut payload = [0u8; 8];
    payload[..4].copy_from_slice(&report.faults.bits().to_le_bytes());
    payload[4..].copy_from_slice(&report.warnings.to_le_bytes());
    frame(
        kind::FAULT_REPORT,
        u16::from(report.motor_id),
        report.host_id,
        &payload,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::CanId;
    use crate::robstride::{
        FeedbackFaults, Model, Param, ReportFaults, decode_fault_report, decode_feedback,
        decode_get_id_reply, decode_read_reply, encode_control, encode_enable, encode_get_id,
        encode_read, encode_save, encode_set_zero, encode_stop, encode_write,
    };

    fn ext(raw: u32, data: &[u8]) -> Frame {
        Frame::data(CanId::extended(raw).unwrap(), data).unwrap()
    }

    #[test]
    fn golden_control_frames_decode_to_their_commands() {
        // The manual's RS03 example (position ±4π: 0x8A2F), and CyberGearDriver's vector,
        // whose position range is ±12.5.
        let rs03 = Model::Rs03.ranges();
        let frame = ext(
            0x0180_6C01,
            &[0x8A, 0x2F, 0x83, 0x32, 0x00, 0x83, 0x02, 0x8F],
        );
        let decoded = decode_request(&frame, &rs03).unwrap();
        assert_eq!((decoded.motor_id, decoded.host_id), (1, None));
        let Request::Control(c) = decoded.request else {
            panic!("{decoded:?}")
        };
        let close = |a: f32, b: f32, step: f32| (a - b).abs() <= step;
        assert!(close(c.pos_rad, 1.0, 8.0 * std::f32::consts::PI / 65535.0));
        assert!(close(c.vel_rad_s, 0.5, 40.0 / 65535.0));
        assert!(close(c.kp, 10.0, 5000.0 / 65535.0));
        assert!(close(c.kd, 1.0, 100.0 / 65535.0));
        assert!(close(c.torque_ff_nm, 0.2, 120.0 / 65535.0));
        let cybergear = MitRanges {
            p_max_rad: 12.5,
            ..Model::CyberGear.ranges()
        };
        let frame = ext(
            0x0182_217F,
            &[0x8A, 0x3C, 0x82, 0x21, 0x05, 0x1E, 0x33, 0x33],
        );
        let decoded = decode_request(&frame, &cybergear).unwrap();
        assert_eq!(decoded.motor_id, 0x7F);
        let Request::Control(c) = decoded.request else {
            panic!("{decoded:?}")
        };
        assert!(close(c.pos_rad, 1.0, 25.0 / 65535.0));
        assert!(close(c.vel_rad_s, 0.5, 60.0 / 65535.0));
        assert!(close(c.kp, 10.0, 500.0 / 65535.0));
        assert!(close(c.kd, 1.0, 5.0 / 65535.0));
        assert!(close(c.torque_ff_nm, 0.2, 24.0 / 65535.0));
    }

    #[test]
    fn host_encoders_round_trip_through_the_drive_decoder() {
        for model in Model::ALL {
            let ranges = model.ranges();
            let command = Control {
                pos_rad: -2.5,
                vel_rad_s: 0.3 * ranges.v_max_rad_s,
                kp: 0.1 * ranges.kp_max,
                kd: 0.2 * ranges.kd_max,
                torque_ff_nm: -0.4 * ranges.t_max_nm,
            };
            let frame = encode_control(9, &command, &ranges).unwrap();
            let Request::Control(c) = decode_request(&frame, &ranges).unwrap().request else {
                panic!("{model}")
            };
            let step = |span: f32| span / 65535.0 * 1.01;
            assert!((c.pos_rad - command.pos_rad).abs() <= step(2.0 * ranges.p_max_rad));
            assert!((c.vel_rad_s - command.vel_rad_s).abs() <= step(2.0 * ranges.v_max_rad_s));
            assert!((c.kp - command.kp).abs() <= step(ranges.kp_max));
            assert!((c.kd - command.kd).abs() <= step(ranges.kd_max));
            assert!((c.torque_ff_nm - command.torque_ff_nm).abs() <= step(2.0 * ranges.t_max_nm));
        }
        let r = Model::Rs02.ranges();
        let host = |f: Frame| decode_request(&f, &r).unwrap();
        assert_eq!(
            host(encode_get_id(0xFD, 0x7F).unwrap()).request,
            Request::GetId
        );
        assert_eq!(host(encode_get_id(0xFD, 0x7F).unwrap()).host_id, Some(0xFD));
        assert_eq!(host(encode_enable(0, 1).unwrap()).request, Request::Enable);
        assert_eq!(
            host(encode_stop(0, 1, true).unwrap()).request,
            Request::Stop { clear_faults: true }
        );
        assert_eq!(
            host(encode_stop(0, 1, false).unwrap()).request,
            Request::Stop {
                clear_faults: false
            }
        );
        assert_eq!(
            host(encode_set_zero(0, 1).unwrap()).request,
            Request::SetZero
        );
        assert_eq!(
            host(encode_save(Model::Rs02, 0, 1).unwrap()).request,
            Request::Save
        );
        let timeout = Param::named(Model::Rs02, "canTimeout").unwrap();
        assert_eq!(
            host(encode_read(0xFD, 1, &timeout).unwrap()).request,
            Request::ReadParam { index: 0x7028 }
        );
        let write = host(encode_write(0xFD, 1, &timeout, ParamValue::U32(20_000)).unwrap());
        let Request::WriteParam { index, value } = write.request else {
            panic!("{write:?}")
        };
        assert_eq!(index, 0x7028);
        assert_eq!(write_value(timeout.kind, value), ParamValue::U32(20_000));
        // Set CAN id (type 7) is not read, and an 11-bit id is no RobStride frame.
        assert_eq!(
            host(ext(0x0705_FD01, &[0; 8])).request,
            Request::Other { kind: 7 }
        );
        let standard = Frame::data(CanId::standard(0x001).unwrap(), &[0; 8]).unwrap();
        assert!(decode_request(&standard, &r).is_err());
        assert!(decode_request(&ext(0x0300_0001, &[0; 7]), &r).is_err());
    }

    #[test]
    fn replies_decode_on_the_host_side() {
        // The manual's read example: loc_kp = 30.0 from motor 0x7F to host 0xFD.
        let reply = encode_read_reply(0x7F, 0xFD, 0x701E, Some(ParamValue::F32(30.0))).unwrap();
        assert_eq!(
            reply,
            ext(0x1100_7FFD, &[0x1E, 0x70, 0, 0, 0, 0, 0xF0, 0x41])
        );
        let (motor, param, value) = decode_read_reply(&reply).unwrap();
        assert_eq!(
            (motor, param.name, value),
            (0x7F, "loc_kp", ParamValue::F32(30.0))
        );
        let failed = encode_read_reply(0x7F, 0xFD, 0x7777, None).unwrap();
        assert_eq!(failed.id().raw(), 0x1101_7FFD);
        assert!(decode_read_reply(&failed).is_err());

        let id_reply = encode_get_id_reply(0x7F, [1, 2, 3, 4, 5, 6, 7, 8]).unwrap();
        assert_eq!(id_reply.id().raw(), 0x0000_7FFE);
        assert_eq!(
            decode_get_id_reply(&id_reply).unwrap(),
            (0x7F, [1, 2, 3, 4, 5, 6, 7, 8])
        );

        let ranges = Model::Rs03.ranges();
        let feedback = Feedback {
            motor_id: 0x7F,
            host_id: 0xFD,
            faults: FeedbackFaults::OVER_TEMPERATURE | FeedbackFaults::UNCALIBRATED,
            mode: MotorMode::Run,
            pos_rad: 1.25,
            vel_rad_s: -3.0,
            torque_nm: 100.0,
            temperature_c: 31.5,
        };
        let frame = encode_feedback(&feedback, &ranges).unwrap();
        assert_eq!(frame.id().raw(), 0x02A4_7FFD);
        assert_eq!(&frame.payload()[4..], [0xFF, 0xFF, 0x01, 0x3B]);
        let back = decode_feedback(&frame, &ranges).unwrap();
        assert_eq!(
            (back.motor_id, back.host_id, back.mode),
            (0x7F, 0xFD, MotorMode::Run)
        );
        assert_eq!(back.faults, feedback.faults);
        assert!((back.pos_rad - 1.25).abs() < 4e-4);
        assert!((back.vel_rad_s + 3.0).abs() < 1e-3);
        assert_eq!(back.torque_nm, 60.0, "clamped to the range");
        assert_eq!(back.temperature_c, 31.5);

        let report = FaultReport {
            motor_id: 0x7F,
            host_id: 0xFD,
            faults: ReportFaults::UNDER_VOLTAGE | ReportFaults::PHASE_A_OVER_CURRENT,
            warnings: 1,
        };
        let frame = encode_fault_report(&report).unwrap();
        assert_eq!(frame, ext(0x1500_7FFD, &[0x04, 0, 0x01, 0, 0x01, 0, 0, 0]));
        assert_eq!(decode_fault_report(&frame).unwrap(), report);
    }
}
