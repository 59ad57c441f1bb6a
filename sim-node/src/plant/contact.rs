//! A wall the link can run into (`[plant.contact]`): a stiff spring with an optional damper that
//! acts only while the link is inside it, and only ever pushes it back out, so that a collision
//! has something to collide with. Its torque is an external torque on the link, part of the
//! plant's [`super::Truth::tau_external_nm`], against which the gateway's estimate of the
//! external torque is scored.
//!
//! ```toml
//! [contact]
//! wall_rad = 0.5                # where the wall starts, link angle
//! side = "above"                # it blocks q > wall_rad ("below": q < wall_rad)
//! stiffness_nm_per_rad = 2000.0
//! damping_nm_s_per_rad = 5.0    # default 0
//! ```

use serde::{Deserialize, Serialize};

use super::config::{ConfigError, finite, invalid, non_negative, positive};

/// Which side of `wall_rad` the wall is on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ContactSide {
    /// The wall blocks angles above `wall_rad` (the link runs into it moving positively).
    #[default]
    Above,
    /// The wall blocks angles below `wall_rad`.
    Below,
}

/// The wall.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactConfig {
    /// The link angle where the wall's surface is, rad.
    pub wall_rad: f64,
    /// Which side of it is the wall. Default `above`.
    #[serde(default)]
    pub side: ContactSide,
    /// The wall's stiffness, N·m per rad of penetration, > 0.
    pub stiffness_nm_per_rad: f64,
    /// Its damping while in contact, N·m·s/rad, ≥ 0. Default 0.
    #[serde(default)]
    pub damping_nm_s_per_rad: f64,
}

impl ContactConfig {
    /// The wall's torque on the link at `q_rad` moving at `qd_rad_s`, N·m: zero outside it;
    /// inside, `k·penetration` plus the damping, pushing out and never pulling in.
    pub fn torque_nm(&self, q_rad: f64, qd_rad_s: f64) -> f64 {
        let (k, d) = (self.stiffness_nm_per_rad, self.damping_nm_s_per_rad);
        match self.side {
            ContactSide::Above if q_rad > self.wall_rad => {
                (-k * (q_rad - self.wall_rad) - d * qd_rad_s).min(0.0)
            }
            ContactSide::Below if q_rad < self.wall_rad => {
                (k * (self.wall_rad - q_rad) - d * qd_rad_s).max(0.0)
            }
            _ => 0.0,
        }
    }

    /// Checks the values, and that the spring and damper, integrated explicitly over sub-steps
    /// of `h_s` on a body of `inertia_kg_m2`, stay well inside stability (`ω·h ≤ 0.5`,
    /// `d·h/J ≤ 0.5`).
    pub(crate) fn validate(&self, h_s: f64, inertia_kg_m2: f64) -> Result<(), ConfigError> {
        finite("contact.wall_rad", self.wall_rad)?;
        positive("contact.stiffness_nm_per_rad", self.stiffness_nm_per_rad)?;
        non_negative("contact.damping_nm_s_per_rad", self.damping_nm_s_per_rad)?;
        if h_s * (self.stiffness_nm_per_rad / inertia_kg_m2).sqrt() > 0.5 {
            return Err(invalid(
                "contact.stiffness_nm_per_rad",
                self.stiffness_nm_per_rad,
                "too stiff for integration.rate_hz and the link's inertia (need ω·h ≤ 0.5)",
            ));
        }
        if h_s * self.damping_nm_s_per_rad / inertia_kg_m2 > 0.5 {
            return Err(invalid(
                "contact.damping_nm_s_per_rad",
                self.damping_nm_s_per_rad,
                "too much damping for integration.rate_hz and the link's inertia (need d·h/J ≤ 0.5)",
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall(side: ContactSide) -> ContactConfig {
        ContactConfig {
            wall_rad: 0.5,
            side,
            stiffness_nm_per_rad: 2000.0,
            damping_nm_s_per_rad: 10.0,
        }
    }

    #[test]
    fn the_wall_pushes_back_by_penetration_times_stiffness_and_never_pulls() {
        let above = wall(ContactSide::Above);
        assert_eq!(above.torque_nm(0.49, 1.0), 0.0);
        assert!((above.torque_nm(0.51, 0.0) - (-20.0)).abs() < 1e-9);
        assert!((above.torque_nm(0.51, 1.0) - (-30.0)).abs() < 1e-9);
        // Leaving fast, the damper would pull: the wall lets go instead.
        assert_eq!(above.torque_nm(0.5001, -5.0), 0.0);
        let below = wall(ContactSide::Below);
        assert_eq!(below.torque_nm(0.6, -1.0), 0.0);
        assert!((below.torque_nm(0.48, 0.0) - 40.0).abs() < 1e-9);
        assert!((below.torque_nm(0.48, -1.0) - 50.0).abs() < 1e-9);
    }

    #[test]
    fn values_and_stability_are_checked() {
        let h_s = 50e-6;
        assert!(wall(ContactSide::Above).validate(h_s, 0.3).is_ok());
        let e = ContactConfig {
            stiffness_nm_per_rad: 1e9,
            ..wall(ContactSide::Above)
        }
        .validate(h_s, 0.3)
        .unwrap_err();
        assert!(
            e.to_string()
                .contains("contact.stiffness_nm_per_rad = 1000000000"),
            "{e}"
        );
        let e = ContactConfig {
            stiffness_nm_per_rad: 0.0,
            ..wall(ContactSide::Above)
        }
        .validate(h_s, 0.3)
        .unwrap_err();
        assert!(
            e.to_string().contains("contact.stiffness_nm_per_rad"),
            "{e}"
        );
        let e = ContactConfig {
            wall_rad: f64::NAN,
            ..wall(ContactSide::Above)
        }
        .validate(h_s, 0.3)
        .unwrap_err();
        assert!(e.to_string().contains("contact.wall_rad"), "{e}");
    }
}
