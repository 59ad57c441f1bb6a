//! Little-endian payload reading and writing with length and range checks.

use crate::error::ProtocolError;
use crate::finite::finite;

/// A received payload, length-checked once, zero-padded to 8 bytes so reads cannot fail.
pub(super) struct Payload {
    bytes: [u8; 8],
}

impl Payload {
    /// Checks that `payload` has at least `needed` bytes for `message`.
    pub(super) fn need(
        payload: &[u8],
        message: &'static str,
        needed: usize,
    ) -> Result<Self, ProtocolError> {
        if payload.len() < needed {
            return Err(ProtocolError::PayloadTooShort {
                message,
                expected: needed,
                actual: payload.len(),
            });
        }
        let mut bytes = [0u8; 8];
        let len = payload.len().min(8);
        bytes[..len].copy_from_slice(&payload[..len]);
        Ok(Payload { bytes })
    }

    fn array<const N: usize>(&self, at: usize) -> [u8; N] {
        let mut out = [0u8; N];
        out.copy_from_slice(&self.bytes[at..at + N]);
        out
    }

    pub(super) fn u8(&self, at: usize) -> u8 {
        self.bytes[at]
    }

    pub(super) fn u16(&self, at: usize) -> u16 {
        u16::from_le_bytes(self.array(at))
    }

    pub(super) fn i16(&self, at: usize) -> i16 {
        i16::from_le_bytes(self.array(at))
    }

    pub(super) fn u32(&self, at: usize) -> u32 {
        u32::from_le_bytes(self.array(at))
    }

    pub(super) fn i32(&self, at: usize) -> i32 {
        i32::from_le_bytes(self.array(at))
    }

    pub(super) fn u48(&self, at: usize) -> u64 {
        let mut wide = [0u8; 8];
        wide[..6].copy_from_slice(&self.bytes[at..at + 6]);
        u64::from_le_bytes(wide)
    }

    pub(super) fn u64(&self, at: usize) -> u64 {
        u64::from_le_bytes(self.array(at))
    }

    pub(super) fn f32(&self, at: usize) -> f32 {
        f32::from_le_bytes(self.array(at))
    }
}

/// A payload being built (at most 8 bytes).
pub(super) struct Writer {
    bytes: [u8; 8],
    len: usize,
}

impl Writer {
    pub(super) fn new() -> Self {
        Writer {
            bytes: [0; 8],
            len: 0,
        }
    }

    fn put(mut self, data: &[u8]) -> Self {
        self.bytes[self.len..self.len + data.len()].copy_from_slice(data);
        self.len += data.len();
        self
    }

    pub(super) fn u8(self, value: u8) -> Self {
        self.put(&[value])
    }

    pub(super) fn u16(self, value: u16) -> Self {
        self.put(&value.to_le_bytes())
    }

    pub(super) fn u32(self, value: u32) -> Self {
        self.put(&value.to_le_bytes())
    }

    pub(super) fn i32(self, value: i32) -> Self {
        self.put(&value.to_le_bytes())
    }

    pub(super) fn u64(self, value: u64) -> Self {
        self.put(&value.to_le_bytes())
    }

    /// The low 48 bits; fails if `value` has higher bits set.
    pub(super) fn u48(self, field: &'static str, value: u64) -> Result<Self, ProtocolError> {
        if value >> 48 != 0 {
            return Err(ProtocolError::ValueOutOfRange {
                field,
                value: value as f64,
                range: "48 bits",
            });
        }
        Ok(self.put(&value.to_le_bytes()[..6]))
    }

    /// A finite f32.
    pub(super) fn f32(self, field: &'static str, value: f32) -> Result<Self, ProtocolError> {
        Ok(self.put(&finite(field, value)?.to_le_bytes()))
    }

    /// `value * per_unit` rounded to an i16.
    pub(super) fn i16_scaled(
        self,
        field: &'static str,
        value: f32,
        per_unit: f32,
    ) -> Result<Self, ProtocolError> {
        let raw = (finite(field, value)? * per_unit).round();
        if !(f32::from(i16::MIN)..=f32::from(i16::MAX)).contains(&raw) {
            return Err(ProtocolError::ValueOutOfRange {
                field,
                value: f64::from(value),
                range: "i16 x 0.001, -32.768..=32.767",
            });
        }
        Ok(self.put(&(raw as i16).to_le_bytes()))
    }

    /// Zero bytes up to a length of 8 (drive replies are always 8 bytes long).
    pub(super) fn pad(mut self) -> Self {
        self.len = 8;
        self
    }

    pub(super) fn as_slice(&self) -> &[u8] {
        &self.bytes[..self.len]
    }
}
