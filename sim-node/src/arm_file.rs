//! `sim-node --arm FILE`: the gateway's arm file (`[arm]`: the model, URDF or the planar arm,
//! and a drive per joint) read as the simulator's truth. Each joint's drive goes on the bus of
//! its channel, the last part of its `bus` (`socketcand://127.0.0.1:29536/can1` → `can1`;
//! `can0` without one); the arm moves as one plant under all of them. The joints' `limits` are
//! the gateway's business and are not read here.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use canjoint_dynamics::{ArmSource, Planar2};
use canjoint_protocol::{DriveProtocol, ProtocolChoice};
use serde::Deserialize;

use crate::config_file::read_config_file;
use crate::node_config::NodeConfig;
use crate::plant::{ArmJointConfig, ArmPlant, IntegrationConfig, SharedArmPlant};
use crate::rig::Rig;
use crate::virtual_bus::VirtualBus;

/// The channel of a joint that names no bus.
pub const DEFAULT_CHANNEL: &str = "can0";

/// The file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmFile {
    /// `[arm]`.
    pub arm: ArmSpec,
}

/// `[arm]`, as the simulator reads it.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmSpec {
    /// URDF file, relative to the arm file.
    #[serde(default)]
    pub urdf: Option<PathBuf>,
    /// Or the planar arm.
    #[serde(default)]
    pub planar2: Option<Planar2>,
    /// Gravity in the URDF's root frame, m/s².
    #[serde(default = "down")]
    pub gravity_m_s2: [f64; 3],
    /// The payload the gateway's model assumes (the plant carries it too, plus `--payload`).
    #[serde(default)]
    pub payload_kg: f64,
    /// Where, in the last joint's link frame, m.
    #[serde(default)]
    pub payload_at_m: [f64; 3],
    /// The drives' protocol (default `--protocol`).
    #[serde(default)]
    pub protocol: Option<String>,
    /// The pose the arm starts in, rad.
    #[serde(default)]
    pub sim_start_rad: Option<Vec<f64>>,
    /// The joints.
    pub joints: Vec<JointSpec>,
}

fn down() -> [f64; 3] {
    [0.0, 0.0, -9.81]
}

/// One joint and its drive.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSpec {
    /// The URDF joint.
    pub name: String,
    /// The drive's node (motor) id.
    pub node: u8,
    /// Its bus; the channel is its last part.
    #[serde(default)]
    pub bus: Option<String>,
    /// Its drive's protocol, if not the arm's.
    #[serde(default)]
    pub protocol: Option<String>,
    /// A MIT motor's range preset, if not `[node.mit]`'s.
    #[serde(default)]
    pub mit_preset: Option<String>,
    /// Gear ratio (default 50).
    #[serde(default)]
    pub gear_ratio: Option<f64>,
    /// Torque constant, N·m/A (default 0.1).
    #[serde(default)]
    pub kt_nm_per_a: Option<f64>,
    /// Gear efficiency (default 0.9).
    #[serde(default)]
    pub efficiency: Option<f64>,
    /// Current limit, A (default 20).
    #[serde(default)]
    pub current_limit_a: Option<f64>,
    /// Rotor inertia `N²·J_m`, link side, kg·m².
    pub rotor_inertia_kg_m2: f64,
    /// `-1`: the drive is mounted the other way round (default 1).
    #[serde(default)]
    pub direction: Option<f64>,
    /// The joint angle at the drive's zero, rad (default 0).
    #[serde(default)]
    pub zero_offset_rad: Option<f64>,
    /// The gateway's bounds (not read here).
    #[serde(default)]
    pub limits: Option<toml::Table>,
}

impl JointSpec {
    /// The joint's channel.
    pub fn channel(&self) -> &str {
        self.bus
            .as_deref()
            .map_or(DEFAULT_CHANNEL, |b| b.rsplit('/').next().unwrap_or(b))
    }
}

impl ArmFile {
    /// Reads `path` (a regular file of at most
    /// [`MAX_CONFIG_FILE_BYTES`](crate::config_file::MAX_CONFIG_FILE_BYTES)); a relative
    /// URDF path is taken relative to it.
    pub fn load(path: &Path) -> Result<Self, String> {
        let text = read_config_file(path).map_err(|e| format!("--arm {}: {e}", path.display()))?;
        let mut file: ArmFile =
            toml::from_str(&text).map_err(|e| format!("--arm {}: {e}", path.display()))?;
        if let Some(urdf) = &file.arm.urdf {
            if urdf.is_relative() {
                file.arm.urdf = Some(path.parent().unwrap_or(Path::new(".")).join(urdf));
            }
        }
        Ok(file)
    }

    /// The channels, in order of first use.
    pub fn channels(&self) -> Vec<String> {
        let mut channels: Vec<String> = Vec::new();
        for j in &self.arm.joints {
            if !channels.iter().any(|c| c == j.channel()) {
                channels.push(j.channel().to_owned());
            }
        }
        channels
    }

    /// The rig: the arm's plant (with `extra_payload_kg` more than the file says), and one bus
    /// per channel with a drive per joint on it, speaking its joint's protocol, else the
    /// arm's, else `protocol`.
    pub fn rig(
        &self,
        protocol: DriveProtocol,
        node: &NodeConfig,
        extra_payload_kg: f64,
        seed: u64,
    ) -> Result<Rig, String> {
        let a = &self.arm;
        let model = ArmSource {
            urdf: a.urdf.clone(),
            planar2: a.planar2,
            gravity_m_s2: a.gravity_m_s2,
            payload_kg: a.payload_kg + extra_payload_kg,
            payload_at_m: a.payload_at_m,
            joints: a.joints.iter().map(|j| j.name.clone()).collect(),
            rotor_inertia_kg_m2: a.joints.iter().map(|j| j.rotor_inertia_kg_m2).collect(),
        }
        .build()?;
        let defaults = ArmJointConfig::default();
        let joints: Vec<ArmJointConfig> = a
            .joints
            .iter()
            .map(|j| ArmJointConfig {
                gear_ratio: j.gear_ratio.unwrap_or(defaults.gear_ratio),
                kt_nm_per_a: j.kt_nm_per_a.unwrap_or(defaults.kt_nm_per_a),
                efficiency: j.efficiency.unwrap_or(defaults.efficiency),
                current_max_a: j.current_limit_a.unwrap_or(defaults.current_max_a),
                direction: j.direction.unwrap_or(defaults.direction),
                zero_offset_rad: j.zero_offset_rad.unwrap_or(defaults.zero_offset_rad),
                ..defaults.clone()
            })
            .collect();
        let mut plant = ArmPlant::new(model, &joints, &IntegrationConfig::default(), seed)
            .map_err(|e| format!("the arm: {e}"))?;
        if let Some(start) = &a.sim_start_rad {
            plant
                .set_state(start, &vec![0.0; start.len()])
                .map_err(|e| format!("arm.sim_start_rad: {e}"))?;
        }
        let plant: SharedArmPlant = Arc::new(Mutex::new(plant));
        let channels = self.channels();
        let mut buses: Vec<VirtualBus> = channels
            .iter()
            .enumerate()
            .map(|(k, _)| VirtualBus::new(seed.wrapping_add(k as u64)))
            .collect();
        // An emulated drive runs one firmware: `odrive` is fw 0.6.
        let parse = |key: String, p: &str| -> Result<DriveProtocol, String> {
            p.parse::<ProtocolChoice>()
                .map(ProtocolChoice::assumed)
                .map_err(|e| format!("{key}: {e}"))
        };
        let arm_protocol = match &a.protocol {
            Some(p) => parse("arm.protocol".into(), p)?,
            None => protocol,
        };
        for (joint, spec) in a.joints.iter().enumerate() {
            let k = channels
                .iter()
                .position(|c| c == spec.channel())
                .expect("every joint's channel is listed");
            let protocol = match &spec.protocol {
                Some(p) => parse(format!("arm.joints[{joint}].protocol"), p)?,
                None => arm_protocol,
            };
            let mut node = node.clone();
            if let Some(preset) = &spec.mit_preset {
                node.mit.preset = preset.clone();
            }
            buses[k]
                .add_arm_node(protocol, spec.node, Arc::clone(&plant), joint, node)
                .map_err(|e| format!("arm joint `{}` (node {}): {e}", spec.name, spec.node))?;
        }
        Ok(Rig::new(buses, vec![plant]))
    }
}
