//! `sim-node`: emulated joint drivers (ODrive fw 0.6 / fw 0.5 or MIT) with their plants, served
//! on a socketcand raw-mode TCP port (default 127.0.0.1:29536) or a SocketCAN interface,
//! in real time, until Ctrl-C / SIGTERM or `--duration`.
//!
//! With `--listen`, the first line on stdout is `listening ADDR:PORT` (port 0 picks a free one).
//! Every usage or start-up error ends it with one line on stderr and exit status 1 (`--help`
//! and `--version` exit 0); on exit it logs a one-line summary of the server's counters.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, bail};
use canjoint_protocol::{DriveProtocol, ProtocolChoice, ProtocolError};
use canjoint_sim::arm_file;
use canjoint_sim::attach::realtime::{Runner, RunnerOptions, TruthSink};
use canjoint_sim::attach::{BusEvent, BusLink, Quirk, socketcan, socketcand};
use canjoint_sim::faults::FaultSpec;
use canjoint_sim::node_config::SimConfig;
use canjoint_sim::rig::Rig;
use canjoint_sim::virtual_bus::VirtualBus;
use clap::Parser;
use tracing_subscriber::EnvFilter;

/// Emulated ODrive / MIT / moteus / RobStride / CyberGear joint drivers with a physical plant,
/// on socketcand TCP or SocketCAN (CAN FD for moteus).
#[derive(Debug, Parser)]
#[command(name = "sim-node", version)]
struct Args {
    /// SocketCAN interface to serve on (e.g. vcan0).
    #[arg(long, value_name = "IFACE", conflicts_with = "listen")]
    bus: Option<String>,
    /// socketcand raw-mode TCP address to listen on [default: 127.0.0.1:29536].
    #[arg(long, value_name = "ADDR:PORT")]
    listen: Option<SocketAddr>,
    /// Protocol: odrive-0.6, odrive-0.5 (alias odrive-v3), mit, damiao, moteus (CAN FD: on
    /// SocketCAN only), robstride (model from [node] model) or cybergear; odrive is an ODrive
    /// on fw 0.6.
    #[arg(long, default_value = "odrive", value_parser = emulated_protocol)]
    protocol: DriveProtocol,
    /// Node (MIT: motor) id; repeat or give a comma list for several nodes [default: 0; 1 for
    /// moteus, robstride and cybergear].
    #[arg(long, value_name = "N", value_delimiter = ',')]
    node: Vec<u8>,
    /// TOML file with [plant], [node] and [bus] sections.
    // The brackets are TOML table names in the --help text, not rustdoc links.
    #[allow(rustdoc::broken_intra_doc_links)]
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Payload mass, kg (overrides plant.joint.payload_kg; with --arm: at the end effector,
    /// beyond what the arm file's model assumes).
    #[arg(long, value_name = "KG")]
    payload: Option<f64>,
    /// External torque on the joint's link over time, added to plant.disturbance: `step:T:NM[:D]`,
    /// `sine:NM:HZ[:T]` or `ramp:T:NM_PER_S:MAX_NM` (plant time in s, N·m); repeat to add.
    #[arg(long, value_name = "SPEC")]
    disturbance: Vec<canjoint_sim::plant::Disturbance>,
    /// Serve an arm: the gateway's arm file (its model, URDF or planar, and a drive per joint),
    /// the arm moving as one plant; each joint's drive on the socketcand channel its `bus`
    /// names (the last part: `socketcand://HOST:PORT/can1` → `can1`; default `can0`).
    #[arg(long, value_name = "FILE", conflicts_with = "node")]
    arm: Option<PathBuf>,
    /// Seed of the plants' noise and of fault injection.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Write the ground truth every 1 ms to this CSV file.
    #[arg(long, value_name = "FILE.csv")]
    truth: Option<PathBuf>,
    /// Inject a fault, e.g. drop=0.1, delay=2ms, jitter=1ms, corrupt=0.01, silent-after=3s,
    /// reboot-at=2s, no-heartbeat, calibration-fails, drive-error=motor-over-temp@2s,
    /// push=T:NM[:DURATION] (repeatable).
    #[arg(long, value_name = "SPEC")]
    fault: Vec<FaultSpec>,
    /// Stop after this many seconds, in (0, 1e7].
    #[arg(long, value_name = "S", value_parser = parse_duration_s)]
    duration: Option<f64>,
    /// Run the realtime thread at SCHED_FIFO priority 50 with all memory locked (needs root,
    /// or CAP_SYS_NICE and CAP_IPC_LOCK): the sim stands in for hardware.
    #[arg(long)]
    rt: bool,
    /// Test quirk of the socketcand server: reset-on-close behaves like the socketcand
    /// daemon when a client closes (a client that closes without draining can lose its last
    /// frames).
    #[arg(long, value_enum, value_name = "QUIRK", conflicts_with = "bus")]
    quirk: Option<Quirk>,
    /// Write the emulated fw 0.6 axis' endpoint table to FILE, in the layout of an ODrive
    /// flat_endpoints.json (for the gateway's `param` and `config --endpoints`), and exit.
    #[arg(long, value_name = "FILE")]
    write_endpoints: Option<PathBuf>,
}

/// How long a `--fault bus-off@T` lasts: the controller restarts after it, as with
/// `ip link set can0 type can restart-ms 100`.
const BUS_OFF_RESTART_S: f64 = 0.1;

/// Longest `--duration`, s (≈ 116 days).
const MAX_DURATION_S: f64 = 1e7;

fn parse_duration_s(text: &str) -> anyhow::Result<f64> {
    match text.parse::<f64>() {
        Ok(s) if s > 0.0 && s <= MAX_DURATION_S => Ok(s),
        Ok(_) => bail!("must be a number of seconds in (0, {MAX_DURATION_S:e}]"),
        Err(err) => bail!("not a number of seconds: {err}"),
    }
}

/// The buses to serve and their channel names (none: one bus under any name).
fn build_rig(args: &Args) -> anyhow::Result<(Rig, Vec<String>)> {
    let mut config = match &args.config {
        Some(path) => SimConfig::load(path)?,
        None => SimConfig::default(),
    };
    let mut rig = match &args.arm {
        Some(path) => {
            // The message names its cause already: printed as a chain, it would say it twice.
            let arm = arm_file::load(path).map_err(|e| anyhow::anyhow!("{e}"))?;
            if !args.disturbance.is_empty() {
                bail!("--disturbance acts on the single-joint plant, not on an --arm");
            }
            if args.fault.iter().any(FaultSpec::pushes) {
                bail!("--fault push acts on the single-joint plant, not on an --arm");
            }
            let payload_kg = args.payload.unwrap_or(0.0);
            if !(payload_kg.is_finite() && payload_kg >= 0.0) {
                bail!("--payload {payload_kg}: must be a mass >= 0 kg");
            }
            let channels = arm_file::channels(&arm);
            if args.bus.is_some() && channels.len() > 1 {
                bail!(
                    "--arm {}: its joints are on {} channels ({}); a SocketCAN interface is one bus, serve them over socketcand",
                    path.display(),
                    channels.len(),
                    channels.join(", ")
                );
            }
            let rig = arm_file::rig(&arm, args.protocol, &config.node, payload_kg, args.seed)
                .map_err(|e| anyhow::anyhow!("--arm {}: {e}", path.display()))?;
            (rig, channels)
        }
        None => {
            config
                .plant
                .disturbance
                .extend(args.disturbance.iter().copied());
            if let Some(payload_kg) = args.payload {
                config.plant.joint.payload_kg = payload_kg;
                config
                    .plant
                    .validate()
                    .with_context(|| format!("--payload {payload_kg}"))?;
            }
            // Node 0 by default, matching the gateway's default `--node`; 1 for the drives
            // whose id 0 is no drive's (moteus, RobStride, CyberGear).
            let ids = if args.node.is_empty() {
                vec![default_node(args.protocol)]
            } else {
                args.node.clone()
            };
            let mut bus = VirtualBus::new(args.seed);
            for id in ids {
                bus.add_node(args.protocol, id, config.plant.clone(), config.node.clone())
                    .with_context(|| format!("--node {id}"))?;
            }
            (Rig::single(bus), Vec::new())
        }
    };
    for bus in rig.0.buses_mut() {
        bus.configure(&config.bus)?;
    }
    for spec in &args.fault {
        for bus in rig.0.buses_mut() {
            // A bus-off here ends like one on a SocketCAN interface with restart-ms.
            bus.restart_after(BUS_OFF_RESTART_S);
            bus.inject(*spec);
        }
    }
    Ok(rig)
}

async fn wait_for_stop(duration: Option<f64>) -> anyhow::Result<()> {
    let mut sigterm = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        .context("cannot install the SIGTERM handler")?;
    let timeout = async {
        match duration {
            Some(s) => tokio::time::sleep(Duration::from_secs_f64(s)).await,
            None => std::future::pending().await,
        }
    };
    tokio::select! {
        _ = tokio::signal::ctrl_c() => tracing::info!("interrupted"),
        _ = sigterm.recv() => tracing::info!("terminated"),
        () = timeout => tracing::info!("duration reached"),
    }
    Ok(())
}

/// The transport, ready to be served.
enum Transport {
    Socketcan(String, tokio::sync::mpsc::Receiver<BusEvent>),
    Socketcand(tokio::net::TcpListener),
}

async fn run(args: Args) -> anyhow::Result<()> {
    let (rig, channels) = build_rig(&args)?;
    let truth: Option<TruthSink> = match &args.truth {
        Some(path) => {
            let file = File::create(path).with_context(|| format!("--truth {}", path.display()))?;
            Some(Box::new(BufWriter::new(file)))
        }
        None => None,
    };
    let (link, mut hub) = BusLink::with_channels(channels);
    // Bind first and start the runner next, so that `listening` is printed only once both
    // have worked.
    let transport = match &args.bus {
        Some(interface) => Transport::Socketcan(interface.clone(), hub.tap()),
        None => {
            socketcand::refuse_fd(args.protocol)?;
            let addr = args
                .listen
                .unwrap_or_else(|| SocketAddr::from(([127, 0, 0, 1], 29536)));
            let listener = tokio::net::TcpListener::bind(addr)
                .await
                .with_context(|| format!("--listen {addr}: cannot bind"))?;
            Transport::Socketcand(listener)
        }
    };
    let options = RunnerOptions {
        truth,
        realtime: args.rt,
        quirk: args.quirk,
    };
    let protocol = args.protocol;
    let runner =
        Runner::start_rig(rig, hub, options).context("cannot start the realtime thread")?;
    let transport = match transport {
        Transport::Socketcan(interface, tap) => tokio::spawn(async move {
            let mode = if protocol.needs_fd() {
                socketcan::Mode::Fd
            } else {
                socketcan::Mode::Classic
            };
            socketcan::serve(&interface, mode, link, tap)
                .await
                .map_err(anyhow::Error::from)
        }),
        Transport::Socketcand(listener) => {
            let mut stdout = std::io::stdout();
            writeln!(stdout, "listening {}", listener.local_addr()?)?;
            stdout.flush()?;
            tokio::spawn(async move {
                socketcand::serve(listener, link).await;
                Ok(())
            })
        }
    };
    let outcome = tokio::select! {
        stop = wait_for_stop(args.duration) => stop,
        ended = transport => ended.context("transport task failed")?,
    };
    let stats = Arc::clone(runner.stats());
    let stopped = runner.stop();
    tracing::info!("{}", stats.summary());
    let rig = stopped.context("truth file")?;
    let (host_frames, node_frames) = rig.buses().iter().fold((0, 0), |(host, node), bus| {
        let drops = bus.dropped();
        (host + drops.host_frames, node + drops.node_frames)
    });
    tracing::info!(
        "summary: {host_frames} host frames and {node_frames} node frames dropped for a full \
         wire queue (the bus overloaded)"
    );
    outcome
}

/// The arguments, or the exit code: 0 after `--help` / `--version`, 1 for a usage error (with
/// its reason on one line).
/// Writes the sim's endpoint file, versioned as the emulated axis reports itself.
fn write_endpoints(path: &std::path::Path) -> ExitCode {
    use canjoint_sim::node::odrive::{FIRMWARE_VERSION, HARDWARE_VERSION, sdo};
    let dotted = |v: [u8; 3]| format!("{}.{}.{}", v[0], v[1], v[2]);
    let text = sdo::endpoint_file(&dotted(FIRMWARE_VERSION), &dotted(HARDWARE_VERSION));
    match std::fs::write(path, text) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("sim-node: --write-endpoints {}: {err}", path.display());
            ExitCode::FAILURE
        }
    }
}

fn parse_args() -> Result<Args, ExitCode> {
    Args::try_parse().map_err(|err| {
        use clap::error::ErrorKind;
        if matches!(
            err.kind(),
            ErrorKind::DisplayHelp | ErrorKind::DisplayVersion
        ) {
            let _ = err.print();
            return ExitCode::SUCCESS;
        }
        let text = err.to_string();
        let reason = text
            .lines()
            .find(|line| !line.trim().is_empty())
            .unwrap_or("invalid arguments")
            .trim_start_matches("error: ");
        eprintln!("sim-node: {reason} (see --help)");
        ExitCode::FAILURE
    })
}

/// The node id without `--node`.
fn default_node(protocol: DriveProtocol) -> u8 {
    match protocol {
        DriveProtocol::Moteus | DriveProtocol::Robstride | DriveProtocol::Cybergear => 1,
        _ => 0,
    }
}

/// `--protocol`: an emulated drive runs one firmware, so `odrive` is fw 0.6.
fn emulated_protocol(name: &str) -> Result<DriveProtocol, ProtocolError> {
    name.parse::<ProtocolChoice>().map(ProtocolChoice::assumed)
}

fn main() -> ExitCode {
    let args = match parse_args() {
        Ok(args) => args,
        Err(code) => return code,
    };
    if let Some(path) = &args.write_endpoints {
        return write_endpoints(path);
    }
    tracing_subscriber::fmt()
        .with_env_filter(
            EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    // The runtime only accepts connections and runs handshakes (and the SocketCAN adapter):
    // the runner thread serves the clients in raw mode.
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
    {
        Ok(runtime) => runtime,
        Err(err) => {
            eprintln!("sim-node: cannot start the runtime: {err}");
            return ExitCode::FAILURE;
        }
    };
    match runtime.block_on(run(args)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("sim-node: {err:#}");
            ExitCode::FAILURE
        }
    }
}
