//! `[arm]`: several joints that act on each other, with one rigid-body model for all of them
//! (from URDF, or the closed-form planar arm) and, per joint, its drive. With it the server
//! runs the coupled observer and inverse dynamics; without it every joint is its own
//! `[model]`, side by side.
//!
//! The section's schema is the arm file's, [`canjoint_dynamics::arm_file`], which the
//! simulator reads too (its keys are listed there). What the gateway does with it is here:
//! [`GatewayArm`] checks it against the configuration and groups its joints by bus,
//! [`GatewayArmJoint`] gives a joint's bounds and mounting.

use canjoint_protocol::{DriveProtocol, ProtocolChoice};
use nalgebra::DVector;

pub use canjoint_dynamics::arm_file::{ArmFile, ArmJoint, ArmSection};

use super::ConfigError;
use crate::bus::BusSpec;
use crate::model::{ArmModel, SingleJoint};
use crate::server::{Limits, Mounting};
use crate::session::DriveUnits;

/// Why a joint's `limits` do not make bounds.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum JointLimitsError {
    /// `[limits]` could not be written as a table to merge the joint's keys into.
    #[error("{0}")]
    Base(#[source] toml::ser::Error),
    /// The merged table is no set of bounds (an unknown key, a value of the wrong type).
    #[error("{}", .0.message())]
    Invalid(#[source] toml::de::Error),
}

/// Two joints on one bus whose drives speak different protocols.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "nodes {first_node} ({first}) and {other_node} ({other}) are both on {bus}: the joints on one bus must speak one protocol"
)]
pub struct MixedProtocols {
    /// The bus.
    pub bus: BusSpec,
    /// The bus's first node.
    pub first_node: u8,
    /// Its protocol.
    pub first: DriveProtocol,
    /// The first node on the bus that speaks another.
    pub other_node: u8,
    /// That one.
    pub other: DriveProtocol,
}

/// One joint's bounds and mounting, as the gateway reads them.
pub trait GatewayArmJoint {
    /// The joint's bounds: `base` (`[limits]`) with the keys this joint gives replaced.
    fn limits(&self, base: &Limits) -> Result<Limits, JointLimitsError>;

    /// How the drive sits on the joint.
    fn mounting(&self) -> Mounting;
}

impl GatewayArmJoint for ArmJoint {
    fn limits(&self, base: &Limits) -> Result<Limits, JointLimitsError> {
        let Some(own) = &self.limits else {
            return Ok(*base);
        };
        let mut table = toml::Table::try_from(base).map_err(JointLimitsError::Base)?;
        table.extend(own.clone());
        table.try_into().map_err(JointLimitsError::Invalid)
    }

    fn mounting(&self) -> Mounting {
        Mounting {
            direction: self.direction,
            zero_offset_rad: self.zero_offset_rad,
        }
    }
}

/// What the gateway does with `[arm]`: the shipped planar arm, the joints' buses and drive
/// units, the check against the configuration, and the joints' single-joint equivalents.
pub trait GatewayArm {
    /// The paper's 2-DOF planar arm (`gateway/arms/planar2.toml`), nodes 1 and 2.
    fn planar2() -> ArmSection;

    /// The joints' buses, each with its nodes in joint order: a joint without a bus of its
    /// own is on `default`.
    fn buses(&self, default: &BusSpec) -> Vec<(BusSpec, Vec<u8>)>;

    /// Each bus with the protocol its joints share (see [`GatewayArm::buses`]), or why they
    /// share none: the first two joints on one bus that differ.
    fn bus_protocols(
        &self,
        default_bus: &BusSpec,
        default: DriveProtocol,
    ) -> Result<Vec<(BusSpec, Vec<u8>, DriveProtocol)>, MixedProtocols>;

    /// A joint's drive units, `[drive]`'s where the joint does not say.
    fn units(&self, joint: usize, drive: &DriveUnits) -> DriveUnits;

    /// Checks the section; `origin` names the file in errors.
    fn validate(
        &self,
        origin: &str,
        drive: &DriveUnits,
        current_limit_a: f64,
    ) -> Result<(), ConfigError>;

    /// Per joint, the single-joint equivalent the supervisor and the drive's own position
    /// gains use, over a fixed, dense sample of poses: the smallest inertia the joint shows
    /// when every joint's drive pushes as hard as its own, `1/max Σ_j |(M+B)⁻¹_ij|` (the others'
    /// torques move it too), and the largest gravity torque it meets (its bound on what gravity
    /// can do), as a pendulum of that moment.
    fn joint_equivalents(model: &dyn ArmModel) -> Vec<SingleJoint>;
}

impl GatewayArm for ArmSection {
    fn planar2() -> ArmSection {
        let file: ArmFile = toml::from_str(include_str!("../../arms/planar2.toml"))
            .expect("the shipped planar arm file parses");
        file.arm
    }

    fn buses(&self, default: &BusSpec) -> Vec<(BusSpec, Vec<u8>)> {
        let mut buses: Vec<(BusSpec, Vec<u8>)> = Vec::new();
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

    fn bus_protocols(
        &self,
        default_bus: &BusSpec,
        default: DriveProtocol,
    ) -> Result<Vec<(BusSpec, Vec<u8>, DriveProtocol)>, MixedProtocols> {
        self.buses(default_bus)
            .into_iter()
            .map(|(spec, nodes)| {
                let of = |n: u8| {
                    self.joint_protocol(n, default.into())
                        .map_or(default, ProtocolChoice::assumed)
                };
                let first = of(nodes[0]);
                match nodes.iter().find(|&&n| of(n) != first) {
                    Some(&other) => Err(MixedProtocols {
                        first_node: nodes[0],
                        first,
                        other_node: other,
                        other: of(other),
                        bus: spec,
                    }),
                    None => Ok((spec, nodes, first)),
                }
            })
            .collect()
    }

    fn units(&self, joint: usize, drive: &DriveUnits) -> DriveUnits {
        let j = &self.joints[joint];
        DriveUnits {
            gear_ratio: j.gear_ratio.unwrap_or(drive.gear_ratio),
            kt_nm_per_a: j.kt_nm_per_a.unwrap_or(drive.kt_nm_per_a),
            efficiency: j.efficiency.unwrap_or(drive.efficiency),
        }
    }

    fn validate(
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
                bus.parse::<BusSpec>().map_err(|e| {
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
            j.limits(&Limits::default()).map_err(|e| {
                invalid(
                    format!("arm.joints[{i}].limits"),
                    j.name.clone(),
                    &e.to_string(),
                )
            })?;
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
            .map_err(|e| invalid("arm".into(), String::new(), &e.to_string()))
    }

    fn joint_equivalents(model: &dyn ArmModel) -> Vec<SingleJoint> {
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
