//! Where an arm's model comes from, as an arm file states it: a URDF file or the closed-form
//! planar arm, the rotor inertias of its joints, gravity and a payload at the end effector.
//! The gateway (its model) and the simulator (its truth) build theirs from the same file.

use std::path::PathBuf;
use std::sync::Arc;

use super::{ArmModel, Planar2, UrdfArm};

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

impl ArmSource {
    /// The model; the error says what is wrong with the description, naming the value.
    pub fn build(&self) -> Result<Arc<dyn ArmModel>, String> {
        let rotors = &self.rotor_inertia_kg_m2;
        if !(self.payload_kg.is_finite() && self.payload_kg >= 0.0) {
            return Err(format!(
                "payload_kg = {}: must be a finite number ≥ 0",
                self.payload_kg
            ));
        }
        match (&self.urdf, &self.planar2) {
            (None, Some(planar)) => {
                let [b1, b2] = rotors.as_slice() else {
                    return Err(format!("the planar arm has 2 joints, not {}", rotors.len()));
                };
                planar.check().map_err(|e| format!("planar2.{e}"))?;
                let arm = Planar2 {
                    rotor_inertia_kg_m2: [*b1, *b2],
                    m2_kg: planar.m2_kg + self.payload_kg,
                    ..*planar
                };
                // The joints' rotor inertias, and the payload, in place.
                arm.check()
                    .map_err(|e| format!("the planar arm with its joints: {e}"))?;
                Ok(Arc::new(arm))
            }
            (Some(path), None) => {
                let names: Vec<&str> = self.joints.iter().map(String::as_str).collect();
                let mut arm = UrdfArm::from_urdf_file(path, &names, rotors, self.gravity_m_s2)
                    .map_err(|e| e.to_string())?;
                if self.payload_kg > 0.0 {
                    let last = names.last().ok_or("the arm has no joints")?;
                    arm.add_point_mass(last, self.payload_kg, self.payload_at_m)
                        .map_err(|e| e.to_string())?;
                }
                Ok(Arc::new(arm))
            }
            _ => Err(
                "give the model as `urdf = \"FILE\"` or as an [arm.planar2] table, one of the two"
                    .into(),
            ),
        }
    }
}
