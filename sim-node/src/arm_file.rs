//! `sim-node --arm FILE`: the gateway's arm file (`[arm]`: the model, URDF or the planar arm,
//! and a drive per joint), read through the schema the gateway reads it by
//! ([`canjoint_dynamics::arm_file`]), as the simulator's truth. Each joint's drive goes on the
//! bus of its channel, the last part of its `bus` (`socketcand://127.0.0.1:29536/can1` →
//! `can1`; `can0` without one); the arm moves as one plant under all of them. The joints'
//! `limits` are the gateway's business and are not read here.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use canjoint_dynamics::ArmSourceError;
use canjoint_dynamics::small_file::SmallFileError;
use canjoint_protocol::{DriveProtocol, ProtocolChoice, ProtocolError};

pub use canjoint_dynamics::arm_file::{ArmFile, ArmJoint, ArmSection};

use crate::config_file::read_config_file;
use crate::node::integration_for;
use crate::node_config::NodeConfig;
use crate::plant::{ArmJointConfig, ArmPlant, ConfigError, IntegrationConfig, SharedArmPlant};
use crate::rig::Rig;
use crate::virtual_bus::{VirtualBus, VirtualBusError};

/// The channel of a joint that names no bus.
pub const DEFAULT_CHANNEL: &str = "can0";

/// Why an arm file could not be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ArmFileError {
    /// The file could not be read (or is no regular file of at most
    /// [`MAX_CONFIG_FILE_BYTES`](crate::config_file::MAX_CONFIG_FILE_BYTES)).
    #[error("--arm {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: SmallFileError,
    },
    /// The TOML is malformed, or has a key the schema does not know.
    #[error("--arm {}: {source}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's error.
        #[source]
        source: toml::de::Error,
    },
}

/// Why an arm makes no rig.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ArmRigError {
    /// The arm's model could not be built.
    #[error(transparent)]
    Model(#[from] ArmSourceError),
    /// The plant refused the arm's joints.
    #[error("the arm: {0}")]
    Plant(#[source] ConfigError),
    /// `sim_start_rad` is no pose of the arm.
    #[error("arm.sim_start_rad: {0}")]
    Start(#[source] ConfigError),
    /// A protocol name the simulator does not know.
    #[error("{key}: {source}")]
    Protocol {
        /// The key that names it (`arm.protocol`, `arm.joints[1].protocol`).
        key: String,
        /// Why.
        #[source]
        source: ProtocolError,
    },
    /// A joint's drive could not be put on its bus.
    #[error("arm joint `{name}` (node {node}): {source}")]
    Node {
        /// The joint.
        name: String,
        /// Its drive's node id.
        node: u8,
        /// Why.
        #[source]
        source: VirtualBusError,
    },
}

/// The `[arm]` of the file at `path` (a regular file of at most
/// [`MAX_CONFIG_FILE_BYTES`](crate::config_file::MAX_CONFIG_FILE_BYTES)); a relative URDF path
/// is taken relative to it.
pub fn load(path: &Path) -> Result<ArmSection, ArmFileError> {
    let text = read_config_file(path).map_err(|source| ArmFileError::Read {
        path: path.to_owned(),
        source,
    })?;
    let mut file: ArmFile = toml::from_str(&text).map_err(|source| ArmFileError::Parse {
        path: path.to_owned(),
        source,
    })?;
    file.arm
        .resolve_paths(path.parent().unwrap_or(Path::new(".")));
    Ok(file.arm)
}

/// A joint's channel.
pub fn channel(joint: &ArmJoint) -> &str {
    joint
        .bus
        .as_deref()
        .map_or(DEFAULT_CHANNEL, |b| b.rsplit('/').next().unwrap_or(b))
}

/// The arm's channels, in order of first use.
pub fn channels(arm: &ArmSection) -> Vec<String> {
    let mut channels: Vec<String> = Vec::new();
    for j in &arm.joints {
        if !channels.iter().any(|c| c == channel(j)) {
            channels.push(channel(j).to_owned());
        }
    }
    channels
}

/// The rig of `arm`: its plant (with `extra_payload_kg` more than the file says), and one bus
/// per channel with a drive per joint on it, speaking its joint's protocol, else the arm's,
/// else `protocol`; a joint's `mit_preset` and `reply_id` replace `node`'s.
pub fn rig(
    arm: &ArmSection,
    protocol: DriveProtocol,
    node: &NodeConfig,
    extra_payload_kg: f64,
    seed: u64,
) -> Result<Rig, ArmRigError> {
    let mut source = arm.source();
    source.payload_kg += extra_payload_kg;
    let model = source.build()?;
    let defaults = ArmJointConfig::default();
    let joints: Vec<ArmJointConfig> = arm
        .joints
        .iter()
        .map(|j| ArmJointConfig {
            gear_ratio: j.gear_ratio.unwrap_or(defaults.gear_ratio),
            kt_nm_per_a: j.kt_nm_per_a.unwrap_or(defaults.kt_nm_per_a),
            efficiency: j.efficiency.unwrap_or(defaults.efficiency),
            current_max_a: j.current_limit_a.unwrap_or(defaults.current_max_a),
            direction: j.direction,
            zero_offset_rad: j.zero_offset_rad,
            ..defaults.clone()
        })
        .collect();
    // An emulated drive runs one firmware: `odrive` is fw 0.6.
    let parse = |key: String, p: &str| -> Result<DriveProtocol, ArmRigError> {
        p.parse::<ProtocolChoice>()
            .map(ProtocolChoice::assumed)
            .map_err(|source| ArmRigError::Protocol { key, source })
    };
    let arm_protocol = match &arm.protocol {
        Some(p) => parse("arm.protocol".into(), p)?,
        None => protocol,
    };
    let protocols = arm
        .joints
        .iter()
        .enumerate()
        .map(|(joint, spec)| match &spec.protocol {
            Some(p) => parse(format!("arm.joints[{joint}].protocol"), p),
            None => Ok(arm_protocol),
        })
        .collect::<Result<Vec<_>, _>>()?;
    // The arm integrates fast enough for every drive's loop (a MIT drive's 40 kHz PD).
    let integration = protocols
        .iter()
        .try_fold(IntegrationConfig::default(), |i, p| integration_for(&i, *p))
        .map_err(ArmRigError::Plant)?;
    let mut plant =
        ArmPlant::new(model, &joints, &integration, seed).map_err(ArmRigError::Plant)?;
    if let Some(start) = &arm.sim_start_rad {
        plant
            .set_state(start, &vec![0.0; start.len()])
            .map_err(ArmRigError::Start)?;
    }
    let plant: SharedArmPlant = Arc::new(Mutex::new(plant));
    let channels = channels(arm);
    let mut buses: Vec<VirtualBus> = channels
        .iter()
        .enumerate()
        .map(|(k, _)| VirtualBus::new(seed.wrapping_add(k as u64)))
        .collect();
    for ((joint, spec), protocol) in arm.joints.iter().enumerate().zip(protocols) {
        let k = channels
            .iter()
            .position(|c| c == channel(spec))
            .expect("every joint's channel is listed");
        let mut node = node.clone();
        if let Some(preset) = &spec.mit_preset {
            node.mit.preset = preset.clone();
        }
        if let Some(reply_id) = spec.reply_id {
            node.mit.reply_id = reply_id;
        }
        buses[k]
            .add_arm_node(protocol, spec.node, Arc::clone(&plant), joint, node)
            .map_err(|source| ArmRigError::Node {
                name: spec.name.clone(),
                node: spec.node,
                source,
            })?;
    }
    Ok(Rig::new(buses, vec![plant]))
}
