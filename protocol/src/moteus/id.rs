//! moteus arbitration ids: destination (bits 0–6), source (bits 8–14), the reply-request bit
//! (bit 15) and a 13-bit prefix (bits 16–28).

use crate::error::ProtocolError;
use crate::frame::{CanId, STANDARD_ID_MAX};

/// Bit 15: the sender asks for a reply.
pub const REPLY_REQUESTED: u32 = 0x8000;

/// Device id 0x7F addresses every device.
pub const BROADCAST: u8 = 0x7F;

/// The fields of a moteus arbitration id. A host's request to device 1 from host 0 with a
/// reply is `{ source: 0, destination: 1, reply_requested: true, prefix: 0 }` = 0x8001; the
/// device's reply has source and destination swapped and no reply bit: 0x0100.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct MoteusId {
    /// The sender's id, 0–0x7F.
    pub source: u8,
    /// The receiver's id, 0–0x7F (0x7F: broadcast).
    pub destination: u8,
    /// True if the sender asks for a reply.
    pub reply_requested: bool,
    /// The 13-bit `can.prefix` the device is configured with (0 by default).
    pub prefix: u16,
}

impl MoteusId {
    /// The raw 29-bit value.
    pub fn raw(&self) -> Result<u32, ProtocolError> {
        for (field, value, max) in [
            ("source", u32::from(self.source), 0x7F),
            ("destination", u32::from(self.destination), 0x7F),
            ("prefix", u32::from(self.prefix), 0x1FFF),
        ] {
            if value > max {
                return Err(ProtocolError::ValueOutOfBounds {
                    field,
                    value: f64::from(value),
                    min: 0.0,
                    max: f64::from(max),
                });
            }
        }
        Ok(u32::from(self.destination)
            | u32::from(self.source) << 8
            | if self.reply_requested {
                REPLY_REQUESTED
            } else {
                0
            }
            | u32::from(self.prefix) << 16)
    }

    /// The CAN id: extended when the value is above 0x7FF, as the moteus Python library
    /// sends it (the firmware ignores the id's format up to 0x7FFF).
    pub fn can_id(&self) -> Result<CanId, ProtocolError> {
        let raw = self.raw()?;
        if raw > u32::from(STANDARD_ID_MAX) {
            CanId::extended(raw)
        } else {
            CanId::standard(raw as u16)
        }
    }

    /// The fields of any CAN id (bit 7 is ignored).
    pub fn from_can_id(id: CanId) -> Self {
        let raw = id.raw();
        MoteusId {
            source: (raw >> 8 & 0x7F) as u8,
            destination: (raw & 0x7F) as u8,
            reply_requested: raw & REPLY_REQUESTED != 0,
            prefix: (raw >> 16 & 0x1FFF) as u16,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn request_and_reply_ids() {
        let request = MoteusId {
            source: 0,
            destination: 1,
            reply_requested: true,
            prefix: 0,
        };
        assert_eq!(request.can_id().unwrap(), CanId::extended(0x8001).unwrap());
        let reply = MoteusId::from_can_id(CanId::standard(0x100).unwrap());
        assert_eq!((reply.source, reply.destination), (1, 0));
        assert!(!reply.reply_requested);
        let no_reply = MoteusId {
            reply_requested: false,
            ..request
        };
        assert_eq!(no_reply.can_id().unwrap(), CanId::standard(0x001).unwrap());
        let prefixed = MoteusId {
            source: 0x7E,
            destination: 0x05,
            reply_requested: true,
            prefix: 0x1FFF,
        };
        assert_eq!(prefixed.raw().unwrap(), 0x1FFF_FE05);
        assert_eq!(MoteusId::from_can_id(prefixed.can_id().unwrap()), prefixed);
        let bad = MoteusId {
            destination: 0x80,
            ..request
        };
        assert!(matches!(
            bad.can_id(),
            Err(ProtocolError::ValueOutOfBounds {
                field: "destination",
                ..
            })
        ));
    }
}
