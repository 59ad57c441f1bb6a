//! Which way a MIT-mode frame went. Host frames and motor replies share one CAN id space and
//! can have the same length (8 bytes), so a frame alone does not always say. What does is
//! the CAN id the motors reply under: the master id (Ben Katz's firmware replies under 0,
//! Damiao under its configured master id) or the motor's own id.
//!
//! ```
//! use canjoint_protocol::mit::{self, Direction, MitCommand, MitRanges, ReplyId, ToldBy};
//!
//! let ranges = MitRanges::preset("ak80-6-v2").unwrap();
//! // A zero command to motor 127: its first byte, 0x7F, is also the motor id.
//! let command = mit::encode_command(127, &MitCommand::ZERO, &ranges).unwrap();
//! let heading = mit::heading(&command, ReplyId::Master(0));
//! assert_eq!((heading.direction, heading.told_by), (Direction::ToMotor, ToldBy::CanId));
//! // Under the motor-id convention that frame could be either: byte 0 decides.
//! assert_eq!(mit::heading(&command, ReplyId::Motor).direction, Direction::FromMotor);
//! ```

use std::fmt;
use std::str::FromStr;

use crate::error::ProtocolError;
use crate::frame::Frame;

/// The CAN id motor replies go out under.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ReplyId {
    /// One master id for every motor on the bus (Ben Katz's firmware: 0; Damiao: the MST_ID
    /// set in each motor). Every other id carries host frames. A motor whose own id is the
    /// master id cannot be told from its replies.
    Master(u16),
    /// Each motor's own id, the id its commands go to: direction is then told by shape.
    Motor,
}

impl Default for ReplyId {
    /// The master id 0 (the Mini Cheetah firmware's).
    fn default() -> Self {
        ReplyId::Master(0)
    }
}

impl fmt::Display for ReplyId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ReplyId::Master(id) => write!(f, "{id}"),
            ReplyId::Motor => f.write_str("motor"),
        }
    }
}

impl FromStr for ReplyId {
    type Err = ProtocolError;

    /// `motor`, or a master id (decimal or `0x…`, at most 0x7FF).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == "motor" {
            return Ok(ReplyId::Motor);
        }
        let parsed = match s.strip_prefix("0x").or_else(|| s.strip_prefix("0X")) {
            Some(hex) => u16::from_str_radix(hex, 16).ok(),
            None => s.parse().ok(),
        };
        match parsed {
            Some(id) if id <= 0x7FF => Ok(ReplyId::Master(id)),
            _ => Err(ProtocolError::UnknownName {
                kind: "MIT reply id",
                value: s.to_owned(),
                expected: "motor, or a master id 0..=0x7FF".to_owned(),
            }),
        }
    }
}

/// In a configuration file: a master id as a number (`0x11` in TOML, or the text `"0x11"`),
/// or `"motor"`.
#[cfg(feature = "serde")]
impl<'de> serde::Deserialize<'de> for ReplyId {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        #[derive(serde::Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Id(u64),
            Text(String),
        }
        let text = match Raw::deserialize(deserializer)? {
            Raw::Id(id) => id.to_string(),
            Raw::Text(text) => text,
        };
        text.parse().map_err(serde::de::Error::custom)
    }
}

#[cfg(feature = "serde")]
impl serde::Serialize for ReplyId {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match self {
            ReplyId::Master(id) => serializer.serialize_u16(*id),
            ReplyId::Motor => serializer.serialize_str("motor"),
        }
    }
}

/// Which way a frame went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum Direction {
    /// Host → motor: enter, exit, zero or a command.
    ToMotor,
    /// Motor → host: a state reply.
    FromMotor,
}

/// What told the direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum ToldBy {
    /// The CAN id, by the reply-id convention.
    CanId,
    /// The frame's length and contents: 6 or 7 bytes are a reply, `FF…FC/FD/FE` a host frame,
    /// an 8-byte frame whose first byte is its id's low byte a reply.
    Shape,
}

/// A frame's direction and what told it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Heading {
    /// Which way.
    pub direction: Direction,
    /// Told by what.
    pub told_by: ToldBy,
}

fn is_special(payload: &[u8]) -> bool {
    payload.len() == 8
        && payload[..7].iter().all(|b| *b == 0xFF)
        && (0xFB..=0xFE).contains(&payload[7])
}

/// Which way `frame` went, on a bus whose motors reply under `reply_id`.
pub fn heading(frame: &Frame, reply_id: ReplyId) -> Heading {
    let payload = frame.payload();
    let shape = |direction| Heading {
        direction,
        told_by: ToldBy::Shape,
    };
    if matches!(payload.len(), 6 | 7) {
        return shape(Direction::FromMotor);
    }
    if payload.len() != 8 || is_special(payload) {
        return shape(Direction::ToMotor);
    }
    match reply_id {
        ReplyId::Master(master) => Heading {
            direction: if frame.id().raw() == u32::from(master) {
                Direction::FromMotor
            } else {
                Direction::ToMotor
            },
            told_by: ToldBy::CanId,
        },
        ReplyId::Motor if u32::from(payload[0]) == frame.id().raw() & 0xFF => {
            shape(Direction::FromMotor)
        }
        ReplyId::Motor => shape(Direction::ToMotor),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::CanId;

    fn frame(id: u16, data: &[u8]) -> Frame {
        Frame::data(CanId::standard(id).unwrap(), data).unwrap()
    }

    #[test]
    fn the_master_id_tells_replies_from_commands_of_any_content() {
        let master = ReplyId::Master(0x11);
        let reply = frame(0x11, &[1, 0x7F, 0xFF, 0x7F, 0xF7, 0xFF, 30, 31]);
        let command = frame(0x01, &[1, 0x7F, 0xFF, 0x7F, 0xF7, 0xFF, 30, 31]);
        assert_eq!(heading(&reply, master).direction, Direction::FromMotor);
        assert_eq!(heading(&command, master).direction, Direction::ToMotor);
        assert_eq!(heading(&command, master).told_by, ToldBy::CanId);
        let short = frame(0x01, &[1, 0x7F, 0xFF, 0x7F, 0xF7, 0xFF]);
        assert_eq!(heading(&short, master).direction, Direction::FromMotor);
        let enable = frame(0x11, &[0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFC]);
        assert_eq!(heading(&enable, master).direction, Direction::ToMotor);
    }

    #[test]
    fn reply_ids_parse_and_name_what_they_accept() {
        assert_eq!("motor".parse::<ReplyId>().unwrap(), ReplyId::Motor);
        assert_eq!("0x11".parse::<ReplyId>().unwrap(), ReplyId::Master(0x11));
        assert_eq!("0".parse::<ReplyId>().unwrap(), ReplyId::Master(0));
        let err = "0x800".parse::<ReplyId>().unwrap_err().to_string();
        assert!(err.contains("0x800") && err.contains("motor"), "{err}");
    }
}
