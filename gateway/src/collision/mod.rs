//! The observer as a collision sensor: the external torque on a joint, and a detector that
//! raises a collision when it stays beyond what the models can explain.
//!
//! The total-momentum observer's residual `r` follows, through its lag `1/(1 + s/K_μ)`,
//! everything the rigid-body model does not explain: the total friction *minus* any external
//! torque (`ṗ = τ_m + Cᵀq̇ − g − τ_f + τ_ext`). With an identified Coulomb + viscous model
//! `f̂(q̇)` ([`crate::friction_model`]) the external torque is what is left:
//!
//! `τ̂_ext = LPF(f̂(q̇)) − r_total`, positive along `q` (the simulator's probe's sign),
//!
//! where `r_total` is the total friction the observer's estimate stands for in the
//! compensation mode in use (in `model+observer` the observer is told `f̂(q̇)` beforehand, so
//! there `τ̂_ext = −r`), and `LPF` is the observer's own lag at its present `K_μ`: the model is
//! delayed as the observer delays the friction, so a Coulomb reversal, which `f̂` takes at once
//! and `r` in `1/K_μ`, does not read as a push. Without a friction model there is no estimate.
//! [`ExternalTorque`] computes it, [`CollisionDetector`] watches it.
//!
//! What the models cannot know is allowed for, per sample ([`Estimate::allowance_nm`]):
//! - inertia the model lacks (an unannounced payload) reads as `ΔJ·q̈`; the allowance is
//!   `inertia_margin · Ĵ · |q̈|`, `q̈` the measured acceleration through the observer's lag;
//! - below `stiction_velocity_rad_s` the friction is static, anywhere within the stiction
//!   band, and the Coulomb model's sign is undetermined; the allowance is `2·F̂_c` times the
//!   share of the lag's memory spent that slowly.
//!
//! The detector raises a collision when `|τ̂_ext| − allowance` stays above
//! `threshold_nm` for `min_duration_s`, while the joint tracks a motion and not within the
//! supervisor's grace after a jump of its reference (the loop's own transient: the torque
//! saturates and the velocity estimate lags the acceleration). A spring–damper, a torque
//! command, zero torque and a floating joint are there to be moved by hand: the estimate runs,
//! the detector waits.
//!
//! ```
//! use canjoint_gateway::collision::{CollisionDetector, ExternalTorque};
//! use canjoint_gateway::friction_model::CoulombViscous;
//!
//! let model = CoulombViscous::new(2.5, 1.0);
//! let mut estimate = ExternalTorque::new(model, 0.0, 0.1);
//! let mut detector = CollisionDetector::new(1.0, 0.005);
//! let (dt_s, k_mu_per_s, v_rad_s) = (1e-3, 100.0, 0.5);
//! let mut raised = None;
//! for k in 0..100 {
//!     let t_s = k as f64 * dt_s;
//!     // The observer's total friction: the model's, less a 2 N·m push from 50 ms on,
//!     // through the observer's lag.
//!     let push_nm = if t_s >= 0.05 { 2.0 * (1.0 - (-k_mu_per_s * (t_s - 0.05)).exp()) } else { 0.0 };
//!     let r_nm = model.torque_nm(v_rad_s) - push_nm;
//!     let e = estimate.step(dt_s, k_mu_per_s, v_rad_s, r_nm, 0.0);
//!     raised = raised.or(detector.step(t_s, Some(e)));
//! }
//! let detection = raised.expect("a 2 N·m push against a 1 N·m threshold");
//! assert!(detection.t_s - 0.05 < 0.02, "{detection:?}");
//! ```

mod detector;
mod estimate;

use std::fmt;

use canjoint_protocol::Shortest;
use serde::{Deserialize, Serialize};

pub use detector::{CollisionDetector, Detection, lasted};
pub use estimate::{Estimate, ExternalTorque};

/// The default threshold is this many times the largest excess `identify` saw (the joint the
/// model was identified on, in its identification run).
pub const NOISE_FACTOR: f64 = 7.0;
/// The default threshold is never below this, N·m: a joint identified without noise still
/// drifts from its model.
pub const THRESHOLD_FLOOR_NM: f64 = 0.5;

/// What a joint does when the detector raises a collision.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Reaction {
    /// The safe stop: a `collision` fault, zero torque and IDLE.
    #[default]
    Stop,
    /// The motion ends and the joint floats: no position or velocity feedback, only the model
    /// torque (gravity, Coriolis) and the friction model at the measured velocity, so it
    /// yields to the contact.
    Float,
    /// The event only; the motion goes on.
    Report,
}

impl Reaction {
    /// The name `[collision] reaction` takes.
    pub fn as_str(self) -> &'static str {
        match self {
            Reaction::Stop => "stop",
            Reaction::Float => "float",
            Reaction::Report => "report",
        }
    }
}

impl fmt::Display for Reaction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// `[collision]`: the detector's settings (see the module docs). The threshold, unless given,
/// comes from the noise `identify` measured ([`ExternalTorqueNoise::threshold_nm`]); without
/// either the detector is off.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CollisionConfig {
    /// The excess of `|τ̂_ext|` over its allowance that is a collision, N·m.
    pub threshold_nm: Option<f64>,
    /// How long the excess must last, s.
    pub min_duration_s: f64,
    /// What the joint does then.
    pub reaction: Reaction,
    /// Inertia the model may lack, as a share of the joint's modelled inertia (an unannounced
    /// payload): allowed for as `inertia_margin · Ĵ · |q̈|`.
    pub inertia_margin: f64,
    /// Below this speed the friction is taken as static (stiction), rad/s.
    pub stiction_velocity_rad_s: f64,
}

impl Default for CollisionConfig {
    fn default() -> Self {
        CollisionConfig {
            threshold_nm: None,
            min_duration_s: 0.005,
            reaction: Reaction::Stop,
            inertia_margin: 0.8,
            stiction_velocity_rad_s: 0.1,
        }
    }
}

/// `[external_torque_noise]`, written by `identify` beside `[friction_model]`: how far the
/// external-torque estimate strayed on the joint and in the run the model was identified on,
/// where nothing pushed it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExternalTorqueNoise {
    /// RMS of `τ̂_ext` over the run, N·m.
    pub rms_nm: f64,
    /// The largest excess of `|τ̂_ext|` over its allowance, N·m (what the detector compares).
    pub peak_nm: f64,
}

impl ExternalTorqueNoise {
    /// The default threshold: `max(NOISE_FACTOR · peak_nm, THRESHOLD_FLOOR_NM)`.
    pub fn threshold_nm(&self) -> f64 {
        (NOISE_FACTOR * self.peak_nm).max(THRESHOLD_FLOOR_NM)
    }
}

/// A collision the detector raised on a joint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CollisionEvent {
    /// The joint's node.
    pub node: u8,
    /// The sample time of the detection, bus clock, s.
    pub t_s: f64,
    /// When the excess began, s.
    pub onset_s: f64,
    /// The external torque estimate at the detection, N·m.
    pub torque_nm: f64,
    /// The bound it crossed: the threshold plus the allowance, N·m.
    pub bound_nm: f64,
    /// What the joint did.
    pub reaction: Reaction,
}

impl CollisionEvent {
    /// How long the excess had lasted at the detection, s.
    pub fn duration_s(&self) -> f64 {
        self.t_s - self.onset_s
    }
}

impl fmt::Display for CollisionEvent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "node {}: collision: external torque {} N·m beyond the bound {} N·m for {} ms",
            self.node,
            Shortest(rounded(self.torque_nm, 1e3)),
            Shortest(rounded(self.bound_nm, 1e3)),
            Shortest(rounded(1e3 * self.duration_s(), 10.0)),
        )
    }
}

/// `value` rounded to `1/per` (the division is exact to the last bit, so the shortest form
/// of the result has no trailing digits).
fn rounded(value: f64, per: f64) -> f64 {
    (value * per).round() / per
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_threshold_is_a_multiple_of_the_noise_with_a_floor() {
        let noisy = ExternalTorqueNoise {
            rms_nm: 0.05,
            peak_nm: 0.2,
        };
        assert!((noisy.threshold_nm() - 1.4).abs() < 1e-12);
        let quiet = ExternalTorqueNoise {
            rms_nm: 0.0,
            peak_nm: 0.01,
        };
        assert_eq!(quiet.threshold_nm(), THRESHOLD_FLOOR_NM);
    }

    #[test]
    fn the_event_names_node_torque_bound_and_duration() {
        let event = CollisionEvent {
            node: 3,
            t_s: 1.3071,
            onset_s: 1.3021,
            torque_nm: -2.34567,
            bound_nm: 1.1,
            reaction: Reaction::Stop,
        };
        assert_eq!(
            event.to_string(),
            "node 3: collision: external torque -2.346 N·m beyond the bound 1.1 N·m for 5 ms"
        );
    }

    #[test]
    fn reactions_read_by_name() {
        #[derive(Deserialize)]
        struct R {
            reaction: Reaction,
        }
        for reaction in [Reaction::Stop, Reaction::Float, Reaction::Report] {
            let r: R = toml::from_str(&format!("reaction = \"{reaction}\"")).unwrap();
            assert_eq!(r.reaction, reaction);
        }
        assert!(toml::from_str::<R>("reaction = \"brake\"").is_err());
    }
}
