//! Step and sine over a bus against a separately running sim-node, compared with the same
//! experiment on the in-process bus (`--bus sim`, virtual time, same code path), and the
//! bus run's candump log checked as a session.
//!
//! Tolerances, from runs of the debug binaries over socketcand on this project's 2-core
//! machine while other builds kept both cores busy (bus / in-process ratios measured):
//! - step rise time (ODrive profiles): 0.80–1.06; allowed 0.6–1.4 (±40 %). A 10 Hz loop rises
//!   in ≈ 10 cycles, so one late or missed cycle moves it by ≈ 10 %.
//! - RMS position error (step and sine, all protocols): 0.93–2.6 (2.6 with MIT at 25 %
//!   missed cycles); allowed 1/3–3.
//! - control cycles run: ≥ 75 % of nominal (MIT, whose every cycle waits for a round trip to
//!   the node); allowed ≥ 70 %.
//! - streams over the run: torque commands and feedback ≥ 800 per s (≈ 1 kHz less the missed
//!   cycles); at most 1100 torque commands per s for ODrive and 2200 for MIT, which re-sends
//!   its last command as the poll for each cycle's reply.
//!
//! The RMS velocity error is not compared: over the bus it is 2.1–2.5 times the in-process
//! one even with under 1 % missed cycles (up to 3.4 times under heavy load), while the
//! position error stays within a few per cent.

use crate::gateway::Gateway;
use crate::process::{Scratch, exclusive};
use crate::sim_node::{SimNode, Transport};
use crate::{Protocol, build_binaries};

use super::session_log::{assert_safe_stop, assert_startup, streaming};
use super::{NODE, RATE_HZ, assert_records_complete, run_limit};

/// Allowed bus / in-process ratio of the step rise time.
const RISE_TIME_RATIO: (f64, f64) = (0.6, 1.4);
/// Allowed bus / in-process ratio of the RMS position error.
const RMS_POS_ERROR_RATIO: (f64, f64) = (1.0 / 3.0, 3.0);
/// Fewest control cycles, as a fraction of rate × duration.
const MIN_CYCLE_FRACTION: f64 = 0.7;
/// Fewest torque commands and feedback frames per second of streaming.
const MIN_STREAM_PER_S: f64 = 800.0;

/// A tracking experiment of the gateway.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Experiment {
    /// `step --velocity V --duration D`.
    Step {
        velocity_rad_s: f64,
        duration_s: f64,
    },
    /// `sine --amplitude A --frequency F --duration D`.
    Sine {
        amplitude_rad: f64,
        frequency_hz: f64,
        duration_s: f64,
    },
}

impl Experiment {
    fn args(&self) -> Vec<String> {
        match *self {
            Experiment::Step {
                velocity_rad_s,
                duration_s,
            } => vec![
                "step".into(),
                "--velocity".into(),
                velocity_rad_s.to_string(),
                "--duration".into(),
                duration_s.to_string(),
            ],
            Experiment::Sine {
                amplitude_rad,
                frequency_hz,
                duration_s,
            } => vec![
                "sine".into(),
                "--amplitude".into(),
                amplitude_rad.to_string(),
                "--frequency".into(),
                frequency_hz.to_string(),
                "--duration".into(),
                duration_s.to_string(),
            ],
        }
    }

    fn duration_s(&self) -> f64 {
        match *self {
            Experiment::Step { duration_s, .. } | Experiment::Sine { duration_s, .. } => duration_s,
        }
    }

    fn name(&self) -> &'static str {
        match self {
            Experiment::Step { .. } => "step",
            Experiment::Sine { .. } => "sine",
        }
    }
}

fn assert_ratio(what: &str, bus: f64, in_process: f64, (low, high): (f64, f64)) {
    let ratio = bus / in_process;
    assert!(
        (low..=high).contains(&ratio),
        "{what}: {bus} over the bus, {in_process} in-process: ratio {ratio:.2} outside {low:.2}..={high:.2}"
    );
}

/// Runs `experiment` in-process and over `transport` against a sim-node of `protocol`; checks
/// that the quality matches within the stated tolerances, that the records are complete and
/// that the candump log shows the start-up, the streams and the safe stop.
pub fn matches_in_process(transport: &Transport, protocol: Protocol, experiment: Experiment) {
    let _slot = exclusive();
    build_binaries();
    let scratch = Scratch::new(&format!("{}-{}", protocol.cli_name(), experiment.name()));
    let args = experiment.args();
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let limit = run_limit(experiment.duration_s());

    let reference = Gateway::new("sim", protocol, NODE, &args, &scratch, "in-process").run(limit);
    reference.assert_exit(0);
    let node = SimNode::start(transport, protocol, NODE, &[], &scratch);
    let run = Gateway::new(node.bus(), protocol, NODE, &args, &scratch, "bus").run(limit);
    drop(node);
    run.assert_exit(0);
    eprintln!(
        "{} {} over {transport:?}: metrics {} timing {}; in-process metrics {}",
        protocol.cli_name(),
        experiment.name(),
        run.json()["metrics"],
        run.json()["timing"],
        reference.json()["metrics"]
    );

    if matches!(experiment, Experiment::Step { .. }) && !protocol.is_mit_mode() {
        let key = "rise_time_s";
        assert_ratio(key, run.metric(key), reference.metric(key), RISE_TIME_RATIO);
    }
    let key = "rms_pos_error_rad";
    assert_ratio(
        key,
        run.metric(key),
        reference.metric(key),
        RMS_POS_ERROR_RATIO,
    );
    let nominal_cycles = RATE_HZ * experiment.duration_s();
    assert!(
        run.timing("cycles") >= MIN_CYCLE_FRACTION * nominal_cycles,
        "{} of {nominal_cycles} cycles",
        run.timing("cycles")
    );

    let records = assert_records_complete(&run, protocol);
    assert_startup(protocol, &records.events);
    let streams = streaming(&records.events);
    let max_torque_per_s = if protocol.is_mit_mode() {
        2200.0
    } else {
        1100.0
    };
    assert!(
        (MIN_STREAM_PER_S..=max_torque_per_s).contains(&streams.torque_per_s)
            && streams.feedback_per_s >= MIN_STREAM_PER_S,
        "streams: {streams:?}"
    );
    assert!(
        streams.span_s > 0.9 * experiment.duration_s(),
        "torque streamed for {} s only",
        streams.span_s
    );
    assert_safe_stop(&records.events);
}
