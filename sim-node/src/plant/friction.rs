//! Friction laws the plant contains (and the observer must not know).
//!
//! Both are evaluated at the *end-of-sub-step* velocity, so the integrator can treat them
//! implicitly (see [`super::implicit`]): neither the steep `tanh(v/ε)` nor the stiff bristle
//! terms `σ₀z` and `σ₁ż` can make the sub-step chatter.

use super::config::{LinkFrictionConfig, LuGreConfig};

/// Motor-side LuGre friction with its bristle state `z` (rad, link side).
#[derive(Debug, Clone)]
pub struct LuGre {
    params: LuGreConfig,
    z_rad: f64,
}

/// The LuGre force for a candidate velocity held over one sub-step, and the bristle state it leads to.
#[derive(Debug, Clone, Copy)]
pub struct LuGreStep {
    pub force_nm: f64,
    pub z_next_rad: f64,
}

impl LuGre {
    pub fn new(params: LuGreConfig) -> Self {
        LuGre { params, z_rad: 0.0 }
    }

    /// Sets the bristle deflection (e.g. 0 when the joint is placed somewhere).
    pub fn set_z_rad(&mut self, z_rad: f64) {
        self.z_rad = z_rad;
    }

    /// `s(v) = F_c + (F_s − F_c)·e^{−(v/v_s)²}`, N·m.
    fn stribeck_nm(&self, v_rad_s: f64) -> f64 {
        let p = &self.params;
        let r = v_rad_s / p.stribeck_velocity_rad_s;
        p.coulomb_nm + (p.stiction_nm - p.coulomb_nm) * (-r * r).exp()
    }

    /// Exact bristle update for `v` held over `h`: `z⁺ = z_ss + (z − z_ss)·e^{−σ₀|v|h/s(v)}`,
    /// `z_ss = sgn(v)·s(v)/σ₀`; force `σ₀z⁺ + σ₁(z⁺ − z)/h + σ₂v` (ż as the sub-step's mean rate).
    pub fn evaluate(&self, v_rad_s: f64, h_s: f64) -> LuGreStep {
        let p = &self.params;
        let sigma0 = p.bristle_stiffness_nm_per_rad;
        let viscous_nm = p.viscous_nm_s_per_rad * v_rad_s;
        let s_nm = self.stribeck_nm(v_rad_s);
        if sigma0 == 0.0 || s_nm <= 0.0 {
            // No dry friction: nothing for the bristles to hold.
            return LuGreStep {
                force_nm: viscous_nm,
                z_next_rad: 0.0,
            };
        }
        let z_ss = v_rad_s.signum() * s_nm / sigma0;
        let decay = (-sigma0 * v_rad_s.abs() * h_s / s_nm).exp();
        let z_next_rad = z_ss + (self.z_rad - z_ss) * decay;
        let z_dot = (z_next_rad - self.z_rad) / h_s;
        LuGreStep {
            force_nm: sigma0 * z_next_rad + p.bristle_damping_nm_s_per_rad * z_dot + viscous_nm,
            z_next_rad,
        }
    }

    /// Accepts a sub-step evaluated with [`LuGre::evaluate`].
    pub fn commit(&mut self, step: LuGreStep) {
        self.z_rad = step.z_next_rad;
    }
}

/// Link-side Stribeck + Coulomb + viscous friction with load, temperature, wear and angle
/// dependence (see [`super::departures`]).
#[derive(Debug, Clone)]
pub struct LinkFriction {
    params: LinkFrictionConfig,
    gear_ratio: f64,
    load_nm: f64,
    temperature_rise_k: f64,
    ripple_scale: f64,
    coulomb_nm: f64,
    stiction_nm: f64,
    viscous_nm_s_per_rad: f64,
}

impl LinkFriction {
    /// Friction of a joint with `gear_ratio` for a load torque `τ_load` (N·m) and a
    /// temperature rise over ambient (K), at link angle 0.
    pub fn new(
        params: LinkFrictionConfig,
        gear_ratio: f64,
        load_nm: f64,
        temperature_rise_k: f64,
    ) -> Self {
        let mut f = LinkFriction {
            params,
            gear_ratio,
            load_nm,
            temperature_rise_k,
            ripple_scale: 1.0,
            coulomb_nm: 0.0,
            stiction_nm: 0.0,
            viscous_nm_s_per_rad: 0.0,
        };
        f.set_position_rad(0.0);
        f
    }

    /// `F_c = F_c0·max(0, 1 + β·ΔT) + F_wear + μ_l·|τ_load|` (the same for `F_s`).
    pub fn set_load_nm(&mut self, load_nm: f64) {
        self.load_nm = load_nm;
        self.refresh();
    }

    /// `F_v = F_v0·max(0, 1 + α·ΔT)`, and the dry friction's `β` term.
    pub fn set_temperature_rise_k(&mut self, temperature_rise_k: f64) {
        self.temperature_rise_k = temperature_rise_k;
        self.refresh();
    }

    /// The link angle, which sets the ripple of the dry friction.
    pub fn set_position_rad(&mut self, q_rad: f64) {
        self.ripple_scale = self.params.ripple.scale(q_rad, self.gear_ratio);
        self.refresh();
    }

    fn refresh(&mut self) {
        let p = &self.params;
        let dt_k = self.temperature_rise_k;
        let dry_scale = (1.0 + p.coulomb_temperature_coefficient_per_k * dt_k).max(0.0);
        let extra_nm = p.wear_coulomb_nm + p.load_coefficient * self.load_nm.abs();
        self.coulomb_nm = (p.coulomb_nm * dry_scale + extra_nm) * self.ripple_scale;
        self.stiction_nm = (p.stiction_nm * dry_scale + extra_nm) * self.ripple_scale;
        let viscous_scale = (1.0 + p.viscous_temperature_coefficient_per_k * dt_k).max(0.0);
        self.viscous_nm_s_per_rad = p.viscous_nm_s_per_rad * viscous_scale;
    }
    /// Friction torque at velocity `v`, N·m.
    pub fn torque_nm(&self, v_rad_s: f64) -> f64 {
        let p = &self.params;
        let r = v_rad_s.abs() / p.stribeck_velocity_rad_s;
        let stribeck = if p.stribeck_exponent == 2.0 {
            r * r
        } else {
            r.powf(p.stribeck_exponent)
        };
        let level_nm = self.coulomb_nm + (self.stiction_nm - self.coulomb_nm) * (-stribeck).exp();
        level_nm * (v_rad_s / p.tanh_velocity_rad_s).tanh() + self.viscous_nm_s_per_rad * v_rad_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lugre_without_dry_friction_is_viscous_only() {
        let lugre = LuGre::new(LuGreConfig {
            coulomb_nm: 0.0,
            stiction_nm: 0.0,
            ..LuGreConfig::default()
        });
        for v_rad_s in [0.0, 1e-9, -0.3, 2.0] {
            let step = lugre.evaluate(v_rad_s, 5e-5);
            assert_eq!(step.force_nm, 0.4 * v_rad_s, "at {v_rad_s} rad/s");
            assert_eq!(step.z_next_rad, 0.0);
        }
    }
}
