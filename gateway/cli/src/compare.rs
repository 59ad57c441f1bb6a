//! `gateway compare [--model single|planar2] [--arm FILE]`: the paper's comparison table on the
//! joint (none vs Coulomb + viscous model vs observer vs the drive's own position controller),
//! the paper's 2-DOF study of estimate accuracy against K_μ, or an arm's joint-space sine
//! without and with the coupled observer's compensation.

use anyhow::bail;
use canjoint_gateway::config::{ArmSection, GatewayArm};
use canjoint_gateway::controller::Compensation;
use canjoint_gateway::experiment::{
    ARM_SKIP_S, ArmMotion, CompareReport, Comparison, DEFAULT_REVERSAL_K_MU_PER_S, PAYLOAD_KG,
    PLANAR2_AMPLITUDE_RAD, PLANAR2_FREQUENCY_HZ, PLANAR2_LADDER_PER_S, compare_arm, default_cases,
    k_mu_ladder,
};
use canjoint_gateway::rig::Bench;
use clap::{Args, ValueEnum};
use serde_json::json;

use crate::args::Cli;
use crate::exit::ExitError;
use crate::experiment::{
    ExperimentArgs, bench_with, ensure_friction_model, multi_run_checks, one_joint, parameters_json,
};

/// Which model `compare` runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CompareModel {
    /// The single joint on `--bus` (the embedded sim by default), or the arm of `--arm`.
    Single,
    /// The paper's 2-DOF planar arm (nodes 1 and 2 on `--bus`): the K_μ ladder.
    Planar2,
}

/// Arguments of `compare`.
#[derive(Debug, Clone, Args)]
pub struct CompareArgs {
    /// The joint model.
    #[arg(long, value_enum, default_value_t = CompareModel::Single)]
    pub model: CompareModel,
    /// Skip the payload cases (required off the embedded sim, where the payload cannot be set).
    #[arg(long)]
    pub no_payload: bool,
    /// Identify the model on the embedded sim's plain joint (cold, unloaded), then run every
    /// case on the joint as it is after a while of work: 40 K warm (thinner grease, a 4.4 %
    /// weaker motor), worn, with friction ripple over the angle (and the payload cases' load on
    /// its bearings).
    #[arg(long)]
    pub realistic: bool,
    /// Run the table again with the controller's model wrong in each corner of ±20 % inertia
    /// and ±10 % K_t, and show how much of each mode's improvement it keeps.
    #[arg(long)]
    pub mismatch: bool,
    /// Length of each arm run (`--arm`, `--model planar2`), s.
    #[arg(long, alias = "planar2-duration", default_value_t = 6.0)]
    pub arm_duration: f64,
    /// The arm's sinusoid amplitudes, rad, one per joint [default: 0.2 each; planar2: 0.5,0.4].
    #[arg(long, value_delimiter = ',')]
    pub arm_amplitude: Vec<f64>,
    /// The arm's sinusoid frequencies, Hz, one per joint [default: 0.3, 0.4, 0.5, …; planar2:
    /// 0.5,0.8].
    #[arg(long, value_delimiter = ',')]
    pub arm_frequency: Vec<f64>,
    #[command(flatten)]
    pub exp: ExperimentArgs,
}

/// Run the comparison and print the table.
pub fn run(cli: &Cli, args: &CompareArgs) -> anyhow::Result<()> {
    multi_run_checks(&args.exp, "compare")?;
    let mut config = cli.config()?;
    if args.model == CompareModel::Planar2 {
        config.arm = Some(ArmSection::planar2());
    }
    one_joint(cli, &config, "compare")?;
    let mut bench = bench_with(cli, &args.exp, config, true)?;
    if args.model == CompareModel::Planar2 {
        return planar2(&mut bench, args);
    }
    if bench.config.arm.is_some() {
        return arm(&bench, args);
    }
    if !bench.is_sim() && !args.no_payload {
        bail!(
            "compare on {}: the payload cases need the embedded sim; pass --no-payload",
            bench.bus
        );
    }
    if args.realistic && !bench.is_sim() {
        bail!(
            "compare --realistic on {}: the realistic joint is the embedded sim's; a real joint is as realistic as it is",
            bench.bus
        );
    }
    ensure_friction_model(&mut bench, Compensation::Model)?;
    let friction_model = bench.config.friction_model.expect("ensured above");
    #[cfg(feature = "sim")]
    {
        bench.options.sim.realistic = args.realistic;
    }
    let payloads: &[f64] = if args.no_payload {
        &[0.0]
    } else {
        &[0.0, PAYLOAD_KG]
    };
    let cases = default_cases(payloads);
    let k_mu_per_s = bench.config.control.k_mu_per_s;
    let reversal_k_mu_per_s = bench
        .config
        .control
        .k_mu_reversal_per_s
        .unwrap_or(DEFAULT_REVERSAL_K_MU_PER_S);
    let quiet = args.exp.quiet;
    let mut on_run = |i, n, label: &str| {
        if !quiet {
            eprintln!("compare {i}/{n}: {label}");
        }
    };
    let comparison = Comparison {
        bench: &bench,
        cases: &cases,
        k_mu_per_s,
        reversal_k_mu_per_s,
        friction_model,
    };
    if args.mismatch {
        let report = comparison.run_mismatch(&mut on_run)?;
        if args.exp.json {
            outln!(
                "{}",
                json!({ "command": "compare", "model": "single", "mismatch": true, "parameters": parameters_json(&bench, &args.exp), "result": report })
            );
        } else {
            out!("{}", report.to_text());
        }
        return stopped_runs(&report.matched);
    }
    let report = comparison.run(&mut on_run)?;
    if args.exp.json {
        outln!(
            "{}",
            json!({ "command": "compare", "model": "single", "parameters": parameters_json(&bench, &args.exp), "result": report })
        );
    } else {
        out!("{}", report.to_text());
    }
    stopped_runs(&report)
}

/// Exit 2 naming the runs that stopped on a fault, if any.
fn stopped_runs(report: &CompareReport) -> anyhow::Result<()> {
    let stopped: Vec<&str> = report
        .rows
        .iter()
        .filter(|r| r.fault.is_some())
        .map(|r| r.case.as_str())
        .collect();
    if !stopped.is_empty() {
        return Err(ExitError {
            code: 2,
            message: format!(
                "{} of {} runs stopped on a fault ({}); see the table",
                stopped.len(),
                report.rows.len(),
                stopped.join(", ")
            ),
        }
        .into());
    }
    Ok(())
}

/// The arm's motion from the options: the defaults for the arm's joints, or the lists given.
fn arm_motion(n: usize, args: &CompareArgs) -> anyhow::Result<ArmMotion> {
    crate::experiment::check_duration("--arm-duration", args.arm_duration, 600.0)?;
    if args.arm_duration <= ARM_SKIP_S {
        bail!(
            "--arm-duration {}: must be longer than the {ARM_SKIP_S} s that are not scored",
            args.arm_duration
        );
    }
    let mut motion = ArmMotion::default_for(n);
    motion.duration_s = args.arm_duration;
    for (option, given, field) in [
        (
            "--arm-amplitude",
            &args.arm_amplitude,
            &mut motion.amplitude_rad,
        ),
        (
            "--arm-frequency",
            &args.arm_frequency,
            &mut motion.frequency_hz,
        ),
    ] {
        if given.is_empty() {
            continue;
        }
        if given.len() != n {
            bail!("{option}: the arm has {n} joints, give {n} values (comma separated)");
        }
        if let Some(v) = given
            .iter()
            .find(|v| !(v.is_finite() && **v > 0.0 && **v <= 10.0))
        {
            bail!("{option} {v}: must be a number in (0, 10]");
        }
        *field = given.clone();
    }
    Ok(motion)
}

/// `compare --arm FILE`: the joint-space sine without and with compensation, and the coupled
/// observer against per-joint ones.
fn arm(bench: &Bench, args: &CompareArgs) -> anyhow::Result<()> {
    let motion = arm_motion(bench.node_ids.len(), args)?;
    let k_mu_per_s = bench.config.control.k_mu_per_s;
    let quiet = args.exp.quiet;
    let report = compare_arm(
        bench,
        &motion,
        k_mu_per_s,
        &mut progress(quiet, motion.duration_s),
    )?;
    if args.exp.json {
        outln!(
            "{}",
            json!({ "command": "compare", "model": "arm", "parameters": parameters_json(bench, &args.exp), "result": report })
        );
    } else {
        outln!("arm on {}", bench.drive_layout()?);
        out!("{}", report.to_text());
    }
    Ok(())
}

/// `compare --model planar2`: the paper's 2-DOF study, the K_μ ladder on the planar arm.
fn planar2(bench: &mut Bench, args: &CompareArgs) -> anyhow::Result<()> {
    let mut motion = arm_motion(2, args)?;
    if args.arm_amplitude.is_empty() {
        motion.amplitude_rad = PLANAR2_AMPLITUDE_RAD.to_vec();
    }
    if args.arm_frequency.is_empty() {
        motion.frequency_hz = PLANAR2_FREQUENCY_HZ.to_vec();
    }
    let quiet = args.exp.quiet;
    let report = k_mu_ladder(
        bench,
        &motion,
        &PLANAR2_LADDER_PER_S,
        &mut progress(quiet, motion.duration_s),
    )?;
    if args.exp.json {
        outln!(
            "{}",
            json!({ "command": "compare", "model": "planar2", "parameters": parameters_json(bench, &args.exp), "result": report })
        );
    } else {
        out!("{}", report.to_text());
    }
    Ok(())
}

/// A progress line per second of each run, unless `quiet`.
fn progress(quiet: bool, duration_s: f64) -> impl FnMut(&str, f64) {
    let mut shown = (String::new(), -1.0f64);
    move |label: &str, t_s: f64| {
        if quiet {
            return;
        }
        let second = t_s.floor();
        if label != shown.0 || second > shown.1 {
            eprintln!("compare {label}: {second:.0}/{duration_s} s");
            shown = (label.to_owned(), second);
        }
    }
}
