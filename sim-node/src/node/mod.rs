//! The emulated drive nodes: an ODrive axis ([`odrive::OdriveNode`]) or an MIT motor
//! ([`mit::MitNode`]), each owning its plant. Sans-IO: they take frames and time, and put
//! frames into the caller's vector; buses and runners ([`crate::virtual_bus`],
//! [`crate::attach`]) move the frames.

pub mod mit;
pub mod odrive;

use std::fmt;
use std::str::FromStr;

use canjoint_protocol::Frame;
use canjoint_protocol::odrive::Profile;

use crate::faults::DriveErrorKind;
use crate::plant::Plant;
pub use mit::MitNode;
pub use odrive::OdriveNode;

/// Which protocol a node speaks (`--protocol odrive|odrive-v3|mit`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeProtocol {
    /// ODrive CANSimple in the given profile.
    Odrive(Profile),
    /// MIT mode.
    Mit,
}

impl fmt::Display for NodeProtocol {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            NodeProtocol::Odrive(profile) => write!(f, "{profile}"),
            NodeProtocol::Mit => f.write_str("mit"),
        }
    }
}

/// An unknown `--protocol` name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("unknown protocol '{0}' (expected odrive, odrive-v3 or mit)")]
pub struct UnknownProtocol(pub String);

impl FromStr for NodeProtocol {
    type Err = UnknownProtocol;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "mit" => Ok(NodeProtocol::Mit),
            other => other
                .parse()
                .map(NodeProtocol::Odrive)
                .map_err(|_| UnknownProtocol(other.to_owned())),
        }
    }
}

/// Any emulated node. (A few of them live in one `Vec`; the size difference does not matter.)
#[derive(Debug)]
#[allow(clippy::large_enum_variant)]
pub enum Node {
    Odrive(OdriveNode),
    Mit(MitNode),
}

impl Node {
    /// The node / motor id.
    pub fn id(&self) -> u8 {
        match self {
            Node::Odrive(n) => n.node_id(),
            Node::Mit(n) => n.motor_id(),
        }
    }

    /// Handles a frame from the bus that arrived at `now_s`.
    pub fn handle_frame(&mut self, frame: &Frame, now_s: f64, out: &mut Vec<Frame>) {
        match self {
            Node::Odrive(n) => n.handle_frame(frame, now_s, out),
            Node::Mit(n) => n.handle_frame(frame, now_s, out),
        }
    }

    /// Advances the node and its plant by `dt_s`.
    pub fn advance(&mut self, dt_s: f64, out: &mut Vec<Frame>) {
        match self {
            Node::Odrive(n) => n.advance(dt_s, out),
            Node::Mit(n) => n.advance(dt_s),
        }
    }

    /// The plant.
    pub fn plant(&self) -> &Plant {
        match self {
            Node::Odrive(n) => n.plant(),
            Node::Mit(n) => n.plant(),
        }
    }

    /// The plant, mutable.
    pub fn plant_mut(&mut self) -> &mut Plant {
        match self {
            Node::Odrive(n) => n.plant_mut(),
            Node::Mit(n) => n.plant_mut(),
        }
    }

    /// Frames addressed to the node that it could not use.
    pub fn bad_frames(&self) -> u64 {
        match self {
            Node::Odrive(n) => n.bad_frames(),
            Node::Mit(n) => n.bad_frames(),
        }
    }

    /// Reboots the node.
    pub fn reboot(&mut self) {
        match self {
            Node::Odrive(n) => n.reboot(),
            Node::Mit(n) => n.reboot(),
        }
    }

    /// Raises a drive error.
    pub fn raise_drive_error(&mut self, kind: DriveErrorKind) {
        match self {
            Node::Odrive(n) => n.raise_drive_error(kind),
            Node::Mit(n) => n.raise_drive_error(kind),
        }
    }

    /// Stops heartbeats (MIT motors send none).
    pub fn stop_heartbeat(&mut self) {
        if let Node::Odrive(n) = self {
            n.set_heartbeat_enabled(false);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn protocol_names() {
        assert_eq!("odrive".parse(), Ok(NodeProtocol::Odrive(Profile::Odrive)));
        assert_eq!(
            "odrive-v3".parse(),
            Ok(NodeProtocol::Odrive(Profile::OdriveV3))
        );
        assert_eq!("mit".parse(), Ok(NodeProtocol::Mit));
        assert!(
            "can"
                .parse::<NodeProtocol>()
                .unwrap_err()
                .to_string()
                .contains("'can'")
        );
        assert_eq!(
            NodeProtocol::Odrive(Profile::OdriveV3).to_string(),
            "odrive-v3"
        );
    }
}
