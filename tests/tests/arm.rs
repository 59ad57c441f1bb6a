//! The 2-DOF arm over socketcand on 127.0.0.1: `sim-node --arm` serves the planar arm with
//! each joint's drive on its own channel (`can0`, `can1`), the arm moving as one plant, and
//! `gateway compare --arm` runs the coupled observer and inverse dynamics across both
//! channels. Its RMS tracking errors must be within 25 % of the same runs in-process (the
//! embedded sim, one bus, virtual time), both at 500 Hz (`RATE_HZ`). A socketcand run that the
//! machine stalled (its own timing report says so) is tried again, up to `ATTEMPTS` times.
//! And a sim-node that the machine freezes again and again does not make the gateway stop.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use canjoint_system_tests::cli::gateway;
use canjoint_system_tests::gateway::TEST_MAX_FEEDBACK_AGE_S;
use canjoint_system_tests::process::{Scratch, Signal, exclusive};
use canjoint_system_tests::serve::test_config;
use canjoint_system_tests::sim_node::{Options, SimNode, Transport};
use canjoint_system_tests::{ODRIVE, build_binaries};
use serde_json::Value;

/// The shipped planar arm with each joint on its own channel of `server` (`HOST:PORT`).
fn arm_on_two_channels(server: &str) -> String {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../gateway/arms/planar2.toml");
    let text = std::fs::read_to_string(file).expect("gateway/arms/planar2.toml");
    text.replace(
        "name = \"shoulder\"",
        &format!("name = \"shoulder\"\nbus = \"socketcand://{server}/can0\""),
    )
    .replace(
        "name = \"elbow\"",
        &format!("name = \"elbow\"\nbus = \"socketcand://{server}/can1\""),
    )
}

fn joints(out: &Value) -> Vec<(String, f64, f64)> {
    out["result"]["joints"]
        .as_array()
        .expect("joints")
        .iter()
        .map(|j| {
            (
                j["name"].as_str().unwrap().to_owned(),
                j["rms_vel_none_rad_s"].as_f64().unwrap(),
                j["rms_vel_observer_rad_s"].as_f64().unwrap(),
            )
        })
        .collect()
}

fn json_of(stdout: &str) -> Value {
    let line = stdout
        .lines()
        .find(|l| l.starts_with('{'))
        .unwrap_or_else(|| panic!("no JSON in {stdout}"));
    serde_json::from_str(line).expect("JSON")
}

/// The loop rate of both runs. At 1 kHz the socketcand run overran (more than half of 1000
/// cycles late or lost) beside the two CPU hogs of scripts/test.sh on this project's 2-core
/// machines, and in most tries beside four; at 500 Hz it passed beside four.
const RATE_HZ: f64 = 500.0;

/// `sim-node --arm` over socketcand with each joint on its own channel, and the gateway's
/// config and arm files for it in `scratch`: `(sim, config path, arm path)`.
fn two_channel_arm(scratch: &Scratch) -> (SimNode, String, String) {
    let options = Options {
        arm: Some(arm_on_two_channels("127.0.0.1:0")),
        ..Options::default()
    };
    let sim = SimNode::start_nodes(&Transport::Socketcand, ODRIVE, &[], &options, scratch);
    let server = sim.address().to_owned();
    let arm_path = scratch.path("arm.toml");
    std::fs::write(&arm_path, arm_on_two_channels(&server)).unwrap();
    let config_path = scratch.path("gateway.toml");
    std::fs::write(
        &config_path,
        test_config(
            &format!("rate_hz = {RATE_HZ}"),
            &format!("[limits]\nmax_feedback_age_s = {TEST_MAX_FEEDBACK_AGE_S}"),
        ),
    )
    .unwrap();
    let path = |p: &Path| p.to_str().unwrap().to_owned();
    (sim, path(&config_path), path(&arm_path))
}

/// Bound of one `compare --arm` run.
const RUN_LIMIT: Duration = Duration::from_secs(120);

/// The command line of `compare --arm` with the gateway config `config` and the arm `arm`.
fn compare<'a>(config: &'a str, arm: &'a str) -> [&'a str; 7] {
    [
        "--config", config, "--arm", arm, "compare", "--json", "--quiet",
    ]
}

#[test]
fn two_channel_arm_over_socketcand_tracks_like_the_in_process_run() {
    build_binaries();
    let _guard = exclusive();
    let scratch = Scratch::new("arm-two-channels");
    let (sim, config_path, arm_path) = two_channel_arm(&scratch);
    let run = |args: &[&str]| {
        let ended = gateway(args, &scratch, RUN_LIMIT);
        ended.assert_exit(0, RUN_LIMIT);
        json_of(&ended.stdout)
    };
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../gateway/arms/planar2.toml");
    let in_process = run(&compare(&config_path, shipped.to_str().unwrap()));
    let mut attempt = 1;
    let failures = loop {
        let network = run(&compare(&config_path, &arm_path));
        let failures = disagreements(&network, &in_process);
        let stalled = stalled_runs(&network);
        if failures.is_empty() || stalled.is_empty() || attempt == ATTEMPTS {
            break failures;
        }
        // The machine, not the loop: a run whose control thread was not scheduled for
        // longer than a period tracks worse however good the loop is. Run it again.
        eprintln!(
            "attempt {attempt}: {failures:?}, but the machine stalled the loop ({stalled:?}); again"
        );
        attempt += 1;
    };
    drop(sim);
    assert!(failures.is_empty(), "{failures:?}");
}

/// How often the socketcand runs are tried when the machine stalled them.
const ATTEMPTS: u32 = 3;

/// How long the stall test freezes the sim-node, and how long it lets it run in between.
const FROZEN: Duration = Duration::from_millis(10);
const THAWED: Duration = Duration::from_millis(70);

/// A busy machine stalls processes, the simulated drives' included. Frozen for 10 ms after
/// every 70 ms, the sim-node catches up on its bus time when it thaws: its frames must still show
/// only commands sent before their stamps, and the gateway, which then acts on a burst of
/// samples a few periods old, must not take them for a drive that does not follow its
/// torque commands. Both compare runs end without a fault.
#[test]
fn a_sim_node_the_machine_stalls_does_not_stop_the_arm() {
    build_binaries();
    let _guard = exclusive();
    let scratch = Scratch::new("arm-stalled-sim");
    let (sim, config_path, arm_path) = two_channel_arm(&scratch);
    let done = AtomicBool::new(false);
    let (ended, stalls) = std::thread::scope(|s| {
        let staller = s.spawn(|| {
            let mut stalls = 0u32;
            while !done.load(Ordering::Relaxed) {
                std::thread::sleep(THAWED);
                sim.signal(Signal::Stop);
                std::thread::sleep(FROZEN);
                sim.signal(Signal::Cont);
                stalls += 1;
            }
            stalls
        });
        let ended = gateway(&compare(&config_path, &arm_path), &scratch, RUN_LIMIT);
        done.store(true, Ordering::Relaxed);
        (
            ended,
            staller.join().expect("the thread freezing the sim-node"),
        )
    });
    assert!(stalls >= 20, "only {stalls} stalls of the sim-node");
    ended.assert_exit(0, RUN_LIMIT);
    drop(sim);
}

/// What fails the comparison of `network` against `in_process`, per joint.
fn disagreements(network: &Value, in_process: &Value) -> Vec<String> {
    let mut failures = Vec::new();
    for ((name, none_net, obs_net), (_, none_sim, obs_sim)) in
        joints(network).into_iter().zip(joints(in_process))
    {
        eprintln!(
            "{name}: RMS velocity error none {none_net:.5} / {none_sim:.5} rad/s, observer {obs_net:.5} / {obs_sim:.5} rad/s (socketcand / in-process)"
        );
        for (what, net, sim) in [("none", none_net, none_sim), ("observer", obs_net, obs_sim)] {
            if (net - sim).abs() > 0.25 * sim {
                failures.push(format!(
                    "{name}, {what}: {net} rad/s over socketcand vs {sim} in-process"
                ));
            }
        }
        if obs_net >= 0.7 * none_net {
            failures.push(format!(
                "{name}: the observer does not help over the network ({obs_net} vs {none_net} rad/s)"
            ));
        }
    }
    failures
}

/// The runs of `out` whose loop the machine stalled: a control thread not run for longer
/// than a period, or more than 1 % of the cycles late or lost.
fn stalled_runs(out: &Value) -> Vec<String> {
    ["none", "observer"]
        .iter()
        .filter_map(|run| {
            let t = &out["result"]["timing"][run];
            let count = |key: &str| t[key].as_u64().unwrap_or(0);
            let missed = count("late_cycles") + count("lost_cycles");
            (count("stalls") > 0 || missed * 100 > count("cycles")).then(|| {
                format!(
                    "{run}: {} stalls, {missed} of {} cycles late or lost",
                    count("stalls"),
                    count("cycles")
                )
            })
        })
        .collect()
}
