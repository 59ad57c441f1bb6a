//! The gateway on the network, across processes on 127.0.0.1: a sim-node over socketcand,
//! `gateway serve --zenoh` on it, and clients that share nothing with the gateway but the
//! wire: the Python client of `scripts/` (eclipse-zenoh from PyPI), `gateway remote monitor`,
//! and a ROS 2 reference script that reads and writes CDR with the pure-Python `rosbags`.
//!
//! - The Python client runs a step and a sine; scored by the gateway's own scoring code, they
//!   agree with the in-process `gateway step` / `gateway sine` against the same sim-node
//!   within the tolerances below (the network run is a joint-server motion, the in-process
//!   one an experiment loop: same controller, a different session and a different moment of
//!   the simulated joint's noise).
//! - `gateway remote monitor` sees the state at the configured `--zenoh-rate`, counted on the
//!   server's clock (a loaded machine may delay the stream, not thin it), also while another
//!   subscriber process is frozen (SIGSTOP).
//! - Killing the Python client (SIGKILL) mid-motion makes the server fall back to its idle
//!   behaviour within the watchdog timeout, and say so on status.
//! - `rosbags` decodes the JointState (type name and RIHS01 hash in the key match its own),
//!   and a position command it encodes moves the joint.
//! - A collision the detector reports is an event line on `serve`'s stdout and in the joint's
//!   status, and `rosbags` reads the push as the effort on the ROS 2 `external_torque` topic.
//!
//! Python comes from `$CANJOINT_PYTHON` (the venv scripts/test.sh makes, with
//! scripts/requirements-zenoh.txt and rosbags); without it the test says it is skipped.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use canjoint_gateway::experiment::{step_metrics, tracking_metrics};
use canjoint_gateway::record::CycleRow;
use canjoint_system_tests::gateway::{Gateway, TEST_MAX_FEEDBACK_AGE_S};
use canjoint_system_tests::lines::LineChild;
use canjoint_system_tests::process::{Scratch, Signal, signal, wait_bounded};
use canjoint_system_tests::serve::{ServeCommand, SimNodes, exclusive, test_config};
use canjoint_system_tests::{Child, ODRIVE, binary, build_binaries};
use serde_json::Value;

const NODE: u8 = 1;
/// `--zenoh-rate`: half the 1 kHz loop rate, so the decimation shows.
const STATE_RATE_HZ: f64 = 500.0;
/// `--watchdog`, s.
const WATCHDOG_S: f64 = 0.5;
/// The share of published states a client must see beside the two CPU hogs.
const MOST_DELIVERED: f64 = 0.8;
const GATEWAY: &str = "systest";
const STEP: (f64, f64) = (0.5, 2.0);
const SINE: (f64, f64, f64) = (0.2, 1.0, 4.0);
/// The sine is scored after its first second, as `gateway sine` does.
const SINE_SKIP_S: f64 = 1.0;
const K_MU_PER_S: f64 = 100.0;
const RUN_LIMIT: Duration = Duration::from_secs(60);

/// Relative and absolute tolerance of each metric compared: a value agrees when
/// |network − in-process| ≤ abs + rel · |in-process|. Times get 3 ms for the 2 ms between
/// published states; the rest allow for the simulated joint's sensor noise and two sessions.
const TOLERANCES: &[(&str, f64, f64)] = &[
    ("rise_time_s", 0.2, 0.003),
    // The 10–90 % rise spans ~11 cycles: beside the CPU hogs one wall-clock stall of a few
    // milliseconds in it moved t90 by 6 ms (rise 5.7 ms, t90 17.4 ms vs 11.4 in-process).
    ("t90_s", 0.2, 0.010),
    ("overshoot_pct", 0.3, 3.0),
    ("rms_vel_error_rad_s", 0.25, 0.005),
    ("rms_pos_error_rad", 0.3, 0.0002),
    ("steady_rms_vel_error_rad_s", 0.5, 0.002),
    // A maximum is set by the worst cycle: beside the CPU hogs one late cycle of the server
    // doubled it (1.38 vs 0.70 mrad) while the RMS errors agreed within 4 %.
    ("max_abs_pos_error_rad", 1.5, 0.0002),
];

fn python() -> Option<OsString> {
    let python = std::env::var_os("CANJOINT_PYTHON");
    if python.is_none() {
        eprintln!("skipped: CANJOINT_PYTHON not set (scripts/test.sh sets it)");
    }
    python
}

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path)
}

fn free_endpoint() -> String {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    format!("tcp/127.0.0.1:{}", listener.local_addr().unwrap().port())
}

/// `gateway serve --zenoh` of `node` on `bus` as [`GATEWAY`], listening at `endpoint`.
fn zenoh_serve(
    bus: &str,
    node: u8,
    config: &str,
    endpoint: &str,
    scratch: &Scratch,
) -> ServeCommand {
    ServeCommand::new(bus, ODRIVE, &[node], config, 10.0, scratch, "serve")
        .arg("--zenoh")
        .arg("--listen")
        .arg(endpoint)
        .arg("--name")
        .arg(GATEWAY)
}

/// The rows of a CSV with the `--record` columns (extra columns are ignored).
fn rows(path: &Path) -> Vec<CycleRow> {
    csv::Reader::from_path(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .deserialize()
        .collect::<Result<_, _>>()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// How many times the network step is run when a stall cut into its rise.
const ATTEMPTS: usize = 3;

/// The part of a step where one stall decides its overshoot and t90, s.
const RISE_S: f64 = 0.05;
/// A gap in a sine's published states that is a stall of the machine, not Zenoh dropping a
/// few states (gaps of 3–4 states beside the hogs): 10 periods. A 100 ms stall of the
/// sim-node left gaps of 50 ms and raised the RMS velocity error by 60 %.
const SINE_STALL_S: f64 = 10.0 / STATE_RATE_HZ;

/// The first gap between two published states from `from_s` to `to_s` longer than
/// `longest_s` (the loop ran no cycle meanwhile): its times.
fn gap(rows: &[CycleRow], from_s: f64, to_s: f64, longest_s: f64) -> Option<(f64, f64)> {
    rows.windows(2)
        .skip_while(|w| w[1].t_s < from_s)
        .take_while(|w| w[0].t_s < to_s)
        .find(|w| w[1].t_s - w[0].t_s > longest_s)
        .map(|w| (w[0].t_s, w[1].t_s))
}

/// Runs `motion` again (at most [`ATTEMPTS`] times in all) while `stall` finds a stall of the
/// machine in its rows: such a run measures the stall, not the network. The last rows.
fn unstalled(
    what: &str,
    mut motion: impl FnMut() -> Vec<CycleRow>,
    stall: impl Fn(&[CycleRow]) -> Option<(f64, f64)>,
) -> Vec<CycleRow> {
    let mut attempt = 1;
    loop {
        let rows = motion();
        match stall(&rows) {
            Some((from_s, to_s)) if attempt < ATTEMPTS => eprintln!(
                "{what} attempt {attempt}: no state published from t = {from_s:.4} s to {to_s:.4} s (a stall of the machine); running it again"
            ),
            _ => return rows,
        }
        attempt += 1;
    }
}

/// Asserts that every metric of `network` named in [`TOLERANCES`] agrees with `local`.
fn assert_agree(what: &str, network: &Value, local: &Value) {
    let mut compared = 0;
    for &(key, rel, abs) in TOLERANCES {
        let (Some(n), Some(l)) = (network[key].as_f64(), local[key].as_f64()) else {
            continue;
        };
        compared += 1;
        eprintln!("{what} {key}: network {n:.6}, in-process {l:.6}");
        assert!(
            (n - l).abs() <= abs + rel * l.abs(),
            "{what}: {key} {n} over the network, {l} in-process (tolerance {abs} + {rel}·|in-process|)"
        );
    }
    for friction in ["observer_friction", "compensation_friction"] {
        let (n, l) = (
            network[friction]["rmse_nm"].as_f64(),
            local[friction]["rmse_nm"].as_f64(),
        );
        if let (Some(n), Some(l)) = (n, l) {
            compared += 1;
            eprintln!("{what} {friction}.rmse_nm: network {n:.5}, in-process {l:.5}");
            assert!(
                (n - l).abs() <= 0.02 + 0.3 * l,
                "{what}: {friction} RMSE {n} N·m over the network, {l} in-process"
            );
        }
    }
    assert!(compared >= 3, "{what}: only {compared} metrics compared");
}

/// The in-process experiment's metrics against the sim-node at `bus`.
fn in_process(bus: &str, args: &[&str], scratch: &Scratch, label: &str) -> Value {
    let run = Gateway::new(bus, ODRIVE, NODE, args, scratch, label).run(RUN_LIMIT);
    run.assert_exit(0);
    run.json()["metrics"].clone()
}

/// Runs the Python client to the end; the CSV it wrote.
fn python_motion(python: &OsString, endpoint: &str, scratch: &Scratch, args: &[&str]) -> PathBuf {
    let csv = scratch.path(&format!("python-{}.csv", args[0]));
    let mut command = Command::new(python);
    command
        .arg(repo("scripts/zenoh_client.py"))
        .args(["--connect", endpoint, "--name", GATEWAY, "--csv"])
        .arg(&csv)
        .args(args)
        .stdin(Stdio::null());
    let stderr = scratch.path(&format!("python-{}.stderr", args[0]));
    let mut client = LineChild::spawn(command, "the python client", &stderr);
    let (status, _) = wait_bounded(&mut client.child, RUN_LIMIT, "python client");
    assert!(status.success(), "python client: {}", client.stderr());
    csv
}

/// A `gateway remote monitor --json`, its stderr in `<label>.stderr`.
fn monitor(endpoint: &str, scratch: &Scratch, duration_s: f64, label: &str) -> LineChild {
    let mut command = Command::new(binary("canjoint-gateway-cli", "gateway"));
    command
        .args(["remote", "--connect", endpoint, "--name", GATEWAY, "--json"])
        .args(["monitor", "--duration", &duration_s.to_string()])
        .stdin(Stdio::null());
    let stderr = scratch.path(&format!("{label}.stderr"));
    LineChild::spawn(command, "gateway remote monitor", &stderr)
}

/// `gateway remote --json status` against the server at `endpoint`, with no `--joint`: its
/// one JSON object (the command must succeed).
fn remote_status(endpoint: &str) -> Value {
    let out = Command::new(binary("canjoint-gateway-cli", "gateway"))
        .args(["remote", "--connect", endpoint, "--name", GATEWAY, "--json"])
        .arg("status")
        .output()
        .expect("gateway remote status");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "remote status: {stderr}");
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("status {e}: {stderr}"))
}

fn state(line: &str) -> Value {
    serde_json::from_str(line).unwrap_or_else(|e| panic!("monitor line {line:?}: {e}"))
}

/// How long a subscriber is frozen: beyond the 2 s lease `gateway remote` announces, so the
/// server gives up on it meanwhile.
const FREEZE: Duration = Duration::from_secs(6);

/// A subscriber process frozen with SIGSTOP (its sockets open, reading nothing, answering
/// nothing) costs the others and the loop nothing: `watcher` goes on seeing every published
/// state on time, and the frozen one finds, once it thaws, that what was published meanwhile
/// was not kept for it.
fn stalled_subscriber(endpoint: &str, scratch: &Scratch, watcher: &LineChild) {
    let frozen = monitor(endpoint, scratch, 120.0, "frozen");
    let _ = state(&frozen.expect_line(Duration::from_secs(20)));
    signal(&frozen.child, Signal::Stop);
    let since = Instant::now();
    let mut seen: Vec<(f64, u64)> = Vec::new();
    while since.elapsed() < FREEZE {
        if let Some((_, line)) = watcher.next(Duration::from_secs(1)) {
            let s = state(&line);
            seen.push((
                s["server_t_s"].as_f64().unwrap(),
                s["seq"].as_u64().unwrap(),
            ));
        }
    }
    signal(&frozen.child, Signal::Cont);
    let late = &seen[seen.len() / 2..];
    let span_s = late.last().unwrap().0 - late[0].0;
    let rate_hz = (late.len() - 1) as f64 / span_s;
    let worst_gap_s = late.windows(2).map(|w| w[1].0 - w[0].0).fold(0.0, f64::max);
    eprintln!(
        "a subscriber frozen for {FREEZE:?}: the other one saw {rate_hz:.1} Hz in its second \
         half, the longest gap {:.1} ms of server time",
        1e3 * worst_gap_s
    );
    // Held up by the frozen one, the watcher would see nothing until the server gave up on
    // it (the 2 s lease). How many states arrive beside CPU hogs is a performance figure:
    // most of them is this test's.
    assert!(
        rate_hz >= MOST_DELIVERED * STATE_RATE_HZ && worst_gap_s < 0.5,
        "a frozen subscriber slowed the others: {rate_hz:.1} Hz, a gap of {worst_gap_s:.3} s"
    );
    // Thawed, it reads what was queued for it, then a jump: what it was not sent.
    let mut last_seq = None;
    let mut widest_jump = 0;
    let give_up = Instant::now() + Duration::from_secs(20);
    while Instant::now() < give_up {
        let Some((_, line)) = frozen.next(Duration::from_secs(1)) else {
            continue;
        };
        let seq = state(&line)["seq"].as_u64().unwrap();
        if let Some(last) = last_seq {
            widest_jump = widest_jump.max(seq.saturating_sub(last));
        }
        last_seq = Some(seq);
        if seq >= seen.last().unwrap().1 {
            break;
        }
    }
    eprintln!("the thawed subscriber's widest jump: {widest_jump} cycles");
    assert!(
        widest_jump > 1000,
        "the frozen subscriber missed nothing (widest jump {widest_jump} cycles): something \
         kept {FREEZE:?} of states for it"
    );
}

#[test]
fn a_python_client_steps_and_sines_a_joint_served_over_zenoh_like_the_in_process_gateway() {
    let Some(python) = python() else { return };
    let _slot = exclusive();
    build_binaries();
    let scratch = Scratch::new("zenoh");
    let sim = SimNodes::start(ODRIVE, &[NODE], None, &scratch);
    let bus = sim.bus().to_owned();

    let (velocity, duration) = (STEP.0.to_string(), STEP.1.to_string());
    let local_step = in_process(
        &bus,
        &["step", "--velocity", &velocity, "--duration", &duration],
        &scratch,
        "step",
    );
    let (amplitude, frequency, sine_s) =
        (SINE.0.to_string(), SINE.1.to_string(), SINE.2.to_string());
    let sine_args = [
        "sine",
        "--amplitude",
        &amplitude,
        "--frequency",
        &frequency,
        "--duration",
        &sine_s,
    ];
    let local_sine = in_process(&bus, &sine_args, &scratch, "sine");

    let endpoint = free_endpoint();
    let limits = format!("[limits]\nmax_feedback_age_s = {TEST_MAX_FEEDBACK_AGE_S}");
    let mut serve = zenoh_serve(&bus, NODE, &test_config("", &limits), &endpoint, &scratch)
        .arg("--zenoh-rate")
        .arg(&STATE_RATE_HZ.to_string())
        .arg("--watchdog")
        .arg(&WATCHDOG_S.to_string())
        .spawn();
    serve.until_running(&[NODE]);

    // A step and a sine from Python, scored like the in-process runs. A step whose rise a
    // wall-clock stall of the machine cut into is run again: its overshoot is the stall's.
    // So is a sine with a long stall where it is scored.
    let step_rows = unstalled(
        "step",
        || {
            rows(&python_motion(
                &python,
                &endpoint,
                &scratch,
                &["step", "--velocity", &velocity, "--duration", &duration],
            ))
        },
        |rows| gap(rows, 0.0, RISE_S, 3.0 / STATE_RATE_HZ),
    );
    // The publisher skips to the newest state when its thread was held up, and Zenoh drops
    // rather than blocks: beside two CPU hogs runs lost 54 of 1000 states (5.4 %) in gaps of
    // 3–4 states, and once 469 (the Python subscriber starved too). How many arrive is a
    // performance figure (README, Network); the tracking metrics below are what must agree.
    let expected_rows = STEP.1 * STATE_RATE_HZ;
    assert!(
        (step_rows.len() as f64) > 0.4 * expected_rows
            && (step_rows.len() as f64) <= expected_rows + 1.0,
        "{} step rows at {STATE_RATE_HZ} Hz for {} s",
        step_rows.len(),
        STEP.1
    );
    let network_step = serde_json::to_value(step_metrics(&step_rows, STEP.0, K_MU_PER_S)).unwrap();
    assert_agree("step", &network_step, &local_step);
    let sine_rows = unstalled(
        "sine",
        || rows(&python_motion(&python, &endpoint, &scratch, &sine_args)),
        |rows| gap(rows, SINE_SKIP_S, f64::INFINITY, SINE_STALL_S),
    );
    let network_sine =
        serde_json::to_value(tracking_metrics(&sine_rows, SINE_SKIP_S, K_MU_PER_S)).unwrap();
    assert_agree("sine", &network_sine, &local_sine);

    // A second client sees the configured rate, and the fall-back when the first one dies.
    let watcher = monitor(&endpoint, &scratch, 120.0, "watcher");
    stalled_subscriber(&endpoint, &scratch, &watcher);
    let mut command = Command::new(&python);
    command
        .arg(repo("scripts/zenoh_client.py"))
        .args(["--connect", &endpoint, "--name", GATEWAY, "--csv"])
        .arg(scratch.path("killed.csv"))
        .args(["sine", "--amplitude", "0.1", "--frequency", "0.5"])
        .args(["--duration", "20"])
        .stdin(Stdio::null());
    let client = LineChild::spawn(command, "the python client", &scratch.path("killed.stderr"));
    let reply = state(&client.expect_line(Duration::from_secs(20)));
    assert_eq!(reply["ok"], true, "{reply}");
    let motion = reply["motion"].as_u64().expect("motion id");
    let mut during: Vec<Value> = Vec::new();
    let give_up = Instant::now() + Duration::from_secs(20);
    // Two seconds of the sine, on the server's clock.
    loop {
        assert!(
            Instant::now() < give_up,
            "the monitor saw no 2 s of the sine"
        );
        let Some((_, line)) = watcher.next(Duration::from_secs(1)) else {
            continue;
        };
        let s = state(&line);
        if s["motion_id"] == motion {
            during.push(s);
            let span_s = during.last().unwrap()["server_t_s"].as_f64().unwrap()
                - during[0]["server_t_s"].as_f64().unwrap();
            if span_s >= 2.0 {
                break;
            }
        }
    }
    let span_s = during.last().unwrap()["server_t_s"].as_f64().unwrap()
        - during[0]["server_t_s"].as_f64().unwrap();
    // Per cycle the loop ran, at its 1 kHz: a cycle the machine's stall lost (the loop ran
    // none for a few ms) publishes nothing, and is not the publisher's to answer for.
    let cycles =
        during.last().unwrap()["seq"].as_u64().unwrap() - during[0]["seq"].as_u64().unwrap();
    let rate_hz = (during.len() - 1) as f64 / cycles as f64 * 1000.0;
    eprintln!(
        "monitor: {} states over {cycles} cycles, {span_s:.3} s of server time: {rate_hz:.1} Hz per 1 kHz of cycles",
        during.len()
    );
    // Never more than configured, and most of it: a state lost beside the CPU hogs is a
    // performance figure, a state between two published cycles is a decimation bug.
    assert!(
        (MOST_DELIVERED * STATE_RATE_HZ..=1.02 * STATE_RATE_HZ).contains(&rate_hz),
        "the second client saw {rate_hz:.1} Hz, configured {STATE_RATE_HZ}"
    );
    let strides: Vec<u64> = during
        .windows(2)
        .map(|w| w[1]["seq"].as_u64().unwrap() - w[0]["seq"].as_u64().unwrap())
        .collect();
    assert!(
        strides.iter().all(|&d| d > 0 && d % 2 == 0)
            && strides.iter().filter(|&&d| d == 2).count() as f64
                >= MOST_DELIVERED * strides.len() as f64,
        "every second cycle is published: strides {strides:?}"
    );

    signal(&client.child, Signal::Kill);
    let mut last_of_motion = during.last().unwrap()["server_t_s"].as_f64().unwrap();
    let killed_at_s = last_of_motion;
    let fallen = loop {
        let (_, line) = watcher
            .next(Duration::from_secs(5))
            .expect("the monitor's stream stopped after the kill");
        let s = state(&line);
        if s["motion_id"] == motion {
            last_of_motion = s["server_t_s"].as_f64().unwrap();
        } else {
            break s;
        }
    };
    let fallen_s = fallen["server_t_s"].as_f64().unwrap();
    eprintln!(
        "SIGKILL of the client: the sine ran {:.1} ms more (server clock, from the last state \
         the monitor had seen), then `{}`",
        1e3 * (last_of_motion - killed_at_s),
        fallen["motion"]
    );
    assert!(
        fallen_s - killed_at_s <= WATCHDOG_S,
        "the fall-back came {:.3} s after the kill, watchdog {WATCHDOG_S} s",
        fallen_s - killed_at_s
    );
    assert_eq!(fallen["motion"], "hold", "the idle behaviour: {fallen}");
    let status = remote_status(&endpoint);
    let event = status["event"].as_str().unwrap_or_default();
    assert!(
        event.contains("is gone") && event.contains("fell back"),
        "status says why: {status}"
    );

    // ROS 2: rosbags reads the JointState and writes a position command.
    let mut command = Command::new(&python);
    command
        .arg(repo("tests/python/ros2_joint_state.py"))
        .args([&endpoint, "0", "canjoint"])
        .stdin(Stdio::null());
    let mut ros = LineChild::spawn(command, "the ROS 2 reference", &scratch.path("ros.stderr"));
    let report = state(&ros.expect_line(RUN_LIMIT));
    let _ = wait_bounded(&mut ros.child, Duration::from_secs(10), "ROS 2 reference");
    eprintln!("rosbags: {report}");
    assert_eq!(report["samples"], 50, "{report}");
    assert_eq!(report["key_type"], report["rosbags_type"], "{report}");
    assert_eq!(report["key_hash"], report["rosbags_hash"], "{report}");
    assert_eq!(report["names"], serde_json::json!([format!("node{NODE}")]));
    assert_eq!(report["lengths"], serde_json::json!([1, 1, 1]));
    assert_eq!(report["all_finite"], true, "{report}");
    assert_eq!(report["attachment_lengths"], serde_json::json!([33]));
    assert_eq!(report["sequences_increase"], true, "{report}");
    assert_eq!(report["stamps_increase"], true, "{report}");
    let target = report["target_rad"].as_f64().unwrap();
    let reached = report["reached_rad"].as_f64().unwrap();
    assert!(
        (reached - target).abs() < 2e-3,
        "the rosbags-encoded position command: target {target} rad, reached {reached} rad"
    );

    serve.write_line(r#"{"cmd":"shutdown"}"#);
    let ended = serve.finish(Duration::from_secs(15));
    assert_eq!(ended.code, 0, "serve: {}", ended.stderr);
    drop(watcher);
    drop(sim);
}

/// `gateway remote impedance` through `serve --zenoh` on the embedded sim, whose joint is
/// pushed by a 5 N·m sinusoid: scored from the published state, the model's friction
/// compensation takes most of the drag a pusher feels without it, and the spring is the
/// commanded one.
#[test]
fn remote_impedance_is_scored_from_the_published_state_and_feels_the_compensation() {
    let _slot = exclusive();
    build_binaries();
    let scratch = Scratch::new("zenoh-impedance");
    let endpoint = free_endpoint();
    // The identified model of the default joint (`gateway identify`), and the push.
    let rest = "[friction_model]\ncoulomb_nm = 2.513\nviscous_nm_s_per_rad = 0.995\n\n\
                [sim.plant]\ndisturbance = [\"sine:5:0.5\"]";
    let mut serve = zenoh_serve("sim", 0, &test_config("", rest), &endpoint, &scratch).spawn();
    serve.until_running(&[0]);
    let (stiffness, damping) = (20.0, 2.0);
    let run = |compensation: &str| -> Value {
        let mut command = Command::new(binary("canjoint-gateway-cli", "gateway"));
        command
            .args(["remote", "--connect", &endpoint, "--name", GATEWAY])
            .args(["--joint", "0", "--json", "--quiet", "impedance"])
            .args(["--stiffness", &stiffness.to_string()])
            .args(["--damping", &damping.to_string()])
            .args(["--duration", "6", "--compensation", compensation])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        let mut child = Child(command.spawn().expect("gateway remote impedance"));
        let (status, _) = wait_bounded(&mut child, RUN_LIMIT, "gateway remote impedance");
        let mut out = String::new();
        std::io::Read::read_to_string(child.0.stdout.as_mut().unwrap(), &mut out).unwrap();
        let mut err = String::new();
        std::io::Read::read_to_string(child.0.stderr.as_mut().unwrap(), &mut err).unwrap();
        assert!(status.success(), "remote impedance {compensation}: {err}");
        serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out} {err}"))
    };
    let model = run("model");
    let none = run("none");
    eprintln!("model: {}\nnone: {}", model["metrics"], none["metrics"]);
    let metric = |report: &Value, key: &str| {
        report["metrics"][key]
            .as_f64()
            .unwrap_or_else(|| panic!("{key} in {report}"))
    };
    for report in [&model, &none] {
        assert!(report["rows"].as_u64().unwrap() > 3000, "{report}");
        assert!(report["fault"].is_null(), "{report}");
    }
    let k_model = metric(&model, "stiffness_nm_per_rad");
    assert!(
        (k_model / stiffness - 1.0).abs() < 0.1,
        "apparent stiffness {k_model} N·m/rad, commanded {stiffness}"
    );
    let (drag_model, drag_none) = (metric(&model, "friction_nm"), metric(&none, "friction_nm"));
    assert!(
        drag_none > 2.0 && drag_model < 0.2 * drag_none,
        "drag felt while moving: model {drag_model} N·m, none {drag_none} N·m"
    );
    assert!(
        metric(&model, "rms_deviation_rad") < 0.5 * metric(&none, "rms_deviation_rad"),
        "model {model}, none {none}"
    );
    serve.write_line(r#"{"cmd":"shutdown"}"#);
    let ended = serve.finish(Duration::from_secs(15));
    assert_eq!(ended.code, 0, "serve: {}", ended.stderr);
}

/// `gateway serve --zenoh` and `gateway remote status` with their defaults: the remote talks
/// to the server's only joint (node 0), where it used to ask for a `node1` the server lacks.
#[test]
fn remote_without_a_joint_talks_to_the_servers_only_joint() {
    let _slot = exclusive();
    build_binaries();
    let scratch = Scratch::new("zenoh-default-joint");
    let endpoint = free_endpoint();
    let mut serve = zenoh_serve("sim", 0, &test_config("", ""), &endpoint, &scratch).spawn();
    serve.until_running(&[0]);
    let status = remote_status(&endpoint);
    assert_eq!(status["joint"], "node0", "{status}");
    serve.write_line(r#"{"cmd":"shutdown"}"#);
    let ended = serve.finish(Duration::from_secs(15));
    assert_eq!(ended.code, 0, "serve: {}", ended.stderr);
}

/// A collision on the embedded sim with `[collision] reaction = "report"`: a −2 N·m push on
/// the joint turning at +0.5 rad/s is an event line on `serve`'s stdout, the joint's status
/// over Zenoh carries it, the motion goes on, and the ROS 2 `external_torque` topic, read by
/// rosbags, carries the push as the joint's effort.
#[test]
fn a_collision_is_an_event_line_and_a_status_and_the_external_torque_topic_reads_the_push() {
    let _slot = exclusive();
    build_binaries();
    let scratch = Scratch::new("zenoh-collision");
    let endpoint = free_endpoint();
    // What `gateway identify` writes for the default joint, and the push, 3 s into the sim.
    let rest = "[friction_model]\ncoulomb_nm = 2.513\nviscous_nm_s_per_rad = 0.995\n\n\
                [external_torque_noise]\nrms_nm = 0.256\npeak_nm = 0.19\n\n\
                [collision]\nreaction = \"report\"\n\n\
                [sim.plant]\ndisturbance = [\"step:3:-2\"]";
    let mut serve = zenoh_serve("sim", 0, &test_config("", rest), &endpoint, &scratch).spawn();
    serve.until_running(&[0]);
    let motion = serve.motion(&serde_json::json!({"cmd": "velocity", "vel_rad_s": 0.5}));
    let give_up = Instant::now() + RUN_LIMIT;
    let event = loop {
        serve.watch(Duration::from_millis(100));
        if let Some(line) = serve.others.iter().find(|l| l.contains("\"event\"")) {
            break state(line);
        }
        assert!(
            Instant::now() < give_up,
            "no event line; {:?}",
            serve.others
        );
    };
    eprintln!("event line: {event}");
    assert_eq!(event["event"], "collision", "{event}");
    let collision = &event["collision"];
    assert_eq!(collision["node"], 0, "{event}");
    assert_eq!(collision["reaction"], "report", "{event}");
    let torque_nm = collision["torque_nm"].as_f64().unwrap();
    assert!(
        torque_nm < -1.141 && torque_nm > -3.0,
        "the push's sign and size: {event}"
    );
    let status = remote_status(&endpoint);
    assert_eq!(status["collision"], *collision, "{status}");
    assert_eq!(status["motion_id"], motion, "the motion goes on: {status}");
    assert_eq!(status["motion"], "velocity", "{status}");

    if let Some(python) = python() {
        let mut command = Command::new(&python);
        command
            .arg(repo("tests/python/ros2_joint_state.py"))
            .args([&endpoint, "0", "canjoint", "external_torque"])
            .stdin(Stdio::null());
        let mut ros = LineChild::spawn(command, "the ROS 2 reference", &scratch.path("ros.stderr"));
        let report = state(&ros.expect_line(RUN_LIMIT));
        let _ = wait_bounded(&mut ros.child, Duration::from_secs(10), "ROS 2 reference");
        eprintln!("rosbags: {report}");
        assert_eq!(report["samples"], 50, "{report}");
        assert_eq!(report["key_type"], report["rosbags_type"], "{report}");
        assert_eq!(report["key_hash"], report["rosbags_hash"], "{report}");
        assert_eq!(report["names"], serde_json::json!(["node0"]));
        assert_eq!(report["lengths"], serde_json::json!([0, 0, 1]));
        assert_eq!(report["attachment_lengths"], serde_json::json!([33]));
        assert_eq!(report["sequences_increase"], true, "{report}");
        let (lo, hi) = (
            report["effort_min_nm"].as_f64().unwrap(),
            report["effort_max_nm"].as_f64().unwrap(),
        );
        assert!(lo > -2.6 && hi < -1.4, "the push as the effort: {report}");
    }

    serve.write_line(r#"{"cmd":"shutdown"}"#);
    let ended = serve.finish(Duration::from_secs(15));
    assert_eq!(ended.code, 0, "serve: {}", ended.stderr);
}
