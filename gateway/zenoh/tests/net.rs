//! The joint server over Zenoh, in one process: a real-time embedded sim, the network side on
//! a free loopback port, and clients. Commands move the joint and get replies; bad commands
//! get a refusal each and move nothing; the watchdog sends a joint to its idle behaviour when
//! its streamed setpoint is not renewed or its client goes away.

mod support;

use std::time::{Duration, Instant};

use canjoint_zenoh::StatusMessage;
use serde_json::{Value, json};
use support::{Served, WATCHDOG_S, wait_state};

const NODE: u8 = 1;
const START: Duration = Duration::from_secs(15);

fn running(served: &Served) -> canjoint_zenoh::remote::Remote {
    let remote = served.client();
    wait_state(&remote, NODE, START, "running", |s| {
        s.phase == canjoint_gateway::server::Phase::Running
    });
    remote
}

#[test]
fn a_step_through_zenoh_is_published_every_cycle_and_scored_like_the_in_process_one() {
    let served = Served::start(&[NODE], 1000.0, None);
    let remote = running(&served);
    let run = remote
        .run_motion(
            NODE,
            &json!({"cmd": "step", "vel_rad_s": 0.2, "duration_s": 1.0}),
            1.0,
            |_| {},
        )
        .unwrap();
    assert_eq!(run.reply["ok"], true, "{}", run.reply);
    assert!(run.fault.is_none(), "{:?}", run.fault);
    // At the loop rate every cycle is published. The publisher skips to the newest state when
    // its thread is held up and counts each skip, so under load (this crate's other servers
    // run beside this one, and CI adds two CPU hogs) some are missing: 2.1 % and 7.3 % seen
    // beside the hogs. How many arrive is a performance figure (README, Network), not this
    // test's: it checks that most do, that each is the step's, and the step's metrics.
    assert!(run.rows.len() >= 800, "{} rows", run.rows.len());
    assert!(
        run.rows
            .iter()
            .skip(1)
            .all(|r| r.t_s < 1.0 && r.qd_ref_rad_s == 0.2),
        "only the step's own cycles, each with the step's reference"
    );
    assert!(
        run.missing_cycles <= 200,
        "{} cycles missing",
        run.missing_cycles
    );
    let metrics = canjoint_gateway::experiment::step_metrics(&run.rows, 0.2, 100.0).unwrap();
    let rise_s = metrics
        .motion
        .rise_time_s
        .expect("the step reaches its velocity");
    assert!(rise_s < 0.05, "rise time {rise_s} s");
    assert!(
        metrics.motion.steady_rms_vel_error_rad_s < 0.005,
        "{metrics:?}"
    );
    // The sim's truth comes along, so the friction estimate is scored too.
    let friction = metrics.observer_friction.expect("truth from the sim");
    assert!(friction.rmse_nm < 0.2, "{friction:?}");
    drop(remote);
    assert!(served.stop().fault.is_none());
}

#[test]
fn status_and_config_queries_answer() {
    let served = Served::start(&[NODE], 100.0, None);
    let remote = running(&served);
    let status: StatusMessage = remote.status(NODE).unwrap();
    assert_eq!((status.node, status.joint.as_str()), (NODE, "node1"));
    assert_eq!(status.motion, "hold");
    assert_eq!(remote.config().unwrap()["nodes"], json!([NODE]));
    let unknown = remote.status(9).unwrap_err().to_string();
    assert!(
        unknown.contains("no joint node9") && unknown.contains("node1"),
        "{unknown}"
    );
}

/// Payloads that must each be refused, with a word the reason must contain.
fn bad_commands() -> Vec<(&'static str, Option<Vec<u8>>, &'static str)> {
    let cmd = "canjoint/test/node1/cmd";
    let s = |text: &str| Some(text.as_bytes().to_vec());
    vec![
        (cmd, None, "no payload"),
        (cmd, s(""), "not JSON"),
        (cmd, s("step"), "not JSON"),
        (cmd, Some(vec![0xff, 0xfe, 0x7b]), "UTF-8"),
        (cmd, Some(vec![b' '; 70 * 1024]), "longer than"),
        (cmd, s("[1,2]"), "JSON object"),
        (cmd, s("42"), "JSON object"),
        (cmd, s(r#"{"vel_rad_s":1}"#), "cmd"),
        (cmd, s(r#"{"cmd":"dance"}"#), "dance"),
        (
            cmd,
            s(r#"{"cmd":"step","velocity":0.2,"duration_s":1}"#),
            "velocity",
        ),
        (cmd, s(r#"{"cmd":"step","duration_s":1}"#), "vel_rad_s"),
        (
            cmd,
            s(r#"{"cmd":"step","vel_rad_s":"fast","duration_s":1}"#),
            "\"fast\"",
        ),
        (
            cmd,
            s(r#"{"cmd":"step","vel_rad_s":50,"duration_s":1}"#),
            "velocity",
        ),
        (
            cmd,
            s(r#"{"cmd":"step","vel_rad_s":0.2,"duration_s":-1}"#),
            "duration",
        ),
        (
            cmd,
            s(r#"{"cmd":"step","vel_rad_s":0.2,"duration_s":1e9}"#),
            "duration",
        ),
        (
            cmd,
            s(r#"{"cmd":"sine","amplitude_rad":0.1,"frequency_hz":500,"duration_s":2}"#),
            "node 1",
        ),
        (cmd, s(r#"{"cmd":"torque","torque_nm":1e6}"#), "torque"),
        (cmd, s(r#"{"cmd":"position","q_rad":100}"#), "node 1"),
        (cmd, s(r#"{"cmd":"compensation","mode":"magic"}"#), "magic"),
        (cmd, s(r#"{"cmd":"compensation","k_mu_per_s":-5}"#), "k_mu"),
        (cmd, s(r#"{"cmd":"hold","joint":2}"#), "joint 2"),
        (cmd, s(r#"{"cmd":"shutdown"}"#), "whole gateway"),
        (
            cmd,
            s(r#"{"cmd":"points","points":[{"t_s":1,"q_rad":0},{"t_s":0.5,"q_rad":0}]}"#),
            "node 1",
        ),
        (
            "canjoint/test/node9/cmd",
            s(r#"{"cmd":"hold"}"#),
            "no joint node9",
        ),
        (
            "canjoint/test/cmd",
            s(r#"{"cmd":"hold","joint":9}"#),
            "no joint node9",
        ),
        (
            "canjoint/test/node1/bogus",
            s(r#"{"cmd":"hold"}"#),
            "not a key",
        ),
    ]
}

#[test]
fn bad_commands_are_refused_with_the_reason_and_move_nothing() {
    let served = Served::start(&[NODE], 100.0, None);
    let remote = running(&served);
    let before = wait_state(&remote, NODE, START, "holding", |s| s.motion == "hold");
    let cases = bad_commands();
    assert!(cases.len() >= 20);
    for (key, payload, word) in cases {
        let reply = remote
            .query(key, payload)
            .unwrap_or_else(|e| panic!("{key}: {e}"));
        let error = reply["error"].as_str().unwrap_or_default();
        assert_eq!(reply["ok"], false, "{key} {word}: {reply}");
        assert!(
            error.contains(word),
            "{key}: `{error}` should name `{word}`"
        );
    }
    let after = wait_state(&remote, NODE, START, "still holding", |_| true);
    assert_eq!(
        after.motion_id, before.motion_id,
        "a refused command started a motion"
    );
    assert!((after.position_rad - before.position_rad).abs() < 1e-3);
}

#[test]
fn a_streamed_setpoint_that_is_not_renewed_falls_back_within_the_watchdog() {
    let served = Served::start(&[NODE], 1000.0, None);
    let remote = running(&served);
    let reply = remote
        .command(Some(NODE), &json!({"cmd": "velocity", "vel_rad_s": 0.3}))
        .unwrap();
    assert_eq!(reply["ok"], true, "{reply}");
    let motion = reply["motion"].as_u64().unwrap();
    let sent = Instant::now();
    let fallen = wait_state(&remote, NODE, START, "the fall-back", |s| {
        s.motion_id != motion && s.motion == "hold"
    });
    let after_s = sent.elapsed().as_secs_f64();
    // The watchdog, its tick and a loaded machine's scheduling.
    assert!(after_s < WATCHDOG_S + 0.3, "fell back after {after_s} s");
    assert!(
        after_s >= WATCHDOG_S * 0.9,
        "fell back early, after {after_s} s"
    );
    let status = remote.status(NODE).unwrap();
    let event = status.event.expect("the status says why");
    assert!(event.contains("watchdog: no command for"), "{event}");
    assert!(fallen.phase == canjoint_gateway::server::Phase::Running);
}

#[test]
fn a_renewed_setpoint_keeps_running() {
    let served = Served::start(&[NODE], 100.0, None);
    let remote = running(&served);
    let mut motion = 0;
    for _ in 0..20 {
        let reply = remote
            .command(Some(NODE), &json!({"cmd": "velocity", "vel_rad_s": 0.2}))
            .unwrap();
        motion = reply["motion"].as_u64().unwrap();
        std::thread::sleep(Duration::from_secs_f64(WATCHDOG_S / 4.0));
    }
    let state = wait_state(&remote, NODE, START, "still moving", |_| true);
    assert_eq!(state.motion_id, motion, "{state:?}");
    assert!(remote.status(NODE).unwrap().event.is_none());
}

#[test]
fn a_client_that_goes_away_stops_the_motion_it_started() {
    let served = Served::start(&[NODE], 200.0, None);
    let watcher = running(&served);
    let mover = served.client();
    let reply = mover
        .command(
            Some(NODE),
            &json!({"cmd": "step", "vel_rad_s": 0.2, "duration_s": 30}),
        )
        .unwrap();
    let motion = reply["motion"].as_u64().unwrap();
    wait_state(&watcher, NODE, START, "the step", |s| s.motion_id == motion);
    let id = mover.id().to_owned();
    let gone = Instant::now();
    mover.close();
    wait_state(&watcher, NODE, START, "the fall-back", |s| {
        s.motion_id != motion
    });
    let after_s = gone.elapsed().as_secs_f64();
    assert!(
        after_s < 1.0,
        "fell back {after_s} s after the client closed"
    );
    let event = watcher.status(NODE).unwrap().event.expect("an event");
    assert!(event.contains(&format!("client {id} is gone")), "{event}");
}

#[test]
fn ros2_position_commands_move_the_joint() {
    use canjoint_zenoh::ros2::{
        FLOAT64_MULTI_ARRAY_HASH, FLOAT64_MULTI_ARRAY_TYPE, Float64MultiArray, Topic, cdr_encode,
    };
    let served = Served::start(&[NODE], 100.0, None);
    let remote = running(&served);
    let start = wait_state(&remote, NODE, START, "holding", |_| true).position_rad;
    let topic = Topic::new(
        0,
        "/canjoint/position_command",
        FLOAT64_MULTI_ARRAY_TYPE,
        FLOAT64_MULTI_ARRAY_HASH,
    )
    .unwrap();
    let config = canjoint_zenoh::config::session_config(
        canjoint_zenoh::config::Mode::Client,
        None,
        &[],
        std::slice::from_ref(&served.endpoint),
    )
    .unwrap();
    let session = zenoh::Wait::wait(zenoh::open(config)).unwrap();
    let target = start + 0.02;
    let payload = cdr_encode(&Float64MultiArray {
        data: vec![target],
        ..Float64MultiArray::default()
    })
    .unwrap();
    let give_up = Instant::now() + Duration::from_secs(3);
    let mut reached = false;
    while Instant::now() < give_up && !reached {
        zenoh::Wait::wait(session.put(topic.key.clone(), payload.clone())).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        let state = wait_state(&remote, NODE, START, "any", |_| true);
        reached = state.motion == "position" && (state.position_rad - target).abs() < 2e-3;
    }
    assert!(reached, "the joint did not go to {target} rad");
    let wrong = cdr_encode(&Float64MultiArray {
        data: vec![target, 0.0],
        ..Float64MultiArray::default()
    })
    .unwrap();
    zenoh::Wait::wait(session.put(topic.key.clone(), wrong)).unwrap();
    let _ = zenoh::Wait::wait(session.close());
    // The stream stopped: the watchdog holds the joint again.
    let held = wait_state(&remote, NODE, START, "held", |s| s.motion == "hold");
    assert!((held.position_rad - target).abs() < 5e-3, "{held:?}");
    let _: Value = remote.config().unwrap();
}
