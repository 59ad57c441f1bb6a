//! The plant behind one emulated drive: a joint of its own, or one joint of an arm that
//! several drives share (each on its own node id, on one bus or several).

use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

use super::{ArmPlant, ConfigError, Plant, PlantConfig, Sensors, Truth};

/// An arm plant shared by the drives of its joints; its owner steps it, once per sub-step,
/// before the drives act.
pub type SharedArmPlant = Arc<Mutex<ArmPlant>>;

/// What a drive needs to know of its motor and sensors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveParams {
    /// Motor torque constant, N·m/A (motor side).
    pub kt_nm_per_a: f64,
    /// Link torque per ampere `η·N·K_t`, N·m/A.
    pub torque_per_amp_nm_per_a: f64,
    /// Current limit, A.
    pub current_max_a: f64,
    /// Encoder resolution, bits per motor turn.
    pub encoder_bits: u32,
    /// The configured bandwidth of the drive's velocity estimate (its PLL), Hz.
    pub velocity_bandwidth_hz: f64,
    /// Gear ratio `N`.
    pub gear_ratio: f64,
    /// `1`, or `-1` for a drive mounted the other way round on its joint.
    pub direction: f64,
    /// The joint angle at the drive's zero, rad.
    pub zero_offset_rad: f64,
}

/// One drive's joint.
#[derive(Debug)]
pub enum DrivenJoint {
    /// The drive's own single-joint plant, stepped by the drive.
    Single(Box<Plant>),
    /// Joint `joint` of a shared arm.
    Arm {
        /// The arm.
        arm: SharedArmPlant,
        /// Which of its joints.
        joint: usize,
        /// The joint's drive.
        params: DriveParams,
    },
}

impl DrivenJoint {
    /// A single joint built from `config`, its noise drawn from `seed`.
    pub fn single(config: PlantConfig, seed: u64) -> Result<Self, ConfigError> {
        Ok(DrivenJoint::Single(Box::new(Plant::new(config, seed)?)))
    }

    /// Joint `joint` of `arm`, whose drive is `params`.
    pub fn arm(arm: SharedArmPlant, joint: usize) -> Result<Self, ConfigError> {
        let params = {
            let plant = lock(&arm);
            if joint >= plant.dof() {
                return Err(super::config::invalid(
                    "joint",
                    joint,
                    &format!("the arm has {} joints", plant.dof()),
                ));
            }
            plant.drive_params(joint)
        };
        Ok(DrivenJoint::Arm { arm, joint, params })
    }

    /// The motor and sensors.
    pub fn params(&self) -> DriveParams {
        match self {
            DrivenJoint::Single(p) => {
                let c = p.config();
                DriveParams {
                    kt_nm_per_a: c.motor.kt_nm_per_a,
                    torque_per_amp_nm_per_a: c.torque_per_amp_nm_per_a(),
                    current_max_a: c.motor.current_max_a,
                    encoder_bits: c.sensors.encoder_bits,
                    velocity_bandwidth_hz: c.sensors.velocity_filter_bandwidth_hz,
                    gear_ratio: c.joint.gear_ratio,
                    direction: 1.0,
                    zero_offset_rad: 0.0,
                }
            }
            DrivenJoint::Arm { params, .. } => *params,
        }
    }

    /// Plant time, s.
    pub fn time_s(&self) -> f64 {
        match self {
            DrivenJoint::Single(p) => p.time_s(),
            DrivenJoint::Arm { arm, .. } => lock(arm).time_s(),
        }
    }

    /// What the drive measures now: in its own angles, which its mounting on the joint
    /// relates to the joint's.
    pub fn sensors(&self) -> Sensors {
        match self {
            DrivenJoint::Single(p) => p.sensors(),
            DrivenJoint::Arm { arm, joint, params } => {
                let s = lock(arm).sensors(*joint);
                let (d, offset_rad) = (params.direction, params.zero_offset_rad);
                Sensors {
                    motor_pos_rad: d * (s.motor_pos_rad - params.gear_ratio * offset_rad),
                    motor_vel_rad_s: d * s.motor_vel_rad_s,
                    link_pos_rad: d * (s.link_pos_rad - offset_rad),
                    link_vel_rad_s: d * s.link_vel_rad_s,
                    iq_measured_a: d * s.iq_measured_a,
                    iq_setpoint_a: d * s.iq_setpoint_a,
                    ..s
                }
            }
        }
    }

    /// Ground truth now, in the joint's angles.
    pub fn truth(&self) -> Truth {
        match self {
            DrivenJoint::Single(p) => p.truth(),
            DrivenJoint::Arm { arm, joint, .. } => lock(arm).truth(*joint),
        }
    }

    /// The q-axis current setpoint, A.
    pub fn set_current_command_a(&mut self, current_a: f64) {
        match self {
            DrivenJoint::Single(p) => p.set_current_command_a(current_a),
            DrivenJoint::Arm { arm, joint, params } => {
                lock(arm).set_current_command_a(*joint, params.direction * current_a)
            }
        }
    }

    /// The bandwidth of the drive's velocity estimate (its PLL) now, Hz.
    pub fn velocity_bandwidth_hz(&self) -> f64 {
        match self {
            DrivenJoint::Single(p) => p.velocity_bandwidth_hz(),
            DrivenJoint::Arm { arm, joint, .. } => lock(arm).velocity_bandwidth_hz(*joint),
        }
    }

    /// The drive's velocity estimate retuned to `bandwidth_hz` as it runs, if that is finite,
    /// > 0 and stable at the plant's sub-step; returns whether it was.
    pub fn set_velocity_bandwidth_hz(&mut self, bandwidth_hz: f64) -> bool {
        match self {
            DrivenJoint::Single(p) => p.set_velocity_bandwidth_hz(bandwidth_hz),
            DrivenJoint::Arm { arm, joint, .. } => {
                lock(arm).set_velocity_bandwidth_hz(*joint, bandwidth_hz)
            }
        }
    }

    /// Advances a drive's own joint by `dt_s`; an arm's joint moves when its owner steps the arm.
    pub fn step(&mut self, dt_s: f64) {
        if let DrivenJoint::Single(p) = self {
            p.step(dt_s);
        }
    }

    /// The single-joint plant, to set its payload or external torque.
    pub fn single_mut(&mut self) -> Option<&mut Plant> {
        match self {
            DrivenJoint::Single(p) => Some(p),
            DrivenJoint::Arm { .. } => None,
        }
    }
}

/// The arm, also after a panic in another thread that held it (its state is still a state).
pub fn lock(arm: &SharedArmPlant) -> MutexGuard<'_, ArmPlant> {
    arm.lock().unwrap_or_else(PoisonError::into_inner)
}
