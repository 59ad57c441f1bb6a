//! How a real joint departs from the friction identified on it, and a preset of those
//! departures for experiments that must not flatter a fixed model.
//!
//! An identified Coulomb + viscous model is exact only for the joint it was identified on, at
//! that temperature, load and age. Real joints move away from it (Bittencourt, Wernholt,
//! Sander-Tavallaey, Brogårdh, "An extended friction model to capture load and temperature
//! effects in robot joints", IROS 2010; Simoni, Beschi, Legnani, Visioli, "Modelling the
//! temperature in joint friction of industrial manipulators", Robotica 2017): friction at speed
//! falls by tens of percent as the gear's grease warms over tens of minutes, it ripples with
//! the joint angle at the gear's mesh and the motor's pole periods, it grows with the load on
//! the bearings, and it drifts as the gear wears. The plant models each, and every one is off
//! by default:
//!
//! - temperature: `[friction.link] viscous_temperature_coefficient_per_k` and
//!   `coulomb_temperature_coefficient_per_k` scale the link side's viscous and dry friction by
//!   `max(0, 1 + α·ΔT)`, `ΔT` the motor temperature above ambient. It follows the thermal model
//!   (`[thermal]`, time constant `motor_thermal_time_constant_s`) and starts at
//!   `[thermal] start_rise_k`, a joint warm from earlier work;
//! - position ripple: [`RippleConfig`] (`[friction.link.ripple]`);
//! - load: `[friction.link] load_coefficient` (on by default), with the payload;
//! - wear: `[friction.link] wear_coulomb_nm`, dry friction added since identification;
//! - the torque constant: `[motor] kt_temperature_coefficient_per_k` makes a warm motor give
//!   less torque per ampere than the K_t the drive converts with (NdFeB magnets lose about
//!   0.11 % of their flux per kelvin), following the same temperature.
//!
//! [`PlantConfig::with_realistic_departures`] sets all of them at once.

use serde::{Deserialize, Serialize};

use super::config::{ConfigError, PlantConfig, invalid, non_negative};

/// Position-dependent ripple of the link side's dry friction (Coulomb and stiction levels):
/// the level is scaled by `1 + a_g·sin(n_g·q) + a_m·sin(n_m·N·q)`, `q` the link angle, `N` the
/// gear ratio.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RippleConfig {
    /// Gear-mesh ripple amplitude `a_g`, a fraction of the level, ≥ 0. Default 0 (off).
    pub gear_fraction: f64,
    /// Gear-mesh periods per link revolution `n_g`, ≥ 0.
    pub gear_cycles_per_rev: f64,
    /// Motor ripple amplitude `a_m` (its pole or cogging period), a fraction, ≥ 0. Default 0.
    pub motor_fraction: f64,
    /// Motor ripple periods per motor revolution `n_m` (e.g. the pole pairs), ≥ 0.
    pub motor_cycles_per_rev: f64,
}

impl RippleConfig {
    /// The level's scale at link angle `q_rad` of a joint with `gear_ratio`.
    pub fn scale(&self, q_rad: f64, gear_ratio: f64) -> f64 {
        let mut scale = 1.0;
        if self.gear_fraction > 0.0 {
            scale += self.gear_fraction * (self.gear_cycles_per_rev * q_rad).sin();
        }
        if self.motor_fraction > 0.0 {
            scale += self.motor_fraction * (self.motor_cycles_per_rev * gear_ratio * q_rad).sin();
        }
        scale
    }

    /// Checks the ranges; the amplitudes together must stay below 1 (the level never turns
    /// negative).
    pub(crate) fn validate(&self, section: &str) -> Result<(), ConfigError> {
        for (key, value) in [
            ("gear_fraction", self.gear_fraction),
            ("gear_cycles_per_rev", self.gear_cycles_per_rev),
            ("motor_fraction", self.motor_fraction),
            ("motor_cycles_per_rev", self.motor_cycles_per_rev),
        ] {
            non_negative(&format!("{section}.{key}"), value)?;
        }
        if self.gear_fraction + self.motor_fraction >= 1.0 {
            return Err(invalid(
                &format!("{section}.motor_fraction"),
                self.motor_fraction,
                "gear_fraction + motor_fraction must be < 1",
            ));
        }
        Ok(())
    }
}

/// The joint's start temperature above ambient in the realistic preset, K.
pub const REALISTIC_START_RISE_K: f64 = 40.0;

/// The temperature coefficient of the motor's K_t in the realistic preset, 1/K (sintered NdFeB).
pub const REALISTIC_KT_TEMPERATURE_COEFFICIENT_PER_K: f64 = -0.0011;

impl PlantConfig {
    /// This plant as a joint that has been working a while since its friction was identified
    /// cold and unloaded: 40 K warmer (the link side's viscous friction −1.25 %/K, i.e. half of
    /// it gone, its dry friction −0.4 %/K, the motor's K_t −0.11 %/K: 4.4 % less torque per
    /// ampere than the drive assumes), a 10 % ripple of the dry friction at 20 periods per
    /// link revolution (the output stage's mesh) and 5 % at 7 per motor revolution (a 7
    /// pole-pair motor), and 0.5 N·m more dry friction from wear. The load dependence is the
    /// plant's own. The values are chosen on the scale of the temperature and angle effects the
    /// studies in this module's documentation measured on industrial joints.
    pub fn with_realistic_departures(mut self) -> PlantConfig {
        let link = &mut self.friction.link;
        link.viscous_temperature_coefficient_per_k = -0.0125;
        link.coulomb_temperature_coefficient_per_k = -0.004;
        link.wear_coulomb_nm = 0.5;
        link.ripple = RippleConfig {
            gear_fraction: 0.10,
            gear_cycles_per_rev: 20.0,
            motor_fraction: 0.05,
            motor_cycles_per_rev: 7.0,
        };
        self.motor.kt_temperature_coefficient_per_k = REALISTIC_KT_TEMPERATURE_COEFFICIENT_PER_K;
        self.thermal.start_rise_k = REALISTIC_START_RISE_K;
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::friction::LinkFriction;
    use crate::plant::{Plant, PlantConfig};

    #[test]
    fn ripple_scales_the_level_at_both_periods() {
        let r = RippleConfig {
            gear_fraction: 0.1,
            gear_cycles_per_rev: 20.0,
            motor_fraction: 0.05,
            motor_cycles_per_rev: 7.0,
        };
        assert_eq!(r.scale(0.0, 50.0), 1.0);
        let quarter_gear = std::f64::consts::FRAC_PI_2 / 20.0;
        let motor = 0.05 * (7.0 * 50.0 * quarter_gear).sin();
        assert!((r.scale(quarter_gear, 50.0) - (1.1 + motor)).abs() < 1e-12);
        assert_eq!(RippleConfig::default().scale(1.234, 50.0), 1.0);
    }

    #[test]
    fn ripple_amplitudes_that_could_turn_the_level_negative_are_refused() {
        let r = RippleConfig {
            gear_fraction: 0.6,
            motor_fraction: 0.4,
            ..RippleConfig::default()
        };
        let e = r.validate("friction.link.ripple").unwrap_err().to_string();
        assert!(e.contains("friction.link.ripple.motor_fraction"), "{e}");
        let r = RippleConfig {
            gear_cycles_per_rev: -1.0,
            ..RippleConfig::default()
        };
        assert!(r.validate("x").is_err());
    }

    #[test]
    fn the_realistic_joint_is_warm_worn_and_less_viscous_than_the_identified_one() {
        let cold = PlantConfig::default();
        let warm = PlantConfig::default().with_realistic_departures();
        warm.validate().unwrap();
        let plant = Plant::new(warm.clone(), 1).unwrap();
        assert!((plant.sensors().motor_temperature_c - 65.0).abs() < 1e-9);
        let gear = cold.joint.gear_ratio;
        let cold_link = LinkFriction::new(cold.friction.link.clone(), gear, 0.0, 0.0);
        let warm_link = LinkFriction::new(
            warm.friction.link.clone(),
            gear,
            0.0,
            REALISTIC_START_RISE_K,
        );
        // Fast, the viscous loss dominates: warm grease is thinner (0.6 → 0.3 N·m·s/rad).
        let fast = warm_link.torque_nm(2.0) - cold_link.torque_nm(2.0);
        assert!((fast - (-0.6 - 0.24 + 0.5)).abs() < 1e-6, "{fast}");
        // Slowly, the dry friction dominates: wear outweighs the warm-up.
        let slow = warm_link.torque_nm(0.2) - cold_link.torque_nm(0.2);
        assert!(slow > 0.15, "{slow}");
    }

    #[test]
    fn a_hot_motor_makes_less_torque_per_ampere_by_its_coefficient_times_its_rise() {
        let nominal = PlantConfig::default().torque_per_amp_nm_per_a();
        // The torque per ampere over the drive's, and the motor's rise above ambient, K.
        let run = |config: PlantConfig| {
            let mut plant = Plant::new(config, 1).unwrap();
            plant.set_current_command_a(2.0);
            plant.step(0.01);
            let t = plant.truth();
            let rise_k = plant.sensors().motor_temperature_c - 25.0;
            (t.tau_m_nm / t.iq_a / nominal, rise_k)
        };
        let mut cold = PlantConfig::default();
        cold.motor.kt_temperature_coefficient_per_k = -0.0011;
        let (ratio, rise_k) = run(cold.clone());
        assert!(rise_k.abs() < 1e-3 && (ratio - 1.0).abs() < 1e-6, "{ratio}");
        let mut hot = cold;
        hot.thermal.start_rise_k = 60.0;
        let (ratio, rise_k) = run(hot.clone());
        // 60 K above ambient (less the millikelvin it cooled by in 10 ms): 6.6 % less.
        assert!((rise_k - 60.0).abs() < 0.01, "{rise_k}");
        assert!((ratio - (1.0 - 0.0011 * rise_k)).abs() < 1e-9, "{ratio}");
        assert!((ratio - 0.934).abs() < 1e-4, "{ratio}");
        // Off by default: the same hot motor keeps its K_t.
        hot.motor.kt_temperature_coefficient_per_k = 0.0;
        assert!((run(hot).0 - 1.0).abs() < 1e-9);
        // The realistic preset sets it: 40 K warm, 4.4 % less torque per ampere.
        let (realistic, _) = run(PlantConfig::default().with_realistic_departures());
        assert!((realistic - (1.0 - 0.044)).abs() < 1e-4, "{realistic}");
    }

    #[test]
    fn an_out_of_range_kt_coefficient_is_refused_naming_it() {
        let mut config = PlantConfig::default();
        config.motor.kt_temperature_coefficient_per_k = -0.05;
        let e = config.validate().unwrap_err().to_string();
        assert!(
            e.contains("motor.kt_temperature_coefficient_per_k = -0.05"),
            "{e}"
        );
    }

    #[test]
    fn the_ripple_follows_the_link_angle() {
        let warm = PlantConfig::default().with_realistic_departures();
        let gear = warm.joint.gear_ratio;
        let mut link = LinkFriction::new(warm.friction.link.clone(), gear, 0.0, 0.0);
        let flat_nm = link.torque_nm(1.0);
        // A quarter gear period on, where the motor term happens to be small too.
        let q_rad = std::f64::consts::FRAC_PI_2 / 20.0;
        link.set_position_rad(q_rad);
        let expected = warm.friction.link.ripple.scale(q_rad, gear);
        let dry_nm = 1.5 + 0.5;
        let rippled_nm = link.torque_nm(1.0);
        assert!(
            (rippled_nm - flat_nm - dry_nm * (expected - 1.0)).abs() < 1e-3,
            "{rippled_nm} vs {flat_nm}"
        );
    }
}
