//! `gateway calibrate`: runs an ODrive calibration procedure on each drive in turn
//! (FULL_CALIBRATION_SEQUENCE unless `--procedure` names another), shows each phase on stderr
//! as the drive enters it, waits until the drive is back in IDLE and reports the outcome: fw
//! 0.6's procedure result, or the errors (fw 0.5: with the motor error word). A failed
//! calibration exits 2. Ctrl-C or `--timeout` ends the procedure with an IDLE request.

use canjoint_gateway::bus::{Bus, listen};
use canjoint_gateway::rig::Bench;
use canjoint_gateway::session::{CalibrationReport, DriveCalibration};
use canjoint_protocol::odrive::AxisState;
use clap::Args;

use crate::args::Cli;
use crate::exit::ExitError;
use crate::experiment::{check_duration, odrive_profile_of, prepared_bench};

/// Arguments of `calibrate`.
#[derive(Debug, Clone, Args)]
pub struct CalibrateArgs {
    /// The procedure, an axis state: FULL_CALIBRATION_SEQUENCE, MOTOR_CALIBRATION,
    /// ENCODER_OFFSET_CALIBRATION, ENCODER_INDEX_SEARCH, ENCODER_DIR_FIND,
    /// ENCODER_HALL_POLARITY_CALIBRATION, ENCODER_HALL_PHASE_CALIBRATION or (fw 0.6)
    /// ANTICOGGING_CALIBRATION.
    #[arg(long, default_value = "FULL_CALIBRATION_SEQUENCE")]
    pub procedure: AxisState,
    /// How long each drive's procedure may take, s (at most 600; a real full calibration
    /// takes 10–30 s).
    #[arg(long, default_value_t = 60.0)]
    pub timeout: f64,
    /// Print one JSON object per node instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Calibrate and report.
pub fn run(cli: &Cli, args: &CalibrateArgs) -> anyhow::Result<()> {
    check_duration("--timeout", args.timeout, 600.0)?;
    let bench = prepared_bench(cli, canjoint_gateway::rig::Sends::Commands)?;
    let (mut bus, _probe) = bench.open_bus(None)?;
    let mut failed = Vec::new();
    for &node in &bench.node_ids {
        let report = calibrate(&bench, bus.as_mut(), node, args)?;
        if args.json {
            outln!("{}", serde_json::to_string(&report)?);
        } else {
            print_text(&report);
        }
        if let Some(reason) = &report.reason {
            failed.push(format!("node {node}: {reason}"));
        }
    }
    if !failed.is_empty() {
        return Err(ExitError {
            code: 2,
            message: format!("calibration failed: {}", failed.join("; ")),
        }
        .into());
    }
    Ok(())
}

/// Runs the procedure on one node and follows it to its end; an interrupted or timed-out
/// procedure is ended with an IDLE request.
fn calibrate(
    bench: &Bench,
    bus: &mut dyn Bus,
    node: u8,
    args: &CalibrateArgs,
) -> anyhow::Result<CalibrationReport> {
    let profile = odrive_profile_of(bench, node, "calibrate", "no calibration over CAN")?;
    let mut calibration = DriveCalibration::new(profile, node, args.procedure)
        .map_err(|e| anyhow::anyhow!("--procedure {}: {e}", args.procedure))?;
    let start_s = bus.now_s();
    bus.send(&calibration.request(start_s)?)?;
    if !args.json {
        eprintln!("node {node}: {} requested", args.procedure);
    }
    let rtr = bus.carries_remote_frames();
    let deadline_s = start_s + args.timeout;
    let ended = listen(
        bus,
        &bench.options.interrupt,
        node,
        deadline_s,
        |bus, timed| {
            if let Some(phase) = calibration.on_frame(&timed.frame, timed.t_s) {
                eprintln!("node {node}: {phase} ({:.1} s)", timed.t_s - start_s);
            }
            if let Some(ask) = calibration.follow_up(rtr) {
                bus.send(&ask?)?;
            }
            Ok::<_, anyhow::Error>(calibration.outcome())
        },
    );
    match ended {
        Ok(Some(report)) => Ok(report),
        Ok(None) => {
            bus.send(&calibration.abort_frame()?)?;
            let still = calibration
                .phase()
                .map_or("not started".to_owned(), |p| format!("still {p}"));
            Err(ExitError {
                code: 2,
                message: format!(
                    "node {node} on {}: {} not done within {} s ({still}); IDLE requested",
                    bus.bus_of(node),
                    args.procedure,
                    args.timeout
                ),
            }
            .into())
        }
        Err(e) => {
            // Interrupted (or the bus failed): end the procedure on the way out.
            let _ = calibration.abort_frame().map(|f| bus.send(&f));
            Err(e)
        }
    }
}

fn print_text(r: &CalibrationReport) {
    let phases: Vec<String> = r
        .phases
        .iter()
        .map(|p| format!("{} from {:.1} s", p.state, p.from_s))
        .collect();
    match &r.reason {
        None => outln!(
            "node {}: {} succeeded in {:.1} s ({}), {}",
            r.node,
            r.procedure,
            r.duration_s,
            phases.join(", "),
            r.axis_state
        ),
        Some(reason) => outln!(
            "node {}: {} failed after {:.1} s: {reason}",
            r.node,
            r.procedure,
            r.duration_s
        ),
    }
}
