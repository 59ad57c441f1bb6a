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
    ExperimentArgs, Report, check_experiment_duration, check_trajectory, run_single,
};

/// Start of the run the metrics skip, s (the paper's sinusoid experiments).
pub use canjoint_gateway::experiment::SINE_SKIP_S as SKIP_S;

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
    let trajectory = Trajectory::Sine {
        amplitude_rad: args.amplitude,
        frequency_hz: args.frequency,
    };
    check_trajectory(
        &trajectory,
        &[
            ("amplitude_rad", "--amplitude"),
            ("frequency_hz", "--frequency"),
        ],
    )?;
    check_experiment_duration(args.duration)?;
    if args.duration <= SKIP_S {
        bail!(
            "--duration {}: must be longer than the {SKIP_S} s the metrics skip",
            Shortest(args.duration)
        );
    }
    let peak_vel_rad_s = trajectory.peaks().vel_rad_s;
    let label = format!("sine {} rad at {} Hz", args.amplitude, args.frequency);
    run_single(cli, &args.exp, label, trajectory, args.duration)?.report(
        &args.exp,
        |rows, k_mu_per_s| tracking_metrics(rows, SKIP_S, k_mu_per_s),
        Report {
            command: "sine",
            title: format!(
                "sinusoid {} rad at {} Hz, compensation {}",
                args.amplitude,
                args.frequency,
                args.exp.compensation.as_str()
            ),
            heading: format!(
                "sine {} rad at {} Hz (peak {peak_vel_rad_s:.3} rad/s) for {} s",
                args.amplitude, args.frequency, args.duration
            ),
            params: vec![
                ("amplitude_rad", json!(args.amplitude)),
                ("frequency_hz", json!(args.frequency)),
                ("peak_velocity_rad_s", json!(peak_vel_rad_s)),
                ("duration_s", json!(args.duration)),
            ],
            print: print_tracking_metrics,
        },
    )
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
