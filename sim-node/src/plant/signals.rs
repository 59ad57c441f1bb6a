//! What a drive measures ([`Sensors`]) and what really happened ([`Truth`], for scoring).

use std::io::{self, Write};

use canjoint_protocol::Shortest;
use serde::Serialize;

/// The drive's measurements, sampled at the last sub-step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sensors {
    /// Plant time, s.
    pub t_s: f64,
    /// Motor-shaft angle, rad, multi-turn, quantised to `sensors.encoder_bits` per motor turn.
    pub motor_pos_rad: f64,
    /// Motor-shaft velocity from the drive's PLL on the quantised angle, rad/s.
    pub motor_vel_rad_s: f64,
    /// Link angle, rad: the link encoder (elastic joint) or, rigid, the motor encoder's reading / N.
    pub link_pos_rad: f64,
    /// Link velocity, rad/s: PLL on the link encoder (elastic) or motor PLL / N (rigid).
    pub link_vel_rad_s: f64,
    /// Measured q-axis current (true current + Gaussian noise drawn once per `step` call), A.
    pub iq_measured_a: f64,
    /// Current setpoint after the ±I_max clamp, A.
    pub iq_setpoint_a: f64,
    /// Motor (winding and gear) temperature from the lumped thermal model, °C.
    pub motor_temperature_c: f64,
    /// Power-stage (FET) temperature from the lumped thermal model, °C.
    pub fet_temperature_c: f64,
    /// DC bus voltage, V: the configured `motor.bus_voltage_v` (an ideal supply).
    pub bus_voltage_v: f64,
    /// DC bus current (mechanical + copper + FET power over bus voltage; negative when regenerating), A.
    pub bus_current_a: f64,
}

/// Ground truth, link side, at the last sub-step.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Truth {
    /// Plant time, s.
    pub t_s: f64,
    /// Link angle `q`, rad.
    pub q_rad: f64,
    /// Link velocity `q̇`, rad/s.
    pub qd_rad_s: f64,
    /// Motor angle reflected to the link `θ = θ_motor/N`, rad (equals `q` for a rigid joint).
    pub theta_rad: f64,
    /// Motor velocity reflected to the link `θ̇ = θ̇_motor/N`, rad/s (equals `q̇` for a rigid joint).
    pub theta_dot_rad_s: f64,
    /// True q-axis current, A.
    pub iq_a: f64,
    /// Motor torque at the link `η·N·K_t·i_q`, N·m.
    pub tau_m_nm: f64,
    /// Motor-side (LuGre) friction at the link, N·m.
    pub tau_f_motor_nm: f64,
    /// Link-side friction, N·m.
    pub tau_f_link_nm: f64,
    /// `τ_f = τ_fm + τ_fl`: what the total-momentum observer estimates, N·m.
    pub tau_f_total_nm: f64,
    /// Payload mass in force, kg (`joint.payload_kg`, or the last [`super::Plant::set_payload_kg`]).
    pub payload_kg: f64,
    /// External torque on the link, N·m: the disturbance profile, a torque set from outside
    /// and the wall's (`[contact]`) together.
    pub tau_external_nm: f64,
}

impl Truth {
    /// Header of the `--truth FILE.csv` table (no line end); [`Truth::write_csv_row`] writes its rows.
    pub const CSV_HEADER: &'static str = "t_s,q_rad,qd_rad_s,theta_dot_rad_s,iq_a,tau_m_nm,tau_f_motor_nm,tau_f_link_nm,tau_f_total_nm,payload_kg,tau_external_nm";

    /// Writes one row matching [`Truth::CSV_HEADER`], ending in `\n` (shortest round-trip floats,
    /// scientific beyond everyday magnitudes: [`Shortest`]).
    pub fn write_csv_row(&self, out: &mut impl Write) -> io::Result<()> {
        writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{}",
            Shortest(self.t_s),
            Shortest(self.q_rad),
            Shortest(self.qd_rad_s),
            Shortest(self.theta_dot_rad_s),
            Shortest(self.iq_a),
            Shortest(self.tau_m_nm),
            Shortest(self.tau_f_motor_nm),
            Shortest(self.tau_f_link_nm),
            Shortest(self.tau_f_total_nm),
            Shortest(self.payload_kg),
            Shortest(self.tau_external_nm)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_truth_row_of_tiny_and_huge_values_stays_short_and_reads_back() {
        let truth = Truth {
            t_s: 1.5,
            tau_f_total_nm: 4.4e-300,
            qd_rad_s: -1e300,
            ..Truth::default()
        };
        let mut row = Vec::new();
        truth.write_csv_row(&mut row).unwrap();
        let row = String::from_utf8(row).unwrap();
        assert!(row.len() < 80, "{row}");
        let values: Vec<f64> = row.trim().split(',').map(|v| v.parse().unwrap()).collect();
        assert_eq!(values[0], 1.5);
        assert_eq!(values[2], -1e300);
        assert_eq!(values[8], 4.4e-300);
    }
}
