//! Lumped first-order temperatures of the motor (with its gear) and of the drive's FETs.

use super::config::ThermalConfig;

#[derive(Debug, Clone)]
pub struct Thermal {
    config: ThermalConfig,
    motor_c: f64,
    fet_c: f64,
}

impl Thermal {
    pub fn new(config: ThermalConfig) -> Self {
        let ambient_c = config.ambient_c;
        Thermal {
            motor_c: ambient_c + config.start_rise_k,
            config,
            fet_c: ambient_c,
        }
    }

    /// Advances both temperatures by `h`: `τ·Ṫ = R_th·P − (T − T_ambient)`.
    pub fn step(&mut self, motor_loss_w: f64, fet_loss_w: f64, h_s: f64) {
        let c = &self.config;
        let motor_rate = (c.motor_thermal_resistance_k_per_w * motor_loss_w
            - (self.motor_c - c.ambient_c))
            / c.motor_thermal_time_constant_s;
        let fet_rate = (c.fet_thermal_resistance_k_per_w * fet_loss_w - (self.fet_c - c.ambient_c))
            / c.fet_thermal_time_constant_s;
        self.motor_c += h_s * motor_rate;
        self.fet_c += h_s * fet_rate;
    }

    pub fn fet_loss_w(&self, iq_a: f64) -> f64 {
        1.5 * self.config.fet_resistance_ohm * iq_a * iq_a
    }

    pub fn motor_c(&self) -> f64 {
        self.motor_c
    }

    pub fn fet_c(&self) -> f64 {
        self.fet_c
    }

    /// Motor temperature above ambient, K (drives the viscous-friction drift).
    pub fn motor_rise_k(&self) -> f64 {
        self.motor_c - self.config.ambient_c
    }
}
