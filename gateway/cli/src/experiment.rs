//! The experiment commands' shared options and plumbing: the bench from the global options,
//! output files opened before any motion, progress, `--record`, `--plot`, `--json`, exit codes.

use std::fs::File;
use std::os::unix::fs::{FileTypeExt, MetadataExt};
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use canjoint_gateway::Interrupt;
use canjoint_gateway::config::GatewayConfig;
use canjoint_gateway::controller::{Compensation, Gains, PositionLoop};
use canjoint_gateway::experiment::RunMetrics;
use canjoint_gateway::experiment::{
    DEFAULT_DWELL_S, DEFAULT_PLATEAUS_RAD_S, LoopOwner, MAX_EXPERIMENT_S, RunResult, RunSpec,
    identify,
};
use canjoint_gateway::record::{CycleRecord, CycleRow, RecordWriter, csv_writer, mcap_writer};
#[cfg(feature = "sim")]
use canjoint_gateway::rig::SimOptions;
use canjoint_gateway::rig::{Bench, Sends, Setup, create_output};
use canjoint_gateway::server::rt::Realtime;
use canjoint_gateway::server::supervisor::MAX_DURATION_S;
use canjoint_gateway::trajectory::{Trajectory, TrajectoryError};
use canjoint_protocol::Shortest;
use clap::Args;
use serde_json::json;

use crate::args::Cli;
use crate::exit::{ExitError, from_fault};
use crate::progress::Progress;

/// Options every experiment takes.
#[derive(Debug, Clone, Args)]
pub struct ExperimentArgs {
    /// Friction compensation: none, observer, model (Coulomb + viscous from `identify`) or
    /// model+observer (the model, and the observer on what it misses).
    #[arg(long, default_value = "observer")]
    pub compensation: Compensation,
    /// Observer gain K_μ in 1/s (default: `[control] k_mu_per_s`, 100).
    #[arg(long = "k-mu")]
    pub k_mu: Option<f64>,
    /// K_μ scheduling: use this larger gain, 1/s, near reversals and starts of the reference
    /// velocity (default: `[control] k_mu_reversal_per_s`, off: the paper's plain observer).
    #[arg(long = "k-mu-reversal")]
    pub k_mu_reversal: Option<f64>,
    /// Payload of the embedded simulated joint, kg (sim only).
    #[arg(long)]
    pub payload: Option<f64>,
    /// External torque on the embedded simulated joint's link (sim only): `step:T:NM[:D]`,
    /// `sine:NM:HZ[:T]` or `ramp:T:NM_PER_S:MAX_NM` (sim time in s, N·m); repeat to add.
    #[cfg(feature = "sim")]
    #[arg(long, value_name = "SPEC")]
    pub disturbance: Vec<canjoint_sim::plant::Disturbance>,
    /// Write one row per control cycle and joint as the run goes: CSV, or MCAP (JSON
    /// messages, a channel per joint) when the name ends in `.mcap`.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Write an SVG plot: commanded vs actual, estimated vs true friction.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Write the bus traffic as candump -L lines (as the run goes).
    #[arg(long)]
    pub candump: Option<PathBuf>,
    /// Print one JSON object on stdout instead of text.
    #[arg(long)]
    pub json: bool,
    /// Inject a fault into the embedded sim (repeatable), e.g. `silent-after=1s`, `drop=0.1`,
    /// `push=T:NM[:DURATION]`.
    #[arg(long)]
    pub fault: Vec<String>,
    /// Seed of the embedded sim (default: `[sim] seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Control loop rate in Hz (default: `[control] rate_hz`, 1000).
    #[arg(long)]
    pub rate: Option<f64>,
    /// Who closes the position loop: gateway (torque commands) or drive (the drive's own
    /// position controller, the compensation in its torque feed-forward) [default:
    /// `[control] position_loop`, gateway].
    #[arg(long, value_name = "OWNER")]
    pub position_loop: Option<PositionLoop>,
    /// Real-time scheduling of the control thread (SCHED_FIFO and mlockall): auto (where
    /// permitted, else a warning), on (or fail), off. `--rt` alone means on.
    #[arg(long, value_name = "MODE", default_value = "auto", num_args = 0..=1, default_missing_value = "on")]
    pub rt: Realtime,
    /// No progress lines on stderr.
    #[arg(long)]
    pub quiet: bool,
}

/// The files an experiment writes, created (or checked) before any motion.
pub struct Outputs {
    /// `--record`: the CSV or MCAP writer thread.
    pub csv: Option<RecordWriter<CycleRecord>>,
    /// `--plot`: created now, drawn at the end.
    pub plot: Option<PathBuf>,
}

impl Outputs {
    /// Creates `--record` and `--plot` now, so a bad path fails before the drive moves.
    pub fn open(args: &ExperimentArgs, lossless: bool) -> anyhow::Result<Self> {
        distinct_outputs(&[
            ("--record", args.record.as_deref()),
            ("--plot", args.plot.as_deref()),
            ("--candump", args.candump.as_deref()),
        ])?;
        let csv = match &args.record {
            Some(path) => {
                let file = create_output("--record", path)?;
                let what = format!("--record {}", path.display());
                let is_mcap = path
                    .extension()
                    .is_some_and(|e| e.eq_ignore_ascii_case("mcap"));
                let writer = if is_mcap {
                    mcap_writer(file, &what, lossless)
                } else {
                    csv_writer(file, &what, lossless)
                };
                Some(writer.with_context(|| what.clone())?)
            }
            None => None,
        };
        if let Some(path) = &args.plot {
            File::create(path).with_context(|| format!("--plot {}", path.display()))?;
        }
        Ok(Outputs {
            csv,
            plot: args.plot.clone(),
        })
    }

    /// Finishes the CSV and draws the plot; the first problem is the command's error (exit 1).
    pub fn finish(self, title: &str, rows: &[CycleRow]) -> anyhow::Result<()> {
        if let Some(csv) = self.csv {
            csv.finish()?;
        }
        if let Some(path) = &self.plot {
            crate::plot::write_svg(path, title, rows)?;
        }
        Ok(())
    }
}

/// Refuses two output options that name the same file: their writers would interleave and
/// neither record would survive whole.
fn distinct_outputs(outputs: &[(&str, Option<&Path>)]) -> anyhow::Result<()> {
    // The file a path names: the existing file's device and inode, else the absolute path.
    // A character device (`/dev/null`) takes any number of writers.
    let identity = |path: &Path| match std::fs::metadata(path) {
        Ok(meta) if meta.file_type().is_char_device() => None,
        Ok(meta) => Some(Err((meta.dev(), meta.ino()))),
        Err(_) => {
            let dir = path.parent().filter(|d| !d.as_os_str().is_empty());
            let dir = std::fs::canonicalize(dir.unwrap_or(Path::new("."))).ok();
            let full = dir.zip(path.file_name()).map(|(d, f)| d.join(f));
            Some(Ok(full.unwrap_or_else(|| path.to_owned())))
        }
    };
    let named: Vec<_> = outputs
        .iter()
        .filter_map(|(option, path)| path.and_then(|p| Some((*option, p, identity(p)?))))
        .collect();
    for (i, (first, path, id)) in named.iter().enumerate() {
        if let Some((second, ..)) = named[i + 1..].iter().find(|(_, _, other)| other == id) {
            bail!(
                "{first} and {second} both name {}: give each its own file",
                path.display()
            );
        }
    }
    Ok(())
}

/// A number option in a range, or an error naming it.
pub fn check_range(option: &str, value: f64, lo: f64, hi: f64, unit: &str) -> anyhow::Result<()> {
    if !(value.is_finite() && value >= lo && value <= hi) {
        bail!(
            "{option} {}: must be in [{}, {}] {unit}",
            Shortest(value),
            Shortest(lo),
            Shortest(hi)
        );
    }
    Ok(())
}

/// A duration option: in (0, `max_s`].
pub fn check_duration(option: &str, value: f64, max_s: f64) -> anyhow::Result<()> {
    if !(value.is_finite() && value > 0.0 && value <= max_s) {
        bail!(
            "{option} {}: must be a time in s in (0, {}]",
            Shortest(value),
            Shortest(max_s)
        );
    }
    Ok(())
}

/// An experiment's length: in (0, [`MAX_EXPERIMENT_S`]].
pub fn check_experiment_duration(value: f64) -> anyhow::Result<()> {
    check_duration("--duration", value, MAX_EXPERIMENT_S.min(MAX_DURATION_S))
}

/// The bench of the global options and the experiment options, every override checked,
/// with the configuration read once.
pub fn bench(cli: &Cli, args: &ExperimentArgs, candump_per_run: bool) -> anyhow::Result<Bench> {
    bench_with(cli, args, cli.config()?, candump_per_run)
}

/// [`bench`] on `config` (the configuration file's, changed by the command).
pub fn bench_with(
    cli: &Cli,
    args: &ExperimentArgs,
    mut config: GatewayConfig,
    candump_per_run: bool,
) -> anyhow::Result<Bench> {
    if let Some(payload_kg) = args.payload {
        check_range("--payload", payload_kg, 0.0, 100.0, "kg")?;
    }
    if let Some(k_mu) = args.k_mu {
        config.control.k_mu_per_s = k_mu;
    }
    if let Some(k_mu) = args.k_mu_reversal {
        config.control.k_mu_reversal_per_s = Some(k_mu);
    }
    if let Some(rate_hz) = args.rate {
        config.control.rate_hz = rate_hz;
    }
    if let Some(position_loop) = args.position_loop {
        config.control.position_loop = position_loop;
    }
    config.validate("command line (--k-mu, --k-mu-reversal, --rate)")?;
    let mut setup = setup(cli, config)?;
    #[cfg(feature = "sim")]
    {
        setup.options.sim = SimOptions {
            faults: args
                .fault
                .iter()
                .map(|f| f.parse().map_err(|e| anyhow::anyhow!("--fault {f}: {e}")))
                .collect::<anyhow::Result<_>>()?,
            payload_kg: args.payload,
            seed: args.seed,
            disturbance: args.disturbance.clone(),
            ..SimOptions::default()
        };
        if setup.config.arm.is_some() && !args.disturbance.is_empty() {
            bail!("--disturbance acts on the single simulated joint, not on an arm");
        }
    }
    setup.options.candump = args.candump.clone();
    setup.options.candump_per_run = candump_per_run;
    setup.options.realtime = args.rt;
    // An arm's joints may name buses of their own: the run is simulated only if all are.
    if !setup.is_sim() {
        if let Some(payload_kg) = args.payload {
            bail!(
                "--payload {payload_kg} sets the embedded simulated joint's payload; it needs the embedded sim, not {} (give it to sim-node for other buses)",
                setup.bus_names()
            );
        }
        #[cfg(feature = "sim")]
        if !args.disturbance.is_empty() {
            bail!(
                "--disturbance works on the embedded sim only; for {} give it to sim-node",
                setup.bus_names()
            );
        }
        if !args.fault.is_empty() {
            bail!(
                "--fault works on the embedded sim only; for {} give the faults to sim-node",
                setup.bus_names()
            );
        }
    }
    let bench = setup.prepare(Sends::Commands)?;
    warn_unarmed_watchdog(&bench);
    Ok(bench)
}

/// The run's request from the global options, on `config` (read once, by the caller).
pub fn setup(cli: &Cli, config: GatewayConfig) -> anyhow::Result<Setup> {
    Ok(Setup::new(
        cli.bus.clone(),
        cli.protocol,
        cli.node.clone(),
        config,
        Interrupt::on_signals()?,
    ))
}

/// Says, before any motion, where the drives' own watchdogs cannot be armed and how to arm
/// them.
pub fn warn_unarmed_watchdog(bench: &Bench) {
    for note in bench.watchdog_notes() {
        eprintln!("gateway: {note}");
    }
}

/// How a run's text heading ends: where it ran and with which compensation.
pub fn heading_tail(bench: &Bench, exp: &ExperimentArgs, k_mu_per_s: f64) -> String {
    format!(
        "on {} ({}, node {:?}), compensation {}, K_μ {} 1/s",
        bench.bus_names(),
        bench.protocol,
        bench.node_ids,
        exp.compensation.as_str(),
        k_mu_per_s
    )
}

/// The bench for the commands that run no experiment (`status`, `monitor`, `serve`,
/// `clear`, `reboot`, `param`, `config`): the global options only, each ODrive's firmware
/// asked and checked, and no other master heard for what the command `sends`.
pub fn prepared_bench(cli: &Cli, sends: Sends) -> anyhow::Result<Bench> {
    Ok(setup(cli, cli.config()?)?.prepare(sends)?)
}

/// The ODrive firmware profile node `node` speaks, for a maintenance `command` that other
/// protocols lack (`what` says what they lack, e.g. "no reboot message").
pub fn odrive_profile_of(
    bench: &Bench,
    node: u8,
    command: &str,
    what: &str,
) -> anyhow::Result<canjoint_protocol::odrive::Profile> {
    match bench.config.protocol_of(bench.protocol, node) {
        canjoint_protocol::DriveProtocol::Odrive(profile) => Ok(profile),
        other => bail!("{command}: node {node} speaks {other}, which has {what}"),
    }
}

/// The command-line option of each trajectory parameter, for a refusal that names it.
pub type Flags = &'static [(&'static str, &'static str)];

/// Refuses `trajectory` where a parameter is out of the range the library checks, naming
/// its option in `flags`.
pub fn check_trajectory(trajectory: &Trajectory, flags: Flags) -> anyhow::Result<()> {
    match trajectory.validate() {
        Err(TrajectoryError::OutOfRange {
            key,
            expected,
            value,
        }) => {
            let flag = flags
                .iter()
                .find(|(k, _)| *k == key)
                .map_or(key, |&(_, flag)| flag);
            bail!("{flag} {}: must be {expected}", Shortest(value))
        }
        other => Ok(other?),
    }
}

/// How a single run is reported.
pub struct Report<M> {
    /// The command, as the JSON names it.
    pub command: &'static str,
    /// The plot's title.
    pub title: String,
    /// The text heading, before where it ran.
    pub heading: String,
    /// The run's own parameters in the JSON, beside the common ones.
    pub params: Vec<(&'static str, serde_json::Value)>,
    /// The text lines of one joint's metrics.
    pub print: fn(&RunMetrics<M>),
}

impl Single {
    /// Scores each joint with `score` (its rows and K_μ), draws the plot, prints the report
    /// (JSON or text) and ends as the run did.
    pub fn report<M: serde::Serialize>(
        self,
        exp: &ExperimentArgs,
        score: impl Fn(&[CycleRow], f64) -> Option<RunMetrics<M>>,
        report: Report<M>,
    ) -> anyhow::Result<()> {
        let Single {
            bench,
            k_mu_per_s,
            result,
            outputs,
        } = self;
        let metrics = per_node(&bench, &result, |rows| score(rows, k_mu_per_s));
        outputs.finish(&report.title, &result.rows)?;
        if exp.json {
            let mut params = parameters_json(&bench, exp);
            for (key, value) in report.params {
                params[key] = value;
            }
            print_run_json(report.command, params, &metrics, &result);
        } else {
            outln!(
                "{} {}",
                report.heading,
                heading_tail(&bench, exp, k_mu_per_s)
            );
            print_per_node(&metrics, report.print);
            outln!("  {}", timing_line(&result));
        }
        finish(&result)
    }
}

/// A single gateway-run experiment (`step`, `sine`): its bench, the gain it ran with, the
/// run and its outputs.
pub struct Single {
    /// The bench from the command line.
    pub bench: Bench,
    /// The observer gain of the run, 1/s.
    pub k_mu_per_s: f64,
    /// The run.
    pub result: RunResult,
    /// Its CSV, plot and candump outputs.
    pub outputs: Outputs,
}

/// Runs `trajectory` for `duration_s` with the gateway closing the loop, with progress on
/// stderr and the CSV written as it goes.
pub fn run_single(
    cli: &Cli,
    args: &ExperimentArgs,
    label: String,
    trajectory: Trajectory,
    duration_s: f64,
) -> anyhow::Result<Single> {
    let mut bench = bench(cli, args, false)?;
    ensure_friction_model(&mut bench, args.compensation)?;
    let k_mu_per_s = bench.config.control.k_mu_per_s;
    let spec = RunSpec {
        label,
        owner: LoopOwner::new(bench.config.control.position_loop, args.compensation),
        k_mu_per_s,
        reversal_k_mu_per_s: bench.config.control.k_mu_reversal_per_s,
        payload_kg: None,
        trajectory,
        duration_s,
        per_joint: Vec::new(),
        impedance: None,
    };
    let outputs = Outputs::open(args, bench.is_sim())?;
    let mut progress = Progress::new(spec.label.clone(), spec.duration_s, !args.quiet);
    let result = bench.run(&spec, outputs.csv.as_ref(), &mut |t_s| progress.update(t_s))?;
    progress.finish(if result.fault.is_none() {
        "done"
    } else {
        "stopped"
    });
    Ok(Single {
        bench,
        k_mu_per_s,
        result,
        outputs,
    })
}

/// Prints each node's metrics with `print`, under a `node N:` line when there are several;
/// nodes without metrics are left out.
pub fn print_per_node<M>(metrics: &[(u8, Option<M>)], print: impl Fn(&M)) {
    let several = metrics.len() > 1;
    for (node, metrics) in metrics {
        let Some(metrics) = metrics else { continue };
        if several {
            outln!("  node {node}:");
        }
        print(metrics);
    }
}

/// The parameters block of every experiment's JSON.
pub fn parameters_json(bench: &Bench, args: &ExperimentArgs) -> serde_json::Value {
    let c = &bench.config;
    let gains = Gains::critically_damped(c.control.bandwidth_hz);
    json!({
        "bus": bench.bus_names(),
        "protocol": bench.protocol.to_string(),
        "nodes": bench.node_ids,
        "compensation": args.compensation.as_str(),
        "k_mu_per_s": c.control.k_mu_per_s,
        "k_mu_reversal_per_s": c.control.k_mu_reversal_per_s,
        "reversal_window_s": c.control.reversal_window_s,
        "rate_hz": c.control.rate_hz,
        "bandwidth_hz": c.control.bandwidth_hz,
        "kp_per_s2": gains.kp_per_s2,
        "kd_per_s": gains.kd_per_s,
        "payload_kg": if bench.is_sim() { Some(args.payload.unwrap_or(0.0)) } else { None },
        "seed": if bench.is_sim() { Some(args.seed.unwrap_or(1)) } else { None },
    })
}

/// Each node's metrics of a run, in `--node` order.
pub fn per_node<M>(
    bench: &Bench,
    result: &RunResult,
    score: impl Fn(&[CycleRow]) -> M,
) -> Vec<(u8, M)> {
    bench
        .node_ids
        .iter()
        .map(|&node| (node, score(&result.rows_of(node))))
        .collect()
}

/// Print the one JSON object of a single-run experiment: `metrics` of the first joint and, per
/// joint, `joints`.
pub fn print_run_json<M: serde::Serialize>(
    command: &str,
    parameters: serde_json::Value,
    metrics: &[(u8, M)],
    result: &RunResult,
) {
    let joints: Vec<_> = metrics
        .iter()
        .map(|(node, m)| json!({ "node": node, "metrics": m }))
        .collect();
    let out = json!({
        "command": command,
        "parameters": parameters,
        "metrics": metrics.first().map(|(_, m)| m),
        "joints": joints,
        "timing": result.timing,
        "fault": result.fault.as_ref().map(|f| f.to_string()),
        "record_error": result.record_error,
    });
    outln!("{out}");
}

/// The command's end: a fault that stopped the run (exit 2, 3 or 130), then an incomplete
/// record (exit 1). The outputs are written before this.
pub fn finish(result: &RunResult) -> anyhow::Result<()> {
    if let Some(fault) = &result.fault {
        return Err(from_fault(fault));
    }
    if let Some(error) = &result.record_error {
        return Err(ExitError {
            code: 1,
            message: error.clone(),
        }
        .into());
    }
    Ok(())
}

/// Multi-run commands (`tune`, `identify`, `compare`) write no per-cycle record or plot (run
/// `step` or `sine` for those); their `--candump` gets one file per run.
pub fn multi_run_checks(args: &ExperimentArgs, command: &str) -> anyhow::Result<()> {
    for (flag, given) in [
        ("--record", args.record.is_some()),
        ("--plot", args.plot.is_some()),
    ] {
        if given {
            bail!(
                "{command} runs many experiments and writes no {flag}; use `step` or `sine` with the K_μ or model it reports"
            );
        }
    }
    Ok(())
}

/// Multi-run commands but those on an arm take one joint (checked before any bus is opened).
pub fn one_joint(cli: &Cli, config: &GatewayConfig, command: &str) -> anyhow::Result<()> {
    let nodes = &cli.node;
    if nodes.len() > 1 && config.arm.is_none() {
        bail!(
            "{command} runs one joint; --node {:?} names {}",
            nodes,
            nodes.len()
        );
    }
    Ok(())
}

/// `model` compensation needs Coulomb + viscous parameters: take them from the config, or on
/// the embedded sim identify them first and say so.
pub fn ensure_friction_model(bench: &mut Bench, compensation: Compensation) -> anyhow::Result<()> {
    if !compensation.needs_friction_model() || bench.config.friction_model.is_some() {
        return Ok(());
    }
    if !bench.is_sim() {
        bail!(
            "--compensation {compensation} needs a [friction_model] section: run `gateway identify --output friction.toml` on this joint and pass `--config friction.toml`"
        );
    }
    let mut plain = bench.clone();
    plain.options.candump = None;
    let report = identify(&plain, &DEFAULT_PLATEAUS_RAD_S, DEFAULT_DWELL_S)?;
    eprintln!(
        "no [friction_model] configured: identified Coulomb + viscous on the embedded sim first: F_c = {:.3} N·m, F_v = {:.3} N·m·s/rad",
        report.model.coulomb_nm, report.model.viscous_nm_s_per_rad
    );
    bench.config.friction_model = Some(report.model);
    Ok(())
}

/// The loop-timing summary line of a run.
pub fn timing_line(result: &RunResult) -> String {
    let t = &result.timing;
    let buses = if t.buses.len() > 1 {
        let each: Vec<String> = t
            .buses
            .iter()
            .map(|b| {
                let measured = b
                    .measured_load_pct
                    .map_or(String::new(), |m| format!(", measured {m:.0} %"));
                format!(
                    "{} nodes {:?} {:.0} % planned{measured}",
                    b.bus, b.nodes, b.planned_load_pct
                )
            })
            .collect();
        format!("; per bus (worst-case stuffing): {}", each.join(", "))
    } else {
        String::new()
    };
    let line = format!(
        "loop: {} cycles at {} Hz ({} clock), feedback→command p50/p99/max {:.1}/{:.1}/{:.1} µs, period jitter p99 {:.1} µs, {} late and {} lost cycles, bus {:.0} frames/s ({:.1} % of {:.0} kbit/s)",
        t.cycles,
        t.rate_hz,
        t.clock,
        t.feedback_to_command_latency.p50_us,
        t.feedback_to_command_latency.p99_us,
        t.feedback_to_command_latency.max_us,
        t.period_jitter.p99_us,
        t.late_cycles,
        t.lost_cycles,
        t.bus_frames_per_s,
        t.bus_load_pct,
        t.bitrate_bit_s / 1e3
    );
    line + &buses
}
