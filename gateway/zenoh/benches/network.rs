//! The network side's cost, on one machine over loopback TCP.
//!
//! `cargo bench -p canjoint-zenoh --bench network` starts a `sim-node` (release build, or
//! `$SIM_NODE`; with `--rt` where permitted) on a free loopback port and serves its joint as
//! `gateway serve --zenoh` does: the joint server at 1 kHz over socketcand, its control
//! thread real-time where permitted, published over Zenoh on a free `tcp/127.0.0.1` port;
//! a client session connects to it over TCP. The supervisor's feedback bounds are relaxed as
//! in the system tests (a stall of this VM must not end the run). It measures:
//!
//! 1. `publish_one_state`: what the publishing thread does per cycle and joint (criterion):
//!    the state message as JSON and the ROS 2 JointState as CDR.
//! 2. Command latency: from a client's `torque` query leaving to the first CAN frame that
//!    carries the new torque (seen where the control thread hands it to the bus), p50 / p99
//!    over alternating ±0.05 N·m commands; also the query's round trip (the reply back at
//!    the client). The loop acts on a command in the cycle after it arrives, so up to one
//!    period (1 ms) of the figure is the wait for that cycle's samples.
//! 3. The loop's period jitter (|period − 1 ms| between consecutive command frames handed to
//!    the bus) and its own per-cycle work (the last sample received → the command sent) with
//!    and without a client subscribed to the joint's
//!    state at 1 kHz, in alternating windows of one run, so both see the same machine.
//!
//! The table goes to stdout, the numbers to `target/bench/zenoh-network.json`.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::Receiver;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};

use canjoint_gateway::Interrupt;
use canjoint_gateway::bus::{Bus, BusError, Decorator, SocketcandBus};
use canjoint_gateway::config::GatewayConfig;
use canjoint_gateway::server::rt::Realtime;
use canjoint_gateway::server::{Distribution, JointServer, Phase, Snapshot, Subscription};
use canjoint_protocol::{DriveProtocol, Frame};
use canjoint_zenoh::config::{Mode, session_config};
use canjoint_zenoh::remote::Remote;
use canjoint_zenoh::ros2::{JointStateMsg, cdr_encode};
use canjoint_zenoh::{NetOptions, NetServer, Ros2Options, StateMessage};
use criterion::Criterion;
use serde_json::json;
use zenoh::Wait;

const NODE: u8 = 1;
const GATEWAY: &str = "bench";
/// ODrive CANSimple Set_Input_Torque of node 1.
const TORQUE_FRAME_ID: u32 = ((NODE as u32) << 5) | 0x0E;
const COMMANDS: usize = 400;
/// Below the joint's static friction: the joint stays where it is.
const TORQUE_NM: f64 = 0.05;
const WINDOWS: usize = 16;
const WINDOW: Duration = Duration::from_millis(1500);
/// Left out at the start of each window (the subscriber's declaration settling).
const SETTLE: Duration = Duration::from_millis(200);
const PERIOD_S: f64 = 1e-3;

/// Torque frames the tap keeps (more than a window's).
const TAP_LEN: usize = 8192;

/// Torque frames the control thread handed to the bus: (when, value).
type Sent = Arc<Mutex<VecDeque<(Instant, [u8; 4])>>>;

/// The bus as the server sees it, noting when each torque frame is handed over.
struct TapBus {
    inner: SocketcandBus,
    sent: Sent,
}

impl Decorator for TapBus {
    type Inner = SocketcandBus;
    fn inner(&self) -> &SocketcandBus {
        &self.inner
    }
    fn inner_mut(&mut self) -> &mut SocketcandBus {
        &mut self.inner
    }
    fn send_frame(&mut self, frame: &Frame) -> Result<(), BusError> {
        let result = self.inner.send(frame);
        if frame.id().raw() == TORQUE_FRAME_ID && frame.payload().len() >= 4 {
            let mut value = [0; 4];
            value.copy_from_slice(&frame.payload()[..4]);
            let mut sent = self.sent.lock().expect("tap");
            if sent.len() == TAP_LEN {
                sent.pop_front();
            }
            sent.push_back((Instant::now(), value));
        }
        result
    }
}

fn free_endpoint() -> String {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    format!("tcp/127.0.0.1:{}", listener.local_addr().unwrap().port())
}

struct Bench {
    sim_node: Child,
    server: JointServer,
    net: NetServer,
    remote: Remote,
    cycles: Receiver<Arc<Snapshot>>,
    sent: Sent,
    endpoint: String,
}

/// The sim-node binary: `$SIM_NODE`, or the release build (built here).
fn sim_node_binary() -> std::path::PathBuf {
    if let Some(path) = std::env::var_os("SIM_NODE") {
        return path.into();
    }
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let status = Command::new(cargo)
        .args([
            "build",
            "--release",
            "--quiet",
            "-p",
            "canjoint-sim",
            "--bin",
            "sim-node",
        ])
        .status()
        .expect("cargo build");
    assert!(status.success(), "cargo build -p canjoint-sim failed");
    let exe = std::env::current_exe().expect("bench path");
    exe.parent()
        .and_then(|deps| deps.parent())
        .expect("target/release")
        .join("sim-node")
}

/// A sim-node on a free loopback port (`--rt` if it can have it): the child, its port and
/// whether it runs real-time.
fn sim_node() -> (Child, u16, bool) {
    let binary = sim_node_binary();
    for rt in [true, false] {
        let mut command = Command::new(&binary);
        command
            .args(["--listen", "127.0.0.1:0", "--protocol", "odrive", "--node"])
            .arg(NODE.to_string())
            .args(["--duration", "600"])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null());
        if rt {
            command.arg("--rt");
        }
        let mut child = command.spawn().expect("start sim-node");
        let mut lines = BufReader::new(child.stdout.take().expect("stdout")).lines();
        let port = lines.by_ref().map_while(Result::ok).find_map(|line| {
            line.strip_prefix("listening ")
                .and_then(|addr| addr.rsplit(':').next()?.trim().parse::<u16>().ok())
        });
        if let Some(port) = port {
            std::thread::spawn(move || lines.for_each(drop));
            return (child, port, rt);
        }
        let _ = child.kill();
        let _ = child.wait();
    }
    panic!("sim-node did not start")
}

fn start() -> Bench {
    let mut config = GatewayConfig::default();
    config.control.max_missed_cycles = 250;
    config.limits.max_feedback_age_s = Some(0.1);
    let protocol = DriveProtocol::default();
    let (sim_node, port, sim_rt) = sim_node();
    println!(
        "sim-node on 127.0.0.1:{port}, {}",
        if sim_rt {
            "--rt"
        } else {
            "without --rt (not permitted)"
        }
    );
    let bus = SocketcandBus::connect("127.0.0.1", port, "vcan0", &Interrupt::new())
        .expect("connect to sim-node");
    let sessions =
        canjoint_gateway::rig::sessions(&config, protocol, &[NODE], &bus, false).expect("sessions");
    let sent = Sent::default();
    let mut builder = JointServer::builder(canjoint_gateway::rig::server_config(
        &config,
        &[NODE],
        false,
    ))
    .realtime(Realtime::Auto);
    let cycles = builder.subscribe(Subscription {
        every: 1,
        queue: 8192,
        lossless: false,
    });
    let tap = TapBus {
        inner: bus,
        sent: sent.clone(),
    };
    let server = builder
        .start(Box::new(tap), None, sessions, Interrupt::new())
        .expect("server");
    let endpoint = free_endpoint();
    let session = zenoh::open(
        session_config(Mode::Router, None, std::slice::from_ref(&endpoint), &[]).expect("config"),
    )
    .wait()
    .expect("zenoh");
    let options = NetOptions {
        gateway: GATEWAY.into(),
        state_rate_hz: 1000.0,
        loop_rate_hz: config.control.rate_hz,
        watchdog_s: 0.2,
        ros2: Some(Ros2Options::default()),
    };
    let net = NetServer::start(session, &server, &[NODE], json!({}), &options).expect("net");
    let remote = Remote::connect(
        session_config(Mode::Client, None, &[], std::slice::from_ref(&endpoint)).expect("config"),
        GATEWAY,
    )
    .expect("client");
    Bench {
        sim_node,
        server,
        net,
        remote,
        cycles,
        sent,
        endpoint,
    }
}

/// Waits for the first running cycle; returns it.
fn running(cycles: &Receiver<Arc<Snapshot>>) -> Arc<Snapshot> {
    loop {
        let snapshot = cycles
            .recv_timeout(Duration::from_secs(30))
            .expect("the server runs");
        if snapshot.phase == Phase::Running && !snapshot.joints.is_empty() {
            return snapshot;
        }
    }
}

fn publish_one_state(c: &mut Criterion, snapshot: &Snapshot) {
    let joint = &snapshot.joints[0];
    c.bench_function("publish_one_state", |b| {
        b.iter(|| {
            let json = serde_json::to_string(&StateMessage::new(snapshot, joint)).unwrap();
            let ros = JointStateMsg::of(snapshot, Duration::from_secs(1_700_000_000));
            let cdr = cdr_encode(&ros).unwrap();
            std::hint::black_box((json, cdr))
        })
    });
}

/// Command latencies: (to the first frame, the reply's round trip).
fn command_latency(bench: &Bench) -> (Distribution, Distribution) {
    let (mut to_frame, mut round_trip) = (Distribution::default(), Distribution::default());
    let mut sign = 1.0;
    let mut missing = 0;
    for i in 0..COMMANDS {
        sign = -sign;
        let before = bench.sent.lock().unwrap().back().map(|&(_, value)| value);
        let t0 = Instant::now();
        let reply = bench
            .remote
            .command(
                Some(NODE),
                &json!({"cmd": "torque", "torque_nm": sign * TORQUE_NM}),
            )
            .expect("reply");
        let replied = t0.elapsed();
        assert_eq!(reply["ok"], true, "{reply}");
        // 15 ms and a fraction of a period that changes from command to command: the commands
        // land at every phase of the cycle, not phase-locked to it.
        std::thread::sleep(Duration::from_micros(15_000 + (i as u64 * 377) % 1000));
        let sent = bench.sent.lock().unwrap();
        let first = sent
            .iter()
            .find(|&&(at, value)| at > t0 && Some(value) != before);
        match first {
            Some(&(at, _)) if i > 0 => {
                to_frame.record_s((at - t0).as_secs_f64());
                round_trip.record_s(replied.as_secs_f64());
            }
            Some(_) => {}
            None => missing += 1,
        }
    }
    assert!(
        missing <= COMMANDS / 100,
        "{missing} commands showed no new torque frame"
    );
    (to_frame, round_trip)
}

#[derive(Default)]
struct Loop {
    jitter: Distribution,
    work: Distribution,
    cycles: u64,
    late: u64,
    /// Each window's period jitter p99, µs: how much windows of the same kind differ.
    window_jitter_p99_us: Vec<f64>,
}

/// Alternating windows without and with a 1 kHz state subscriber.
fn subscriber_cost(bench: &Bench) -> (Loop, Loop, f64) {
    let (mut without, mut with) = (Loop::default(), Loop::default());
    let received = Arc::new(AtomicU64::new(0));
    let mut subscribed_s = 0.0;
    for window in 0..WINDOWS {
        let subscribed = window % 2 == 1;
        let subscriber = subscribed.then(|| {
            let count = received.clone();
            bench
                .remote
                .session()
                .declare_subscriber(bench.remote.keys().state(NODE))
                .callback(move |_sample| {
                    count.fetch_add(1, Ordering::Relaxed);
                })
                .wait()
                .expect("subscriber")
        });
        let start = Instant::now();
        let stats = if subscribed { &mut with } else { &mut without };
        while bench.cycles.try_recv().is_ok() {}
        while start.elapsed() < WINDOW {
            let Ok(snapshot) = bench.cycles.recv_timeout(Duration::from_secs(1)) else {
                continue;
            };
            if start.elapsed() < SETTLE {
                continue;
            }
            stats.work.record_s(snapshot.timing.latency_s);
            stats.cycles += 1;
            stats.late += u64::from(snapshot.timing.late);
        }
        // The period: between consecutive command frames handed to the bus.
        let sends: Vec<Instant> = bench
            .sent
            .lock()
            .unwrap()
            .iter()
            .map(|&(at, _)| at)
            .filter(|&at| at > start + SETTLE)
            .collect();
        let mut window_jitter = Distribution::default();
        for pair in sends.windows(2) {
            let jitter_s = ((pair[1] - pair[0]).as_secs_f64() - PERIOD_S).abs();
            stats.jitter.record_s(jitter_s);
            window_jitter.record_s(jitter_s);
        }
        stats
            .window_jitter_p99_us
            .push(window_jitter.percentiles().p99_us);
        if let Some(subscriber) = subscriber {
            subscribed_s += WINDOW.as_secs_f64();
            subscriber.undeclare().wait().expect("undeclare");
        }
    }
    let rate_hz = received.load(Ordering::Relaxed) as f64 / subscribed_s;
    (without, with, rate_hz)
}

fn main() {
    let mut criterion = Criterion::default().configure_from_args();
    let bench = start();
    let first = running(&bench.cycles);
    publish_one_state(&mut criterion, &first);
    criterion.final_summary();

    let (to_frame, round_trip) = command_latency(&bench);
    let (without, with, rate_hz) = subscriber_cost(&bench);

    let (f, r) = (to_frame.percentiles(), round_trip.percentiles());
    println!(
        "\nZenoh over tcp/127.0.0.1 ({}), one sim-node joint over socketcand at 1 kHz",
        bench.endpoint
    );
    println!(
        "command → first CAN frame with it: p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs ({} commands)",
        f.p50_us, f.p99_us, f.max_us, f.samples
    );
    println!(
        "command → reply at the client:     p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
        r.p50_us, r.p99_us, r.max_us
    );
    println!(
        "\n| loop | cycles | late | period jitter p50 / p99 / max | p99 of each window | own work per cycle p50 / p99 / max |"
    );
    println!("|---|---|---|---|---|---|");
    for (name, l) in [
        ("no subscriber", &without),
        ("1 kHz state subscriber", &with),
    ] {
        let (j, w) = (l.jitter.percentiles(), l.work.percentiles());
        let (lo, hi) = l
            .window_jitter_p99_us
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        println!(
            "| {name} | {} | {} | {:.1} / {:.1} / {:.1} µs | {lo:.0}–{hi:.0} µs | {:.1} / {:.1} / {:.1} µs |",
            l.cycles, l.late, j.p50_us, j.p99_us, j.max_us, w.p50_us, w.p99_us, w.max_us
        );
    }
    let cost = |f: fn(&Loop) -> f64| f(&with) - f(&without);
    let jitter_cost_us = cost(|l| l.jitter.percentiles().p99_us);
    let work_cost_us = cost(|l| l.work.percentiles().p99_us);
    println!(
        "\nthe subscriber received {rate_hz:.1} states/s; its cost to the loop at p99: period jitter {jitter_cost_us:+.1} µs, own work {work_cost_us:+.1} µs (target ≤ 10 µs)"
    );

    let report = json!({
        "endpoint": bench.endpoint,
        "commands": f.samples,
        "command_to_first_frame": f,
        "command_round_trip": r,
        "without_subscriber": {"cycles": without.cycles, "late": without.late,
            "period_jitter": without.jitter.percentiles(), "work": without.work.percentiles(),
            "window_period_jitter_p99_us": without.window_jitter_p99_us},
        "with_subscriber": {"cycles": with.cycles, "late": with.late,
            "period_jitter": with.jitter.percentiles(), "work": with.work.percentiles(),
            "window_period_jitter_p99_us": with.window_jitter_p99_us},
        "subscriber_rate_hz": rate_hz,
        "subscriber_cost_p99_us": {"period_jitter": jitter_cost_us, "work": work_cost_us},
    });
    let dir = std::env::current_exe()
        .ok()
        .and_then(|exe| Some(exe.parent()?.parent()?.parent()?.join("bench")))
        .unwrap_or_else(|| "target/bench".into());
    let _ = std::fs::create_dir_all(&dir);
    let path = dir.join("zenoh-network.json");
    match std::fs::write(&path, format!("{report:#}\n")) {
        Ok(()) => println!("numbers in {}", path.display()),
        Err(e) => eprintln!("cannot write {}: {e}", path.display()),
    }
    bench.remote.close();
    let outcome = bench.server.shutdown();
    bench.net.close();
    let mut sim_node = bench.sim_node;
    let _ = sim_node.kill();
    let _ = sim_node.wait();
    if let Some(fault) = outcome.fault {
        eprintln!("the server stopped during the run: {fault}");
        std::process::exit(1);
    }
}
