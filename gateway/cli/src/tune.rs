//! `gateway tune [--velocity RAD_S] [--ladder K,K,…]`: the paper's K_μ rule.

use anyhow::bail;
use canjoint_gateway::experiment::{DEFAULT_LADDER_PER_S, tune};
use clap::Args;
use serde_json::json;

use crate::args::Cli;
use crate::experiment::{
    ExperimentArgs, bench_with, check_duration, check_range, multi_run_checks, one_joint,
    parameters_json,
};

/// Arguments of `tune`.
#[derive(Debug, Clone, Args)]
pub struct TuneArgs {
    /// Velocity of the test step, rad/s.
    #[arg(long, default_value_t = 0.1, allow_negative_numbers = true)]
    pub velocity: f64,
    /// Length of each step run, s.
    #[arg(long, default_value_t = 2.0)]
    pub duration: f64,
    /// The K_μ ladder in 1/s, ascending, comma separated.
    #[arg(long, value_delimiter = ',', default_values_t = DEFAULT_LADDER_PER_S.to_vec())]
    pub ladder: Vec<f64>,
    #[command(flatten)]
    pub exp: ExperimentArgs,
}

/// Run the ladder and report the choice.
pub fn run(cli: &Cli, args: &TuneArgs) -> anyhow::Result<()> {
    multi_run_checks(&args.exp, "tune")?;
    if !args.velocity.is_finite() || args.velocity == 0.0 {
        bail!(
            "--velocity {}: must be a non-zero velocity in rad/s",
            args.velocity
        );
    }
    check_duration("--duration", args.duration, 60.0)?;
    if args.duration <= 0.2 {
        bail!("--duration {}: must be longer than 0.2 s", args.duration);
    }
    if args.ladder.is_empty() || args.ladder.len() > 100 {
        bail!("--ladder: give 1 to 100 values of K_μ");
    }
    for &k in &args.ladder {
        check_range("--ladder", k, 1e-3, 1e6, "1/s")?;
    }
    if args.ladder.windows(2).any(|w| w[1] <= w[0]) {
        bail!("--ladder {:?}: must be strictly ascending", args.ladder);
    }
    let config = cli.config()?;
    one_joint(cli, &config, "tune")?;
    let bench = bench_with(cli, &args.exp, config, true)?;
    let quiet = args.exp.quiet;
    let report = tune(
        &bench,
        &args.ladder,
        args.velocity,
        args.duration,
        &mut |i, n, label| {
            if !quiet {
                eprintln!("tune {i}/{n}: {label}");
            }
        },
    )?;
    if args.exp.json {
        let out = json!({ "command": "tune", "parameters": parameters_json(&bench, &args.exp), "result": report });
        outln!("{out}");
    } else {
        outln!(
            "K_μ ladder, velocity step {} rad/s, observer compensation:",
            report.step_velocity_rad_s
        );
        outln!(
            "{:>8} {:>7} {:>10} {:>12} {:>12} {:>11}",
            "K_μ 1/s",
            "K_μ·T",
            "rise ms",
            "noise N·m",
            "level N·m",
            "admissible"
        );
        for r in &report.ladder {
            outln!(
                "{:>8} {:>7.3} {:>10} {:>12.4} {:>12.3} {:>11}",
                r.k_mu_per_s,
                r.k_mu_t,
                r.rise_time_s
                    .map_or("-".to_owned(), |s| format!("{:.1}", s * 1e3)),
                r.estimate_noise_nm,
                r.friction_level_nm,
                if r.admissible { "yes" } else { "no" }
            );
        }
        outln!(
            "chosen K_μ = {} 1/s: {}",
            report.chosen_k_mu_per_s,
            report.reason
        );
    }
    Ok(())
}
