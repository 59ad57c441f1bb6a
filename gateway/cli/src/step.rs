//! `gateway step --velocity RAD_S [--duration S] [--ramp S]`: a velocity step from rest,
//! tracked as the position ramp q_d = ∫v_d dt with the inverse-dynamics law.

use anyhow::bail;
use canjoint_gateway::experiment::{RunMetrics, step_metrics};
use canjoint_gateway::metrics::StepMetrics;
use canjoint_gateway::trajectory::Trajectory;
use canjoint_protocol::Shortest;
use clap::Args;
use serde_json::json;

use crate::args::Cli;
use crate::experiment::{
    ExperimentArgs, Report, check_experiment_duration, check_trajectory, run_single,
};

/// Arguments of `step`.
#[derive(Debug, Clone, Args)]
pub struct StepArgs {
    /// Target velocity at the link, rad/s.
    #[arg(long, allow_negative_numbers = true)]
    pub velocity: f64,
    /// Run length, s.
    #[arg(long, default_value_t = 3.0)]
    pub duration: f64,
    /// Ramp the velocity reference over this many seconds (0 = ideal step).
    #[arg(long, default_value_t = 0.0)]
    pub ramp: f64,
    #[command(flatten)]
    pub exp: ExperimentArgs,
}

/// Run the step and report.
pub fn run(cli: &Cli, args: &StepArgs) -> anyhow::Result<()> {
    let trajectory = Trajectory::VelocityStep {
        vel_rad_s: args.velocity,
        ramp_s: args.ramp,
        start_s: 0.0,
    };
    check_trajectory(
        &trajectory,
        &[("vel_rad_s", "--velocity"), ("ramp_s", "--ramp")],
    )?;
    check_experiment_duration(args.duration)?;
    if args.ramp >= args.duration {
        bail!(
            "--ramp {}: must be shorter than --duration",
            Shortest(args.ramp)
        );
    }
    let label = format!("step {} rad/s", args.velocity);
    run_single(cli, &args.exp, label, trajectory, args.duration)?.report(
        &args.exp,
        |rows, k_mu_per_s| step_metrics(rows, args.velocity, k_mu_per_s),
        Report {
            command: "step",
            title: format!(
                "velocity step {} rad/s, compensation {}",
                args.velocity,
                args.exp.compensation.as_str()
            ),
            heading: format!("step {} rad/s for {} s", args.velocity, args.duration),
            params: vec![
                ("velocity_rad_s", json!(args.velocity)),
                ("duration_s", json!(args.duration)),
                ("ramp_s", json!(args.ramp)),
            ],
            print: print_step_metrics,
        },
    )
}

/// The text lines of a step's metrics (one joint).
pub fn print_step_metrics(metrics: &RunMetrics<StepMetrics>) {
    let ms = |v: Option<f64>| v.map_or("not reached".to_owned(), |s| format!("{:.1} ms", s * 1e3));
    let m = &metrics.motion;
    outln!(
        "  rise time 10–90 %: {}   t90: {}   settling 2 %: {}   overshoot: {:.1} %",
        ms(m.rise_time_s),
        ms(m.t90_s),
        ms(m.settling_time_s),
        m.overshoot_pct
    );
    outln!(
        "  RMS velocity error: {:.5} rad/s (steady state {:.5})   RMS position error: {:.6} rad",
        m.rms_vel_error_rad_s,
        m.steady_rms_vel_error_rad_s,
        m.rms_pos_error_rad
    );
    if let Some(f) = metrics.observer_friction {
        outln!(
            "  friction estimate vs plant truth: RMSE {:.3} N·m ({:.1} % of RMS τ_f)",
            f.rmse_nm,
            100.0 * f.normalised
        );
    }
}
