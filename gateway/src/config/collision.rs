//! `[collision]` and `[external_torque_noise]`: the collision detector's settings, and the
//! noise `gateway identify` measured, from which the detector's threshold is derived (see
//! [`crate::collision`]).
//!
//! ```toml
//! [collision]
//! threshold_nm = 1.1             # default: from [external_torque_noise]; without it, off
//! min_duration_s = 0.005
//! reaction = "stop"              # or "float", "report"
//! inertia_margin = 0.8           # of the joint's modelled inertia
//! stiction_velocity_rad_s = 0.1
//!
//! [external_torque_noise]        # written by `gateway identify`
//! rms_nm = 0.12
//! peak_nm = 0.2
//! ```

use super::{Check, ConfigError, GatewayConfig};
use crate::collision::CollisionConfig;

impl GatewayConfig {
    /// The detector's settings, its threshold `[collision] threshold_nm` or else the one
    /// `[external_torque_noise]` gives (none: the detector is off).
    pub fn collision_settings(&self) -> CollisionConfig {
        CollisionConfig {
            threshold_nm: self
                .collision
                .threshold_nm
                .or(self.external_torque_noise.map(|n| n.threshold_nm())),
            ..self.collision
        }
    }

    /// Why the collision detector is off, if it is.
    pub fn collision_note(&self) -> Option<&'static str> {
        if self.friction_model.is_none() {
            Some(
                "collision detection is off: there is no [friction_model] to tell friction from a push (run `gateway identify --output FILE` and pass `--config FILE`)",
            )
        } else if self.collision_settings().threshold_nm.is_none() {
            Some(
                "collision detection is off: neither [collision] threshold_nm nor an [external_torque_noise] (written by `gateway identify`) to derive it from",
            )
        } else {
            None
        }
    }
}

/// Checks `[collision]` and `[external_torque_noise]`; the error names the key.
pub(super) fn check(c: &Check<'_>, config: &GatewayConfig) -> Result<(), ConfigError> {
    let k = &config.collision;
    if let Some(t) = k.threshold_nm {
        c.positive("collision.threshold_nm", t, 1e4)?;
    }
    c.range(
        "collision.min_duration_s",
        k.min_duration_s,
        0.0,
        10.0,
        false,
    )?;
    c.range(
        "collision.inertia_margin",
        k.inertia_margin,
        0.0,
        100.0,
        false,
    )?;
    c.range(
        "collision.stiction_velocity_rad_s",
        k.stiction_velocity_rad_s,
        0.0,
        1e3,
        false,
    )?;
    if let Some(n) = &config.external_torque_noise {
        c.range("external_torque_noise.rms_nm", n.rms_nm, 0.0, 1e4, false)?;
        c.range("external_torque_noise.peak_nm", n.peak_nm, 0.0, 1e4, false)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::collision::{Reaction, THRESHOLD_FLOOR_NM};
    use crate::config::GatewayConfig;

    const MODEL: &str = "[friction_model]\ncoulomb_nm = 2.5\nviscous_nm_s_per_rad = 1.0\n";

    #[test]
    fn the_threshold_is_given_or_comes_from_the_noise_or_the_detector_is_off() {
        let off = GatewayConfig::from_toml_str(MODEL, "f").unwrap();
        assert_eq!(off.collision_settings().threshold_nm, None);
        assert!(off.collision_note().unwrap().contains("threshold_nm"));
        let none = GatewayConfig::from_toml_str("", "f").unwrap();
        assert!(none.collision_note().unwrap().contains("[friction_model]"));

        let noise = format!("{MODEL}[external_torque_noise]\nrms_nm = 0.01\npeak_nm = 0.02\n");
        let derived = GatewayConfig::from_toml_str(&noise, "f").unwrap();
        assert_eq!(
            derived.collision_settings().threshold_nm,
            Some(THRESHOLD_FLOOR_NM)
        );
        assert_eq!(derived.collision_note(), None);

        let given = format!("{noise}[collision]\nthreshold_nm = 2.0\nreaction = \"float\"\n");
        let given = GatewayConfig::from_toml_str(&given, "f").unwrap();
        let settings = given.collision_settings();
        assert_eq!(settings.threshold_nm, Some(2.0));
        assert_eq!(settings.reaction, Reaction::Float);
    }

    #[test]
    fn bad_values_name_their_key() {
        for (text, key) in [
            ("[collision]\nthreshold_nm = 0\n", "collision.threshold_nm"),
            ("[collision]\nthreshold_nm = -1\n", "collision.threshold_nm"),
            (
                "[collision]\nmin_duration_s = 11\n",
                "collision.min_duration_s",
            ),
            (
                "[collision]\ninertia_margin = -0.1\n",
                "collision.inertia_margin",
            ),
            (
                "[collision]\nstiction_velocity_rad_s = nan\n",
                "collision.stiction_velocity_rad_s",
            ),
            (
                "[external_torque_noise]\nrms_nm = 0.1\npeak_nm = -1\n",
                "external_torque_noise.peak_nm",
            ),
        ] {
            let e = GatewayConfig::from_toml_str(text, "f.toml")
                .unwrap_err()
                .to_string();
            assert!(e.contains(key) && e.contains("f.toml"), "{text}: {e}");
        }
        let e = GatewayConfig::from_toml_str("[collision]\nreaction = \"brake\"\n", "f")
            .unwrap_err()
            .to_string();
        assert!(e.contains("brake") && e.contains("stop"), "{e}");
        let e = GatewayConfig::from_toml_str("[collision]\nthreshold = 1\n", "f")
            .unwrap_err()
            .to_string();
        assert!(e.contains("threshold"), "{e}");
    }
}
