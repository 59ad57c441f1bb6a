//! The 29-bit id layout and the control, feedback and fault frames.

use super::model::Model;
use crate::error::ProtocolError;
use crate::frame::{CanId, Frame};
use crate::mit::{MitRanges, float_to_uint, uint_to_float};

/// The communication types this crate builds or reads (id bits 24–28).
pub mod kind {
    /// Get the device id and MCU UID.
    pub const GET_ID: u8 = 0;
    /// Operation control (MIT-style).
    pub const CONTROL: u8 = 1;
    /// Feedback.
    pub const FEEDBACK: u8 = 2;
    /// Enable.
    pub const ENABLE: u8 = 3;
    /// Stop (optionally clearing faults).
    pub const STOP: u8 = 4;
    /// Set the mechanical zero.
    pub const SET_ZERO: u8 = 6;
    /// Read a parameter.
    pub const READ_PARAM: u8 = 17;
    /// Write a parameter (RAM).
    pub const WRITE_PARAM: u8 = 18;
    /// Fault report.
    pub const FAULT_REPORT: u8 = 21;
    /// Save the parameters (RobStride only).
    pub const SAVE: u8 = 22;
}

/// The fields of an id: communication type (bits 24–28), data area 2 (bits 8–23, usually the
/// host id in its low byte) and the target (bits 0–7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct RsId {
    /// Communication type, 0–31.
    pub kind: u8,
    /// Data area 2.
    pub data: u16,
    /// The target's id (a motor, or the host in a reply).
    pub target: u8,
}

impl RsId {
    /// The 29-bit CAN id; fails for a type above 31.
    pub fn can_id(self) -> Result<CanId, ProtocolError> {
        if self.kind > 31 {
            return Err(ProtocolError::ValueOutOfBounds {
                field: "communication type",
                value: f64::from(self.kind),
                min: 0.0,
                max: 31.0,
            });
        }
        CanId::extended(
            u32::from(self.kind) << 24 | u32::from(self.data) << 8 | u32::from(self.target),
        )
    }

    /// The fields of a frame's id; fails for an 11-bit id.
    pub fn of(frame: &Frame) -> Result<Self, ProtocolError> {
        let id = frame.id();
        if !id.is_extended() {
            return Err(ProtocolError::BadLength {
                message: "a RobStride frame",
                expected: "a 29-bit id",
                actual: 11,
            });
        }
        let raw = id.raw();
        Ok(RsId {
            kind: (raw >> 24) as u8 & 0x1F,
            data: (raw >> 8) as u16,
            target: raw as u8,
        })
    }
}

pub(super) fn frame(
    kind: u8,
    data: u16,
    target: u8,
    payload: &[u8; 8],
) -> Result<Frame, ProtocolError> {
    Frame::data(RsId { kind, data, target }.can_id()?, payload)
}

/// Get-id (type 0) from `host_id` to `motor_id`; [`decode_get_id_reply`] reads the answer.
pub fn encode_get_id(host_id: u8, motor_id: u8) -> Result<Frame, ProtocolError> {
    frame(kind::GET_ID, u16::from(host_id), motor_id, &[0; 8])
}

/// A get-id reply: the motor id and its 64-bit MCU UID (the data bytes, in order).
pub fn decode_get_id_reply(frame: &Frame) -> Result<(u8, [u8; 8]), ProtocolError> {
    let id = expect(frame, kind::GET_ID, "get-id reply")?;
    let uid: [u8; 8] = payload8(frame, "get-id reply")?;
    Ok((id.data as u8, uid))
}

/// Enable (type 3).
pub fn encode_enable(host_id: u8, motor_id: u8) -> Result<Frame, ProtocolError> {
    frame(kind::ENABLE, u16::from(host_id), motor_id, &[0; 8])
}

/// Stop (type 4); with `clear_faults` the drive also clears its faults.
pub fn encode_stop(host_id: u8, motor_id: u8, clear_faults: bool) -> Result<Frame, ProtocolError> {
    let mut data = [0; 8];
    data[0] = u8::from(clear_faults);
    frame(kind::STOP, u16::from(host_id), motor_id, &data)
}

/// Set the current position as the mechanical zero (type 6).
pub fn encode_set_zero(host_id: u8, motor_id: u8) -> Result<Frame, ProtocolError> {
    frame(
        kind::SET_ZERO,
        u16::from(host_id),
        motor_id,
        &[1, 0, 0, 0, 0, 0, 0, 0],
    )
}

/// Save the parameters to flash (type 22); the CyberGear has no save (its type 22 sets the
/// baud rate), so it is refused there.
pub fn encode_save(model: Model, host_id: u8, motor_id: u8) -> Result<Frame, ProtocolError> {
    if model.is_cybergear() {
        return Err(ProtocolError::NotOnModel {
            what: "save (type 22)",
            model: model.name(),
        });
    }
    frame(
        kind::SAVE,
        u16::from(host_id),
        motor_id,
        &[1, 2, 3, 4, 5, 6, 7, 8],
    )
}

/// An operation-control command: the drive applies
/// `torque = kp·(pos − measured) + kd·(vel − measured) + torque_ff`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Control {
    /// Target position, rad.
    pub pos_rad: f32,
    /// Target velocity, rad/s.
    pub vel_rad_s: f32,
    /// Stiffness, N·m/rad.
    pub kp: f32,
    /// Damping, N·m·s/rad.
    pub kd: f32,
    /// Feedforward torque, N·m.
    pub torque_ff_nm: f32,
}

fn scaled(field: &'static str, value: f32, min: f32, max: f32) -> Result<u16, ProtocolError> {
    if !value.is_finite() {
        return Err(ProtocolError::NotFinite { field, value });
    }
    if !(min..=max).contains(&value) {
        return Err(ProtocolError::ValueOutOfBounds {
            field,
            value: f64::from(value),
            min: f64::from(min),
            max: f64::from(max),
        });
    }
    Ok(float_to_uint(value, min, max, 16))
}

/// Operation control (type 1) to `motor_id`: torque in id bits 8–23, position, velocity, kp
/// and kd big-endian in the data, each mapped linearly onto 0–65535 over its range as the
/// manuals' sample code does (in f32, truncated). Fails, naming the field, for a value
/// outside `ranges`.
pub fn encode_control(
    motor_id: u8,
    command: &Control,
    ranges: &MitRanges,
) -> Result<Frame, ProtocolError> {
    let r = ranges;
    let torque = scaled(
        "torque_ff_nm",
        command.torque_ff_nm,
        -r.t_max_nm,
        r.t_max_nm,
    )?;
    let fields = [
        scaled("pos_rad", command.pos_rad, -r.p_max_rad, r.p_max_rad)?,
        scaled(
            "vel_rad_s",
            command.vel_rad_s,
            -r.v_max_rad_s,
            r.v_max_rad_s,
        )?,
        scaled("kp", command.kp, 0.0, r.kp_max)?,
        scaled("kd", command.kd, 0.0, r.kd_max)?,
    ];
    let mut data = [0u8; 8];
    for (chunk, field) in data.chunks_exact_mut(2).zip(fields) {
        chunk.copy_from_slice(&field.to_be_bytes());
    }
    frame(kind::CONTROL, torque, motor_id, &data)
}

bitflags::bitflags! {
    /// The fault bits of a feedback frame (id bits 16–21).
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
    pub struct FeedbackFaults: u8 {
        /// Under-voltage.
        const UNDER_VOLTAGE = 1 << 0;
        /// Over-current.
        const OVER_CURRENT = 1 << 1;
        /// Over-temperature.
        const OVER_TEMPERATURE = 1 << 2;
        /// Magnetic encoder fault.
        const MAGNETIC_ENCODER = 1 << 3;
        /// Stall or HALL encoder fault.
        const STALL_OR_HALL = 1 << 4;
        /// Not calibrated.
        const UNCALIBRATED = 1 << 5;
    }
}

/// The mode in a feedback frame (id bits 22–23).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MotorMode {
    /// 0: reset (disabled).
    Reset,
    /// 1: calibrating.
    Calibration,
    /// 2: running (enabled).
    Run,
    /// 3: not documented.
    Unknown,
}

impl MotorMode {
    /// The mode's name.
    pub fn name(self) -> &'static str {
        match self {
            MotorMode::Reset => "reset",
            MotorMode::Calibration => "calibration",
            MotorMode::Run => "run",
            MotorMode::Unknown => "unknown",
        }
    }
}

/// A feedback frame (type 2), the answer to control, enable, stop, zero and parameter writes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Feedback {
    /// The motor that sent it.
    pub motor_id: u8,
    /// The host it went to.
    pub host_id: u8,
    /// Its fault bits.
    pub faults: FeedbackFaults,
    /// Its mode.
    pub mode: MotorMode,
    /// Position, rad.
    pub pos_rad: f32,
    /// Velocity, rad/s.
    pub vel_rad_s: f32,
    /// Torque, N·m.
    pub torque_nm: f32,
    /// Winding temperature, °C (the wire carries tenths).
    pub temperature_c: f32,
}

fn expect(frame: &Frame, kind: u8, message: &'static str) -> Result<RsId, ProtocolError> {
    if frame.is_remote() {
        return Err(ProtocolError::UnexpectedRemote { message });
    }
    let id = RsId::of(frame)?;
    if id.kind != kind {
        return Err(ProtocolError::WrongFrameType {
            message,
            expected: kind,
            actual: id.kind,
        });
    }
    Ok(id)
}

fn payload8(frame: &Frame, message: &'static str) -> Result<[u8; 8], ProtocolError> {
    frame
        .payload()
        .try_into()
        .map_err(|_| ProtocolError::BadLength {
            message,
            expected: "8",
            actual: frame.payload().len(),
        })
}

/// A feedback frame, scaled to `ranges` (the inverse of the control mapping).
pub fn decode_feedback(frame: &Frame, ranges: &MitRanges) -> Result<Feedback, ProtocolError> {
    let id = expect(frame, kind::FEEDBACK, "feedback")?;
    let data = payload8(frame, "feedback")?;
    let word = |i: usize| u16::from_be_bytes([data[2 * i], data[2 * i + 1]]);
    let r = ranges;
    Ok(Feedback {
        motor_id: id.data as u8,
        host_id: id.target,
        faults: FeedbackFaults::from_bits_truncate((id.data >> 8) as u8 & 0x3F),
        mode: match id.data >> 14 {
            0 => MotorMode::Reset,
            1 => MotorMode::Calibration,
            2 => MotorMode::Run,
            _ => MotorMode::Unknown,
        },
        pos_rad: uint_to_float(word(0), -r.p_max_rad, r.p_max_rad, 16),
        vel_rad_s: uint_to_float(word(1), -r.v_max_rad_s, r.v_max_rad_s, 16),
        torque_nm: uint_to_float(word(2), -r.t_max_nm, r.t_max_nm, 16),
        temperature_c: f32::from(word(3)) / 10.0,
    })
}

bitflags::bitflags! {
    /// The fault word of a fault report (type 21).
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
    pub struct ReportFaults: u32 {
        /// Over-temperature.
        const OVER_TEMPERATURE = 1 << 0;
        /// Driver chip fault.
        const DRIVER_CHIP = 1 << 1;
        /// Under-voltage.
        const UNDER_VOLTAGE = 1 << 2;
        /// Over-voltage.
        const OVER_VOLTAGE = 1 << 3;
        /// Phase B over-current.
        const PHASE_B_OVER_CURRENT = 1 << 4;
        /// Phase C over-current.
        const PHASE_C_OVER_CURRENT = 1 << 5;
        /// Not calibrated.
        const UNCALIBRATED = 1 << 7;
        /// Hardware identification fault.
        const HARDWARE_ID = 1 << 8;
        /// Position initialisation fault.
        const POSITION_INIT = 1 << 9;
        /// Stall (overload).
        const STALL = 1 << 14;
        /// Phase A over-current.
        const PHASE_A_OVER_CURRENT = 1 << 16;
        // Bits the manuals leave undocumented are kept, not dropped.
        const _ = !0;
    }
}

/// A fault report (type 21): the fault word and the warning word (bit 0: over-temperature
/// warning), from `motor_id` to `host_id`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FaultReport {
    /// The motor that sent it.
    pub motor_id: u8,
    /// The host it went to.
    pub host_id: u8,
    /// The faults.
    pub faults: ReportFaults,
    /// The warning word.
    pub warnings: u32,
}

/// A fault report.
pub fn decode_fault_report(frame: &Frame) -> Result<FaultReport, ProtocolError> {
    let id = expect(frame, kind::FAULT_REPORT, "fault report")?;
    let d = payload8(frame, "fault report")?;
    Ok(FaultReport {
        motor_id: id.data as u8,
        host_id: id.target,
        faults: ReportFaults::from_bits_retain(u32::from_le_bytes([d[0], d[1], d[2], d[3]])),
        warnings: u32::from_le_bytes([d[4], d[5], d[6], d[7]]),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ext(raw: u32, data: &[u8]) -> Frame {
        Frame::data(CanId::extended(raw).unwrap(), data).unwrap()
    }

    #[test]
    fn control_golden() {
        // RS03, motor 1: pos 1.0, vel 0.5, kp 10, kd 1, τ 0.2. The manual's example gives
        // position 0x8A2E with its sample code's ±12.57; with the table's ±4π it is 0x8A2F.
        let command = Control {
            pos_rad: 1.0,
            vel_rad_s: 0.5,
            kp: 10.0,
            kd: 1.0,
            torque_ff_nm: 0.2,
        };
        let frame = encode_control(1, &command, &Model::Rs03.ranges()).unwrap();
        assert_eq!(frame.id(), CanId::extended(0x0180_6C01).unwrap());
        assert_eq!(
            frame.payload(),
            [0x8A, 0x2F, 0x83, 0x32, 0x00, 0x83, 0x02, 0x8F]
        );
        let twelve_57 = MitRanges {
            p_max_rad: 12.57,
            ..Model::Rs03.ranges()
        };
        let manual = encode_control(1, &command, &twelve_57).unwrap();
        assert_eq!(&manual.payload()[..2], [0x8A, 0x2E]);
        let err = encode_control(
            1,
            &Control {
                kp: 5001.0,
                ..command
            },
            &Model::Rs03.ranges(),
        )
        .unwrap_err();
        assert!(err.to_string().contains("kp = 5001"), "{err}");
        let err = encode_control(
            1,
            &Control {
                pos_rad: f32::NAN,
                ..command
            },
            &Model::Rs03.ranges(),
        )
        .unwrap_err();
        assert!(err.to_string().contains("pos_rad"), "{err}");
    }

    #[test]
    fn simple_frames_golden() {
        assert_eq!(
            encode_enable(0xFD, 0x7F).unwrap(),
            ext(0x0300_FD7F, &[0; 8])
        );
        assert_eq!(
            encode_stop(0xFD, 0x7F, true).unwrap(),
            ext(0x0400_FD7F, &[1, 0, 0, 0, 0, 0, 0, 0])
        );
        assert_eq!(encode_stop(0, 1, false).unwrap().payload(), [0; 8]);
        assert_eq!(
            encode_set_zero(0, 1).unwrap(),
            ext(0x0600_0001, &[1, 0, 0, 0, 0, 0, 0, 0])
        );
        assert_eq!(
            encode_get_id(0xFD, 0x7F).unwrap(),
            ext(0x0000_FD7F, &[0; 8])
        );
        assert_eq!(
            encode_save(Model::Rs02, 0, 1).unwrap(),
            ext(0x1600_0001, &[1, 2, 3, 4, 5, 6, 7, 8])
        );
        assert!(encode_save(Model::CyberGear, 0, 1).is_err());
        let (motor, uid) =
            decode_get_id_reply(&ext(0x0000_7FFE, &[1, 2, 3, 4, 5, 6, 7, 8])).unwrap();
        assert_eq!((motor, uid), (0x7F, [1, 2, 3, 4, 5, 6, 7, 8]));
    }

    #[test]
    fn feedback_with_faults_and_mode() {
        // Motor 0x7F to host 0xFD, run mode, over-temperature and uncalibrated; position at the
        // top of the range, zero velocity, torque at the bottom, 31.5 °C.
        let frame = ext(
            0x02A4_7FFD,
            &[0xFF, 0xFF, 0x7F, 0xFF, 0x00, 0x00, 0x01, 0x3B],
        );
        let fb = decode_feedback(&frame, &Model::Rs03.ranges()).unwrap();
        assert_eq!((fb.motor_id, fb.host_id), (0x7F, 0xFD));
        assert_eq!(fb.mode, MotorMode::Run);
        assert_eq!(
            fb.faults,
            FeedbackFaults::OVER_TEMPERATURE | FeedbackFaults::UNCALIBRATED
        );
        assert_eq!(fb.pos_rad, P_MAX_RAD_TEST);
        assert!(fb.vel_rad_s.abs() < 1e-3);
        assert_eq!(fb.torque_nm, -60.0);
        assert_eq!(fb.temperature_c, 31.5);
        assert!(decode_feedback(&ext(0x0100_0001, &[0; 8]), &Model::Rs03.ranges()).is_err());
        assert!(decode_feedback(&ext(0x0200_0001, &[0; 7]), &Model::Rs03.ranges()).is_err());
    }

    const P_MAX_RAD_TEST: f32 = super::super::model::P_MAX_RAD;

    #[test]
    fn fault_report_bits() {
        let frame = ext(0x1500_7FFD, &[0x85, 0x40, 0x01, 0x00, 0x01, 0, 0, 0]);
        let report = decode_fault_report(&frame).unwrap();
        assert_eq!(
            report.faults,
            ReportFaults::OVER_TEMPERATURE
                | ReportFaults::UNDER_VOLTAGE
                | ReportFaults::UNCALIBRATED
                | ReportFaults::STALL
                | ReportFaults::PHASE_A_OVER_CURRENT
        );
        assert_eq!(report.warnings, 1);
        assert_eq!((report.motor_id, report.host_id), (0x7F, 0xFD));
    }
}
