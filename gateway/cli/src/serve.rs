//! `gateway serve`: the joint server as a long-running process. It brings the joints up, then
//! holds them (or leaves them at zero torque, or idle: `--idle`) until told otherwise.
//!
//! Commands come on standard input as JSON lines, one command per line, and each gets one JSON
//! reply line on standard output: `{"ok":true,"cmd":"step","motion":2}` or
//! `{"ok":false,"cmd":"step","error":"…"}`; a line that is not a command gets an error reply
//! and causes no motion. With `--state-rate HZ`, state lines `{"state":{…}}` (the server's
//! snapshots) follow at that rate. Each collision the detector raises (reaction `float` or
//! `report`) is an event line `{"event":"collision","collision":{…}}`; a `stop` ends the
//! server with the `collision` fault. End of input shuts the server down (the safe stop, exit 0),
//! except with `--zenoh` or `--foxglove`: a network server runs until `{"cmd":"shutdown"}` (on
//! stdin, on the gateway's Zenoh `cmd` key, or from Foxglove with `--foxglove-commands`) or a
//! signal, so it can run with stdin closed. SIGINT,
//! SIGTERM or any other terminating signal give the safe stop and exit 130.
//!
//! ```text
//! {"cmd":"step","vel_rad_s":0.2,"duration_s":2}
//! {"cmd":"sine","amplitude_rad":0.1,"frequency_hz":0.5,"duration_s":6}
//! {"cmd":"position","q_rad":0.05}
//! {"cmd":"compensation","mode":"observer","k_mu_per_s":200}
//! {"cmd":"stop"}
//! ```

use std::sync::mpsc::{self, SyncSender, TrySendError};
use std::time::{Duration, Instant};

use anyhow::Context;
use canjoint_gateway::controller::PositionLoop;
use canjoint_gateway::server::rt::Realtime;
use canjoint_gateway::server::{Command, IdleBehaviour, Reply, Subscription};
use clap::Args;
use serde_json::json;

use crate::args::Cli;
use crate::exit::{ExitError, from_fault};
use crate::experiment::{check_range, setup, warn_unarmed_watchdog};
use crate::lines::{Line, read_line};
use canjoint_gateway::rig::Sends;

/// Longest command line read, bytes; a longer one is an error reply.
const MAX_LINE_BYTES: u64 = 64 * 1024;

/// Lines waiting for stdout.
const OUT_QUEUE: usize = 1024;

/// How often the joints' last collisions are looked at, Hz: each stays in the snapshots until
/// the next one on its joint, so only collisions of one joint closer together than this
/// period share a line (the later one's).
const EVENT_RATE_HZ: f64 = 50.0;

/// How long the end of the run waits for the last lines to reach stdout.
const FLUSH_WAIT: Duration = Duration::from_secs(2);

/// What goes to the stdout thread.
enum Out {
    Line(String),
    /// Nothing more will be printed: flush and finish.
    End,
}

/// Arguments of `serve`.
#[derive(Debug, Clone, Args)]
pub struct ServeArgs {
    /// Print the state as JSON lines at this rate, Hz (0: none).
    #[arg(long, default_value_t = 0.0)]
    pub state_rate: f64,
    /// What joints do when nothing is asked of them (default: `[server] idle`, hold).
    #[arg(long)]
    pub idle: Option<IdleBehaviour>,
    /// Who closes the position loop: gateway (torque commands) or drive (the drive's own
    /// position controller, the compensation in its torque feed-forward) [default:
    /// `[control] position_loop`, gateway].
    #[arg(long, value_name = "OWNER")]
    pub position_loop: Option<PositionLoop>,
    /// Real-time scheduling of the control thread (SCHED_FIFO and mlockall): auto (where
    /// permitted, else a warning), on (or fail), off. `--rt` alone means on.
    #[arg(long, value_name = "MODE", default_value = "auto", num_args = 0..=1, default_missing_value = "on")]
    pub rt: Realtime,
    /// Write the bus traffic as candump -L lines.
    #[arg(long)]
    pub candump: Option<std::path::PathBuf>,
    /// Inject a fault into the embedded sim (repeatable).
    #[arg(long)]
    pub fault: Vec<String>,
    /// Payload of the embedded simulated joint, kg (sim only).
    #[arg(long)]
    pub payload: Option<f64>,
    /// Serve over Zenoh as well as stdin: state, status and timing published, commands as
    /// queries, ROS 2 JointState (see the README's "On the network").
    #[command(flatten)]
    pub net: crate::net::NetArgs,
    /// Serve the joints live to Foxglove as well (see docs/foxglove.md).
    #[command(flatten)]
    pub foxglove: crate::foxglove::FoxgloveArgs,
}

/// One line for stdout.
fn line(value: &impl serde::Serialize) -> String {
    serde_json::to_string(value).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"))
}

/// Serve until shut down.
pub fn run(cli: &Cli, args: &ServeArgs) -> anyhow::Result<()> {
    let mut config = cli.config()?;
    let rate_hz = config.control.rate_hz;
    if args.state_rate != 0.0 {
        check_range("--state-rate", args.state_rate, 0.01, rate_hz, "Hz")?;
    }
    args.foxglove.check(rate_hz)?;
    if let Some(idle) = args.idle {
        config.server.idle = idle;
    }
    if let Some(position_loop) = args.position_loop {
        config.control.position_loop = position_loop;
    }
    if let Some(kg) = args.payload {
        check_range("--payload", kg, 0.0, 100.0, "kg")?;
    }
    let mut setup = setup(cli, config)?;
    setup.options.candump = args.candump.clone();
    setup.options.realtime = args.rt;
    #[cfg(feature = "sim")]
    {
        setup.options.sim.faults = args
            .fault
            .iter()
            .map(|f| f.parse().map_err(|e| anyhow::anyhow!("--fault {f}: {e}")))
            .collect::<anyhow::Result<_>>()?;
        setup.options.sim.payload_kg = args.payload;
        setup.options.sim.real_time = true;
    }
    if !setup.is_sim() && (!args.fault.is_empty() || args.payload.is_some()) {
        anyhow::bail!("--fault and --payload set up the embedded sim; they need --bus sim");
    }
    let bench = setup.prepare(Sends::Commands)?;
    warn_unarmed_watchdog(&bench);
    if let Some(note) = bench.config.collision_note() {
        eprintln!("gateway: {note}");
    }
    let mut builder =
        bench.server_builder(bench.config.control.position_loop == PositionLoop::Drive);
    let states = (args.state_rate > 0.0).then(|| {
        let every = (rate_hz / args.state_rate).round().max(1.0) as u64;
        builder.subscribe(Subscription::decimated(every))
    });
    let events = builder.subscribe(Subscription::decimated(
        (rate_hz / EVENT_RATE_HZ).round().max(1.0) as u64,
    ));
    let (server, candump) = bench.serve_recorded(builder)?;
    let net = match args.net.start(&server, &bench, rate_hz) {
        Ok(net) => net,
        Err(e) => {
            // The drives are up: the safe stop before the error.
            let _ = server.shutdown();
            return Err(e);
        }
    };
    let live = match args.foxglove.start(&server, &bench.node_ids, rate_hz) {
        Ok(live) => live,
        Err(e) => {
            let _ = server.shutdown();
            if let Some((net, _)) = net {
                net.close();
            }
            return Err(e);
        }
    };
    eprintln!(
        "gateway: serving node {:?} on {} ({}); commands as JSON lines on stdin{}{}",
        bench.node_ids,
        bench.bus,
        bench.protocol,
        net.as_ref()
            .map(|(_, at)| format!(" and over Zenoh at {at}"))
            .unwrap_or_default(),
        live.as_ref()
            .map(|live| format!(
                "; live in Foxglove at ws://{} (commands {})",
                live.local_addr(),
                if args.foxglove.foxglove_commands {
                    "on"
                } else {
                    "off"
                }
            ))
            .unwrap_or_default()
    );

    let (out, queue) = mpsc::sync_channel::<Out>(OUT_QUEUE);
    let (flushed_tx, flushed) = mpsc::channel::<()>();
    let stopper = server.client();
    std::thread::Builder::new()
        .name("serve-stdout".into())
        .spawn(move || {
            for item in queue {
                let Out::Line(text) = item else { break };
                outln!("{text}");
                if crate::output::failure().is_some() {
                    // Nobody can read the replies or the state any more: the safe stop, then
                    // exit 1 (main reports the failed write).
                    let _ = stopper.send(Command::Shutdown);
                    return;
                }
            }
            let _ = flushed_tx.send(());
        })
        .context("starting the output thread")?;
    let state_thread = match states {
        Some(states) => {
            let out = out.clone();
            let thread = std::thread::Builder::new()
                .name("serve-state".into())
                .spawn(move || print_states(states, &out))
                .context("starting the state thread")?;
            Some(thread)
        }
        None => None,
    };
    let event_thread = {
        let out = out.clone();
        std::thread::Builder::new()
            .name("serve-events".into())
            .spawn(move || print_events(events, &out))
            .context("starting the event thread")?
    };
    let client = server.client();
    let replies = out.clone();
    let networked = net.is_some() || live.is_some();
    std::thread::Builder::new()
        .name("serve-stdin".into())
        .spawn(move || read_commands(&client, &replies, !networked))
        .context("starting the input thread")?;

    let outcome = server.join();
    if let Some((net, _)) = net {
        net.close();
    }
    if let Some(live) = live {
        live.close();
    }
    // The server is gone, so the state thread has its last snapshot: print everything before
    // exiting, within FLUSH_WAIT in case stdout is blocked.
    let give_up = Instant::now() + FLUSH_WAIT;
    if let Some(thread) = state_thread {
        let _ = thread.join();
    }
    let _ = event_thread.join();
    if send_before(&out, Out::End, give_up) {
        let _ = flushed.recv_timeout(give_up.saturating_duration_since(Instant::now()));
    }
    if let Some(e) = &outcome.stop_error {
        eprintln!("gateway: the safe stop: {e}");
    }
    if let Some(fault) = &outcome.fault {
        return Err(from_fault(fault));
    }
    // The last lines reach the candump file when its writer closes, after the run.
    match candump.map(|health| health.verdict()) {
        Some(Err(e)) => Err(ExitError {
            code: 1,
            message: e.to_string(),
        }
        .into()),
        _ => Ok(()),
    }
}

/// Prints the snapshots as state lines until the server has gone. A state line may be dropped
/// when stdout is slow (replies never are), except the last one, which tells how it ended.
fn print_states(
    states: impl IntoIterator<Item = std::sync::Arc<canjoint_gateway::server::Snapshot>>,
    out: &SyncSender<Out>,
) {
    let mut dropped = None;
    for snapshot in states {
        match out.try_send(Out::Line(line(&json!({ "state": &*snapshot })))) {
            Ok(()) => dropped = None,
            Err(TrySendError::Full(last)) => dropped = Some(last),
            Err(TrySendError::Disconnected(_)) => return,
        }
    }
    if let Some(last) = dropped {
        send_before(out, last, Instant::now() + FLUSH_WAIT);
    }
}

/// Prints an event line for each new collision of a joint until the server has gone; event
/// lines wait for room on stdout, as replies do.
fn print_events(
    snapshots: impl IntoIterator<Item = std::sync::Arc<canjoint_gateway::server::Snapshot>>,
    out: &SyncSender<Out>,
) {
    let mut printed = std::collections::BTreeMap::new();
    for snapshot in snapshots {
        for joint in &snapshot.joints {
            let Some(collision) = joint.collision else {
                continue;
            };
            if printed.insert(joint.node, collision) == Some(collision) {
                continue;
            }
            let event = json!({ "event": "collision", "collision": collision });
            if out.send(Out::Line(line(&event))).is_err() {
                return;
            }
        }
    }
}

/// Queues `item` for stdout, waiting for room until `give_up`; whether it was queued.
fn send_before(out: &SyncSender<Out>, mut item: Out, give_up: Instant) -> bool {
    loop {
        match out.try_send(item) {
            Ok(()) => return true,
            Err(TrySendError::Full(back)) if Instant::now() < give_up => {
                item = back;
                std::thread::sleep(Duration::from_millis(2));
            }
            Err(_) => return false,
        }
    }
}

/// Reads command lines until end of input, which shuts the server down if `shutdown_at_end`.
fn read_commands(
    client: &canjoint_gateway::server::Client,
    out: &SyncSender<Out>,
    shutdown_at_end: bool,
) {
    let stdin = std::io::stdin();
    let mut input = stdin.lock();
    let mut raw = Vec::new();
    for number in 1u64.. {
        let reply = match read_line(&mut input, &mut raw, MAX_LINE_BYTES) {
            Ok(Line::End) => break,
            Err(e) => {
                let _ = out.send(Out::Line(line(&Reply::error(
                    "?",
                    format!("reading stdin: {e}"),
                ))));
                break;
            }
            Ok(Line::TooLong) => Reply::error(
                "?",
                format!("line {number}: longer than {MAX_LINE_BYTES} bytes"),
            ),
            Ok(Line::Whole) => {
                let text = String::from_utf8_lossy(&raw);
                let text = text.trim();
                if text.is_empty() {
                    continue;
                }
                match serde_json::from_str::<Command>(text) {
                    Ok(command) => match client.send(command) {
                        Ok(reply) => reply,
                        Err(gone) => {
                            let _ = out.send(Out::Line(line(&Reply::error("?", gone.to_string()))));
                            return;
                        }
                    },
                    Err(e) => Reply::error("?", format!("line {number}: {e}")),
                }
            }
        };
        if out.send(Out::Line(line(&reply))).is_err() {
            break;
        }
    }
    if shutdown_at_end {
        let _ = client.send(Command::Shutdown);
    }
}
