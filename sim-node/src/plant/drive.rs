//! The drive's side of a joint: current loop, encoders and velocity estimator.

use std::f64::consts::TAU;

/// First-order current loop: `i_q` follows the clamped setpoint with time constant `τ`,
/// integrated exactly for a setpoint held over the sub-step.
#[derive(Debug, Clone)]
pub struct CurrentLoop {
    max_a: f64,
    decay: f64,
    setpoint_a: f64,
    iq_a: f64,
}

impl CurrentLoop {
    /// `tau_s = 0` gives an ideal loop (`i_q` equals the setpoint after one sub-step).
    pub fn new(max_a: f64, tau_s: f64, h_s: f64) -> Self {
        let decay = if tau_s > 0.0 {
            (-h_s / tau_s).exp()
        } else {
            0.0
        };
        CurrentLoop {
            max_a,
            decay,
            setpoint_a: 0.0,
            iq_a: 0.0,
        }
    }

    /// Sets the q-axis setpoint, clamped to ±I_max; a non-finite command is taken as 0 A.
    pub fn set_command_a(&mut self, current_a: f64) {
        self.setpoint_a = if current_a.is_finite() {
            current_a.clamp(-self.max_a, self.max_a)
        } else {
            0.0
        };
    }

    pub fn step(&mut self) {
        self.iq_a = self.setpoint_a + (self.iq_a - self.setpoint_a) * self.decay;
    }

    pub fn setpoint_a(&self) -> f64 {
        self.setpoint_a
    }

    pub fn iq_a(&self) -> f64 {
        self.iq_a
    }
}

/// An incremental encoder read as a multi-turn angle: `floor(angle/LSB)·LSB`.
#[derive(Debug, Clone, Copy)]
pub struct Encoder {
    lsb_rad: f64,
}

impl Encoder {
    pub fn new(bits_per_turn: u32) -> Self {
        Encoder {
            lsb_rad: TAU / 2f64.powi(bits_per_turn as i32),
        }
    }

    pub fn read_rad(&self, angle_rad: f64) -> f64 {
        (angle_rad / self.lsb_rad).floor() * self.lsb_rad
    }
}

/// ODrive-style tracking loop on the quantised angle: a critically damped PLL with
/// `k_p = 2ω`, `k_i = ω²` (double pole at −ω), run at every sub-step:
/// `x̂ += h·v̂; e = x_meas − x̂; x̂ += h·k_p·e; v̂ += h·k_i·e`.
#[derive(Debug, Clone)]
pub struct VelocityPll {
    bandwidth_hz: f64,
    kp_per_s: f64,
    ki_per_s2: f64,
    pos_rad: f64,
    vel_rad_s: f64,
}

/// Largest `ω·h` of the PLL, its bandwidth in rad/s times its update's period: beyond it the
/// discrete loop is far from the continuous one it stands for, and near 1 it is unstable.
pub const MAX_PLL_OMEGA_H: f64 = 0.5;

impl VelocityPll {
    pub fn new(bandwidth_hz: f64) -> Self {
        let mut pll = VelocityPll {
            bandwidth_hz,
            kp_per_s: 0.0,
            ki_per_s2: 0.0,
            pos_rad: 0.0,
            vel_rad_s: 0.0,
        };
        pll.set_gains(bandwidth_hz);
        pll
    }

    fn set_gains(&mut self, bandwidth_hz: f64) {
        let omega = TAU * bandwidth_hz;
        self.bandwidth_hz = bandwidth_hz;
        self.kp_per_s = 2.0 * omega;
        self.ki_per_s2 = omega * omega;
    }

    /// The bandwidth, Hz.
    pub fn bandwidth_hz(&self) -> f64 {
        self.bandwidth_hz
    }

    /// Retunes the loop to `bandwidth_hz` as it runs (its estimates kept), if that is finite,
    /// > 0 and within [`MAX_PLL_OMEGA_H`] at updates of `h_s`; returns whether it did.
    pub fn set_bandwidth_hz(&mut self, bandwidth_hz: f64, h_s: f64) -> bool {
        let fits = bandwidth_hz.is_finite()
            && bandwidth_hz > 0.0
            && TAU * bandwidth_hz * h_s <= MAX_PLL_OMEGA_H;
        if fits {
            self.set_gains(bandwidth_hz);
        }
        fits
    }

    /// Locks onto `pos_rad` at rest.
    pub fn reset(&mut self, pos_rad: f64, vel_rad_s: f64) {
        self.pos_rad = pos_rad;
        self.vel_rad_s = vel_rad_s;
    }

    pub fn update(&mut self, measured_rad: f64, h_s: f64) {
        self.pos_rad += h_s * self.vel_rad_s;
        let error_rad = measured_rad - self.pos_rad;
        self.pos_rad += h_s * self.kp_per_s * error_rad;
        self.vel_rad_s += h_s * self.ki_per_s2 * error_rad;
    }

    pub fn vel_rad_s(&self) -> f64 {
        self.vel_rad_s
    }
}
