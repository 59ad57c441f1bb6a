//! The drive's side of the moteus protocol, for an emulated moteus: a host's frame read as
//! register writes and reads ([`decode_request`]), and the reply built from the values the
//! drive reads out ([`ReplyBuilder`], [`reply_value`]).
//!
//! The reply goes under the id `own << 8 | source`, with the request's prefix and no reply
//! bit ([`reply_id`]). It copies the request's BRS flag and is padded with NOPs to an FD
//! length; a classic request whose reply fits 8 bytes is answered classically. Each read is
//! answered with a reply subframe of the same type, start and count, the count written the way
//! the read wrote it (`1f 01` → `2f 01`, `14 04 00` → `24 04 00`).
//!
//! Integer reply values are scaled as the firmware scales them: the value divided by the step
//! **in f32**, truncated toward zero, saturated at ±the type's maximum, NaN sent as the type's
//! most negative value. The host side ([`super::Quantity::encode`]) divides in f64, as the
//! moteus Python library does, so the two can land one step apart for a value within rounding
//! of a step boundary (0.5 rev/s is int16 2000 from the host, 1999 from the drive).

use super::id::MoteusId;
use super::multiplex::{Action, NOP, Raw, Resolution, Subframe, Writer, subframes};
use super::register::Quantity;
use crate::error::ProtocolError;
use crate::fd::FdFlags;
use crate::frame::Frame;

/// Error code of a write or read of a register the drive does not have.
pub const ERROR_UNKNOWN_REGISTER: u32 = 1;

/// Error code of a write to a register the drive does not let the host write.
pub const ERROR_NOT_WRITEABLE: u32 = 2;

/// One read subframe of a request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReadRequest {
    /// The type to answer in.
    pub resolution: Resolution,
    /// The first register.
    pub start: u32,
    /// How many consecutive registers.
    pub count: u32,
    /// The count was in the opcode's low bits (else a varuint after it); the reply does the same.
    pub count_in_opcode: bool,
}

impl ReadRequest {
    /// The registers it asks for, in order.
    pub fn registers(&self) -> impl Iterator<Item = u32> {
        let start = self.start;
        (0..self.count).map(move |i| start.wrapping_add(i))
    }
}

/// A host's frame as the drive reads it.
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    /// The id's fields (source, destination, reply bit, prefix).
    pub id: MoteusId,
    /// The request's FD flags, `None` for a classic frame.
    pub fd_flags: Option<FdFlags>,
    /// The registers written, in the frame's order, with their wire values.
    pub writes: Vec<(u32, Raw)>,
    /// The reads, in the frame's order.
    pub reads: Vec<ReadRequest>,
}

/// The writes and reads of a host's frame (classic or FD). A reply or error subframe (which
/// only a drive sends), a remote frame, or a malformed payload is an error.
pub fn decode_request(frame: &Frame) -> Result<Request, ProtocolError> {
    if frame.is_remote() {
        return Err(ProtocolError::UnexpectedRemote {
            message: "a moteus request",
        });
    }
    let payload = frame.payload();
    let mut request = Request {
        id: MoteusId::from_can_id(frame.id()),
        fd_flags: frame.fd_flags(),
        writes: Vec::new(),
        reads: Vec::new(),
    };
    let mut parser = subframes(payload);
    loop {
        let at = parser.position();
        let Some(subframe) = parser.next() else {
            break;
        };
        match subframe? {
            Subframe::Registers {
                action: Action::Read,
                resolution,
                start,
                count,
                ..
            } => {
                // The opcode is the first byte after any NOPs; its low bits hold the count, or 0.
                let op = payload[at..].iter().find(|b| **b != NOP).copied();
                request.reads.push(ReadRequest {
                    resolution,
                    start,
                    count,
                    count_in_opcode: op.is_some_and(|op| op & 3 != 0),
                });
            }
            sub @ Subframe::Registers {
                action: Action::Write,
                ..
            } => request.writes.extend(sub.values()),
            Subframe::Registers { .. } | Subframe::Error { .. } => {
                return Err(ProtocolError::BadMultiplex {
                    reason: "a reply or error subframe in a request",
                    offset: at,
                });
            }
        }
    }
    Ok(request)
}

/// The id of the reply of drive `own_id` to a request with id `request`: source `own_id`,
/// destination the request's source, the request's prefix, no reply bit.
pub fn reply_id(own_id: u8, request: &MoteusId) -> MoteusId {
    MoteusId {
        source: own_id,
        destination: request.source,
        reply_requested: false,
        prefix: request.prefix,
    }
}

/// `value` (in the quantity's unit) as the drive puts it in a reply of type `resolution`: f32
/// unscaled, or an integer the firmware's way (module docs).
pub fn reply_value(quantity: Quantity, value: f32, resolution: Resolution) -> Raw {
    let step = quantity.step(resolution) as f32;
    let scaled = value / step;
    match resolution {
        Resolution::F32 => Raw::F32(value),
        // The NaN code is the most negative value, so saturation stops one above it.
        Resolution::Int8 if scaled.is_nan() => Raw::I8(i8::MIN),
        Resolution::Int16 if scaled.is_nan() => Raw::I16(i16::MIN),
        Resolution::Int32 if scaled.is_nan() => Raw::I32(i32::MIN),
        Resolution::Int8 => Raw::I8((scaled as i8).max(-i8::MAX)),
        Resolution::Int16 => Raw::I16((scaled as i16).max(-i16::MAX)),
        Resolution::Int32 => Raw::I32((scaled as i32).max(-i32::MAX)),
    }
}

/// A reply's subframes, in the order the drive answers.
#[derive(Debug, Clone, Default)]
pub struct ReplyBuilder {
    writer: Writer,
}

impl ReplyBuilder {
    /// An empty reply.
    pub fn new() -> Self {
        Self::default()
    }

    /// The answer to `read`: one value per register it asks for, each of the read's type.
    /// Fails if the count or a type differs, or the reply outgrows 64 bytes.
    pub fn registers(&mut self, read: &ReadRequest, values: &[Raw]) -> Result<(), ProtocolError> {
        let at = self.writer.bytes().len();
        if values.len() != read.count as usize
            || values.iter().any(|v| v.resolution() != read.resolution)
        {
            return Err(ProtocolError::BadMultiplex {
                reason: "the reply's values do not match the read's count and type",
                offset: at,
            });
        }
        self.writer.header_in_form(
            Action::Reply,
            read.resolution,
            read.count,
            read.start,
            read.count_in_opcode,
        )?;
        values.iter().try_for_each(|v| self.writer.value(*v))
    }

    /// A write error (`read` false) or read error on `register` with `code`
    /// ([`ERROR_UNKNOWN_REGISTER`], [`ERROR_NOT_WRITEABLE`]).
    pub fn error(&mut self, read: bool, register: u32, code: u32) -> Result<(), ProtocolError> {
        self.writer.error(read, register, code)
    }

    /// The subframes so far.
    pub fn bytes(&self) -> &[u8] {
        self.writer.bytes()
    }

    /// The reply frame of drive `own_id` to `request` (module docs: id, flags, padding).
    pub fn frame(&self, own_id: u8, request: &Request) -> Result<Frame, ProtocolError> {
        let id = reply_id(own_id, &request.id).can_id()?;
        match request.fd_flags {
            None if self.bytes().len() <= 8 => Frame::data(id, self.bytes()),
            None => self.writer.frame(id, FdFlags::empty()),
            Some(flags) => self.writer.frame(id, flags & FdFlags::BRS),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::CanId;
    use crate::moteus::{
        Addressing, Mode, PositionCommand, PositionResolution, QueryResolution, Register,
        decode_reply, encode_position, encode_query, encode_stop,
    };

    fn hex(text: &str) -> Vec<u8> {
        let text: String = text.split_whitespace().collect();
        ::hex::decode(text).expect("hex")
    }

    #[test]
    fn the_golden_position_command_reads_as_its_writes_and_reads() {
        // moteus 1.1.1's make_position: NaN position, 0.5 rev/s, 0.1 N·m, kp scale 0, kd scale 1, default query.
        let frame = Frame::fd(
            CanId::extended(0x8001).unwrap(),
            &hex("01000a 0c0520 0000c07f 0000003f cdcccc3d 00000000 0000803f 1100 1f01 130d"),
            FdFlags::BRS,
        )
        .unwrap();
        let request = decode_request(&frame).unwrap();
        assert_eq!(
            (request.id.source, request.id.destination),
            (0, 1),
            "{request:?}"
        );
        assert!(request.id.reply_requested);
        assert_eq!(request.writes[0], (0, Raw::I8(10)));
        let w = &request.writes[1..];
        assert_eq!(w.len(), 5);
        assert_eq!(w[0].0, Register::CommandPosition.number());
        assert!(matches!(w[0].1, Raw::F32(v) if v.is_nan()));
        assert_eq!(w[1], (0x21, Raw::F32(0.5)));
        assert_eq!(w[2], (0x22, Raw::F32(0.1)));
        assert_eq!(w[4], (0x24, Raw::F32(1.0)));
        assert_eq!(
            request.reads,
            [
                ReadRequest {
                    resolution: Resolution::Int8,
                    start: 0,
                    count: 1,
                    count_in_opcode: true
                },
                ReadRequest {
                    resolution: Resolution::F32,
                    start: 1,
                    count: 3,
                    count_in_opcode: true
                },
                ReadRequest {
                    resolution: Resolution::Int8,
                    start: 0x0D,
                    count: 3,
                    count_in_opcode: true
                },
            ]
        );
    }

    #[test]
    fn the_host_encoders_round_trip_through_the_drive_decoder() {
        let to = Addressing::to(5);
        let command = PositionCommand {
            position_rev: 0.25,
            velocity_rev_s: -1.5,
            feedforward_torque_nm: 0.75,
            kp_scale: 0.5,
            kd_scale: 0.25,
            maximum_torque_nm: Some(2.0),
            watchdog_timeout_s: Some(0.05),
        };
        for resolution in [Resolution::Int16, Resolution::Int32, Resolution::F32] {
            let frame = encode_position(
                &to,
                &command,
                &PositionResolution::all(resolution),
                Some(&QueryResolution::default()),
            )
            .unwrap();
            let request = decode_request(&frame).unwrap();
            assert_eq!(request.id.destination, 5);
            let value = |register: Register| {
                let raw = request
                    .writes
                    .iter()
                    .find(|(r, _)| *r == register.number())
                    .unwrap()
                    .1;
                register.quantity().decode(raw)
            };
            assert_eq!(value(Register::Mode), 10.0);
            let close = |a: f64, b: f32, step: f64| (a - f64::from(b)).abs() <= step;
            assert!(close(
                value(Register::CommandPosition),
                0.25,
                Quantity::Position.step(resolution)
            ));
            assert!(close(
                value(Register::CommandVelocity),
                -1.5,
                Quantity::Velocity.step(resolution)
            ));
            assert!(close(
                value(Register::CommandTimeout),
                0.05,
                Quantity::Time.step(resolution)
            ));
            assert!(close(
                value(Register::CommandKdScale),
                0.25,
                Quantity::Scale.step(resolution)
            ));
            assert_eq!(request.reads.len(), 3);
        }
        let stop = decode_request(&encode_stop(&to, None).unwrap()).unwrap();
        assert_eq!(stop.writes, [(0, Raw::I8(Mode::Stopped.code() as i8))]);
        assert!(stop.reads.is_empty() && !stop.id.reply_requested);
    }

    #[test]
    fn a_reply_echoes_the_read_form_and_decodes_on_the_host_side() {
        // The docs' reply: mode int16 in the long form, then three int8 from 0x00D.
        let frame = Frame::fd(
            CanId::extended(0x8001).unwrap(),
            &hex("140400 130d"),
            FdFlags::BRS,
        )
        .unwrap();
        let request = decode_request(&frame).unwrap();
        assert!(!request.reads[0].count_in_opcode);
        let mut reply = ReplyBuilder::new();
        let r16 = |q, v| reply_value(q, v, Resolution::Int16);
        reply
            .registers(
                &request.reads[0],
                &[
                    Raw::I16(10),
                    r16(Quantity::Position, 0.00805),
                    r16(Quantity::Velocity, 0.06405),
                    r16(Quantity::Torque, -1.4405),
                ],
            )
            .unwrap();
        let r8 = |q, v| reply_value(q, v, Resolution::Int8);
        reply
            .registers(
                &request.reads[1],
                &[
                    r8(Quantity::Voltage, 12.0),
                    r8(Quantity::Temperature, 20.0),
                    Raw::I8(0),
                ],
            )
            .unwrap();
        let out = reply.frame(1, &request).unwrap();
        assert_eq!(out.id(), CanId::standard(0x100).unwrap());
        assert_eq!(out.fd_flags(), Some(FdFlags::BRS));
        assert_eq!(out.payload(), hex("2404000a005000000170ff230d181400"));
        let decoded = decode_reply(out.payload()).unwrap();
        assert_eq!(decoded.mode, Some(Mode::Position));
        assert_eq!(decoded.torque_nm, Some(-1.44));
        // The wrong count is refused, and nothing is written for it.
        assert!(reply.registers(&request.reads[1], &[Raw::I8(0)]).is_err());
    }

    #[test]
    fn the_default_query_is_answered_in_24_bytes_and_classic_when_asked_classically() {
        let query = encode_query(&Addressing::to(1), &QueryResolution::default()).unwrap();
        let request = decode_request(&query).unwrap();
        let mut reply = ReplyBuilder::new();
        let values: [&[Raw]; 3] = [
            &[Raw::I8(0)],
            &[Raw::F32(0.5), Raw::F32(-0.25), Raw::F32(1.0)],
            &[Raw::I8(48), Raw::I8(25), Raw::I8(0)],
        ];
        for (read, values) in request.reads.iter().zip(values) {
            reply.registers(read, values).unwrap();
        }
        assert_eq!(reply.bytes().len(), 22);
        let fd = reply.frame(1, &request).unwrap();
        assert_eq!(fd.dlc(), 24);
        assert_eq!(&fd.payload()[22..], [NOP, NOP]);
        let decoded = decode_reply(fd.payload()).unwrap();
        assert_eq!(decoded.position_rev, Some(0.5));
        assert_eq!(decoded.voltage_v, Some(24.0));

        let classic = Frame::data(CanId::extended(0x8001).unwrap(), &hex("1100")).unwrap();
        let request = decode_request(&classic).unwrap();
        let mut reply = ReplyBuilder::new();
        reply.registers(&request.reads[0], &[Raw::I8(10)]).unwrap();
        assert_eq!(
            reply.frame(1, &request).unwrap(),
            Frame::data(CanId::standard(0x100).unwrap(), &[0x21, 0x00, 0x0A]).unwrap()
        );
    }

    #[test]
    fn the_drive_scales_in_f32_and_saturates() {
        // The documented 1-LSB differences: the host (f64) and the drive (f32) disagree.
        assert_eq!(
            reply_value(Quantity::Velocity, 0.5, Resolution::Int16),
            Raw::I16(1999)
        );
        assert_eq!(
            Quantity::Velocity
                .encode("v", 0.5, Resolution::Int16)
                .unwrap(),
            Raw::I16(2000)
        );
        assert_eq!(
            reply_value(Quantity::Torque, 0.29, Resolution::Int16),
            Raw::I16(29)
        );
        assert_eq!(
            reply_value(Quantity::Position, 1e6, Resolution::Int16),
            Raw::I16(i16::MAX)
        );
        assert_eq!(
            reply_value(Quantity::Position, -1e6, Resolution::Int8),
            Raw::I8(-i8::MAX)
        );
        assert_eq!(
            reply_value(Quantity::Position, f32::NAN, Resolution::Int32),
            Raw::I32(i32::MIN)
        );
        assert_eq!(
            reply_value(Quantity::Voltage, 24.0, Resolution::Int8),
            Raw::I8(48)
        );
    }

    #[test]
    fn replies_and_garbage_are_not_requests() {
        let id = CanId::extended(0x8001).unwrap();
        for payload in [&hex("2100 0a")[..], &hex("3020 02"), &hex("1f"), &hex("40")] {
            let frame = Frame::data(id, payload).unwrap();
            assert!(decode_request(&frame).is_err(), "{payload:02x?}");
        }
        assert!(decode_request(&Frame::remote(id, 3).unwrap()).is_err());
        let mut errors = ReplyBuilder::new();
        errors.error(false, 0x20, ERROR_NOT_WRITEABLE).unwrap();
        assert_eq!(errors.bytes(), [0x30, 0x20, 0x02]);
        assert_eq!(
            decode_reply(errors.bytes()).unwrap().register_error,
            Some((0x20, 2))
        );
    }
}
