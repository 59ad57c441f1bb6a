//! The emulated drive nodes: an ODrive axis ([`odrive::OdriveNode`]), an MIT motor
//! ([`mit::MitNode`]), a moteus ([`moteus::MoteusNode`]) or a RobStride / CyberGear motor
//! ([`robstride::RobstrideNode`]), each driving its joint (its own plant, or a joint of a shared arm). Sans-IO: they take frames and time, and put
//! frames into the caller's vector; buses and runners ([`crate::virtual_bus`],
//! [`crate::attach`]) move the frames.

mod loop_clock;
pub mod mit;
pub mod moteus;
pub mod odrive;
pub mod robstride;

use canjoint_protocol::{DriveProtocol, Frame};

use crate::faults::DriveErrorKind;
use crate::node_config::NodeConfig;
use crate::plant::{ConfigError, DrivenJoint, IntegrationConfig};
pub use mit::MitNode;
pub use moteus::MoteusNode;
pub use odrive::OdriveNode;
pub use robstride::RobstrideNode;

/// Any emulated node. (A few of them live in one `Vec`; the size difference does not matter.)
#[derive(Debug)]
#[allow(clippy::large_enum_variant)]
pub enum Node {
    /// An ODrive axis speaking CANSimple (fw 0.6 or fw 0.5 profile).
    Odrive(OdriveNode),
    /// A motor speaking the MIT (Mini Cheetah) protocol.
    Mit(MitNode),
    /// An mjbots moteus (registers over CAN FD).
    Moteus(MoteusNode),
    /// A RobStride or CyberGear motor (private protocol, 29-bit ids).
    Robstride(RobstrideNode),
}

impl Node {
    /// The node / motor id.
    pub fn id(&self) -> u8 {
        match self {
            Node::Odrive(n) => n.node_id(),
            Node::Mit(n) => n.motor_id(),
            Node::Moteus(n) => n.id(),
            Node::Robstride(n) => n.motor_id(),
        }
    }

    /// Handles a frame from the bus that arrived at `now_s`.
    pub fn handle_frame(&mut self, frame: &Frame, now_s: f64, out: &mut Vec<Frame>) {
        match self {
            Node::Odrive(n) => n.handle_frame(frame, now_s, out),
            Node::Mit(n) => n.handle_frame(frame, now_s, out),
            Node::Moteus(n) => n.handle_frame(frame, now_s, out),
            Node::Robstride(n) => n.handle_frame(frame, now_s, out),
        }
    }

    /// Advances the node and its plant by `dt_s`.
    pub fn advance(&mut self, dt_s: f64, out: &mut Vec<Frame>) {
        match self {
            Node::Odrive(n) => n.advance(dt_s, out),
            Node::Mit(n) => n.advance(dt_s),
            Node::Moteus(n) => n.advance(dt_s),
            Node::Robstride(n) => n.advance(dt_s, out),
        }
    }

    /// The period of the drive's control loop, s (an ODrive's controller 125 µs, a MIT
    /// drive's PD 25 µs, a moteus's position loop 33 µs by default, a RobStride's law 50 µs).
    pub fn loop_period_s(&self) -> f64 {
        match self {
            Node::Odrive(n) => n.loop_period_s(),
            Node::Mit(n) => n.loop_period_s(),
            Node::Moteus(n) => n.loop_period_s(),
            Node::Robstride(n) => n.loop_period_s(),
        }
    }

    /// The plant.
    pub fn plant(&self) -> &DrivenJoint {
        match self {
            Node::Odrive(n) => n.plant(),
            Node::Mit(n) => n.plant(),
            Node::Moteus(n) => n.plant(),
            Node::Robstride(n) => n.plant(),
        }
    }

    /// The plant, mutable.
    pub fn plant_mut(&mut self) -> &mut DrivenJoint {
        match self {
            Node::Odrive(n) => n.plant_mut(),
            Node::Mit(n) => n.plant_mut(),
            Node::Moteus(n) => n.plant_mut(),
            Node::Robstride(n) => n.plant_mut(),
        }
    }

    /// Frames addressed to the node that it could not use.
    pub fn bad_frames(&self) -> u64 {
        match self {
            Node::Odrive(n) => n.bad_frames(),
            Node::Mit(n) => n.bad_frames(),
            Node::Moteus(n) => n.bad_frames(),
            Node::Robstride(n) => n.bad_frames(),
        }
    }

    /// Reboots the node.
    pub fn reboot(&mut self) {
        match self {
            Node::Odrive(n) => n.reboot(),
            Node::Mit(n) => n.reboot(),
            Node::Moteus(n) => n.reboot(),
            Node::Robstride(n) => n.reboot(),
        }
    }

    /// Raises a drive error.
    pub fn raise_drive_error(&mut self, kind: DriveErrorKind) {
        match self {
            Node::Odrive(n) => n.raise_drive_error(kind),
            Node::Mit(n) => n.raise_drive_error(kind),
            Node::Moteus(n) => n.raise_drive_error(kind),
            Node::Robstride(n) => n.raise_drive_error(kind),
        }
    }

    /// Stops heartbeats (MIT motors send none).
    pub fn stop_heartbeat(&mut self) {
        if let Node::Odrive(n) = self {
            n.set_heartbeat_enabled(false);
        }
    }

    /// Makes an ODrive's motor calibrations fail from now on (MIT motors have none).
    pub fn fail_calibrations(&mut self) {
        if let Node::Odrive(n) = self {
            n.fail_calibrations();
        }
    }
}

/// The integration a plant driven by a `protocol` drive needs, with the drive's default
/// settings ([`integration_for_node`]).
pub fn integration_for(
    integration: &IntegrationConfig,
    protocol: DriveProtocol,
) -> Result<IntegrationConfig, ConfigError> {
    integration_for_node(integration, protocol, &NodeConfig::default())
}

/// The integration a plant driven by a `protocol` drive with settings `node` needs: a MIT or
/// Damiao drive's PD evaluates at [`mit::PD_RATE_HZ`], a moteus's position loop at
/// `[node.moteus] control_rate_hz`, each time on sensors that moved, so its plant integrates
/// at least that fast ([`IntegrationConfig::for_loop`]); an ODrive's 8 kHz controller fits in
/// the default 20 kHz.
pub fn integration_for_node(
    integration: &IntegrationConfig,
    protocol: DriveProtocol,
    node: &NodeConfig,
) -> Result<IntegrationConfig, ConfigError> {
    match protocol {
        DriveProtocol::Mit | DriveProtocol::Damiao => {
            integration.for_loop(mit::PD_RATE_HZ, "a MIT drive's PD")
        }
        DriveProtocol::Moteus => integration.for_loop(
            node.moteus.control_rate_hz,
            "a moteus's position loop ([node.moteus] control_rate_hz)",
        ),
        _ => Ok(integration.clone()),
    }
}
