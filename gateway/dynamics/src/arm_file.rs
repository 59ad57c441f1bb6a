//! The arm file's schema: `[arm]`, several joints that act on each other with one
//! rigid-body model (from URDF, or the closed-form planar arm) and, per joint, its drive. The
//! gateway reads it (`--arm FILE`, or `[arm]` in its configuration) as its model and its
//! drives, the simulator (`sim-node --arm FILE`) as its truth; both read it through these
//! types, so that a file one of them takes the other takes too, and a key neither knows is
//! refused by both with the same message. Each keeps its own checks and uses: the gateway
//! checks the joints against its configuration and its buses, the simulator builds its plant
//! and its virtual buses.
//!
//! ```toml
//! [arm]
//! urdf = "arm3.urdf"             # relative to this file; or a [arm.planar2] table
//! gravity_m_s2 = [0, 0, -9.81]   # in the URDF's root frame
//! payload_kg = 0.0               # what the model assumes the last link carries,
//! payload_at_m = [0.27, 0, 0]    # and where, in that link's frame
//! protocol = "mit"               # the drives' protocol, if not --protocol's
//! sim_start_rad = [0, -1.57, 0]  # where the simulator starts it
//!
//! [[arm.joints]]
//! name = "shoulder"              # the URDF joint
//! node = 2                       # ODrive node id / MIT motor id
//! bus = "can1"                   # its bus, if not --bus's (sim/can1: the embedded sim's)
//! protocol = "odrive"            # its drive's protocol (firmware detected), if not the arm's
//! mit_preset = "ak70-10"         # a MIT motor's ranges, if not [mit] preset's
//! reply_id = 0x12                # the CAN id its replies come under, if not [mit]'s
//! gear_ratio = 50                # and kt_nm_per_a, efficiency, current_limit_a: the drive
//! rotor_inertia_kg_m2 = 0.25     # N²·J_m, link side
//! direction = -1                 # the drive turns the joint the other way
//! zero_offset_rad = -1.5708      # the joint angle at the drive's zero
//! limits = { position_rad = [-1.6, 1.6] }   # the gateway's bounds, else [limits]
//! ```
//!
//! ```
//! use canjoint_dynamics::arm_file::ArmFile;
//!
//! let text = "[arm]\nplanar2 = { m1_kg = 2.0, m2_kg = 1.5, l1_m = 0.4, lc1_m = 0.2, \
//!             lc2_m = 0.15, i1_kg_m2 = 0.03, i2_kg_m2 = 0.015, gravity_m_s2 = 9.81 }\n\
//!             [[arm.joints]]\nname = \"shoulder\"\nnode = 1\nrotor_inertia_kg_m2 = 0.25\n\
//!             [[arm.joints]]\nname = \"elbow\"\nnode = 2\nrotor_inertia_kg_m2 = 0.25\n";
//! let file: ArmFile = toml::from_str(text).unwrap();
//! assert_eq!(file.arm.node_ids(), [1, 2]);
//! assert_eq!(file.arm.model().unwrap().dof(), 2);
//! ```

use std::path::{Path, PathBuf};
use std::sync::Arc;

use canjoint_protocol::mit::ReplyId;
use canjoint_protocol::{DriveProtocol, ProtocolChoice};
use serde::{Deserialize, Serialize};

use crate::{ArmModel, ArmSource, ArmSourceError, Planar2};

/// A file that holds an `[arm]` only (`--arm FILE`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmFile {
    /// The arm.
    pub arm: ArmSection,
}

/// The arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmSection {
    /// The URDF file of the arm (relative paths are relative to the file that names it).
    #[serde(default)]
    pub urdf: Option<PathBuf>,
    /// Or the closed-form 2-DOF planar arm (its rotor inertias come from the joints).
    #[serde(default)]
    pub planar2: Option<Planar2>,
    /// Gravity in the URDF's root frame, m/s² (the planar arm's is `planar2.gravity_m_s2`).
    #[serde(default = "down")]
    pub gravity_m_s2: [f64; 3],
    /// The payload the model assumes at the end effector, kg (the simulator's plant carries
    /// it too).
    #[serde(default)]
    pub payload_kg: f64,
    /// Where the payload sits, in the frame of the last joint's link, m.
    #[serde(default)]
    pub payload_at_m: [f64; 3],
    /// The drives' protocol: `odrive` (firmware detected), `odrive-0.6`, `odrive-0.5` or
    /// `mit`; default `--protocol`. A joint may name its own; the joints on one bus share one
    /// protocol, since drives of different protocols can use the same CAN ids.
    #[serde(default)]
    pub protocol: Option<String>,
    /// Where a simulator starts the arm, rad per joint (default: all zero); a real arm is
    /// wherever it is.
    #[serde(default)]
    pub sim_start_rad: Option<Vec<f64>>,
    /// The joints, in the server's order.
    pub joints: Vec<ArmJoint>,
}

fn down() -> [f64; 3] {
    [0.0, 0.0, -9.81]
}

fn forward() -> f64 {
    1.0
}

/// One joint of the arm and its drive.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmJoint {
    /// The joint's name in the URDF (for the planar arm: any name, in shoulder, elbow order).
    pub name: String,
    /// The drive's node id (ODrive) or motor id (MIT); unique over all the arm's buses.
    pub node: u8,
    /// The bus the drive is on (`can1`, `socketcand://HOST:PORT/CHANNEL`, `sim/can1`);
    /// default `--bus`.
    #[serde(default)]
    pub bus: Option<String>,
    /// The drive's protocol, if not the arm's (every joint on its bus must speak the same).
    #[serde(default)]
    pub protocol: Option<String>,
    /// A MIT motor's range preset (`ak80-9`, …), if not `[mit] preset`: the arm's motors
    /// may differ joint by joint.
    #[serde(default)]
    pub mit_preset: Option<String>,
    /// The CAN id a MIT motor's replies come under, if not `[mit] reply_id`: a Damiao arm's
    /// motors often have a master id each.
    #[serde(default)]
    pub reply_id: Option<ReplyId>,
    /// Gear ratio, motor turns per link turn (default the reader's: the gateway's `[drive]`).
    #[serde(default)]
    pub gear_ratio: Option<f64>,
    /// Motor torque constant, N·m/A (default the reader's).
    #[serde(default)]
    pub kt_nm_per_a: Option<f64>,
    /// Gear efficiency (default the reader's).
    #[serde(default)]
    pub efficiency: Option<f64>,
    /// The drive's current limit, A (default the reader's).
    #[serde(default)]
    pub current_limit_a: Option<f64>,
    /// Reflected rotor inertia `N²·J_m`, link side, kg·m².
    pub rotor_inertia_kg_m2: f64,
    /// `1`, or `-1` for a drive whose positive turns move the joint the other way.
    #[serde(default = "forward")]
    pub direction: f64,
    /// The joint angle (the URDF's) when the drive reads zero, rad.
    #[serde(default)]
    pub zero_offset_rad: f64,
    /// The gateway's supervisor bounds for this joint: the keys given replace its
    /// `[limits]`'s (a simulator has none).
    #[serde(default)]
    pub limits: Option<toml::Table>,
}

impl ArmSection {
    /// Makes a relative `urdf` path relative to `dir` (the directory of the file that names it).
    pub fn resolve_paths(&mut self, dir: &Path) {
        if let Some(urdf) = &self.urdf {
            if urdf.is_relative() {
                self.urdf = Some(dir.join(urdf));
            }
        }
    }

    /// The node ids, in joint order.
    pub fn node_ids(&self) -> Vec<u8> {
        self.joints.iter().map(|j| j.node).collect()
    }

    /// Where the arm's model comes from, as the file states it.
    pub fn source(&self) -> ArmSource {
        ArmSource {
            urdf: self.urdf.clone(),
            planar2: self.planar2,
            gravity_m_s2: self.gravity_m_s2,
            payload_kg: self.payload_kg,
            payload_at_m: self.payload_at_m,
            joints: self.joints.iter().map(|j| j.name.clone()).collect(),
            rotor_inertia_kg_m2: self.joints.iter().map(|j| j.rotor_inertia_kg_m2).collect(),
        }
    }

    /// The rigid-body model of the whole arm, in joint order.
    pub fn model(&self) -> Result<Arc<dyn ArmModel>, ArmSourceError> {
        self.source().build()
    }

    /// The arm's protocol (`[arm] protocol`), `default` (`--protocol`) where it names none
    /// (or none it knows: the gateway refuses such a file when it checks it).
    pub fn protocol(&self, default: ProtocolChoice) -> ProtocolChoice {
        self.protocol
            .as_ref()
            .and_then(|p| p.parse().ok())
            .unwrap_or(default)
    }

    /// The protocol of the drive of node `node_id`: its joint's, else the arm's (see
    /// [`ArmSection::protocol`]); `None` where the node is no joint of the arm.
    pub fn joint_protocol(&self, node_id: u8, default: ProtocolChoice) -> Option<ProtocolChoice> {
        let joint = self.joints.iter().find(|j| j.node == node_id)?;
        let own = joint.protocol.as_ref().and_then(|p| p.parse().ok());
        Some(own.unwrap_or_else(|| self.protocol(default)))
    }

    /// Fixes node `node_id`'s protocol (to what its drive turned out to speak).
    pub fn set_joint_protocol(&mut self, node_id: u8, protocol: DriveProtocol) {
        if let Some(joint) = self.joints.iter_mut().find(|j| j.node == node_id) {
            joint.protocol = Some(protocol.cli_name().to_owned());
        }
    }
}
