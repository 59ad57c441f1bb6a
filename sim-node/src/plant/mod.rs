//! The physical plant behind the emulated drive: motor, current loop, gear, link, payload,
//! motor-side LuGre and link-side Stribeck friction, encoders, velocity PLL, current noise and
//! temperatures. Sans-IO: the caller steps it with explicit time.
//!
//! [`Plant`] is the single joint the sim-node serves (rigid, or elastic with a second encoder);
//! [`ArmPlant`] is an arm of several joints on any rigid-body model (the paper's 2-DOF planar
//! arm, [`Planar2Config`], or an arm from URDF); each of its joints is driven by its own drive.
//! Parameters are described on [`PlantConfig`] and in `sim-node/plant.example.toml`.
//!
//! ```
//! use canjoint_sim::plant::{Plant, PlantConfig};
//!
//! let mut plant = Plant::new(PlantConfig::default(), 7).unwrap();
//! plant.set_current_command_a(2.0); // 9 N·m at the link, well above the 3.5 N·m stiction
//! for _ in 0..100 {
//!     plant.step(0.001);
//! }
//! let truth = plant.truth();
//! assert!((plant.time_s() - 0.1).abs() < 1e-12);
//! assert!(truth.qd_rad_s > 0.5);
//! assert!(truth.tau_f_total_nm > 2.0);
//! ```

mod arm;
mod clock;
mod config;
mod contact;
mod departures;
mod disturbance;
mod drive;
mod driven;
mod friction;
mod implicit;
mod joint;
mod planar2;
mod signals;
mod thermal;

pub use arm::{ArmJointConfig, ArmPlant};
pub use config::{
    ConfigError, ElasticConfig, FrictionConfig, IntegrationConfig, JointConfig, LinkFrictionConfig,
    LuGreConfig, MAX_KT_TEMPERATURE_COEFFICIENT_PER_K, MotorConfig, PlantConfig,
    STANDARD_GRAVITY_M_S2, SensorsConfig, ThermalConfig,
};
pub use contact::{ContactConfig, ContactSide};
pub use departures::{
    REALISTIC_KT_TEMPERATURE_COEFFICIENT_PER_K, REALISTIC_START_RISE_K, RippleConfig,
};
pub use disturbance::{Disturbance, DisturbanceError};
pub use driven::{DriveParams, DrivenJoint, SharedArmPlant, lock as lock_arm};
pub use joint::Plant;
pub use planar2::Planar2Config;
pub use signals::{Sensors, Truth};
