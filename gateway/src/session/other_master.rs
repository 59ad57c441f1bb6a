//! Another master on the bus, heard before we send anything. A drive obeys whoever commands
//! it: a second host that starts a run, reboots, clears errors or writes a setting while the
//! first one runs takes the axis from under it. So every command that would command a drive
//! first listens ([`LISTEN_S`]) for frames that only a commanding host makes, and refuses to
//! start when it hears one:
//! - ODrive: a command message (not a Get_* request) to one of our nodes;
//! - MIT: a command frame to one of our motors, or a reply from one (a MIT motor speaks only
//!   when commanded).
//!
//! Sans-IO: frames in, the evidence out.
//!
//! ```
//! use canjoint_gateway::session::{OtherMaster, Watched};
//! use canjoint_protocol::odrive::{self, Message, Profile};
//!
//! let watch = OtherMaster::new(vec![(3, Watched::Odrive(Profile::Fw06))]);
//! let torque = odrive::encode(Profile::Fw06, 3, &Message::SetInputTorque { torque_nm: 0.5 }).unwrap();
//! assert!(watch.heard(&torque).unwrap().contains("Set_Input_Torque"));
//! let other_node = odrive::encode(Profile::Fw06, 4, &Message::SetInputTorque { torque_nm: 0.5 }).unwrap();
//! assert_eq!(watch.heard(&other_node), None);
//! ```

use canjoint_protocol::Frame;
use canjoint_protocol::mit::{self, Direction};
use canjoint_protocol::odrive::{self, Body, Profile};

use super::MitDialect;

/// How long a command listens before it sends anything, s: a running host loop sends tens of
/// frames in it, even at 250 Hz.
pub const LISTEN_S: f64 = 0.2;

/// What a joint's drive speaks, as far as it is known before anything is sent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Watched {
    /// An ODrive of this firmware.
    Odrive(Profile),
    /// A MIT motor of this dialect.
    Mit(MitDialect),
}

/// The joints whose drives must have no other master.
#[derive(Debug, Clone, PartialEq)]
pub struct OtherMaster {
    joints: Vec<(u8, Watched)>,
}

impl OtherMaster {
    /// A watch over `joints` (node id, drive).
    pub fn new(joints: Vec<(u8, Watched)>) -> Self {
        OtherMaster { joints }
    }

    /// What `frame` shows of another master, if anything: the node and the frame's meaning.
    pub fn heard(&self, frame: &Frame) -> Option<String> {
        self.joints
            .iter()
            .find_map(|&(node, watched)| match watched {
                Watched::Odrive(profile) => odrive_command(frame, node, profile),
                Watched::Mit(dialect) => mit_traffic(frame, node, dialect),
            })
    }
}

/// An ODrive command message to `node`, by the name `profile` gives it.
fn odrive_command(frame: &Frame, node: u8, profile: Profile) -> Option<String> {
    let decoded = odrive::decode(profile, frame).ok()?;
    let command = decoded.node_id == node
        && matches!(decoded.body, Body::Message(_))
        && decoded.cmd.sent_by_host(profile);
    command.then(|| {
        format!(
            "node {node}: {} from another host",
            decoded.cmd.name(profile)
        )
    })
}

/// A command to MIT motor `node`, or a reply from it.
fn mit_traffic(frame: &Frame, node: u8, dialect: MitDialect) -> Option<String> {
    let reply = match dialect {
        MitDialect::Standard { reply_id } => mit::is_reply_from(frame, node, reply_id),
        MitDialect::Damiao { master_id } => mit::is_damiao_reply_from(frame, node, master_id),
    };
    if reply {
        return Some(format!("motor {node} replies: another host commands it"));
    }
    let to_motor = match dialect {
        MitDialect::Standard { reply_id } => mit::heading(frame, reply_id).direction,
        MitDialect::Damiao { master_id } => {
            mit::heading(frame, mit::ReplyId::Master(master_id)).direction
        }
    } == Direction::ToMotor;
    (to_motor && !frame.is_remote() && frame.id().raw() == u32::from(node))
        .then(|| format!("motor {node}: a command from another host"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use canjoint_protocol::mit::{MitCommand, MitRanges, ReplyId};
    use canjoint_protocol::odrive::{AxisState, Message};

    #[test]
    fn odrive_requests_and_drive_frames_are_no_master_commands_are() {
        let watch = OtherMaster::new(vec![(3, Watched::Odrive(Profile::Fw06))]);
        let heartbeat = odrive::encode(
            Profile::Fw06,
            3,
            &Message::Heartbeat(odrive::Heartbeat::new(AxisState::ClosedLoopControl)),
        )
        .unwrap();
        assert_eq!(watch.heard(&heartbeat), None);
        let request =
            odrive::request(Profile::Fw06, 3, odrive::CmdId::GetEncoderEstimates).unwrap();
        assert_eq!(watch.heard(&request), None);
        let idle =
            odrive::encode(Profile::Fw06, 3, &Message::SetAxisState(AxisState::Idle)).unwrap();
        assert!(watch.heard(&idle).unwrap().contains("Set_Axis_State"));
    }

    #[test]
    fn a_mit_command_or_reply_for_our_motor_is_a_master() {
        let dialect = MitDialect::Standard {
            reply_id: ReplyId::Master(0),
        };
        let watch = OtherMaster::new(vec![(1, Watched::Mit(dialect))]);
        let ranges = MitRanges::preset("ak80-6-v2").unwrap();
        let torque = MitCommand {
            torque_ff_nm: 0.5,
            ..MitCommand::ZERO
        };
        let command = mit::encode_command(1, &torque, &ranges).unwrap();
        assert!(watch.heard(&command).unwrap().contains("command"));
        let other = mit::encode_command(2, &torque, &ranges).unwrap();
        assert_eq!(watch.heard(&other), None);
    }
}
