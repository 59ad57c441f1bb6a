//! The multi-process checks: the real `gateway` against the real `sim-node`, each check
//! written once for any [`Transport`](crate::sim_node::Transport) so that the socketcand
//! tests and the `vcan_tests` variants run the same code.
//!
//! [`quality`]: step and sine over the bus match the in-process run; the run's candump log
//! shows the start-up, the 1 kHz streams and the safe stop ([`session_log`]).
//! [`faults`]: killed node, dropped frames, error heartbeat, silent node, Ctrl-C.
//! [`bringup`]: `clear` names the errors it cleared.
//! [`parameters`]: `param` and `config backup|restore` by endpoint name.

pub mod bringup;
pub mod faults;
pub mod parameters;
pub mod quality;
pub mod session_log;

use std::time::Duration;

use crate::Protocol;
use crate::gateway::Finished;
use crate::records::{Csv, Logged, check_time_order, read_candump, read_csv};
use session_log::{Event, Step};

/// The node id used throughout (not the default 0, and valid for ODrive and MIT alike).
pub const NODE: u8 = 3;

/// Control rate of every run, Hz (the gateway's default).
pub const RATE_HZ: f64 = 1000.0;

/// Time a run may take beyond its nominal length before it counts as hung: start-up
/// (≈ 0.2 s: a heartbeat period or two) plus a wide margin for a loaded machine.
pub fn run_limit(duration_s: f64) -> Duration {
    Duration::from_secs_f64(duration_s + 15.0)
}

/// Largest gap allowed between the last CSV row and the last torque command of the candump
/// log beyond the run's oldest sample (both are written every cycle, so a complete pair agrees
/// to a cycle or two; the CSV is in the samples' bus time and the log in send time, which a
/// sample that arrived late, after a stall of the machine, puts further apart).
const RECORDS_AGREE_S: f64 = 0.02;

/// A run's records, read back and checked by [`assert_records_complete`].
#[derive(Debug)]
pub struct Records {
    pub csv: Csv,
    pub log: Vec<Logged>,
    /// The log as session events of [`NODE`].
    pub events: Vec<Event>,
}

/// Checks that the run's records are complete: the CSV parses to its last line and has one row
/// per control cycle of the JSON report, the candump log parses to its last line with its
/// timestamps in non-decreasing order, and the two end together (the CSV's last row is as far
/// into the run as the log's last torque command).
pub fn assert_records_complete(run: &Finished, protocol: Protocol) -> Records {
    let csv = read_csv(&run.record);
    let log = read_candump(&run.candump);
    if let Err(e) = check_time_order(&log) {
        panic!("candump log {}: {e}", run.candump.display());
    }
    let events = session_log::events(protocol, NODE, &log);
    assert_eq!(
        csv.rows.len() as f64,
        run.timing("cycles"),
        "CSV rows vs control cycles in the JSON"
    );
    let csv_end_s = csv.column("t_s").last().copied().unwrap_or(0.0);
    let torque_times: Vec<f64> = events
        .iter()
        .filter(|e| e.step == Step::Torque { zero: false })
        .map(|e| e.t_s)
        .collect();
    if let (Some(first), Some(last)) = (torque_times.first(), torque_times.last()) {
        let log_end_s = last - first;
        let timing = &run.json()["timing"];
        let late_s = 1e-6
            * (timing["feedback_age"]["max_us"].as_f64().unwrap_or(0.0)
                + timing["feedback_to_command_latency"]["max_us"]
                    .as_f64()
                    .unwrap_or(0.0));
        assert!(
            (csv_end_s - log_end_s).abs() < RECORDS_AGREE_S + late_s,
            "the CSV ends at {csv_end_s:.4} s, the candump log's torque stream at {log_end_s:.4} s \
             (the oldest sample was {:.1} ms old when sent)",
            late_s * 1e3
        );
    }
    Records { csv, log, events }
}
