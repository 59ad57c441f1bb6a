//! `reboot`: reboots an ODrive and waits until it is back. Sans-IO: received frames with
//! their bus times in, the frame to send out, the outcome at the end.
//!
//! Two heartbeats first give the drive's heartbeat period. After `Reboot` the drive is
//! silent while it starts again; the first heartbeat after a gap of more than
//! [`GAP_PERIODS`] periods says it is back. A drive whose heartbeats go on without a gap did
//! not reboot (it ignored the request, or never got it).
//!
//! ```
//! use canjoint_gateway::session::DriveReboot;
//! use canjoint_protocol::odrive::{self, AxisState, Heartbeat, Message, Profile};
//!
//! let heartbeat = odrive::encode(Profile::Fw06, 3, &Message::Heartbeat(Heartbeat::new(AxisState::Idle))).unwrap();
//! let mut reboot = DriveReboot::new(Profile::Fw06, 3);
//! reboot.on_frame(&heartbeat, 0.0);
//! reboot.on_frame(&heartbeat, 0.1);
//! assert!(reboot.ready());
//! let frame = reboot.reboot_frame(0.15).unwrap();
//! assert_eq!(frame.id().raw(), 3 << 5 | 0x16);
//! reboot.on_frame(&heartbeat, 0.2); // sent before the reboot
//! reboot.on_frame(&heartbeat, 0.45); // back after 0.25 s of silence
//! let back = reboot.outcome().unwrap();
//! assert!((back.silent_s - 0.25).abs() < 1e-9);
//! ```

use canjoint_protocol::odrive::{self, Body, Message, Profile, RebootAction};
use canjoint_protocol::{Frame, ProtocolError};
use serde::Serialize;

/// A silence longer than this many heartbeat periods is the reboot.
pub const GAP_PERIODS: f64 = 1.5;
/// Heartbeats going on without a gap for this many periods after the request: the drive
/// did not reboot.
pub const IGNORED_PERIODS: f64 = 10.0;

/// A drive that came back from a reboot.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RebootReport {
    /// Node id.
    pub node: u8,
    /// The heartbeat period measured before the reboot, s.
    pub heartbeat_period_s: f64,
    /// How long the drive was silent, s.
    pub silent_s: f64,
    /// From the reboot request to the first heartbeat after it, s.
    pub back_after_s: f64,
    /// The axis state it came back in.
    pub axis_state: String,
}

/// One drive's reboot, from its heartbeats before to the first one after.
#[derive(Debug, Clone)]
pub struct DriveReboot {
    profile: Profile,
    node_id: u8,
    action: RebootAction,
    /// Bus times of the heartbeats before the request (the first two).
    before_s: Vec<f64>,
    /// When the request went out.
    sent_s: Option<f64>,
    /// The last heartbeat since the request.
    last_s: Option<f64>,
    outcome: Option<RebootReport>,
}

impl DriveReboot {
    /// A reboot of `node_id`.
    pub fn new(profile: Profile, node_id: u8) -> Self {
        DriveReboot {
            profile,
            node_id,
            action: RebootAction::Reboot,
            before_s: Vec::new(),
            sent_s: None,
            last_s: None,
            outcome: None,
        }
    }

    /// The same, with fw 0.6's `SaveConfiguration` action instead: the drive saves its
    /// configuration to flash and restarts.
    pub fn saving(mut self) -> Self {
        self.action = RebootAction::SaveConfiguration;
        self
    }

    /// The node.
    pub fn node_id(&self) -> u8 {
        self.node_id
    }

    /// Takes one received frame with its bus time.
    pub fn on_frame(&mut self, frame: &Frame, t_s: f64) {
        let Ok(decoded) = odrive::decode(self.profile, frame) else {
            return;
        };
        let Body::Message(Message::Heartbeat(hb)) = decoded.body else {
            return;
        };
        if decoded.node_id != self.node_id || self.outcome.is_some() {
            return;
        }
        let Some(sent_s) = self.sent_s else {
            if self.before_s.len() < 2 {
                self.before_s.push(t_s);
            }
            return;
        };
        let period_s = self.heartbeat_period_s().unwrap_or(0.0);
        let previous_s = self.last_s.unwrap_or(sent_s);
        if t_s - previous_s > GAP_PERIODS * period_s {
            self.outcome = Some(RebootReport {
                node: self.node_id,
                heartbeat_period_s: period_s,
                silent_s: t_s - previous_s,
                back_after_s: t_s - sent_s,
                axis_state: hb.axis_state.to_string(),
            });
        }
        self.last_s = Some(t_s);
    }

    /// The heartbeat period, once two heartbeats came.
    pub fn heartbeat_period_s(&self) -> Option<f64> {
        match self.before_s[..] {
            [a, b] => Some(b - a),
            _ => None,
        }
    }

    /// Whether the heartbeat period is known, so that the request can go out.
    pub fn ready(&self) -> bool {
        self.heartbeat_period_s().is_some()
    }

    /// The `Reboot` frame, sent at bus time `now_s`.
    pub fn reboot_frame(&mut self, now_s: f64) -> Result<Frame, ProtocolError> {
        self.sent_s = Some(now_s);
        odrive::encode(self.profile, self.node_id, &Message::Reboot(self.action))
    }

    /// How long the heartbeats have gone on without a gap since the request, s (a drive
    /// that did not reboot).
    pub fn heard_since_request_s(&self) -> Option<f64> {
        Some(self.last_s? - self.sent_s?)
    }

    /// Whether the heartbeats went on without a gap for [`IGNORED_PERIODS`] after the
    /// request: the drive did not reboot.
    pub fn ignored(&self) -> bool {
        self.outcome.is_none()
            && self
                .heard_since_request_s()
                .zip(self.heartbeat_period_s())
                .is_some_and(|(heard_s, period_s)| heard_s > IGNORED_PERIODS * period_s)
    }

    /// The drive is back.
    pub fn outcome(&self) -> Option<&RebootReport> {
        self.outcome.as_ref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use canjoint_protocol::odrive::{AxisState, Heartbeat};

    fn heartbeat(profile: Profile, node: u8) -> Frame {
        let hb = Heartbeat::new(AxisState::Idle);
        odrive::encode(profile, node, &Message::Heartbeat(hb)).unwrap()
    }

    #[test]
    fn heartbeats_without_a_gap_are_no_reboot() {
        for profile in [Profile::Fw06, Profile::Fw05] {
            let mut r = DriveReboot::new(profile, 2);
            let hb = heartbeat(profile, 2);
            r.on_frame(&hb, 1.0);
            assert!(!r.ready());
            r.on_frame(&hb, 1.1);
            r.reboot_frame(1.12).unwrap();
            for k in 2..10 {
                r.on_frame(&hb, 1.0 + 0.1 * f64::from(k));
            }
            assert!(r.outcome().is_none(), "{profile:?}");
            assert!(!r.ignored(), "0.78 s is under ten periods");
            r.on_frame(&hb, 2.0);
            r.on_frame(&hb, 2.1);
            r.on_frame(&hb, 2.2);
            assert!(r.outcome().is_none() && r.ignored(), "{profile:?}");
            assert!((r.heard_since_request_s().unwrap() - 1.08).abs() < 1e-9);
        }
    }

    #[test]
    fn the_first_heartbeat_after_the_silence_is_the_drive_back() {
        let mut r = DriveReboot::new(Profile::Fw05, 2);
        let hb = heartbeat(Profile::Fw05, 2);
        r.on_frame(&hb, 0.0);
        r.on_frame(&hb, 0.1);
        r.reboot_frame(0.12).unwrap();
        // Another node's heartbeats in the silence do not count.
        r.on_frame(&heartbeat(Profile::Fw05, 7), 0.25);
        r.on_frame(&hb, 0.5);
        let back = r.outcome().unwrap();
        assert!((back.heartbeat_period_s - 0.1).abs() < 1e-9);
        assert!((back.silent_s - 0.38).abs() < 1e-9);
        assert!((back.back_after_s - 0.38).abs() < 1e-9);
        assert_eq!(back.axis_state, "IDLE");
    }
}
