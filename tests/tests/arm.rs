//! The 2-DOF arm over socketcand on 127.0.0.1: `sim-node --arm` serves the planar arm with
//! each joint's drive on its own channel (`can0`, `can1`), the arm moving as one plant, and
//! `gateway compare --arm` runs the coupled observer and inverse dynamics across both
//! channels. Its RMS tracking errors must be within 25 % of the same runs in-process (the
//! embedded sim, one bus, virtual time), both at 500 Hz (`RATE_HZ`). A socketcand run that the
//! machine stalled (its own timing report says so) is tried again, up to `ATTEMPTS` times.

use std::path::Path;
use std::time::Duration;

use canjoint_system_tests::cli::gateway;
use canjoint_system_tests::gateway::TEST_MAX_FEEDBACK_AGE_S;
use canjoint_system_tests::process::{Scratch, exclusive};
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

#[test]
fn two_channel_arm_over_socketcand_tracks_like_the_in_process_run() {
    build_binaries();
    let _guard = exclusive();
    let scratch = Scratch::new("arm-two-channels");
    let options = Options {
        arm: Some(arm_on_two_channels("127.0.0.1:0")),
        ..Options::default()
    };
    let sim = SimNode::start_nodes(&Transport::Socketcand, ODRIVE, &[], &options, &scratch);
    let server = sim
        .bus()
        .trim_start_matches("socketcand://")
        .trim_end_matches("/vcan0")
        .to_owned();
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
    let limit = Duration::from_secs(120);
    let run = |args: &[&str]| {
        let ended = gateway(args, &scratch, limit);
        ended.assert_exit(0, limit);
        json_of(&ended.stdout)
    };
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../gateway/arms/planar2.toml");
    let in_process = run(&[
        "--config",
        config_path.to_str().unwrap(),
        "--arm",
        shipped.to_str().unwrap(),
        "compare",
        "--json",
        "--quiet",
    ]);
    let mut attempt = 1;
    let failures = loop {
        let network = run(&[
            "--config",
            config_path.to_str().unwrap(),
            "--arm",
            arm_path.to_str().unwrap(),
            "compare",
            "--json",
            "--quiet",
        ]);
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
