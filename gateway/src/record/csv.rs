//! The CSV written by `--record FILE.csv`: one [`CycleRow`](super::CycleRow) per control cycle and joint,
//! units in the header, written by a [`RecordWriter`] thread as the run goes.

use std::fs::File;
use std::io::{self, BufWriter};

use super::cycle::CycleRecord;
use super::writer::{RecordWriter, Sink};

struct CsvSink(csv::Writer<BufWriter<File>>);

impl Sink<CycleRecord> for CsvSink {
    /// Writes the joints' rows; the cycle timing has no place in the CSV.
    fn write(&mut self, record: CycleRecord) -> io::Result<()> {
        match record {
            CycleRecord::Joint(row) => self.0.serialize(row).map_err(io::Error::other),
            CycleRecord::Timing(_) => Ok(()),
        }
    }

    fn flush(&mut self) -> io::Result<()> {
        self.0.flush()
    }
}

/// A CSV writer thread for `file` (already created: the caller checks the path before any
/// motion), with a header row; `what` names the record in errors.
pub fn csv_writer(file: File, what: &str, lossless: bool) -> io::Result<RecordWriter<CycleRecord>> {
    let sink = CsvSink(csv::Writer::from_writer(BufWriter::with_capacity(
        1 << 16,
        file,
    )));
    RecordWriter::spawn(what, sink, lossless)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::super::cycle::{CycleRow, TimingRow};
    use super::*;

    /// A row with a value in every field.
    pub(crate) fn sample_row(node: u8) -> CycleRow {
        CycleRow {
            node,
            t_s: 0.001,
            q_ref_rad: 0.0,
            qd_ref_rad_s: 0.1,
            q_rad: 0.0,
            qd_rad_s: 0.05,
            iq_measured_a: 1.0,
            tau_m_nm: 4.5,
            tau_cmd_nm: 4.6,
            torque_out_nm: 4.6,
            saturated: false,
            friction_est_nm: 2.0,
            friction_comp_nm: 2.0,
            friction_model_nm: 2.05,
            friction_true_nm: 2.1,
            qd_true_rad_s: 0.05,
            tau_ext_true_nm: 0.0,
            tau_ext_est_nm: -0.1,
            collision_excess_nm: -0.4,
            collision: false,
        }
    }

    #[test]
    fn header_carries_units_and_rows_are_complete() {
        let dir = std::env::temp_dir().join(format!("canjoint-record-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.csv");
        let row = sample_row(1);
        let writer = csv_writer(File::create(&path).unwrap(), "r.csv", true).unwrap();
        writer.push(CycleRecord::Joint(row));
        writer.push(CycleRecord::Timing(TimingRow::default()));
        writer.push(CycleRecord::Joint(row));
        writer.finish().unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let mut lines = text.lines();
        assert_eq!(
            lines.next().unwrap(),
            "node,t_s,q_ref_rad,qd_ref_rad_s,q_rad,qd_rad_s,iq_measured_a,tau_m_nm,tau_cmd_nm,torque_out_nm,saturated,friction_est_nm,friction_comp_nm,friction_model_nm,friction_true_nm,qd_true_rad_s,tau_ext_true_nm,tau_ext_est_nm,collision_excess_nm,collision"
        );
        assert_eq!(lines.count(), 2);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
