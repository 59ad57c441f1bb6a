//! Several joints on one bus: 4 and 8 ODrive nodes in one `sim-node` over socketcand on
//! 127.0.0.1, and in the embedded sim. A short `step` completes with every joint in the JSON,
//! a `serve` session commands joints one by one and all together, and a loop rate the 1 Mbit/s
//! bus cannot carry is refused at start-up, naming the load and a rate that fits.
//!
//! The bus here is one wire at 1 Mbit/s in both simulators (123 µs per 8-byte frame, one at a
//! time). Each joint costs an encoder and an Iq frame from the drive and a torque command per
//! cycle, about 370 bit with typical stuffing: 8 joints fit at 250 Hz (≈ 60 % load), not at
//! the default 1 kHz. So the runs use 250 Hz with the drives' cyclic feedback every 4 ms (one
//! message per cycle, as in the VM test), and a 5 Hz control bandwidth: at the default 10 Hz,
//! 8 joints at 250 Hz oscillate (see the ignored test at the end).

use std::time::Duration;

use canjoint_system_tests::gateway::{Finished, Gateway};
use canjoint_system_tests::process::Scratch;
use canjoint_system_tests::records::read_candump;
use canjoint_system_tests::scenarios::session_log;
use canjoint_system_tests::serve::{
    ServeCommand, SimNodes, exclusive, mean, node_list, span, test_config,
};
use canjoint_system_tests::{ODRIVE, build_binaries};
use serde_json::{Value, json};

/// Loop rate of the multi-node runs, Hz.
const RATE_HZ: f64 = 250.0;
/// Control bandwidth of the multi-node runs, Hz.
const BANDWIDTH_HZ: f64 = 5.0;
/// The drives' cyclic encoder and Iq period: one of each per cycle.
const CYCLIC_S: f64 = 0.004;
/// Oldest feedback a command may be computed from in the `serve` session, s. The default at
/// 250 Hz and 10 Hz bandwidth (4.05 ms) is barely one period: on a loaded 2-core machine
/// loopback TCP delivers frames late now and then (7 ms while builds ran, 26–30 ms beside
/// other wall-clock test runs, both processes under SCHED_FIFO), which would stop a healthy
/// session. (The one-shot runs get the shared helper's bound,
/// [`canjoint_system_tests::gateway::TEST_MAX_FEEDBACK_AGE_S`].)
const MAX_FEEDBACK_AGE_S: f64 = 0.1;
/// A run of `duration_s` may take this much longer before it counts as hung.
const SLACK_S: f64 = 20.0;
/// Length of every `step` run, s.
const STEP_S: f64 = 1.0;

fn nodes(n: u8) -> Vec<u8> {
    (1..=n).collect()
}

/// The drives' cyclic messages as a `[node.cyclic]` body (sim-node) or `[sim.node.cyclic]`.
fn cyclic_lines(period_s: f64) -> String {
    format!("heartbeat_s = 0.1\nencoder_s = {period_s}\niq_s = {period_s}\n")
}

/// The sim-node's configuration: the drives' cyclic messages every [`CYCLIC_S`].
fn sim_node_config() -> String {
    format!("[node.cyclic]\n{}", cyclic_lines(CYCLIC_S))
}

/// `[control]` lines for [`RATE_HZ`] and [`BANDWIDTH_HZ`].
fn control_lines() -> String {
    format!("rate_hz = {RATE_HZ}\nbandwidth_hz = {BANDWIDTH_HZ}")
}

/// A `step` of every joint in `nodes` on `bus` at 0.1 rad/s for [`STEP_S`], configured as the
/// helper sets it up and nothing more.
fn step_gateway(bus: &str, nodes: &[u8], scratch: &Scratch, label: &str) -> Gateway {
    Gateway::nodes(
        bus,
        ODRIVE,
        &node_list(nodes),
        &[
            "step",
            "--velocity",
            "0.1",
            "--duration",
            &STEP_S.to_string(),
        ],
        scratch,
        label,
    )
}

/// A [`step_gateway`] run at `rate_hz` and `bandwidth_hz`; `embedded_cyclic_s` sets the
/// embedded sim's cyclic period.
fn step(
    bus: &str,
    nodes: &[u8],
    (rate_hz, bandwidth_hz): (f64, f64),
    embedded_cyclic_s: Option<f64>,
    scratch: &Scratch,
    label: &str,
) -> Finished {
    let mut gateway = step_gateway(bus, nodes, scratch, label)
        .config("control", &format!("rate_hz = {rate_hz}"))
        .config("control", &format!("bandwidth_hz = {bandwidth_hz}"));
    if let Some(period_s) = embedded_cyclic_s {
        for line in cyclic_lines(period_s).lines() {
            gateway = gateway.config("sim.node.cyclic", line);
        }
    }
    gateway.run(Duration::from_secs_f64(STEP_S + SLACK_S))
}

/// The run completed for every joint: exit 0, the JSON names every node and has each one's
/// step metrics, the loop ran its cycles, and the candump log shows each joint's safe stop.
/// Returns the bus load in %.
fn assert_every_joint_stepped(run: &Finished, nodes: &[u8]) -> f64 {
    run.assert_exit(0);
    let json = run.json();
    assert_eq!(json["fault"], Value::Null, "{}", run.stdout);
    let listed: Vec<u64> = json["parameters"]["nodes"]
        .as_array()
        .expect("parameters.nodes")
        .iter()
        .filter_map(Value::as_u64)
        .collect();
    let expected: Vec<u64> = nodes.iter().map(|&n| u64::from(n)).collect();
    assert_eq!(listed, expected, "parameters.nodes");
    let joints = json["joints"].as_array().expect("joints");
    let reported: Vec<u64> = joints.iter().filter_map(|j| j["node"].as_u64()).collect();
    assert_eq!(reported, expected, "one entry per joint, in order");
    for joint in joints {
        let node = &joint["node"];
        let m = &joint["metrics"];
        assert_eq!(
            m["target_vel_rad_s"].as_f64(),
            Some(0.1),
            "node {node}: {m}"
        );
        let rise_s = m["rise_time_s"].as_f64().unwrap_or(f64::NAN);
        assert!(
            rise_s > 0.0 && rise_s < 0.1,
            "node {node}: rise time {rise_s} s"
        );
        let steady = m["steady_rms_vel_error_rad_s"].as_f64().unwrap_or(f64::NAN);
        assert!(
            steady < 0.03,
            "node {node}: steady-state RMS velocity error {steady} rad/s"
        );
        let pos = m["rms_pos_error_rad"].as_f64().unwrap_or(f64::NAN);
        assert!(pos < 0.01, "node {node}: RMS position error {pos} rad");
    }
    // No period goes without a cycle. A period can take two: when some joints' samples come
    // after the half-period deadline, the cycle runs with the others and the late ones get
    // a cycle of their own (beside the CPU hogs, eight nodes over socketcand once ran 288
    // cycles in 1 s at 250 Hz, with 42 late and 57 lost). Half again the rate would be a
    // loop running without its samples.
    let cycles = run.timing("cycles");
    assert!(
        (0.95 * RATE_HZ..=1.5 * RATE_HZ).contains(&cycles),
        "{cycles} cycles in 1 s at {RATE_HZ} Hz"
    );
    let log = read_candump(&run.candump);
    for &node in nodes {
        let events = session_log::events(ODRIVE, node, &log);
        session_log::assert_startup(ODRIVE, &events);
        session_log::assert_safe_stop(&events);
    }
    run.timing("bus_load_pct")
}

/// Bus load with `n` joints at [`RATE_HZ`], %: about 3 frames per joint and cycle.
fn assert_load(load_pct: f64, n: u8) {
    let (lo, hi) = match n {
        4 => (20.0, 45.0),
        8 => (45.0, 85.0),
        _ => unreachable!(),
    };
    assert!(
        (lo..=hi).contains(&load_pct),
        "{n} joints at {RATE_HZ} Hz: bus load {load_pct:.1} %, expected {lo}–{hi} %"
    );
}

fn over_socketcand(n: u8) {
    build_binaries();
    let _slot = exclusive();
    let scratch = Scratch::new(&format!("multi-socketcand-{n}"));
    let nodes = nodes(n);
    let mut sim_node = SimNodes::start(ODRIVE, &nodes, Some(&sim_node_config()), &scratch);
    let run = step(
        sim_node.bus(),
        &nodes,
        (RATE_HZ, BANDWIDTH_HZ),
        None,
        &scratch,
        "step",
    );
    let load = assert_every_joint_stepped(&run, &nodes);
    assert_load(load, n);
    assert!(sim_node.is_running(), "{}", sim_node.log());
}

#[test]
fn four_odrive_nodes_over_socketcand_step_together() {
    over_socketcand(4);
}

#[test]
fn eight_odrive_nodes_over_socketcand_step_together() {
    over_socketcand(8);
}

#[test]
fn four_and_eight_nodes_on_the_embedded_sim_step_together() {
    // Virtual time, but a whole core while it runs: not beside a wall-clock run.
    let _slot = exclusive();
    let scratch = Scratch::new("multi-sim");
    let mut loads = Vec::new();
    for n in [4, 8] {
        let nodes = nodes(n);
        let run = step(
            "sim",
            &nodes,
            (RATE_HZ, BANDWIDTH_HZ),
            Some(CYCLIC_S),
            &scratch,
            &format!("sim-{n}"),
        );
        let load = assert_every_joint_stepped(&run, &nodes);
        assert_load(load, n);
        loads.push(load);
    }
    // Twice the joints, twice the traffic (the heartbeats aside).
    let ratio = loads[1] / loads[0];
    assert!(
        (1.8..=2.2).contains(&ratio),
        "bus load 8 vs 4 joints: {loads:?}"
    );
}

/// The suggested rate from "… lower `[control] rate_hz` to at most N Hz …".
fn suggested_rate_hz(reason: &str) -> f64 {
    let (_, after) = reason
        .split_once("to at most ")
        .unwrap_or_else(|| panic!("no suggested rate in {reason:?}"));
    after
        .split_whitespace()
        .next()
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no number after `to at most` in {reason:?}"))
}

/// The bandwidth a refusal names as fitting, where it names one.
fn suggested_bandwidth_hz(reason: &str) -> Option<f64> {
    let (_, after) = reason.split_once("bandwidth_hz` to at most ")?;
    after.split_whitespace().next()?.parse().ok()
}

/// At the default 1 kHz the bus cannot carry `n` joints: the gateway refuses before sending a
/// frame (exit 1), names the joints, the rate and the bit rate it needs against the bus's,
/// and a rate that fits, which is below what that bit rate allows.
fn assert_refused_at_1_khz(run: &Finished, n: u8) {
    run.assert_exit(1);
    let reason = run.reason();
    let (needed_kbit_s, bus_kbit_s) = {
        let number_before = |unit_at: usize| -> f64 {
            reason[..unit_at]
                .split_whitespace()
                .last()
                .and_then(|w| w.parse().ok())
                .unwrap_or_else(|| panic!("no number before kbit/s in {reason:?}"))
        };
        let units: Vec<usize> = reason.match_indices(" kbit/s").map(|(i, _)| i).collect();
        assert_eq!(
            units.len(),
            2,
            "needed and available bit rates in {reason:?}"
        );
        (number_before(units[0]), number_before(units[1]))
    };
    assert!(
        reason.contains(&format!("{n} joints at 1000 Hz")) && reason.contains("on the bus"),
        "{reason}"
    );
    assert_eq!(bus_kbit_s, 1000.0, "{reason}");
    // ≈ 370 bit per joint and cycle.
    let per_joint_bits = needed_kbit_s * 1e3 / 1000.0 / f64::from(n);
    assert!(
        (300.0..450.0).contains(&per_joint_bits),
        "{per_joint_bits} bit per joint and cycle: {reason}"
    );
    let fits_hz = suggested_rate_hz(reason);
    let scaled_hz = 1000.0 * bus_kbit_s / needed_kbit_s;
    assert!(
        fits_hz < 1000.0 && fits_hz <= scaled_hz + 1.0 && fits_hz > 0.75 * scaled_hz,
        "suggested {fits_hz} Hz; {bus_kbit_s}/{needed_kbit_s} of 1 kHz is {scaled_hz:.0} Hz"
    );
    let sent = std::fs::read_to_string(&run.candump).unwrap_or_default();
    assert!(
        sent.is_empty(),
        "frames on the bus before the refusal:\n{}",
        sent.lines().take(5).collect::<Vec<_>>().join("\n")
    );
}

#[test]
fn a_rate_the_bus_cannot_carry_is_refused_at_start_up_naming_the_load() {
    build_binaries();
    let _slot = exclusive();
    let scratch = Scratch::new("multi-refused");
    for n in [4, 8] {
        let nodes = nodes(n);
        let refused_on = |bus: &str, label: &str| {
            let run = step_gateway(bus, &nodes, &scratch, label).run(Duration::from_secs(30));
            assert_refused_at_1_khz(&run, n);
        };
        refused_on("sim", &format!("sim-{n}"));
        let sim_node = SimNodes::start(ODRIVE, &nodes, None, &scratch);
        refused_on(sim_node.bus(), &format!("socketcand-{n}"));
    }
}

#[test]
fn drives_streaming_faster_than_the_bus_carries_are_named_on_the_embedded_sim() {
    // 4 drives each streaming encoder and Iq every 1 ms (their default) are 8000 frames/s,
    // the whole 1 Mbit/s bus, whatever the loop's rate: the gateway says so after the
    // bring-up and stops safely, before any motion.
    let _slot = exclusive();
    let scratch = Scratch::new("multi-drive-streams");
    let nodes = nodes(4);
    let run = step_gateway("sim", &nodes, &scratch, "streams")
        .config("control", &format!("rate_hz = {RATE_HZ}"))
        .run(Duration::from_secs(30));
    run.assert_exit(2);
    let reason = run.reason();
    assert!(
        reason.contains("bus overloaded") && reason.contains("the drives send"),
        "{reason}"
    );
    assert!(
        reason.contains("encoder_msg_rate_ms"),
        "names the drives' setting to lower: {reason}"
    );
    assert_eq!(
        run.timing("cycles"),
        0.0,
        "no control cycle ran: {}",
        run.stdout
    );
}

#[test]
fn drives_streaming_faster_than_the_bus_carries_are_named_over_socketcand() {
    build_binaries();
    let _slot = exclusive();
    let scratch = Scratch::new("multi-drive-streams-socketcand");
    for n in [4, 8] {
        let nodes = nodes(n);
        // The sim-node's drives stream every 1 ms (their default).
        let sim_node = SimNodes::start(ODRIVE, &nodes, None, &scratch);
        let run = step_gateway(sim_node.bus(), &nodes, &scratch, &format!("streams-{n}"))
            .config("control", &control_lines())
            .run(Duration::from_secs(30));
        assert_ne!(run.code, 0, "{n} drives: {}", run.stderr);
        assert!(
            run.reason().contains("bus overloaded"),
            "{n} drives: {}",
            run.reason()
        );
    }
}

#[test]
fn the_suggested_rate_is_accepted() {
    let _slot = exclusive();
    let scratch = Scratch::new("multi-suggested");
    for n in [4, 8] {
        let nodes = nodes(n);
        let refused = step_gateway("sim", &nodes, &scratch, "probe").run(Duration::from_secs(30));
        refused.assert_exit(1);
        let fits_hz = suggested_rate_hz(refused.reason());
        let bandwidth_hz = suggested_bandwidth_hz(refused.reason()).unwrap_or(10.0);
        let run = step(
            "sim",
            &nodes,
            (fits_hz, bandwidth_hz),
            Some(1.0 / fits_hz),
            &scratch,
            &format!("at-{n}"),
        );
        run.assert_exit(0);
    }
}

#[test]
fn a_serve_session_commands_four_joints_one_by_one_and_together() {
    build_binaries();
    let _slot = exclusive();
    let scratch = Scratch::new("multi-serve");
    let nodes = nodes(4);
    let sim_node = SimNodes::start(ODRIVE, &nodes, Some(&sim_node_config()), &scratch);
    let config = test_config(
        &control_lines(),
        &format!("[limits]\nmax_feedback_age_s = {MAX_FEEDBACK_AGE_S}"),
    );
    let state_hz = 25.0;
    let mut serve = ServeCommand::new(
        sim_node.bus(),
        ODRIVE,
        &nodes,
        &config,
        state_hz,
        &scratch,
        "serve",
    )
    .spawn();
    let first = serve.until_running(&nodes);
    let reported: Vec<u8> = first.joints().iter().map(|j| j.node).collect();
    assert_eq!(reported, nodes, "every joint in the state, in order");

    // One joint: only node 2 moves.
    let id = serve.motion(&json!({"cmd":"velocity","joint":2,"vel_rad_s":0.2}));
    serve.until(
        Duration::from_secs(5),
        "node 2's velocity motion at 0.4 s",
        |s| {
            s.try_joint(2)
                .is_some_and(|j| j.motion_id == id && j.elapsed_s >= 0.4)
        },
    );
    let window = serve.watch(Duration::from_secs_f64(0.6));
    assert!(
        window.len() >= 8,
        "{} states in 0.6 s at {state_hz} Hz",
        window.len()
    );
    for &node in &nodes {
        let joints: Vec<_> = window.iter().filter_map(|s| s.try_joint(node)).collect();
        let qd = mean(joints.iter().map(|j| j.qd_rad_s));
        let (lo, hi) = span(joints.iter().map(|j| j.q_rad));
        if node == 2 {
            assert!(
                joints
                    .iter()
                    .all(|j| j.motion_id == id && j.kind == "velocity")
            );
            assert!((qd - 0.2).abs() < 0.02, "node 2: mean q̇ {qd:.4} rad/s");
            assert!(
                hi - lo > 0.08,
                "node 2 moved only {:.4} rad in 0.6 s",
                hi - lo
            );
        } else {
            assert!(
                joints.iter().all(|j| j.motion_id == 0 && j.kind == "hold"),
                "node {node} left its hold: {:?}",
                joints.first()
            );
            assert!(
                hi - lo < 1e-3 && qd.abs() < 0.01,
                "node {node} moved: q over [{lo:.5}, {hi:.5}] rad, mean q̇ {qd:.4} rad/s"
            );
        }
    }
    let error = serve.refused(&json!({"cmd":"velocity","joint":5,"vel_rad_s":0.1}).to_string());
    assert!(
        error.contains("no joint with node id 5") && error.contains("[1, 2, 3, 4]"),
        "{error}"
    );

    // Every joint: one command, one motion id, all turn the other way.
    let all = serve.motion(&json!({"cmd":"velocity","vel_rad_s":-0.1}));
    serve.until(
        Duration::from_secs(5),
        "every joint in the new motion at 0.4 s",
        |s| {
            nodes.iter().all(|&n| {
                s.try_joint(n)
                    .is_some_and(|j| j.motion_id == all && j.elapsed_s >= 0.4)
            })
        },
    );
    let window = serve.watch(Duration::from_secs_f64(0.4));
    for &node in &nodes {
        let qd = mean(
            window
                .iter()
                .filter_map(|s| s.try_joint(node))
                .map(|j| j.qd_rad_s),
        );
        assert!((qd + 0.1).abs() < 0.02, "node {node}: mean q̇ {qd:.4} rad/s");
    }

    serve.close_stdin();
    let ended = serve.finish(Duration::from_secs(5));
    ended.assert_exit(0);
    assert!(
        ended.unclaimed_replies.is_empty(),
        "{:?}",
        ended.unclaimed_replies
    );
    assert_eq!(ended.last_state().phase(), "stopped");
    let log = read_candump(&ended.candump);
    for &node in &nodes {
        session_log::assert_safe_stop(&session_log::events(ODRIVE, node, &log));
    }
}

#[test]
fn eight_joints_at_250_hz_need_less_bandwidth_than_four() {
    // Four joints track at the default 10 Hz. Eight do not: a joint's feedback and command
    // may each wait 3.24 ms behind the other joints' frames, more delay than 10 Hz of
    // bandwidth tolerates (they oscillated when this was let through). The refusal names the
    // bandwidth that fits.
    let _slot = exclusive();
    let scratch = Scratch::new("multi-default-bandwidth");
    let four = nodes(4);
    let run = step(
        "sim",
        &four,
        (RATE_HZ, 10.0),
        Some(CYCLIC_S),
        &scratch,
        "sim-4",
    );
    assert_every_joint_stepped(&run, &four);
    let eight = nodes(8);
    let run = step(
        "sim",
        &eight,
        (RATE_HZ, 10.0),
        Some(CYCLIC_S),
        &scratch,
        "sim-8",
    );
    run.assert_exit(1);
    assert!(
        run.reason().contains("3.24 ms on the wire")
            && suggested_bandwidth_hz(run.reason()).is_some_and(|bw| bw < 10.0),
        "{}",
        run.reason()
    );
}
