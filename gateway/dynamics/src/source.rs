//! Where an arm's model comes from, as an arm file states it: a URDF file or the closed-form
//! planar arm, the rotor inertias of its joints, gravity and a payload at the end effector.
//! The gateway (its model) and the simulator (its truth) build theirs from the same file.

use std::path::PathBuf;
use std::sync::Arc;

use super::{ArmModel, Planar2, Planar2Error, UrdfArm, UrdfError};

/// An arm model's description.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmSource {
    /// The URDF file, or
    pub urdf: Option<PathBuf>,
    /// the planar arm (its rotor inertias replaced by the joints').
    pub planar2: Option<Planar2>,
    /// Gravity in the URDF's root frame, m/s².
    pub gravity_m_s2: [f64; 3],
    /// Payload at the end effector, kg (on the planar arm: added to link 2's mass).
    pub payload_kg: f64,
    /// Where it sits, in the frame of the last joint's link, m (URDF only).
    pub payload_at_m: [f64; 3],
    /// The joints, in the model's order: their names in the URDF.
    pub joints: Vec<String>,
    /// Their rotor inertias `N²·J_m`, link side, kg·m².
    pub rotor_inertia_kg_m2: Vec<f64>,
}

/// Why an [`ArmSource`] makes no model; the message names the value.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ArmSourceError {
    /// The payload is negative or not finite.
    #[error("payload_kg = {payload_kg}: must be a finite number ≥ 0")]
    Payload {
        /// The payload given, kg.
        payload_kg: f64,
    },
    /// The planar arm has another number of joints than 2.
    #[error("the planar arm has 2 joints, not {joint_count}")]
    PlanarJointCount {
        /// The joints given.
        joint_count: usize,
    },
    /// A value of the `[arm.planar2]` table is out of range.
    #[error("planar2.{0}")]
    Planar(#[source] Planar2Error),
    /// The planar arm with the joints' rotor inertias and the payload is out of range.
    #[error("the planar arm with its joints: {0}")]
    PlanarWithJoints(#[source] Planar2Error),
    /// The URDF arm could not be built.
    #[error(transparent)]
    Urdf(#[from] UrdfError),
    /// A payload on an arm without joints.
    #[error("the arm has no joints")]
    NoJoints,
    /// Neither or both of a URDF file and a planar arm.
    #[error("give the model as `urdf = \"FILE\"` or as an [arm.planar2] table, one of the two")]
    NoModel,
}

impl ArmSource {
    /// The model; the error says what is wrong with the description, naming the value.
    pub fn build(&self) -> Result<Arc<dyn ArmModel>, ArmSourceError> {
        let rotors = &self.rotor_inertia_kg_m2;
        if !(self.payload_kg.is_finite() && self.payload_kg >= 0.0) {
            return Err(ArmSourceError::Payload {
                payload_kg: self.payload_kg,
            });
        }
        match (&self.urdf, &self.planar2) {
            (None, Some(planar)) => {
                let [b1, b2] = rotors.as_slice() else {
                    return Err(ArmSourceError::PlanarJointCount {
                        joint_count: rotors.len(),
                    });
                };
                planar.check().map_err(ArmSourceError::Planar)?;
                let arm = Planar2 {
                    rotor_inertia_kg_m2: [*b1, *b2],
                    m2_kg: planar.m2_kg + self.payload_kg,
                    ..*planar
                };
                // The joints' rotor inertias, and the payload, in place.
                arm.check().map_err(ArmSourceError::PlanarWithJoints)?;
                Ok(Arc::new(arm))
            }
            (Some(path), None) => {
                let names: Vec<&str> = self.joints.iter().map(String::as_str).collect();
                let mut arm = UrdfArm::from_urdf_file(path, &names, rotors, self.gravity_m_s2)?;
                if self.payload_kg > 0.0 {
                    let last = names.last().ok_or(ArmSourceError::NoJoints)?;
                    arm.add_point_mass(last, self.payload_kg, self.payload_at_m)?;
                }
                Ok(Arc::new(arm))
            }
            _ => Err(ArmSourceError::NoModel),
        }
    }
}
