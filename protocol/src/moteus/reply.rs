//! moteus → host replies: the registers a query asked for.

use super::mode::{Fault, Mode};
use super::multiplex::{Action, Subframe, subframes};
use super::register::{Quantity, Register};
use crate::error::ProtocolError;

/// What a reply carried; a register the query did not ask for is `None`. Values are in the
/// drive's units (rev, rev/s, N·m, A, V, °C); a register sent as its NaN code is NaN.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MoteusReply {
    /// Mode (0x000).
    pub mode: Option<Mode>,
    /// Position, rev (0x001).
    pub position_rev: Option<f32>,
    /// Velocity, rev/s (0x002).
    pub velocity_rev_s: Option<f32>,
    /// Torque, N·m (0x003): the drive's estimate from the measured q current.
    pub torque_nm: Option<f32>,
    /// q current, A (0x004).
    pub q_current_a: Option<f32>,
    /// d current, A (0x005).
    pub d_current_a: Option<f32>,
    /// Bus voltage, V (0x00D).
    pub voltage_v: Option<f32>,
    /// Board temperature, °C (0x00E).
    pub temperature_c: Option<f32>,
    /// Fault (0x00F).
    pub fault: Option<Fault>,
    /// The first write or read error the drive reported: (register, code; 1 unknown register,
    /// 2 not writeable).
    pub register_error: Option<(u32, u32)>,
}

/// The reply in `payload` (padding included). Registers other than those of
/// [`MoteusReply`] are skipped; write and read subframes (a request, not a reply) are an
/// error, as is a malformed frame.
pub fn decode_reply(payload: &[u8]) -> Result<MoteusReply, ProtocolError> {
    let mut reply = MoteusReply::default();
    for subframe in subframes(payload) {
        let subframe = subframe?;
        match subframe {
            Subframe::Error { register, code, .. } => {
                reply.register_error.get_or_insert((register, code));
            }
            Subframe::Registers {
                action: Action::Write | Action::Read,
                ..
            } => {
                return Err(ProtocolError::BadMultiplex {
                    reason: "a write or read subframe in a reply",
                    offset: 0,
                });
            }
            Subframe::Registers { .. } => {
                for (register, raw) in subframe.values() {
                    let value = |q: Quantity| Some(q.decode(raw) as f32);
                    let integer = Quantity::Integer.decode(raw) as u8;
                    match register {
                        r if r == Register::Mode.number() => {
                            reply.mode = Some(Mode::from_code(integer));
                        }
                        r if r == Register::Position.number() => {
                            reply.position_rev = value(Quantity::Position);
                        }
                        r if r == Register::Velocity.number() => {
                            reply.velocity_rev_s = value(Quantity::Velocity);
                        }
                        r if r == Register::Torque.number() => {
                            reply.torque_nm = value(Quantity::Torque);
                        }
                        r if r == Register::QCurrent.number() => {
                            reply.q_current_a = value(Quantity::Current);
                        }
                        r if r == Register::DCurrent.number() => {
                            reply.d_current_a = value(Quantity::Current);
                        }
                        r if r == Register::Voltage.number() => {
                            reply.voltage_v = value(Quantity::Voltage);
                        }
                        r if r == Register::Temperature.number() => {
                            reply.temperature_c = value(Quantity::Temperature);
                        }
                        r if r == Register::Fault.number() => {
                            reply.fault = Some(Fault::from_code(integer));
                        }
                        _ => {}
                    }
                }
            }
        }
    }
    Ok(reply)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn docs_reply_golden() {
        let payload = [
            0x24, 0x04, 0x00, 0x0A, 0x00, 0x50, 0x00, 0x00, 0x01, 0x70, 0xFF, 0x23, 0x0D, 0x18,
            0x14, 0x00,
        ];
        let reply = decode_reply(&payload).unwrap();
        assert_eq!(reply.mode, Some(Mode::Position));
        assert_eq!(reply.position_rev, Some(0.008));
        assert_eq!(reply.velocity_rev_s, Some(0.064));
        assert_eq!(reply.torque_nm, Some(-1.44));
        assert_eq!(reply.voltage_v, Some(12.0));
        assert_eq!(reply.temperature_c, Some(20.0));
        assert_eq!(reply.fault, Some(Fault::None));
        assert_eq!(reply.q_current_a, None);
    }

    #[test]
    fn default_query_reply_with_a_fault_and_nan() {
        let mut payload = vec![0x21, 0x00, 0x01, 0x2F, 0x01];
        payload.extend(f32::NAN.to_le_bytes());
        payload.extend(2.5f32.to_le_bytes());
        payload.extend((-0.75f32).to_le_bytes());
        payload.extend([0x23, 0x0D, 0x30, 0x28, 40, 0x50, 0x50]);
        let reply = decode_reply(&payload).unwrap();
        assert_eq!(reply.mode, Some(Mode::Fault));
        assert!(reply.position_rev.unwrap().is_nan());
        assert_eq!(reply.velocity_rev_s, Some(2.5));
        assert_eq!(reply.torque_nm, Some(-0.75));
        assert_eq!(reply.voltage_v, Some(24.0));
        assert_eq!(reply.temperature_c, Some(40.0));
        assert_eq!(reply.fault.unwrap().name(), "under voltage");
    }

    #[test]
    fn requests_and_garbage_are_errors() {
        assert!(decode_reply(&[0x01, 0x00, 0x0A]).is_err());
        assert!(decode_reply(&[0x2F, 0x01, 0x00]).is_err());
        let errors = decode_reply(&[0x30, 0x20, 0x02]).unwrap();
        assert_eq!(errors.register_error, Some((0x20, 2)));
    }
}
