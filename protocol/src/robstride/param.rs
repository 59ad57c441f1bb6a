//! Parameters by name: read (type 17) and write to RAM (type 18).
//!
//! Data: the index little-endian in bytes 0–1, two zero bytes, then the value little-endian
//! in bytes 4–7 (a 1-byte value in byte 4, the rest zero).

use super::frame::{RsId, frame, kind};
use super::model::Model;
use crate::error::ProtocolError;
use crate::frame::Frame;

/// A parameter's type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamType {
    /// Unsigned byte.
    U8,
    /// Signed 16-bit.
    I16,
    /// Unsigned 16-bit.
    U16,
    /// Unsigned 32-bit.
    U32,
    /// 32-bit float.
    F32,
}

impl ParamType {
    fn name(self) -> &'static str {
        match self {
            ParamType::U8 => "u8",
            ParamType::I16 => "i16",
            ParamType::U16 => "u16",
            ParamType::U32 => "u32",
            ParamType::F32 => "f32",
        }
    }
}

/// A parameter value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamValue {
    /// An unsigned byte.
    U8(u8),
    /// A signed 16-bit value.
    I16(i16),
    /// An unsigned 16-bit value.
    U16(u16),
    /// An unsigned 32-bit value.
    U32(u32),
    /// A float.
    F32(f32),
}

impl ParamValue {
    /// The value's type.
    pub fn kind(self) -> ParamType {
        match self {
            ParamValue::U8(_) => ParamType::U8,
            ParamValue::I16(_) => ParamType::I16,
            ParamValue::U16(_) => ParamType::U16,
            ParamValue::U32(_) => ParamType::U32,
            ParamValue::F32(_) => ParamType::F32,
        }
    }

    pub(super) fn bytes(self) -> [u8; 4] {
        match self {
            ParamValue::U8(v) => [v, 0, 0, 0],
            ParamValue::I16(v) => {
                let [a, b] = v.to_le_bytes();
                [a, b, 0, 0]
            }
            ParamValue::U16(v) => {
                let [a, b] = v.to_le_bytes();
                [a, b, 0, 0]
            }
            ParamValue::U32(v) => v.to_le_bytes(),
            ParamValue::F32(v) => v.to_le_bytes(),
        }
    }

    pub(super) fn read(kind: ParamType, b: [u8; 4]) -> Self {
        match kind {
            ParamType::U8 => ParamValue::U8(b[0]),
            ParamType::I16 => ParamValue::I16(i16::from_le_bytes([b[0], b[1]])),
            ParamType::U16 => ParamValue::U16(u16::from_le_bytes([b[0], b[1]])),
            ParamType::U32 => ParamValue::U32(u32::from_le_bytes(b)),
            ParamType::F32 => ParamValue::F32(f32::from_le_bytes(b)),
        }
    }
}

/// A parameter: index, name, type, whether it can be written, whether the CyberGear has it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Param {
    /// The index.
    pub index: u16,
    /// The manuals' name.
    pub name: &'static str,
    /// The type.
    pub kind: ParamType,
    /// False for read-only measurements.
    pub writable: bool,
    /// True if the CyberGear has it too.
    pub cybergear: bool,
}

const fn p(
    index: u16,
    name: &'static str,
    kind: ParamType,
    writable: bool,
    cybergear: bool,
) -> Param {
    Param {
        index,
        name,
        kind,
        writable,
        cybergear,
    }
}

use ParamType::{F32, I16, U8, U16, U32};

/// The parameters of the RobStride manuals (type 17/18 list); the CyberGear has 0x7005–0x7020.
pub const PARAMS: [Param; 22] = [
    p(0x7005, "run_mode", U8, true, true),
    p(0x7006, "iq_ref", F32, true, true),
    p(0x700A, "spd_ref", F32, true, true),
    p(0x700B, "limit_torque", F32, true, true),
    p(0x7010, "cur_kp", F32, true, true),
    p(0x7011, "cur_ki", F32, true, true),
    p(0x7014, "cur_filt_gain", F32, true, true),
    p(0x7016, "loc_ref", F32, true, true),
    p(0x7017, "limit_spd", F32, true, true),
    p(0x7018, "limit_cur", F32, true, true),
    p(0x7019, "mechPos", F32, false, true),
    p(0x701A, "iqf", F32, false, true),
    p(0x701B, "mechVel", F32, false, true),
    p(0x701C, "VBUS", F32, false, true),
    p(0x701D, "rotation", I16, true, true),
    p(0x701E, "loc_kp", F32, true, true),
    p(0x701F, "spd_kp", F32, true, true),
    p(0x7020, "spd_ki", F32, true, true),
    p(0x7021, "spd_filt_gain", F32, true, false),
    p(0x7026, "EPScan_time", U16, true, false),
    p(0x7028, "canTimeout", U32, true, false),
    p(0x7029, "zero_sta", U8, true, false),
];

/// `canTimeout` counts in 50 µs steps: 20 000 is 1 s, 0 turns the timeout off. When no
/// command arrives in time the drive enters reset mode (disabled).
pub const CAN_TIMEOUT_STEP_S: f64 = 50e-6;

/// The values of `run_mode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunMode {
    /// 0: operation control (MIT-style), the power-on mode.
    Operation = 0,
    /// 1: profile position.
    ProfilePosition = 1,
    /// 2: velocity.
    Velocity = 2,
    /// 3: current (`iq_ref`).
    Current = 3,
    /// 5: cyclic synchronous position (RobStride only).
    CspPosition = 5,
}

impl Param {
    /// The parameter named `name` on `model` (case-sensitive, as the manuals spell it).
    pub fn named(model: Model, name: &str) -> Result<Param, ProtocolError> {
        PARAMS
            .iter()
            .find(|p| p.name == name && (p.cybergear || !model.is_cybergear()))
            .copied()
            .ok_or_else(|| ProtocolError::UnknownName {
                kind: "RobStride parameter",
                value: name.to_owned(),
                expected: PARAMS
                    .iter()
                    .filter(|p| p.cybergear || !model.is_cybergear())
                    .map(|p| p.name)
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// The parameter at `index`, if this crate knows it.
    pub fn at(index: u16) -> Option<Param> {
        PARAMS.iter().find(|p| p.index == index).copied()
    }
}

/// A parameter read (type 17) from `host_id` to `motor_id`.
pub fn encode_read(host_id: u8, motor_id: u8, param: &Param) -> Result<Frame, ProtocolError> {
    let [lo, hi] = param.index.to_le_bytes();
    frame(
        kind::READ_PARAM,
        u16::from(host_id),
        motor_id,
        &[lo, hi, 0, 0, 0, 0, 0, 0],
    )
}

/// A parameter write to RAM (type 18). Fails if the parameter is read-only, the value is of
/// another type, or a float is not finite.
pub fn encode_write(
    host_id: u8,
    motor_id: u8,
    param: &Param,
    value: ParamValue,
) -> Result<Frame, ProtocolError> {
    if !param.writable {
        return Err(ProtocolError::ValueOutOfRange {
            field: param.name,
            value: f64::NAN,
            range: "read-only",
        });
    }
    if value.kind() != param.kind {
        return Err(ProtocolError::ParameterType {
            name: param.name,
            expected: param.kind.name(),
            actual: value.kind().name(),
        });
    }
    if let ParamValue::F32(v) = value {
        crate::finite::finite(param.name, v)?;
    }
    let [lo, hi] = param.index.to_le_bytes();
    let [a, b, c, d] = value.bytes();
    frame(
        kind::WRITE_PARAM,
        u16::from(host_id),
        motor_id,
        &[lo, hi, 0, 0, a, b, c, d],
    )
}

/// A parameter read reply (type 17): the parameter and its value, from `motor_id`. Fails if
/// the drive reports a failed read (status in id bits 16–23) or the index is unknown.
pub fn decode_read_reply(frame: &Frame) -> Result<(u8, Param, ParamValue), ProtocolError> {
    let id = RsId::of(frame)?;
    if id.kind != kind::READ_PARAM {
        return Err(ProtocolError::WrongFrameType {
            message: "parameter reply",
            expected: kind::READ_PARAM,
            actual: id.kind,
        });
    }
    let d: [u8; 8] = frame
        .payload()
        .try_into()
        .map_err(|_| ProtocolError::BadLength {
            message: "parameter reply",
            expected: "8",
            actual: frame.payload().len(),
        })?;
    let index = u16::from_le_bytes([d[0], d[1]]);
    let status = id.data >> 8;
    if status != 0 {
        return Err(ProtocolError::ValueOutOfRange {
            field: "parameter read status",
            value: f64::from(status),
            range: "0 (the drive reports a failed read)",
        });
    }
    let param = Param::at(index).ok_or(ProtocolError::ValueOutOfRange {
        field: "parameter index",
        value: f64::from(index),
        range: "a known parameter",
    })?;
    Ok((
        id.data as u8,
        param,
        ParamValue::read(param.kind, [d[4], d[5], d[6], d[7]]),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::CanId;

    fn ext(raw: u32, data: &[u8]) -> Frame {
        Frame::data(CanId::extended(raw).unwrap(), data).unwrap()
    }

    #[test]
    fn manual_read_example() {
        let loc_kp = Param::named(Model::Rs03, "loc_kp").unwrap();
        assert_eq!(
            encode_read(0xFD, 0x7F, &loc_kp).unwrap(),
            ext(0x1100_FD7F, &[0x1E, 0x70, 0, 0, 0, 0, 0, 0])
        );
        let reply = ext(0x1100_7FFD, &[0x1E, 0x70, 0, 0, 0, 0, 0xF0, 0x41]);
        let (motor, param, value) = decode_read_reply(&reply).unwrap();
        assert_eq!(
            (motor, param.name, value),
            (0x7F, "loc_kp", ParamValue::F32(30.0))
        );
        let failed = ext(0x1101_7FFD, &[0x1E, 0x70, 0, 0, 0, 0, 0, 0]);
        assert!(decode_read_reply(&failed).is_err());
    }

    #[test]
    fn writes_golden() {
        let run_mode = Param::named(Model::CyberGear, "run_mode").unwrap();
        assert_eq!(
            encode_write(0, 0x7F, &run_mode, ParamValue::U8(0)).unwrap(),
            ext(0x1200_007F, &[0x05, 0x70, 0, 0, 0, 0, 0, 0])
        );
        let timeout = Param::named(Model::Rs03, "canTimeout").unwrap();
        assert_eq!(
            encode_write(0xFD, 1, &timeout, ParamValue::U32(20_000))
                .unwrap()
                .payload(),
            [0x28, 0x70, 0, 0, 0x20, 0x4E, 0, 0]
        );
        assert!(Param::named(Model::CyberGear, "canTimeout").is_err());
        let iq = Param::named(Model::Rs03, "iq_ref").unwrap();
        let err = encode_write(0, 1, &iq, ParamValue::U8(1)).unwrap_err();
        assert!(err.to_string().contains("iq_ref"), "{err}");
        assert!(encode_write(0, 1, &iq, ParamValue::F32(f32::NAN)).is_err());
        let mech = Param::named(Model::Rs03, "mechPos").unwrap();
        assert!(encode_write(0, 1, &mech, ParamValue::F32(0.0)).is_err());
    }
}
