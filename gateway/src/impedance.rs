//! Joint impedance control: a virtual spring–damper around a rest position, with friction
//! compensation, so that a person (or the environment) pushing the link feels the spring and
//! not the gearbox:
//!
//! ```text
//! τ_cmd = K·(q₀ − q) − D·q̇ + ĝ(q) + Ĉ(q,q̇)·q̇ + f̂(q̇)
//! ```
//!
//! `K` is the stiffness, `D` the damping, `q₀` the rest position (where the motion began).
//! The friction term `f̂` is the Coulomb + viscous model at the *measured* velocity: in
//! contact there is no desired velocity to lead with.
//!
//! The momentum observer's estimate cannot be used raw here. It estimates every torque the
//! model does not explain, `r → τ_f − τ_ext`, so adding it to the command would cancel the
//! push itself and make the joint rigid. What the observer contributes to impedance control
//! is the friction model: fitted to its estimate over free motion just before, it is the
//! friction of the joint as it is now (warm, worn, loaded), not as it was at identification
//! (see `gateway impedance --compensation observer`).
//!
//! Sans-IO: positions and velocities in, a torque out.
//!
//! ```
//! use canjoint_gateway::impedance::Impedance;
//!
//! let spring = Impedance::new(20.0, 2.0).unwrap();
//! // Pushed 0.1 rad past its rest position, moving on at 0.5 rad/s: pulled back.
//! assert!((spring.torque_nm(0.0, 0.1, 0.5) - (-2.0 - 1.0)).abs() < 1e-12);
//! assert!(Impedance::new(-1.0, 2.0).is_err());
//! ```

use serde::{Deserialize, Serialize};

/// A virtual spring–damper, link side.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Impedance {
    /// Stiffness `K`, N·m/rad, ≥ 0.
    pub stiffness_nm_per_rad: f64,
    /// Damping `D`, N·m·s/rad, ≥ 0.
    pub damping_nm_s_per_rad: f64,
}

/// An impedance parameter out of range; the message names it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("impedance: {key} {}: must be a finite number >= 0", canjoint_protocol::Shortest(*value))]
pub struct ImpedanceError {
    /// `stiffness_nm_per_rad` or `damping_nm_s_per_rad`.
    pub key: &'static str,
    /// The value given.
    pub value: f64,
}

impl Impedance {
    /// A spring–damper; both values must be finite and ≥ 0.
    pub fn new(
        stiffness_nm_per_rad: f64,
        damping_nm_s_per_rad: f64,
    ) -> Result<Self, ImpedanceError> {
        let law = Impedance {
            stiffness_nm_per_rad,
            damping_nm_s_per_rad,
        };
        law.validate()?;
        Ok(law)
    }

    /// Checks both values (for a law that was deserialised).
    pub fn validate(&self) -> Result<(), ImpedanceError> {
        for (key, value) in [
            ("stiffness_nm_per_rad", self.stiffness_nm_per_rad),
            ("damping_nm_s_per_rad", self.damping_nm_s_per_rad),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ImpedanceError { key, value });
            }
        }
        Ok(())
    }

    /// The bandwidth of the spring–damper on a joint of inertia `J`, Hz: the magnitude of the
    /// fastest root of `J·s² + D·s + K`, over 2π (`√(K/J)` when it rings, up to `D/J` when
    /// the damper dominates). The loop that renders it must run well above it.
    pub fn bandwidth_hz(&self, inertia_kg_m2: f64) -> f64 {
        let (k, d, j) = (
            self.stiffness_nm_per_rad,
            self.damping_nm_s_per_rad,
            inertia_kg_m2,
        );
        let discriminant = d * d - 4.0 * j * k;
        let omega = if discriminant <= 0.0 {
            (k / j).sqrt()
        } else {
            (d + discriminant.sqrt()) / (2.0 * j)
        };
        omega / std::f64::consts::TAU
    }

    /// The spring–damper torque `K·(q₀ − q) − D·q̇`, N·m, at `q_rad`, `qd_rad_s` for the rest
    /// position `rest_rad`.
    pub fn torque_nm(&self, rest_rad: f64, q_rad: f64, qd_rad_s: f64) -> f64 {
        self.stiffness_nm_per_rad * (rest_rad - q_rad) - self.damping_nm_s_per_rad * qd_rad_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_spring_pulls_back_and_the_damper_opposes_motion() {
        let law = Impedance::new(10.0, 3.0).unwrap();
        assert_eq!(law.torque_nm(1.0, 1.0, 0.0), 0.0);
        assert!((law.torque_nm(1.0, 0.8, 0.0) - 2.0).abs() < 1e-12);
        assert!((law.torque_nm(1.0, 1.0, -1.0) - 3.0).abs() < 1e-12);
    }

    #[test]
    fn the_bandwidth_is_the_fastest_root() {
        // Rings: √(K/J).
        let ringing = Impedance::new(400.0, 0.0).unwrap();
        assert!((ringing.bandwidth_hz(1.0) - 20.0 / std::f64::consts::TAU).abs() < 1e-9);
        // Overdamped: the fast root, just under D/J.
        let damped = Impedance::new(1.0, 100.0).unwrap();
        let fast = (100.0 + (100.0f64 * 100.0 - 4.0).sqrt()) / 2.0;
        assert!((damped.bandwidth_hz(1.0) - fast / std::f64::consts::TAU).abs() < 1e-9);
        assert!(damped.bandwidth_hz(1.0) < 100.0 / std::f64::consts::TAU);
    }

    #[test]
    fn out_of_range_values_are_named() {
        let e = Impedance::new(10.0, f64::NAN).unwrap_err();
        assert_eq!(e.key, "damping_nm_s_per_rad");
        assert!(e.to_string().contains("damping_nm_s_per_rad NaN"));
        assert_eq!(
            Impedance::new(-2.0, 0.0).unwrap_err().key,
            "stiffness_nm_per_rad"
        );
    }
}
