//! `gateway identify [--output FILE]`: Coulomb + viscous friction from velocity plateaus,
//! written as a `[friction_model]` config section that `--compensation model` reads, with the
//! external-torque estimate's noise (`[external_torque_noise]`) that gives the collision
//! detector its default threshold.

use std::path::PathBuf;

use anyhow::{Context, bail};
use canjoint_gateway::experiment::{DEFAULT_DWELL_S, DEFAULT_PLATEAUS_RAD_S, identify};
use clap::Args;
use serde_json::json;

use canjoint_gateway::rig::create_output;

use crate::args::Cli;
use crate::experiment::{
    ExperimentArgs, bench_with, check_duration, check_range, multi_run_checks, one_joint,
    parameters_json,
};

/// Arguments of `identify`.
#[derive(Debug, Clone, Args)]
pub struct IdentifyArgs {
    /// Plateau velocities in rad/s (each run in both directions), comma separated.
    #[arg(long, value_delimiter = ',', default_values_t = DEFAULT_PLATEAUS_RAD_S.to_vec())]
    pub plateaus: Vec<f64>,
    /// Dwell on each plateau, s (the second half is averaged).
    #[arg(long, default_value_t = DEFAULT_DWELL_S)]
    pub dwell: f64,
    /// Write the `[friction_model]` and `[external_torque_noise]` sections to this TOML file
    /// (use it with `--config`; the second turns the collision detector on).
    #[arg(long)]
    pub output: Option<PathBuf>,
    #[command(flatten)]
    pub exp: ExperimentArgs,
}

/// Identify and report.
pub fn run(cli: &Cli, args: &IdentifyArgs) -> anyhow::Result<()> {
    multi_run_checks(&args.exp, "identify")?;
    if args.plateaus.is_empty() || args.plateaus.len() > 50 {
        bail!("--plateaus: give 1 to 50 speeds");
    }
    for &v in &args.plateaus {
        check_range("--plateaus", v, 1e-3, 1e3, "rad/s")?;
    }
    check_duration("--dwell", args.dwell, 30.0)?;
    if args.dwell <= 0.2 {
        bail!("--dwell {}: must be longer than 0.2 s", args.dwell);
    }
    let config = cli.config()?;
    one_joint(cli, &config, "identify")?;
    let bench = bench_with(cli, &args.exp, config, false)?;
    // Opened before the motion, so that a bad path cannot lose the run.
    let output = match &args.output {
        Some(path) => Some((path, create_output("--output", path)?)),
        None => None,
    };
    let report = identify(&bench, &args.plateaus, args.dwell)?;
    let toml = report.to_toml()?;
    if let Some((path, mut file)) = output {
        use std::io::Write as _;
        file.write_all(toml.as_bytes())
            .with_context(|| format!("--output {}", path.display()))?;
    }
    if args.exp.json {
        let out = json!({ "command": "identify", "parameters": parameters_json(&bench, &args.exp), "result": report, "collision_threshold_nm": report.noise.threshold_nm() });
        outln!("{out}");
    } else {
        outln!("{:>12} {:>12} {:>12}", "v_cmd rad/s", "v rad/s", "τ_m N·m");
        for s in &report.samples {
            outln!(
                "{:>12.3} {:>12.4} {:>12.4}",
                s.vel_cmd_rad_s,
                s.vel_rad_s,
                s.torque_nm
            );
        }
        outln!(
            "Coulomb + viscous: F_c = {:.4} N·m, F_v = {:.4} N·m·s/rad (residual RMS {:.4} N·m)",
            report.model.coulomb_nm,
            report.model.viscous_nm_s_per_rad,
            report.residual_rms_nm
        );
        outln!(
            "external-torque estimate over the run: RMS {:.4} N·m, largest excess {:.4} N·m: collision threshold {:.3} N·m",
            report.noise.rms_nm,
            report.noise.peak_nm,
            report.noise.threshold_nm()
        );
        match &args.output {
            Some(path) => outln!(
                "written to {} — use it with --config {}",
                path.display(),
                path.display()
            ),
            None => out!("{toml}"),
        }
    }
    Ok(())
}
