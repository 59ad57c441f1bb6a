//! Reading and writing fw 0.6 endpoints one after the other over SDO: RxSdo (0x004, opcode
//! 0 read, 1 write) out, TxSdo (0x005) back. Sans-IO: bus times and received frames in, the
//! next request out, one answer per access at the end.
//!
//! One access is outstanding at a time, so each TxSdo is matched by its endpoint id alone.
//! A read is asked again after [`ANSWER_TIMEOUT_S`], [`READ_TRIES`] times in all. A write is
//! confirmed by a TxSdo from fw 0.6.11 on; older releases send none, so a write waits at
//! most [`WRITE_CONFIRM_S`] and then goes on. What a write did is checked by reading back.
//!
//! ```
//! use canjoint_gateway::session::{SdoAccess, SdoAnswer, SdoExchange};
//! use canjoint_protocol::odrive::{self, Message, Profile};
//!
//! let mut sdo = SdoExchange::new(2, vec![SdoAccess::read(233)]);
//! let request = sdo.poll(0.0).unwrap().unwrap();
//! assert_eq!(request.id().raw(), 2 << 5 | 0x04);
//! let reply = Message::TxSdo { endpoint_id: 233, value: 0.5f32.to_bits() };
//! sdo.on_frame(&odrive::encode(Profile::Fw06, 2, &reply).unwrap());
//! assert!(sdo.done());
//! assert_eq!(sdo.answers(), &[SdoAnswer::Value(0.5f32.to_bits())]);
//! ```

use canjoint_protocol::odrive::{self, Body, Message, Profile};
use canjoint_protocol::{Frame, ProtocolError};

/// How long a request waits for its TxSdo before it is sent again, s.
pub const ANSWER_TIMEOUT_S: f64 = 0.1;
/// How often a read is sent before the endpoint counts as unanswered.
pub const READ_TRIES: u32 = 3;
/// How long a write waits for a confirmation, s.
pub const WRITE_CONFIRM_S: f64 = 0.05;

const OPCODE_READ: u8 = 0;
const OPCODE_WRITE: u8 = 1;

/// One endpoint access.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SdoAccess {
    /// The endpoint's id.
    pub endpoint_id: u16,
    /// The raw value to write; `None` reads.
    pub write: Option<u32>,
}

impl SdoAccess {
    /// Read `endpoint_id`.
    pub fn read(endpoint_id: u16) -> Self {
        SdoAccess {
            endpoint_id,
            write: None,
        }
    }

    /// Write `raw` to `endpoint_id`.
    pub fn write(endpoint_id: u16, raw: u32) -> Self {
        SdoAccess {
            endpoint_id,
            write: Some(raw),
        }
    }
}

/// What an access got.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SdoAnswer {
    /// A read's value (raw).
    Value(u32),
    /// A write went out; the value it was confirmed with, where the firmware confirms.
    Written(Option<u32>),
    /// A read the drive never answered.
    NoAnswer,
}

/// Accesses to one node's endpoints, in order.
#[derive(Debug, Clone)]
pub struct SdoExchange {
    node_id: u8,
    accesses: Vec<SdoAccess>,
    answers: Vec<SdoAnswer>,
    sent_s: Option<f64>,
    tries: u32,
}

impl SdoExchange {
    /// The `accesses` to node `node_id`, in order.
    pub fn new(node_id: u8, accesses: Vec<SdoAccess>) -> Self {
        SdoExchange {
            node_id,
            answers: Vec::with_capacity(accesses.len()),
            accesses,
            sent_s: None,
            tries: 0,
        }
    }

    fn current(&self) -> Option<SdoAccess> {
        self.accesses.get(self.answers.len()).copied()
    }

    fn answer(&mut self, answer: SdoAnswer) {
        self.answers.push(answer);
        self.sent_s = None;
        self.tries = 0;
    }

    /// The request to send at bus time `now_s`, if one is due: the next access, or the
    /// current read again after [`ANSWER_TIMEOUT_S`]. Call it after each frame and at
    /// [`Self::wake_s`].
    pub fn poll(&mut self, now_s: f64) -> Result<Option<Frame>, ProtocolError> {
        if let (Some(access), Some(sent_s)) = (self.current(), self.sent_s) {
            match access.write {
                Some(_) if now_s - sent_s >= WRITE_CONFIRM_S => {
                    self.answer(SdoAnswer::Written(None))
                }
                None if now_s - sent_s >= ANSWER_TIMEOUT_S && self.tries >= READ_TRIES => {
                    self.answer(SdoAnswer::NoAnswer)
                }
                None if now_s - sent_s >= ANSWER_TIMEOUT_S => self.sent_s = None,
                _ => return Ok(None),
            }
        }
        let Some(access) = self.current() else {
            return Ok(None);
        };
        if self.sent_s.is_some() {
            return Ok(None);
        }
        self.sent_s = Some(now_s);
        self.tries += 1;
        let message = Message::RxSdo {
            opcode: if access.write.is_some() {
                OPCODE_WRITE
            } else {
                OPCODE_READ
            },
            endpoint_id: access.endpoint_id,
            value: access.write.unwrap_or(0),
        };
        odrive::encode(Profile::Fw06, self.node_id, &message).map(Some)
    }

    /// Takes one received frame: the TxSdo of the outstanding access answers it.
    pub fn on_frame(&mut self, frame: &Frame) {
        let Some(access) = self.current() else {
            return;
        };
        if self.sent_s.is_none() {
            return;
        }
        let Ok(decoded) = odrive::decode(Profile::Fw06, frame) else {
            return;
        };
        if decoded.node_id != self.node_id {
            return;
        }
        if let Body::Message(Message::TxSdo { endpoint_id, value }) = decoded.body
            && endpoint_id == access.endpoint_id
        {
            self.answer(match access.write {
                Some(_) => SdoAnswer::Written(Some(value)),
                None => SdoAnswer::Value(value),
            });
        }
    }

    /// When [`Self::poll`] has something to do next without a frame, on the bus clock.
    pub fn wake_s(&self) -> Option<f64> {
        let access = self.current()?;
        let sent_s = self.sent_s?;
        Some(
            sent_s
                + match access.write {
                    Some(_) => WRITE_CONFIRM_S,
                    None => ANSWER_TIMEOUT_S,
                },
        )
    }

    /// Whether every access has its answer.
    pub fn done(&self) -> bool {
        self.answers.len() == self.accesses.len()
    }

    /// Accesses answered so far, and in all.
    pub fn progress(&self) -> (usize, usize) {
        (self.answers.len(), self.accesses.len())
    }

    /// The answers, one per access in order (so far).
    pub fn answers(&self) -> &[SdoAnswer] {
        &self.answers
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tx(node: u8, endpoint_id: u16, value: u32) -> Frame {
        odrive::encode(Profile::Fw06, node, &Message::TxSdo { endpoint_id, value }).unwrap()
    }

    #[test]
    fn requests_carry_the_opcode_id_and_value_little_endian() {
        let mut sdo = SdoExchange::new(1, vec![SdoAccess::write(0x1234, 0xAABBCCDD)]);
        let frame = sdo.poll(0.0).unwrap().unwrap();
        assert_eq!(frame.id().raw(), 0x024);
        assert_eq!(frame.payload(), &[1, 0x34, 0x12, 0, 0xDD, 0xCC, 0xBB, 0xAA]);
        let mut sdo = SdoExchange::new(1, vec![SdoAccess::read(0x0102)]);
        assert_eq!(
            sdo.poll(0.0).unwrap().unwrap().payload(),
            &[0, 2, 1, 0, 0, 0, 0, 0]
        );
    }

    #[test]
    fn a_lost_read_is_asked_again_and_then_named_unanswered() {
        let mut sdo = SdoExchange::new(1, vec![SdoAccess::read(5), SdoAccess::read(6)]);
        assert!(sdo.poll(0.0).unwrap().is_some());
        assert!(sdo.poll(0.05).unwrap().is_none());
        assert!(sdo.poll(0.125).unwrap().is_some(), "second try");
        assert!(sdo.poll(0.25).unwrap().is_some(), "third try");
        // The third try times out: the next access goes out at once.
        let next = sdo.poll(0.375).unwrap().unwrap();
        assert_eq!(next.payload()[1], 6);
        assert_eq!(sdo.answers(), &[SdoAnswer::NoAnswer]);
        // Replies of other nodes and other endpoints are not the answer.
        sdo.on_frame(&tx(2, 6, 1));
        sdo.on_frame(&tx(1, 5, 1));
        assert!(!sdo.done());
        sdo.on_frame(&tx(1, 6, 9));
        assert!(sdo.done());
        assert_eq!(sdo.answers()[1], SdoAnswer::Value(9));
        assert_eq!(sdo.poll(0.4).unwrap(), None);
    }

    #[test]
    fn a_write_takes_its_confirmation_or_goes_on_without_one() {
        let mut sdo = SdoExchange::new(1, vec![SdoAccess::write(5, 7), SdoAccess::write(6, 8)]);
        sdo.poll(0.0).unwrap().unwrap();
        sdo.on_frame(&tx(1, 5, 7));
        assert_eq!(sdo.wake_s(), None, "answered: nothing outstanding");
        sdo.poll(0.01).unwrap().unwrap();
        assert_eq!(sdo.wake_s(), Some(0.01 + WRITE_CONFIRM_S));
        assert_eq!(sdo.poll(0.07).unwrap(), None);
        assert_eq!(
            sdo.answers(),
            &[SdoAnswer::Written(Some(7)), SdoAnswer::Written(None)]
        );
        assert_eq!(sdo.progress(), (2, 2));
    }
}
