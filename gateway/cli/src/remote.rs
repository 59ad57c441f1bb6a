//! `gateway remote <step|sine|impedance|hold|status|monitor> --connect ENDPOINT --joint NAME`:
//! the same commands, through a running `gateway serve --zenoh`, from this or another machine.
//! A step, a sine or an impedance hold is scored from the state the server publishes, with the
//! same metrics as the in-process commands (at the server's full state rate the rows are the
//! same rows; an impedance hold only where the server knows the push, its embedded sim).

use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use canjoint_gateway::controller::Compensation;
use canjoint_gateway::experiment::{impedance_series, step_metrics, tracking_metrics};
use canjoint_gateway::impedance::Impedance;
use canjoint_gateway::metrics::impedance_metrics;
use canjoint_zenoh::DEFAULT_GATEWAY;
use canjoint_zenoh::config::{DEFAULT_LISTEN, Mode, session_config};
use canjoint_zenoh::keys::{joint_name, parse_joint};
use canjoint_zenoh::remote::{MotionRun, Remote};
use clap::{Args, Subcommand};
use serde_json::{Value, json};

use crate::exit::ExitError;
use crate::experiment::check_experiment_duration;
use crate::impedance::print_impedance_metrics;
use crate::progress::Progress;
use crate::sine::{SKIP_S, print_tracking_metrics};
use crate::step::print_step_metrics;

/// Arguments of `remote`.
#[derive(Debug, Clone, Args)]
pub struct RemoteArgs {
    /// What to do.
    #[command(subcommand)]
    pub what: RemoteCommand,
    /// The server's Zenoh endpoint (repeatable).
    #[arg(long, value_name = "ENDPOINT", default_value = DEFAULT_LISTEN, global = true)]
    pub connect: Vec<String>,
    /// The gateway's name (`serve --name`).
    #[arg(long, default_value = DEFAULT_GATEWAY, global = true)]
    pub name: String,
    /// The joint: `node<N>` or `N` (default: the server's joint, when it has one).
    #[arg(long, global = true)]
    pub joint: Option<String>,
    /// A Zenoh JSON5 configuration file (TLS, user name and password).
    #[arg(long, value_name = "FILE", global = true)]
    pub zenoh_config: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long, global = true)]
    pub json: bool,
    /// No progress lines on stderr.
    #[arg(long, global = true)]
    pub quiet: bool,
}

/// The remote commands.
#[derive(Debug, Clone, Subcommand)]
pub enum RemoteCommand {
    /// A velocity step from rest, scored from the published state.
    Step {
        /// Target velocity at the link, rad/s.
        #[arg(long, allow_negative_numbers = true)]
        velocity: f64,
        /// Run length, s.
        #[arg(long, default_value_t = 3.0)]
        duration: f64,
        /// Velocity ramp, s (0 = ideal step).
        #[arg(long, default_value_t = 0.0)]
        ramp: f64,
        #[command(flatten)]
        tuning: Tuning,
    },
    /// A position sinusoid, scored from the published state.
    Sine {
        /// Position amplitude at the link, rad.
        #[arg(long)]
        amplitude: f64,
        /// Frequency, Hz.
        #[arg(long)]
        frequency: f64,
        /// Run length, s.
        #[arg(long, default_value_t = 6.0)]
        duration: f64,
        #[command(flatten)]
        tuning: Tuning,
    },
    /// Hold a virtual spring–damper around the present position (compensation none or
    /// model). Scored where the server knows the push on the link (its embedded sim).
    Impedance {
        /// Stiffness of the virtual spring, N·m/rad.
        #[arg(long)]
        stiffness: f64,
        /// Damping of the virtual damper, N·m·s/rad.
        #[arg(long)]
        damping: f64,
        /// Run length, s.
        #[arg(long, default_value_t = 10.0)]
        duration: f64,
        #[command(flatten)]
        tuning: Tuning,
    },
    /// Hold the present position with friction compensation.
    Hold,
    /// The joint's status.
    Status,
    /// Print the joint's state as it comes.
    Monitor {
        /// Stop after this long, s (default: until interrupted).
        #[arg(long)]
        duration: Option<f64>,
    },
}

/// Compensation changes sent before a motion.
#[derive(Debug, Clone, Args)]
pub struct Tuning {
    /// Friction compensation: none, observer, model or model+observer.
    #[arg(long)]
    pub compensation: Option<Compensation>,
    /// Observer gain K_μ, 1/s.
    #[arg(long = "k-mu")]
    pub k_mu: Option<f64>,
}

/// Runs one remote command.
pub fn run(args: &RemoteArgs) -> anyhow::Result<()> {
    let named = args
        .joint
        .as_deref()
        .map(parse_joint)
        .transpose()
        .map_err(anyhow::Error::msg)?;
    let config = session_config(
        Mode::Client,
        args.zenoh_config.as_deref(),
        &[],
        &args.connect,
    )?;
    let remote = Remote::connect(config, &args.name)
        .with_context(|| format!("--connect {}", args.connect.join(", ")))?;
    let node = match named {
        Some(node) => node,
        None => remote.only_joint()?,
    };
    let outcome = match &args.what {
        RemoteCommand::Step {
            velocity,
            duration,
            ramp,
            tuning,
        } => {
            if !velocity.is_finite() || *velocity == 0.0 {
                bail!("--velocity {velocity}: must be a non-zero velocity in rad/s");
            }
            check_experiment_duration(*duration)?;
            let command = json!({"cmd": "step", "vel_rad_s": velocity, "ramp_s": ramp, "duration_s": duration});
            let (k_mu, run) = motion(&remote, args, node, tuning, &command, *duration)?;
            let metrics = step_metrics(&run.rows, *velocity, k_mu).ok_or_else(|| too_few(&run));
            let params =
                json!({"velocity_rad_s": velocity, "duration_s": duration, "ramp_s": ramp});
            report(args, "step", params, k_mu, &run, metrics, |m| {
                outln!(
                    "step {velocity} rad/s for {duration} s on {} via zenoh, K_μ {k_mu} 1/s",
                    joint_name(node)
                );
                print_step_metrics(m);
            })
        }
        RemoteCommand::Sine {
            amplitude,
            frequency,
            duration,
            tuning,
        } => {
            if !(amplitude.is_finite() && *amplitude > 0.0) {
                bail!("--amplitude {amplitude}: must be an angle in rad > 0");
            }
            if !(frequency.is_finite() && *frequency > 0.0) {
                bail!("--frequency {frequency}: must be a frequency in Hz > 0");
            }
            check_experiment_duration(*duration)?;
            let command = json!({"cmd": "sine", "amplitude_rad": amplitude, "frequency_hz": frequency, "duration_s": duration});
            let (k_mu, run) = motion(&remote, args, node, tuning, &command, *duration)?;
            let metrics = tracking_metrics(&run.rows, SKIP_S, k_mu).ok_or_else(|| too_few(&run));
            let params = json!({"amplitude_rad": amplitude, "frequency_hz": frequency, "duration_s": duration});
            report(args, "sine", params, k_mu, &run, metrics, |m| {
                outln!(
                    "sine {amplitude} rad at {frequency} Hz for {duration} s on {} via zenoh, K_μ {k_mu} 1/s",
                    joint_name(node)
                );
                print_tracking_metrics(m);
            })
        }
        RemoteCommand::Impedance {
            stiffness,
            damping,
            duration,
            tuning,
        } => {
            let law = Impedance::new(*stiffness, *damping).map_err(|e| {
                anyhow::anyhow!("--stiffness {stiffness} / --damping {damping}: {e}")
            })?;
            check_experiment_duration(*duration)?;
            let command = json!({"cmd": "impedance", "stiffness_nm_per_rad": stiffness, "damping_nm_s_per_rad": damping, "duration_s": duration});
            let (k_mu, run) = motion(&remote, args, node, tuning, &command, *duration)?;
            // The server does not publish its model: the ideal response takes the joint's
            // apparent inertia from the fit.
            let metrics =
                impedance_metrics(&impedance_series(&run.rows), *stiffness, *damping, None)
                    .map_err(|e| e.to_string());
            let params = json!({"stiffness_nm_per_rad": stiffness, "damping_nm_s_per_rad": damping, "duration_s": duration});
            println_unless_json(
                args,
                &format!(
                    "impedance K = {stiffness} N·m/rad, D = {damping} N·m·s/rad for {duration} s on {} via zenoh",
                    joint_name(node)
                ),
            );
            report(args, "impedance", params, k_mu, &run, metrics, |m| {
                print_impedance_metrics(m, &law);
            })
        }
        RemoteCommand::Hold => {
            let reply = remote.command(Some(node), &json!({"cmd": "hold"}))?;
            print_reply(args, &reply)
        }
        RemoteCommand::Status => {
            let status = remote.status(node)?;
            if args.json {
                outln!("{}", serde_json::to_string(&status)?);
            } else {
                outln!(
                    "{}: {:?}, motion {} ({}), compensation {}, K_μ {} 1/s{}{}{}",
                    status.joint,
                    status.phase,
                    status.motion_id,
                    status.motion,
                    status.compensation.as_str(),
                    status.k_mu_per_s,
                    status
                        .fault
                        .map(|f| format!(", fault: {f}"))
                        .unwrap_or_default(),
                    status
                        .event
                        .map(|e| format!(", last event: {e}"))
                        .unwrap_or_default(),
                    status
                        .collision
                        .map(|c| format!(", last collision: {c} at t = {} s", c.t_s))
                        .unwrap_or_default(),
                );
            }
            Ok(())
        }
        RemoteCommand::Monitor { duration } => monitor(&remote, args, node, *duration),
    };
    remote.close();
    outcome
}

/// Sends the tuning, then runs `command` and collects its rows; the gain it ran with.
fn motion(
    remote: &Remote,
    args: &RemoteArgs,
    node: u8,
    tuning: &Tuning,
    command: &Value,
    duration_s: f64,
) -> anyhow::Result<(f64, MotionRun)> {
    if tuning.compensation.is_some() || tuning.k_mu.is_some() {
        let mut change = json!({"cmd": "compensation"});
        if let Some(mode) = tuning.compensation {
            change["mode"] = json!(mode);
        }
        if let Some(k_mu) = tuning.k_mu {
            change["k_mu_per_s"] = json!(k_mu);
        }
        refused(&remote.command(Some(node), &change)?)?;
    }
    let k_mu = remote.status(node)?.k_mu_per_s;
    let mut progress = Progress::new(
        format!(
            "{} on {} via zenoh",
            command["cmd"].as_str().unwrap_or("motion"),
            joint_name(node)
        ),
        duration_s,
        !args.quiet && !args.json,
    );
    let run = remote.run_motion(node, command, duration_s, |t_s| progress.update(t_s))?;
    refused(&run.reply)?;
    progress.finish(if run.fault.is_some() {
        "stopped"
    } else {
        "done"
    });
    Ok((k_mu, run))
}

/// Why a motion's rows could not be scored.
fn too_few(run: &MotionRun) -> String {
    format!("too few states ({} rows)", run.rows.len())
}

fn println_unless_json(args: &RemoteArgs, line: &str) {
    if !args.json {
        outln!("{line}");
    }
}

/// A refusal as the command's error (exit 1).
fn refused(reply: &Value) -> anyhow::Result<()> {
    if reply["ok"] == json!(true) {
        return Ok(());
    }
    Err(ExitError {
        code: 1,
        message: format!(
            "the server refused `{}`: {}",
            reply["cmd"].as_str().unwrap_or("?"),
            reply["error"].as_str().unwrap_or("no reason given")
        ),
    }
    .into())
}

fn print_reply(args: &RemoteArgs, reply: &Value) -> anyhow::Result<()> {
    if args.json {
        outln!("{reply}");
    } else if reply["ok"] == json!(true) {
        outln!(
            "{}: accepted, motion {}",
            reply["cmd"].as_str().unwrap_or("?"),
            reply["motion"]
        );
    }
    refused(reply)
}

/// Prints a motion's result as the in-process command does (`metrics` or why it could not be
/// scored); a fault during it is exit 2.
fn report<M: serde::Serialize>(
    args: &RemoteArgs,
    command: &str,
    parameters: Value,
    k_mu_per_s: f64,
    run: &MotionRun,
    metrics: Result<M, String>,
    print: impl Fn(&M),
) -> anyhow::Result<()> {
    if args.json {
        let out = json!({
            "command": command,
            "via": "zenoh",
            "joint": run.rows.first().map(|r| joint_name(r.node)),
            "parameters": parameters,
            "k_mu_per_s": k_mu_per_s,
            "metrics": metrics.as_ref().ok(),
            "not_scored": metrics.as_ref().err(),
            "rows": run.rows.len(),
            "missing_cycles": run.missing_cycles,
            "fault": run.fault,
        });
        outln!("{out}");
    } else {
        match &metrics {
            Ok(m) => print(m),
            Err(why) => outln!("  not scored: {why}"),
        }
        outln!(
            "  {} states received, {} cycles of the motion not received",
            run.rows.len(),
            run.missing_cycles
        );
    }
    match &run.fault {
        Some(fault) => Err(ExitError {
            code: 2,
            message: format!("the server stopped: {fault}"),
        }
        .into()),
        None => Ok(()),
    }
}

/// Prints states until `duration_s` (or Ctrl-C).
fn monitor(
    remote: &Remote,
    args: &RemoteArgs,
    node: u8,
    duration_s: Option<f64>,
) -> anyhow::Result<()> {
    let interrupt = canjoint_gateway::Interrupt::on_signals()?;
    let states = remote.states(node)?;
    let until = duration_s.map(|s| Instant::now() + Duration::from_secs_f64(s));
    let mut out = std::io::stdout().lock();
    while until.is_none_or(|t| Instant::now() < t) && interrupt.raised().is_none() {
        let Some(state) = states.next(Duration::from_millis(100))? else {
            continue;
        };
        let line = if args.json {
            serde_json::to_string(&state)?
        } else {
            format!(
                "t {:.3} s  q {:+.5} rad  q̇ {:+.4} rad/s  τ_m {:+.4} N·m  friction est {:+.4} N·m  comp {:+.4} N·m  {} ({})",
                state.server_t_s,
                state.position_rad,
                state.row.qd_rad_s,
                state.row.tau_m_nm,
                state.row.friction_est_nm,
                state.row.friction_comp_nm,
                state.motion,
                state.motion_id
            )
        };
        // A reader that went away (`| head`) ends the monitor, quietly.
        if writeln!(out, "{line}").and_then(|()| out.flush()).is_err() {
            break;
        }
    }
    Ok(())
}
