//! Per-cycle records: the CSV written by `--record FILE.csv`, one row per control cycle,
//! units in the header.

use std::path::Path;

use serde::Serialize;

/// One control cycle, link side. NaN marks a value the bus or protocol does not provide
/// (ground truth off the embedded sim, measured current in MIT mode).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CycleRow {
    /// Node (motor) id of the joint.
    pub node: u8,
    /// Time since the trajectory started, s.
    pub t_s: f64,
    /// Desired position relative to the start, rad.
    pub q_ref_rad: f64,
    /// Desired velocity, rad/s.
    pub qd_ref_rad_s: f64,
    /// Measured position relative to the start, rad.
    pub q_rad: f64,
    /// Measured velocity (the drive's estimate), rad/s.
    pub qd_rad_s: f64,
    /// Measured q-axis current, A.
    pub iq_measured_a: f64,
    /// Motor torque from the measured current, N·m.
    pub tau_m_nm: f64,
    /// Commanded torque before the current clamp, N·m.
    pub tau_cmd_nm: f64,
    /// Commanded current after the clamp, A.
    pub current_cmd_a: f64,
    /// Whether the current command was clamped.
    pub saturated: bool,
    /// The observer's friction estimate r, N·m.
    pub friction_est_nm: f64,
    /// The friction compensation added to the command, N·m.
    pub friction_comp_nm: f64,
    /// The Coulomb + viscous model's friction at the measured velocity (when a model is
    /// configured): the baseline estimator, scored on the same motion as the observer, N·m.
    pub friction_model_nm: f64,
    /// The plant's true total friction (embedded sim only), N·m.
    pub friction_true_nm: f64,
    /// The plant's true velocity (embedded sim only), rad/s.
    pub qd_true_rad_s: f64,
}

/// Write `rows` to `path` as CSV with a header row.
pub fn write_csv(path: &Path, rows: &[CycleRow]) -> Result<(), csv::Error> {
    let mut writer = csv::Writer::from_path(path)?;
    for row in rows {
        writer.serialize(row)?;
    }
    writer.flush()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_carries_units_and_rows_are_complete() {
        let dir = std::env::temp_dir().join(format!("canjoint-record-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.csv");
        let row = CycleRow {
            node: 1,
            t_s: 0.001,
            q_ref_rad: 0.0,
            qd_ref_rad_s: 0.1,
            q_rad: 0.0,
            qd_rad_s: 0.05,
            iq_measured_a: 1.0,
            tau_m_nm: 4.5,
            tau_cmd_nm: 4.6,
            current_cmd_a: 1.02,
            saturated: false,
            friction_est_nm: 2.0,
            friction_comp_nm: 2.0,
            friction_model_nm: 2.05,
            friction_true_nm: 2.1,
            qd_true_rad_s: 0.05,
        };
        write_csv(&path, &[row, row]).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let mut lines = text.lines();
        assert_eq!(
            lines.next().unwrap(),
            "node,t_s,q_ref_rad,qd_ref_rad_s,q_rad,qd_rad_s,iq_measured_a,tau_m_nm,tau_cmd_nm,current_cmd_a,saturated,friction_est_nm,friction_comp_nm,friction_model_nm,friction_true_nm,qd_true_rad_s"
        );
        assert_eq!(lines.count(), 2);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
