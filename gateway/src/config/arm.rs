//! `[arm]`: several joints that act on each other, with one rigid-body model for all of them
//! (from URDF, or the closed-form planar arm) and, per joint, its drive. With it the server
//! runs the coupled observer and inverse dynamics; without it every joint is its own
//! `[model]`, side by side.
//!
//! ```toml
//! [arm]
//! urdf = "arm3.urdf"             # relative to this file; or a [arm.planar2] table
//! gravity_m_s2 = [0, 0, -9.81]   # in the URDF's root frame
//! payload_kg = 0.0               # what the model assumes the last link carries,
//! payload_at_m = [0.27, 0, 0]    # and where, in that link's frame
//! protocol = "mit"               # the drives' protocol, if not --protocol's
//! sim_start_rad = [0, -1.57, 0]  # where the embedded simulator starts it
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
//! limits = { position_rad = [-1.6, 1.6] }   # else [limits]
//! ```

use std::path::{Path, PathBuf};
use std::sync::Arc;

use canjoint_protocol::{DriveProtocol, ProtocolChoice};
use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use super::ConfigError;
use crate::model::{ArmModel, ArmSource, Planar2, SingleJoint};
use crate::server::{Limits, Mounting};
use crate::session::DriveUnits;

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
    /// The payload the model assumes at the end effector, kg.
    #[serde(default)]
    pub payload_kg: f64,
    /// Where the payload sits, in the frame of the last joint's link, m.
    #[serde(default)]
    pub payload_at_m: [f64; 3],
    /// The drives' protocol: `odrive` (firmware detected), `odrive-0.6`, `odrive-0.5` or `mit`; default
    /// `--protocol`. A joint may name its own; the joints on one bus share one protocol,
    /// since drives of different protocols can use the same CAN ids.
    #[serde(default)]
    pub protocol: Option<String>,
    /// Where the embedded simulator starts the arm, rad per joint (default: all zero); a
    /// real arm is wherever it is.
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
    pub reply_id: Option<canjoint_protocol::mit::ReplyId>,

    /// Gear ratio, motor turns per link turn (default `[drive]`'s).
    #[serde(default)]
    pub gear_ratio: Option<f64>,
    /// Motor torque constant, N·m/A (default `[drive]`'s).
    #[serde(default)]
    pub kt_nm_per_a: Option<f64>,
    /// Gear efficiency (default `[drive]`'s).
    #[serde(default)]
    pub efficiency: Option<f64>,
    /// The drive's current limit, A (default `[drive]`'s).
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
    /// The supervisor's bounds for this joint: the keys given replace `[limits]`'s.
    #[serde(default)]
    pub limits: Option<toml::Table>,
}

impl ArmJoint {
    /// The joint's bounds: `base` (`[limits]`) with the keys this joint gives replaced.
    pub fn limits(&self, base: &Limits) -> Result<Limits, String> {
        let Some(own) = &self.limits else {
            return Ok(*base);
        };
        let mut table = toml::Table::try_from(base).map_err(|e| e.to_string())?;
        table.extend(own.clone());
        table
            .try_into()
            .map_err(|e: toml::de::Error| e.message().to_owned())
    }

    /// How the drive sits on the joint.
    pub fn mounting(&self) -> Mounting {
        Mounting {
            direction: self.direction,
            zero_offset_rad: self.zero_offset_rad,
        }
    }
}

/// A file that holds an `[arm]` only (`--arm FILE`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmFile {
    /// The arm.
    pub arm: ArmSection,
}

impl ArmSection {
    /// The paper's 2-DOF planar arm (`gateway/arms/planar2.toml`), nodes 1 and 2.
    pub fn planar2() -> ArmSection {
        let file: ArmFile = toml::from_str(include_str!("../../arms/planar2.toml"))
            .expect("the shipped planar arm file parses");
        file.arm
    }

    /// Makes a relative `urdf` path relative to `dir` (the directory of the file that names it).
    pub fn resolve_paths(&mut self, dir: &Path) {
        if let Some(urdf) = &self.urdf {
            if urdf.is_relative() {
                self.urdf = Some(dir.join(urdf));
            }
        }
    }

    /// The joints' buses, each with its nodes in joint order: a joint without a bus of its
    /// own is on `default`.
    pub fn buses(&self, default: &crate::bus::BusSpec) -> Vec<(crate::bus::BusSpec, Vec<u8>)> {
        let mut buses: Vec<(crate::bus::BusSpec, Vec<u8>)> = Vec::new();
        for j in &self.joints {
            let spec = j
                .bus
                .as_ref()
                .and_then(|b| b.parse().ok())
                .unwrap_or_else(|| default.clone());
            match buses.iter_mut().find(|(s, _)| *s == spec) {
                Some((_, nodes)) => nodes.push(j.node),
                None => buses.push((spec, vec![j.node])),
            }
        }
        buses
    }

    /// The arm's protocol (`[arm] protocol`), `default` (`--protocol`) where it names none.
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

    /// Each bus with the protocol its joints share (see [`ArmSection::buses`]), or why they
    /// share none: the first two joints on one bus that differ.
    pub fn bus_protocols(
        &self,
        default_bus: &crate::bus::BusSpec,
        default: DriveProtocol,
    ) -> Result<Vec<(crate::bus::BusSpec, Vec<u8>, DriveProtocol)>, String> {
        self.buses(default_bus)
            .into_iter()
            .map(|(spec, nodes)| {
                let of = |n: u8| {
                    self.joint_protocol(n, default.into())
                        .map_or(default, ProtocolChoice::assumed)
                };
                let first = of(nodes[0]);
                match nodes.iter().find(|&&n| of(n) != first) {
                    Some(&other) => Err(format!(
                        "nodes {} ({first}) and {other} ({}) are both on {spec}: the joints on one bus must speak one protocol",
                        nodes[0],
                        of(other)
                    )),
                    None => Ok((spec, nodes, first)),
                }
            })
            .collect()
    }

    /// The node ids, in joint order.
    pub fn node_ids(&self) -> Vec<u8> {
        self.joints.iter().map(|j| j.node).collect()
    }

    /// A joint's drive units, `[drive]`'s where the joint does not say.
    pub fn units(&self, joint: usize, drive: &DriveUnits) -> DriveUnits {
        let j = &self.joints[joint];
        DriveUnits {
            gear_ratio: j.gear_ratio.unwrap_or(drive.gear_ratio),
            kt_nm_per_a: j.kt_nm_per_a.unwrap_or(drive.kt_nm_per_a),
            efficiency: j.efficiency.unwrap_or(drive.efficiency),
        }
    }

    /// Checks the section; `origin` names the file in errors.
    pub(super) fn validate(
        &self,
        origin: &str,
        drive: &DriveUnits,
        current_limit_a: f64,
    ) -> Result<(), ConfigError> {
        let invalid = |key: String, value: String, reason: &str| ConfigError::Invalid {
            path: origin.to_owned(),
            key,
            value,
            reason: reason.to_owned(),
        };
        if let Some(protocol) = &self.protocol {
            protocol
                .parse::<ProtocolChoice>()
                .map_err(|e| invalid("arm.protocol".into(), protocol.clone(), &e.to_string()))?;
        }
        if self.joints.is_empty() {
            return Err(invalid(
                "arm.joints".into(),
                "[]".into(),
                "an arm needs at least one joint",
            ));
        }
        for (i, j) in self.joints.iter().enumerate() {
            if self.joints[..i].iter().any(|k| k.node == j.node) {
                return Err(invalid(
                    format!("arm.joints[{i}].node"),
                    j.node.to_string(),
                    "two joints on one node: one drive can have one master only",
                ));
            }
            if let Some(bus) = &j.bus {
                bus.parse::<crate::bus::BusSpec>().map_err(|e| {
                    invalid(format!("arm.joints[{i}].bus"), bus.clone(), &e.to_string())
                })?;
            }
            if let Some(preset) = &j.mit_preset {
                canjoint_protocol::mit::MitRanges::preset(preset).map_err(|e| {
                    invalid(
                        format!("arm.joints[{i}].mit_preset"),
                        preset.clone(),
                        &e.to_string(),
                    )
                })?;
            }
            if let Some(protocol) = &j.protocol {
                protocol.parse::<ProtocolChoice>().map_err(|e| {
                    invalid(
                        format!("arm.joints[{i}].protocol"),
                        protocol.clone(),
                        &e.to_string(),
                    )
                })?;
            }
            let units = self.units(i, drive);
            units
                .validate()
                .map_err(|e| invalid(format!("arm.joints[{i}]"), j.name.clone(), &e.to_string()))?;
            let current = j.current_limit_a.unwrap_or(current_limit_a);
            if !(current.is_finite() && current > 0.0 && current <= 1000.0) {
                return Err(invalid(
                    format!("arm.joints[{i}].current_limit_a"),
                    current.to_string(),
                    "must be a number in (0, 1000] A",
                ));
            }
            j.limits(&Limits::default())
                .map_err(|e| invalid(format!("arm.joints[{i}].limits"), j.name.clone(), &e))?;
            j.mounting()
                .validate()
                .map_err(|e| invalid(format!("arm.joints[{i}]"), j.name.clone(), &e.to_string()))?;
            if !(j.rotor_inertia_kg_m2.is_finite() && j.rotor_inertia_kg_m2 >= 0.0) {
                return Err(invalid(
                    format!("arm.joints[{i}].rotor_inertia_kg_m2"),
                    j.rotor_inertia_kg_m2.to_string(),
                    "must be a number >= 0 kg·m²",
                ));
            }
        }
        if let Some(start) = &self.sim_start_rad {
            if start.len() != self.joints.len() || start.iter().any(|q| !q.is_finite()) {
                return Err(invalid(
                    "arm.sim_start_rad".into(),
                    format!("{start:?}"),
                    "needs one finite angle per joint, rad",
                ));
            }
        }
        self.model()
            .map(|_| ())
            .map_err(|e| invalid("arm".into(), String::new(), &e))
    }

    /// The rigid-body model of the whole arm, in joint order.
    pub fn model(&self) -> Result<Arc<dyn ArmModel>, String> {
        ArmSource {
            urdf: self.urdf.clone(),
            planar2: self.planar2,
            gravity_m_s2: self.gravity_m_s2,
            payload_kg: self.payload_kg,
            payload_at_m: self.payload_at_m,
            joints: self.joints.iter().map(|j| j.name.clone()).collect(),
            rotor_inertia_kg_m2: self.joints.iter().map(|j| j.rotor_inertia_kg_m2).collect(),
        }
        .build()
    }

    /// Per joint, the single-joint equivalent the supervisor and the drive's own position
    /// gains use, over a fixed, dense sample of poses: the smallest inertia the joint shows
    /// when every joint's drive pushes as hard as its own, `1/max Σ_j |(M+B)⁻¹_ij|` (the others'
    /// torques move it too), and the largest gravity torque it meets (its bound on what gravity
    /// can do), as a pendulum of that moment.
    pub fn joint_equivalents(model: &dyn ArmModel) -> Vec<SingleJoint> {
        let n = model.dof();
        let rotor = model.rotor_inertia();
        let mut gravity_max = vec![0.0f64; n];
        let mut mobility_max = vec![0.0f64; n];
        // Every joint over a full turn, in a golden-ratio sequence so that no two move in step.
        for k in 0..512 {
            let q = DVector::from_fn(n, |i, _| {
                let phase = (k as f64 * (0.618_033_988_75 + i as f64 * 0.414_213_562_37)).fract();
                std::f64::consts::TAU * phase
            });
            let g = model.gravity_nm(&q);
            let total = model.mass_matrix(&q) + nalgebra::DMatrix::from_diagonal(&rotor);
            let mobility = total.try_inverse();
            for i in 0..n {
                gravity_max[i] = gravity_max[i].max(g[i].abs());
                if let Some(m) = &mobility {
                    mobility_max[i] = mobility_max[i].max(m.row(i).abs().sum());
                }
            }
        }
        (0..n)
            .map(|i| {
                let total_kg_m2 = 1.0 / mobility_max[i].max(f64::MIN_POSITIVE);
                SingleJoint {
                    link_inertia_kg_m2: (total_kg_m2 - rotor[i]).max(0.0),
                    rotor_inertia_kg_m2: total_kg_m2.min(rotor[i]),
                    link_mass_kg: 1.0,
                    link_com_m: gravity_max[i] / 9.81,
                    payload_kg: 0.0,
                    payload_arm_m: 0.0,
                    gravity_m_s2: 9.81,
                }
            })
            .collect()
    }
}
