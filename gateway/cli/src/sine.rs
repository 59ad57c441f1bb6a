//! `gateway sine --amplitude RAD --frequency HZ [--duration S]`: position sinusoid tracking,
//! q_d = A·sin 2πft (velocity amplitude 2πfA). Metrics skip the first second.

use anyhow::bail;
use canjoint_gateway::experiment::{RunMetrics, tracking_metrics};
use canjoint_gateway::metrics::TrackingMetrics;
use canjoint_gateway::trajectory::Trajectory;
use canjoint_protocol::Shortest;
use clap::Args;
use serde_json::json;

use crate::args::Cli;
use crate::experiment::{
    ExperimentArgs, Single, check_experiment_duration, finish, heading_tail, parameters_json,
    per_node, print_per_node, print_run_json, run_single, timing_line,
};

/// Start of the run the metrics skip, s (the paper's sinusoid experiments).
pub const SKIP_S: f64 = 1.0;

/// Arguments of `sine`.
#[derive(Debug, Clone, Args)]
pub struct SineArgs {
    /// Position amplitude at the link, rad.
    #[arg(long)]
    pub amplitude: f64,
    /// Frequency, Hz.
    #[arg(long)]
    pub frequency: f64,
    /// Run length, s.
    #[arg(long, default_value_t = 6.0)]
    pub duration: f64,
    #[command(flatten)]
    pub exp: ExperimentArgs,
}

/// Run the sinusoid and report.
pub fn run(cli: &Cli, args: &SineArgs) -> anyhow::Result<()> {
    if !(args.amplitude.is_finite() && args.amplitude > 0.0) {
        bail!(
            "--amplitude {}: must be an angle in rad > 0",
            Shortest(args.amplitude)
        );
    }
    if !(args.frequency.is_finite() && args.frequency > 0.0) {
        bail!(
            "--frequency {}: must be a frequency in Hz > 0",
            Shortest(args.frequency)
        );
    }
    check_experiment_duration(args.duration)?;
    if args.duration <= SKIP_S {
        bail!(
            "--duration {}: must be longer than the {SKIP_S} s the metrics skip",
            Shortest(args.duration)
        );
    }
    let Single {
        bench,
        k_mu_per_s,
        result,
        outputs,
    } = run_single(
        cli,
        &args.exp,
        format!("sine {} rad at {} Hz", args.amplitude, args.frequency),
        Trajectory::Sine {
            amplitude_rad: args.amplitude,
            frequency_hz: args.frequency,
        },
        args.duration,
    )?;
    let metrics = per_node(&bench, &result, |rows| {
        tracking_metrics(rows, SKIP_S, k_mu_per_s)
    });
    let title = format!(
        "sinusoid {} rad at {} Hz, compensation {}",
        args.amplitude,
        args.frequency,
        args.exp.compensation.as_str()
    );
    outputs.finish(&title, &result.rows)?;
    if args.exp.json {
        let mut params = parameters_json(&bench, &args.exp);
        params["amplitude_rad"] = json!(args.amplitude);
        params["frequency_hz"] = json!(args.frequency);
        params["peak_velocity_rad_s"] =
            json!(2.0 * std::f64::consts::PI * args.frequency * args.amplitude);
        params["duration_s"] = json!(args.duration);
        print_run_json("sine", params, &metrics, &result);
    } else {
        outln!(
            "sine {} rad at {} Hz (peak {:.3} rad/s) for {} s {}",
            args.amplitude,
            args.frequency,
            2.0 * std::f64::consts::PI * args.frequency * args.amplitude,
            args.duration,
            heading_tail(&bench, &args.exp, k_mu_per_s)
        );
        print_per_node(&metrics, print_tracking_metrics);
        outln!("  {}", timing_line(&result));
    }
    finish(&result)
}

/// The text lines of a sinusoid's metrics (one joint).
pub fn print_tracking_metrics(metrics: &RunMetrics<TrackingMetrics>) {
    outln!(
        "  after {SKIP_S} s: RMS velocity error {:.5} rad/s   RMS position error {:.6} rad   max |position error| {:.6} rad",
        metrics.motion.rms_vel_error_rad_s,
        metrics.motion.rms_pos_error_rad,
        metrics.motion.max_abs_pos_error_rad
    );
    if let (Some(f), Some(c)) = (metrics.observer_friction, metrics.compensation_friction) {
        outln!(
            "  friction estimate vs plant truth: RMSE {:.3} N·m ({:.1} % of RMS τ_f), {:.3} N·m within ±50 ms of reversals; applied compensation RMSE {:.3} N·m",
            f.rmse_nm,
            100.0 * f.normalised,
            f.rmse_near_reversals_nm,
            c.rmse_nm
        );
    }
}
