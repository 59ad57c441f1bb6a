//! Independent measurements of a joint that no drive protocol carries: the embedded
//! simulator's ground truth (true friction, true velocity) and a link-side encoder. They reach
//! the joint server through this side channel, never through [`crate::bus::Bus`], which every
//! real transport implements and which only moves frames.
//!
//! ```
//! use canjoint_gateway::probe::{Probe, ProbeSample};
//!
//! /// A bench with a torque sensor that reads the friction directly.
//! struct TorqueSensor(f64);
//! impl Probe for TorqueSensor {
//!     fn sample(&mut self, _node_id: u8) -> ProbeSample {
//!         ProbeSample { friction_nm: Some(self.0), ..ProbeSample::default() }
//!     }
//! }
//! assert_eq!(TorqueSensor(2.5).sample(0).friction_nm, Some(2.5));
//! ```

/// What a probe knows about one joint at the moment it is asked.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct ProbeSample {
    /// The joint's true total friction (motor and link side), N·m.
    pub friction_nm: Option<f64>,
    /// The joint's true velocity, rad/s.
    pub vel_rad_s: Option<f64>,
    /// A link-side encoder's position (rad) and velocity (rad/s), for the dual-encoder total
    /// momentum.
    pub link_encoder: Option<(f64, f64)>,
    /// The external torque on the link (a push), N·m, positive along `q`.
    pub external_torque_nm: Option<f64>,
}

/// A source of [`ProbeSample`]s, asked once per joint and control cycle, right after the
/// cycle's feedback arrived.
pub trait Probe: Send {
    /// What is known about joint `node_id` now.
    fn sample(&mut self, node_id: u8) -> ProbeSample;
}
