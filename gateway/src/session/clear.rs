//! `clear`: clears an ODrive's (or a Damiao motor's) errors and says which ones it cleared.
//! Sans-IO: frames in, the frame to send out, a report at the end.
//!
//! The errors before come from the drive's heartbeat (and `Get_Error`, with the disarm
//! reason, where it is heard). After `Clear_Errors` the second heartbeat counts (the first
//! may have left the drive before the clear reached it): what it still names did not clear,
//! because its cause persists (a hot motor, a low bus voltage).
//!
//! ```
//! use canjoint_gateway::session::ErrorClearing;
//! use canjoint_protocol::odrive::{self, AxisState, Heartbeat, Message, Profile};
//!
//! let heartbeat = |axis_error| {
//!     let hb = Heartbeat { axis_error, ..Heartbeat::new(AxisState::Idle) };
//!     odrive::encode(Profile::Fw06, 3, &Message::Heartbeat(hb)).unwrap()
//! };
//! let mut clearing = ErrorClearing::new(Profile::Fw06, 3);
//! clearing.on_frame(&heartbeat(0x2000)); // MOTOR_OVER_TEMP
//! assert!(clearing.ready_to_clear());
//! let clear = clearing.clear_frame().unwrap();
//! assert_eq!(clear.id().raw(), 3 << 5 | 0x18);
//! clearing.on_frame(&heartbeat(0));
//! clearing.on_frame(&heartbeat(0));
//! let report = clearing.report().unwrap();
//! assert_eq!(report.cleared, ["MOTOR_OVER_TEMP"]);
//! assert!(report.remaining.is_empty());
//! ```

use canjoint_protocol::mit::{self, DamiaoState, MitCommand, MitRanges};
use canjoint_protocol::odrive::{self, Message, Profile};
use canjoint_protocol::{Frame, ProtocolError};
use serde::Serialize;

use super::status::OdriveStatus;

/// Heartbeats after the clear before its outcome counts.
const HEARTBEATS_AFTER: u32 = 2;

/// What `clear` did to one drive.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ClearReport {
    /// Node id.
    pub node: u8,
    /// The errors (and disarm reasons) active before the clear and gone after it.
    pub cleared: Vec<String>,
    /// The errors still active after the clear.
    pub remaining: Vec<String>,
    /// The axis state after the clear.
    pub axis_state: Option<String>,
}

/// One drive's error clearing, from the first heartbeat to the outcome.
#[derive(Debug, Clone)]
pub struct ErrorClearing {
    profile: Profile,
    node_id: u8,
    before: OdriveStatus,
    after: Option<OdriveStatus>,
}

impl ErrorClearing {
    /// A clearing of `node_id`'s errors.
    pub fn new(profile: Profile, node_id: u8) -> Self {
        ErrorClearing {
            profile,
            node_id,
            before: OdriveStatus::new(profile, node_id),
            after: None,
        }
    }

    /// Takes one received frame.
    pub fn on_frame(&mut self, frame: &Frame) {
        match &mut self.after {
            Some(after) => after.on_frame(frame),
            None => self.before.on_frame(frame),
        }
    }

    /// Whether the errors before are known (a heartbeat was heard).
    pub fn ready_to_clear(&self) -> bool {
        self.before.heartbeats() > 0
    }

    /// The `Clear_Errors` frame to send now; frames from here on tell the outcome.
    pub fn clear_frame(&mut self) -> Result<Frame, ProtocolError> {
        self.after = Some(OdriveStatus::new(self.profile, self.node_id));
        odrive::encode(
            self.profile,
            self.node_id,
            &Message::ClearErrors { identify: false },
        )
    }

    /// The outcome, once enough heartbeats came after the clear.
    pub fn report(&self) -> Option<ClearReport> {
        let after = self.after.as_ref()?;
        if after.heartbeats() < HEARTBEATS_AFTER {
            return None;
        }
        let before = self.before.report();
        let remaining = after.report().errors.clone();
        let mut cleared: Vec<String> = Vec::new();
        for name in before.errors.iter().chain(&before.disarm_reason) {
            if !remaining.contains(name) && !cleared.contains(name) {
                cleared.push(name.clone());
            }
        }
        Some(ClearReport {
            node: self.node_id,
            cleared,
            remaining,
            axis_state: after.report().axis_state.clone(),
        })
    }
}

/// A Damiao motor's error clearing: a zero command (kp = kd = t_ff = 0, which the motor
/// answers with its state, enabled or not), then clear-error (`…FB`), whose reply tells what
/// is left.
#[derive(Debug, Clone)]
pub struct DamiaoClearing {
    motor_id: u8,
    master_id: u16,
    ranges: MitRanges,
    before: Option<DamiaoState>,
    cleared_sent: bool,
    after: Option<DamiaoState>,
}

impl DamiaoClearing {
    /// A clearing of motor `motor_id`, whose replies come under `master_id`.
    pub fn new(motor_id: u8, master_id: u16, ranges: MitRanges) -> Self {
        DamiaoClearing {
            motor_id,
            master_id,
            ranges,
            before: None,
            cleared_sent: false,
            after: None,
        }
    }

    /// The zero command that asks for the state.
    pub fn state_request(&self) -> Result<Frame, ProtocolError> {
        mit::encode_command(self.motor_id, &MitCommand::ZERO, &self.ranges)
    }

    /// Takes one received frame; returns the clear-error frame to send once the state before
    /// is known.
    pub fn on_frame(&mut self, frame: &Frame) -> Option<Result<Frame, ProtocolError>> {
        if !mit::is_damiao_reply_from(frame, self.motor_id, self.master_id) {
            return None;
        }
        let state = mit::decode_damiao_reply(frame, &self.ranges).ok()?.state;
        if self.cleared_sent {
            self.after = Some(state);
            return None;
        }
        self.before = Some(state);
        self.cleared_sent = true;
        Some(mit::clear_error(self.motor_id))
    }

    /// The outcome, once the reply to clear-error came.
    pub fn report(&self) -> Option<ClearReport> {
        let (before, after) = (self.before?, self.after?);
        let named = |state: DamiaoState| {
            if state.is_error() {
                vec![state.to_string()]
            } else {
                Vec::new()
            }
        };
        let remaining = named(after);
        Some(ClearReport {
            node: self.motor_id,
            cleared: named(before)
                .into_iter()
                .filter(|n| !remaining.contains(n))
                .collect(),
            remaining,
            axis_state: Some(after.to_string()),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use canjoint_protocol::odrive::{AxisState, Heartbeat};

    fn heartbeat(profile: Profile, axis_error: u32) -> Frame {
        let hb = Heartbeat {
            axis_error,
            ..Heartbeat::new(AxisState::Idle)
        };
        odrive::encode(profile, 5, &Message::Heartbeat(hb)).unwrap()
    }

    #[test]
    fn an_error_whose_cause_persists_is_named_as_remaining() {
        for profile in [Profile::Fw06, Profile::Fw05] {
            let mut c = ErrorClearing::new(profile, 5);
            assert!(!c.ready_to_clear());
            // Two errors before; after the clear one comes back.
            c.on_frame(&heartbeat(profile, 0b11 << 12));
            c.clear_frame().unwrap();
            // The first heartbeat after the clear does not count yet.
            c.on_frame(&heartbeat(profile, 0b11 << 12));
            assert!(c.report().is_none());
            c.on_frame(&heartbeat(profile, 0b10 << 12));
            let report = c.report().unwrap();
            let names = |raw| odrive::axis_error_names(profile, raw);
            assert_eq!(
                names(0b11 << 12).len(),
                2,
                "two named errors on {profile:?}"
            );
            assert_eq!(report.remaining, names(0b10 << 12), "{profile:?}");
            assert_eq!(report.cleared, names(0b01 << 12), "{profile:?}");
            assert_eq!(report.axis_state.as_deref(), Some("IDLE"));
        }
    }

    #[test]
    fn another_nodes_heartbeat_is_not_taken_for_the_outcome() {
        let mut c = ErrorClearing::new(Profile::Fw06, 5);
        c.on_frame(&heartbeat(Profile::Fw06, 0x2000));
        c.clear_frame().unwrap();
        let other = odrive::encode(
            Profile::Fw06,
            6,
            &Message::Heartbeat(Heartbeat::new(AxisState::Idle)),
        )
        .unwrap();
        c.on_frame(&other);
        c.on_frame(&other);
        assert!(c.report().is_none());
    }

    #[test]
    fn a_damiao_motor_is_asked_then_cleared_and_named() {
        let ranges = MitRanges::preset("damiao-j4310").unwrap();
        let mut c = DamiaoClearing::new(2, 0x12, ranges);
        assert_eq!(c.state_request().unwrap().id().raw(), 2);
        let reply = |state| {
            let r = mit::DamiaoReply {
                motor_id: 2,
                state,
                pos_rad: 0.0,
                vel_rad_s: 0.0,
                torque_nm: 0.0,
                mos_temperature_c: 30.0,
                rotor_temperature_c: 30.0,
            };
            mit::encode_damiao_reply(&r, &ranges, 0x12).unwrap()
        };
        let clear = c
            .on_frame(&reply(DamiaoState::CommunicationLost))
            .unwrap()
            .unwrap();
        assert_eq!(clear.payload()[7], 0xFB);
        assert!(c.report().is_none());
        c.on_frame(&reply(DamiaoState::Disabled));
        let report = c.report().unwrap();
        assert_eq!(report.cleared, ["COMMUNICATION_LOST"]);
        assert!(report.remaining.is_empty());
        assert_eq!(report.axis_state.as_deref(), Some("DISABLED"));
    }
}
