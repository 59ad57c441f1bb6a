//! The mjlib multiplex subframes moteus frames are made of (all little-endian).
//!
//! A subframe starts with an opcode: `0x00 | type << 2 | n` writes, `0x10 | …` reads and
//! `0x20 | …` replies, with `type` 0–3 for int8, int16, int32 and f32. If the two low bits
//! `n` are 1–3 they are the register count, if 0 a varuint count follows. Then comes a varuint
//! start register, and for writes and replies the values. `0x30` / `0x31` carry a write / read
//! error (varuint register, varuint code) and `0x50` is a no-op that pads a frame to an FD
//! length. A varuint holds 7 bits per byte, low group first, the top bit set while more
//! follow, at most 5 bytes.

use crate::error::ProtocolError;
use crate::fd::{FD_MAX_LEN, FdFlags};
use crate::frame::{CanId, Frame};

/// The no-op byte that pads a frame.
pub const NOP: u8 = 0x50;

/// The type of the values in a subframe.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Resolution {
    /// 1-byte signed integer.
    Int8,
    /// 2-byte signed integer.
    Int16,
    /// 4-byte signed integer.
    Int32,
    /// 4-byte IEEE float, unscaled.
    F32,
}

impl Resolution {
    /// The type's 2-bit code in an opcode.
    pub fn code(self) -> u8 {
        match self {
            Resolution::Int8 => 0,
            Resolution::Int16 => 1,
            Resolution::Int32 => 2,
            Resolution::F32 => 3,
        }
    }

    fn from_code(code: u8) -> Self {
        match code & 3 {
            0 => Resolution::Int8,
            1 => Resolution::Int16,
            2 => Resolution::Int32,
            _ => Resolution::F32,
        }
    }

    /// Bytes per value.
    pub fn size(self) -> usize {
        match self {
            Resolution::Int8 => 1,
            Resolution::Int16 => 2,
            Resolution::Int32 | Resolution::F32 => 4,
        }
    }
}

/// One value as it goes on the wire.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Raw {
    /// An int8 value.
    I8(i8),
    /// An int16 value.
    I16(i16),
    /// An int32 value.
    I32(i32),
    /// An f32 value.
    F32(f32),
}

impl Raw {
    /// The value's type.
    pub fn resolution(self) -> Resolution {
        match self {
            Raw::I8(_) => Resolution::Int8,
            Raw::I16(_) => Resolution::Int16,
            Raw::I32(_) => Resolution::Int32,
            Raw::F32(_) => Resolution::F32,
        }
    }

    fn read(resolution: Resolution, bytes: &[u8]) -> Self {
        match resolution {
            Resolution::Int8 => Raw::I8(bytes[0] as i8),
            Resolution::Int16 => Raw::I16(i16::from_le_bytes([bytes[0], bytes[1]])),
            Resolution::Int32 => {
                Raw::I32(i32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]))
            }
            Resolution::F32 => {
                Raw::F32(f32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]))
            }
        }
    }
}

/// What a register subframe does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// Host → device: set registers.
    Write,
    /// Host → device: ask for registers.
    Read,
    /// Device → host: register values.
    Reply,
}

impl Action {
    fn base(self) -> u8 {
        match self {
            Action::Write => 0x00,
            Action::Read => 0x10,
            Action::Reply => 0x20,
        }
    }
}

/// Builds the subframes of one frame, at most 64 bytes.
#[derive(Debug, Clone)]
pub struct Writer {
    bytes: [u8; FD_MAX_LEN],
    len: usize,
}

impl Default for Writer {
    fn default() -> Self {
        Writer {
            bytes: [NOP; FD_MAX_LEN],
            len: 0,
        }
    }
}

impl Writer {
    /// An empty frame.
    pub fn new() -> Self {
        Self::default()
    }

    /// The bytes written so far.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes[..self.len]
    }

    fn push(&mut self, byte: u8) -> Result<(), ProtocolError> {
        let slot = self
            .bytes
            .get_mut(self.len)
            .ok_or(ProtocolError::BadMultiplex {
                reason: "the subframes do not fit 64 bytes",
                offset: FD_MAX_LEN,
            })?;
        *slot = byte;
        self.len += 1;
        Ok(())
    }

    /// A varuint.
    pub fn varuint(&mut self, mut value: u32) -> Result<(), ProtocolError> {
        loop {
            let low = (value & 0x7F) as u8;
            value >>= 7;
            if value == 0 {
                return self.push(low);
            }
            self.push(low | 0x80)?;
        }
    }

    /// A subframe header: the opcode with the count (in its low bits up to 3, else as a
    /// varuint after it) and the start register.
    pub fn header(
        &mut self,
        action: Action,
        resolution: Resolution,
        count: u32,
        start: u32,
    ) -> Result<(), ProtocolError> {
        self.header_in_form(action, resolution, count, start, (1..=3).contains(&count))
    }

    /// A subframe header with the count in the opcode (`count_in_opcode`, for a count of 1–3)
    /// or as a varuint after it, whatever the count: a drive answers a read in the form the
    /// read was written in.
    pub fn header_in_form(
        &mut self,
        action: Action,
        resolution: Resolution,
        count: u32,
        start: u32,
        count_in_opcode: bool,
    ) -> Result<(), ProtocolError> {
        let op = action.base() | resolution.code() << 2;
        if count_in_opcode {
            if !(1..=3).contains(&count) {
                return Err(ProtocolError::BadMultiplex {
                    reason: "only a count of 1 to 3 fits in the opcode",
                    offset: self.len,
                });
            }
            self.push(op | count as u8)?;
        } else {
            self.push(op)?;
            self.varuint(count)?;
        }
        self.varuint(start)
    }

    /// A write error (`read` false, 0x30) or read error (0x31) subframe: the register and the
    /// code (1 unknown register, 2 not writeable).
    pub fn error(&mut self, read: bool, register: u32, code: u32) -> Result<(), ProtocolError> {
        self.push(if read { 0x31 } else { 0x30 })?;
        self.varuint(register)?;
        self.varuint(code)
    }

    /// One value.
    pub fn value(&mut self, raw: Raw) -> Result<(), ProtocolError> {
        let mut buffer = [0u8; 4];
        let bytes: &[u8] = match raw {
            Raw::I8(v) => {
                buffer[0] = v as u8;
                &buffer[..1]
            }
            Raw::I16(v) => {
                buffer[..2].copy_from_slice(&v.to_le_bytes());
                &buffer[..2]
            }
            Raw::I32(v) => {
                buffer.copy_from_slice(&v.to_le_bytes());
                &buffer
            }
            Raw::F32(v) => {
                buffer.copy_from_slice(&v.to_le_bytes());
                &buffer
            }
        };
        bytes.iter().try_for_each(|b| self.push(*b))
    }

    /// Consecutive registers from `start`, each slot `None` (skipped) or its value: one
    /// subframe per run of present values of the same type, as the moteus library groups them.
    pub fn write_run(&mut self, start: u32, slots: &[Option<Raw>]) -> Result<(), ProtocolError> {
        self.runs(Action::Write, start, slots, |raw| raw.resolution(), Some)
    }

    /// Reads of consecutive registers from `start`, each slot `None` (not asked for) or the
    /// type to answer in, grouped as [`Writer::write_run`] groups writes.
    pub fn read_run(
        &mut self,
        start: u32,
        slots: &[Option<Resolution>],
    ) -> Result<(), ProtocolError> {
        self.runs(Action::Read, start, slots, |r| r, |_| None)
    }

    fn runs<T: Copy>(
        &mut self,
        action: Action,
        start: u32,
        slots: &[Option<T>],
        resolution: impl Fn(T) -> Resolution,
        value: impl Fn(T) -> Option<Raw>,
    ) -> Result<(), ProtocolError> {
        let mut i = 0;
        while i < slots.len() {
            let Some(first) = slots[i] else {
                i += 1;
                continue;
            };
            let res = resolution(first);
            let run = slots[i..]
                .iter()
                .take_while(|s| s.is_some_and(|s| resolution(s) == res))
                .count();
            self.header(action, res, run as u32, start + i as u32)?;
            for slot in slots[i..i + run].iter().flatten() {
                if let Some(raw) = value(*slot) {
                    self.value(raw)?;
                }
            }
            i += run;
        }
        Ok(())
    }

    /// The frame: the subframes padded with NOPs to the next FD length.
    pub fn frame(&self, id: CanId, flags: FdFlags) -> Result<Frame, ProtocolError> {
        Frame::fd_padded(id, self.bytes(), flags, NOP)
    }
}

/// One parsed subframe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Subframe<'a> {
    /// A write, read or reply of `count` registers from `start`; `values` holds a write's or
    /// reply's values (empty for a read).
    Registers {
        /// What the subframe does.
        action: Action,
        /// The values' type.
        resolution: Resolution,
        /// The first register.
        start: u32,
        /// How many registers.
        count: u32,
        /// The values, `count × size` bytes (empty for a read).
        values: &'a [u8],
    },
    /// A write (`read == false`) or read error on `register`: 1 unknown register, 2 not
    /// writeable.
    Error {
        /// True for a read error (0x31), false for a write error (0x30).
        read: bool,
        /// The register.
        register: u32,
        /// The error code.
        code: u32,
    },
}

impl<'a> Subframe<'a> {
    /// A write's or reply's registers and values, in order.
    pub fn values(&self) -> impl Iterator<Item = (u32, Raw)> + 'a {
        let (resolution, start, values) = match *self {
            Subframe::Registers {
                resolution,
                start,
                values,
                ..
            } => (resolution, start, values),
            Subframe::Error { .. } => (Resolution::Int8, 0, &[][..]),
        };
        values
            .chunks_exact(resolution.size())
            .enumerate()
            .map(move |(i, bytes)| (start.wrapping_add(i as u32), Raw::read(resolution, bytes)))
    }
}

/// The subframes of a payload, in order; NOP bytes are skipped. Stops after the first error.
pub fn subframes(payload: &[u8]) -> Subframes<'_> {
    Subframes {
        payload,
        offset: 0,
        failed: false,
    }
}

/// [`subframes`]'s iterator.
#[derive(Debug, Clone)]
pub struct Subframes<'a> {
    payload: &'a [u8],
    offset: usize,
    failed: bool,
}

impl<'a> Subframes<'a> {
    /// How many payload bytes the subframes parsed so far took: the next subframe (after any
    /// NOP bytes) starts there.
    pub fn position(&self) -> usize {
        self.offset
    }

    fn byte(&mut self) -> Result<u8, ProtocolError> {
        let byte = *self
            .payload
            .get(self.offset)
            .ok_or(ProtocolError::BadMultiplex {
                reason: "subframe cut short",
                offset: self.offset,
            })?;
        self.offset += 1;
        Ok(byte)
    }

    fn varuint(&mut self) -> Result<u32, ProtocolError> {
        let start = self.offset;
        let mut value = 0u32;
        for i in 0..5 {
            let byte = self.byte()?;
            value |= u32::from(byte & 0x7F) << (7 * i);
            if byte & 0x80 == 0 {
                return Ok(value);
            }
        }
        Err(ProtocolError::BadMultiplex {
            reason: "varuint longer than 5 bytes",
            offset: start,
        })
    }

    fn next_subframe(&mut self) -> Result<Option<Subframe<'a>>, ProtocolError> {
        loop {
            let Some(&op) = self.payload.get(self.offset) else {
                return Ok(None);
            };
            let at = self.offset;
            self.offset += 1;
            let action = match op & 0xF0 {
                0x00 => Action::Write,
                0x10 => Action::Read,
                0x20 => Action::Reply,
                _ => match op {
                    NOP => continue,
                    0x30 | 0x31 => {
                        let register = self.varuint()?;
                        let code = self.varuint()?;
                        return Ok(Some(Subframe::Error {
                            read: op == 0x31,
                            register,
                            code,
                        }));
                    }
                    _ => {
                        return Err(ProtocolError::BadMultiplex {
                            reason: "unknown subframe opcode",
                            offset: at,
                        });
                    }
                },
            };
            let resolution = Resolution::from_code(op >> 2);
            let count = match op & 3 {
                0 => self.varuint()?,
                n => u32::from(n),
            };
            if count == 0 {
                continue;
            }
            let start = self.varuint()?;
            let size = if action == Action::Read {
                0
            } else {
                (count as usize).saturating_mul(resolution.size())
            };
            let values = self
                .payload
                .get(self.offset..self.offset.saturating_add(size))
                .ok_or(ProtocolError::BadMultiplex {
                    reason: "fewer values than the subframe's count",
                    offset: self.offset,
                })?;
            self.offset += size;
            return Ok(Some(Subframe::Registers {
                action,
                resolution,
                start,
                count,
                values,
            }));
        }
    }
}

impl<'a> Iterator for Subframes<'a> {
    type Item = Result<Subframe<'a>, ProtocolError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        let next = self.next_subframe().transpose();
        self.failed = matches!(next, Some(Err(_)));
        next
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn varuints() {
        for (value, bytes) in [
            (0u32, &[0x00][..]),
            (0x7F, &[0x7F]),
            (0x80, &[0x80, 0x01]),
            (300, &[0xAC, 0x02]),
            (u32::MAX, &[0xFF, 0xFF, 0xFF, 0xFF, 0x0F]),
        ] {
            let mut w = Writer::new();
            w.varuint(value).unwrap();
            assert_eq!(w.bytes(), bytes, "{value}");
            let mut parse = subframes(bytes);
            assert_eq!(parse.varuint().unwrap(), value);
        }
        assert!(subframes(&[0x80; 6]).varuint().is_err());
    }

    #[test]
    fn runs_group_like_the_library() {
        let mut w = Writer::new();
        w.read_run(
            0,
            &[
                Some(Resolution::Int8),
                Some(Resolution::F32),
                Some(Resolution::F32),
                Some(Resolution::F32),
                None,
            ],
        )
        .unwrap();
        w.read_run(0x0d, &[Some(Resolution::Int8); 3]).unwrap();
        assert_eq!(w.bytes(), [0x11, 0x00, 0x1F, 0x01, 0x13, 0x0D]);
        let mut w = Writer::new();
        w.write_run(0x20, &[Some(Raw::I16(1)); 5]).unwrap();
        assert_eq!(&w.bytes()[..3], [0x04, 0x05, 0x20]);
        assert_eq!(w.bytes().len(), 13);
    }

    #[test]
    fn parse_reply_subframes() {
        // The docs' reply: mode 10 (int8), 3 int16 from 1, 3 int8 from 0x0d.
        let payload = [
            0x24, 0x04, 0x00, 0x0A, 0x00, 0x50, 0x00, 0x00, 0x01, 0x70, 0xFF, 0x23, 0x0D, 0x18,
            0x14, 0x00,
        ];
        let parsed: Vec<_> = subframes(&payload).collect::<Result<_, _>>().unwrap();
        assert_eq!(parsed.len(), 2);
        let values: Vec<_> = parsed[0].values().collect();
        assert_eq!(
            values,
            [
                (0, Raw::I16(10)),
                (1, Raw::I16(80)),
                (2, Raw::I16(256)),
                (3, Raw::I16(-144))
            ]
        );
        assert_eq!(parsed[1].values().last(), Some((0x0F, Raw::I8(0))));
    }

    #[test]
    fn bad_frames_are_errors() {
        for payload in [
            &[0x21, 0x00][..],
            &[0x2F, 0x01, 0, 0],
            &[0x40, 0x01],
            &[0x30, 0x80],
        ] {
            let last = subframes(payload).last().unwrap();
            assert!(
                matches!(last, Err(ProtocolError::BadMultiplex { .. })),
                "{payload:?}"
            );
        }
        let errors: Vec<_> = subframes(&[0x31, 0x05, 0x01, 0x50, 0x50]).collect();
        assert_eq!(
            errors,
            [Ok(Subframe::Error {
                read: true,
                register: 5,
                code: 1
            })]
        );
    }
}
