//! `gateway serve` end to end, as a child process with piped stdin and stdout: on the embedded
//! sim (`--bus sim`, real time for serve) and over socketcand against a `sim-node` child on
//! 127.0.0.1. One JSON command per stdin line gets one JSON reply line; the `{"state":…}`
//! lines show what each command did to the joint; bad lines get one error each and move
//! nothing; the end of input and the termination signals end in the safe stop (exit 0 and
//! 130). Every session holds [`exclusive`], so the file's sessions run one at a time.

use std::time::Duration;

use canjoint_system_tests::ODRIVE;
use canjoint_system_tests::process::Scratch;
use canjoint_system_tests::records::read_candump;
use canjoint_system_tests::scenarios::session_log::{self, Step};
use canjoint_system_tests::serve::{
    Ended, Joint, Serve, ServeCommand, SimNodes, State, exclusive, mean, span, test_config,
};
use serde_json::json;

/// The joint's node id (not the default 0).
const NODE: u8 = 3;
/// State lines per second: one every 20 cycles at 1 kHz.
const STATE_HZ: f64 = 50.0;
/// From the stop cue (end of input, a signal) to the exit: the safe stop takes a heartbeat or
/// two (≈ 0.1–0.2 s); the rest is margin for a loaded machine.
const STOP_LIMIT: Duration = Duration::from_secs(5);
/// The joint's default velocity limit (`[limits] velocity_rad_s`), rad/s.
const VELOCITY_LIMIT_RAD_S: f64 = 10.0;

fn secs(s: f64) -> Duration {
    Duration::from_secs_f64(s)
}

/// Oldest feedback a command may be computed from over socketcand, s. The default (5.55 ms
/// at 10 Hz bandwidth and 1 kHz) is right for a real joint, but on a loaded 2-core machine
/// loopback TCP delivers frames late now and then even with both processes under SCHED_FIFO
/// (the kernel's deferred network processing runs at normal priority; 7 ms was seen while two
/// builds ran, 26–30 ms beside other wall-clock test runs), which would stop healthy
/// sessions. These tests are about `serve`, not the supervisor's timing bounds.
const SOCKETCAND_MAX_FEEDBACK_AGE_S: f64 = 0.1;

/// A serve session of node [`NODE`] on `bus` with the tests' configuration.
fn start(bus: &str, scratch: &Scratch, label: &str, args: &[&str]) -> Serve {
    let limits = if bus == "sim" {
        String::new()
    } else {
        format!("[limits]\nmax_feedback_age_s = {SOCKETCAND_MAX_FEEDBACK_AGE_S}")
    };
    let mut command = ServeCommand::new(
        bus,
        ODRIVE,
        &[NODE],
        &test_config("", &limits),
        STATE_HZ,
        scratch,
        label,
    );
    for arg in args {
        command = command.arg(arg);
    }
    command.spawn()
}

/// The states of motion `id` whose motion time lies in `[from_s, to_s)`.
fn of_motion(states: &[State], id: u64, from_s: f64, to_s: f64) -> Vec<Joint> {
    states
        .iter()
        .filter(|s| s.phase() == "running")
        .filter_map(|s| s.try_joint(NODE))
        .filter(|j| j.motion_id == id && (from_s..to_s).contains(&j.elapsed_s))
        .collect()
}

/// Waits until motion `id` has run `elapsed_s`, then returns the states of the following
/// `duration_s`.
fn settled(serve: &mut Serve, id: u64, elapsed_s: f64, duration_s: f64) -> Vec<Joint> {
    serve.until(
        secs(elapsed_s + 3.0),
        &format!("motion {id} at {elapsed_s} s"),
        |s| {
            s.phase() == "running"
                && s.try_joint(NODE)
                    .is_some_and(|j| j.motion_id == id && j.elapsed_s >= elapsed_s)
        },
    );
    let watched = serve.watch(secs(duration_s));
    let joints = of_motion(&watched, id, elapsed_s, f64::INFINITY);
    assert!(
        joints.len() as f64 >= 0.5 * duration_s * STATE_HZ,
        "{} states of motion {id} in {duration_s} s at {STATE_HZ} Hz",
        joints.len()
    );
    joints
}

/// The idle behaviour (hold, motion 0) after a motion ended or `stop`; returns its states once
/// the joint has come to rest.
fn idle_hold(serve: &mut Serve, what: &str) -> Vec<Joint> {
    serve.until(secs(4.0), &format!("the idle hold after {what}"), |s| {
        s.phase() == "running"
            && s.try_joint(NODE)
                .is_some_and(|j| j.motion_id == 0 && j.kind == "hold" && j.elapsed_s >= 0.4)
    });
    let joints = of_motion(&serve.watch(secs(0.4)), 0, 0.4, f64::INFINITY);
    assert!(!joints.is_empty(), "no idle-hold states after {what}");
    for j in &joints {
        assert_eq!(j.kind, "hold", "{what}: {j:?}");
    }
    joints
}

/// Asserts that the joint stood still over `joints`: position within `band_rad`, velocity
/// near zero.
fn assert_still(joints: &[Joint], band_rad: f64, what: &str) {
    let (lo, hi) = span(joints.iter().map(|j| j.q_rad));
    assert!(
        hi - lo < band_rad,
        "{what}: q moved over [{lo:.5}, {hi:.5}] rad (allowed {band_rad} rad)"
    );
    let qd = mean(joints.iter().map(|j| j.qd_rad_s.abs()));
    assert!(qd < 0.01, "{what}: mean |q̇| {qd:.4} rad/s while holding");
}

/// Velocity, hold, position, step, sine, torque and stop in one session: each gets an ok
/// reply and the state lines show its effect.
fn exercise_motions(serve: &mut Serve) {
    let start = serve.until_running(&[NODE]).joint(NODE);
    assert_eq!(
        (start.kind.as_str(), start.motion_id),
        ("hold", 0),
        "the joint holds after start-up"
    );

    // A velocity setpoint: q̇ approaches it and q ramps at that rate.
    let v = 0.2;
    let id = serve.motion(&json!({"cmd":"velocity","vel_rad_s":v}));
    let joints = settled(serve, id, 0.4, 0.5);
    assert!(joints.iter().all(|j| j.kind == "velocity"), "{joints:?}");
    let qd = mean(joints.iter().map(|j| j.qd_rad_s));
    assert!((qd - v).abs() < 0.01, "velocity {v}: mean q̇ {qd:.4} rad/s");
    let (first, last) = (&joints[0], &joints[joints.len() - 1]);
    let rate = (last.q_rad - first.q_rad) / (last.elapsed_s - first.elapsed_s);
    assert!(
        (rate - v).abs() < 0.02,
        "velocity {v}: q moved at {rate:.4} rad/s"
    );

    // Hold: the joint stops where it is and stays there.
    let hold = serve.motion(&json!({"cmd":"hold"}));
    assert!(hold > id, "motion ids increase: {hold} after {id}");
    let joints = settled(serve, hold, 0.4, 0.5);
    assert!(joints.iter().all(|j| j.kind == "position"), "{joints:?}");
    assert_still(&joints, 1e-3, "hold");
    let held = mean(joints.iter().map(|j| j.q_rad));
    assert!(
        (held - last.q_rad).abs() < 0.02 && held > first.q_rad,
        "the hold at {held} rad is not where the velocity motion was ({} … {} rad)",
        first.q_rad,
        last.q_rad
    );

    // A position setpoint 0.03 rad on: q settles at it.
    let target = held + 0.03;
    let id = serve.motion(&json!({"cmd":"position","q_rad":target}));
    let joints = settled(serve, id, 0.6, 0.4);
    for j in &joints {
        let q_ref = j.reference.map_or(f64::NAN, |r| r.0);
        assert!(
            (q_ref - target).abs() < 1e-12,
            "reference {q_ref} for {target}: {j:?}"
        );
        assert!(
            (j.q_rad - target).abs() < 2e-3,
            "position {target}: q = {} rad at {} s",
            j.q_rad,
            j.elapsed_s
        );
    }

    // A 1 s velocity step: q̇ reaches the step's velocity, q advances by v·T, then the joint
    // holds (the idle behaviour, motion 0).
    let (v, duration_s) = (0.3, 1.0);
    let before = joints[joints.len() - 1].q_rad;
    let id = serve.motion(&json!({"cmd":"step","vel_rad_s":v,"duration_s":duration_s}));
    let during = settled(serve, id, 0.5, 0.4);
    let during: Vec<_> = during.into_iter().filter(|j| j.elapsed_s < 0.95).collect();
    assert!(!during.is_empty(), "no state in the step's second half");
    let qd = mean(during.iter().map(|j| j.qd_rad_s));
    assert!((qd - v).abs() < 0.015, "step {v}: mean q̇ {qd:.4} rad/s");
    let after = idle_hold(serve, "the step");
    assert_still(&after, 1e-3, "after the step");
    let moved = mean(after.iter().map(|j| j.q_rad)) - before;
    assert!(
        (moved - v * duration_s).abs() < 0.03,
        "the step moved the joint {moved:.4} rad, expected {:.3}",
        v * duration_s
    );

    // A sine of 0.05 rad at 1 Hz for 2 s: q swings ±A about where it started, then holds.
    let (amplitude, duration_s) = (0.05, 2.0);
    let origin = mean(after.iter().map(|j| j.q_rad));
    let id = serve.motion(
        &json!({"cmd":"sine","amplitude_rad":amplitude,"frequency_hz":1.0,"duration_s":duration_s}),
    );
    let swing = settled(serve, id, 0.0, duration_s);
    let (lo, hi) = span(swing.iter().map(|j| j.q_rad - origin));
    assert!(
        (hi - amplitude).abs() < 0.01 && (lo + amplitude).abs() < 0.01,
        "sine ±{amplitude}: q − q₀ over [{lo:.4}, {hi:.4}] rad"
    );
    let after = idle_hold(serve, "the sine");
    assert_still(&after, 1e-3, "after the sine");

    // A torque setpoint above the breakaway friction (3.5 N·m) turns the joint the torque's
    // way; stop brings it to rest in the idle hold.
    let torque = 4.0;
    let before = mean(after.iter().map(|j| j.q_rad));
    let id = serve.motion(&json!({"cmd":"torque","torque_nm":torque}));
    let moving = serve.until(secs(3.0), "the joint turning under the torque", |s| {
        s.try_joint(NODE)
            .is_some_and(|j| j.motion_id == id && j.qd_rad_s > 0.3)
    });
    let turning = moving.joint(NODE);
    assert_eq!(turning.kind, "torque");
    assert_eq!(turning.torque_out_nm, torque, "the torque is sent as is");
    assert!(
        turning.reference.is_none(),
        "a torque motion tracks no reference"
    );
    assert_eq!(
        serve.ok(&json!({"cmd":"stop"})),
        None,
        "stop starts no motion"
    );
    let rest = idle_hold(serve, "stop");
    assert_still(&rest, 1e-3, "after stop");
    let turned = mean(rest.iter().map(|j| j.q_rad)) - before;
    assert!(
        turned > 0.01,
        "the torque turned the joint only {turned:.4} rad"
    );
}

/// The end of the session: exit `code`, the last state `stopped` without a fault, no reply
/// left over, and the candump log ending in the safe stop (zero torque, then IDLE, after the
/// last torque command).
fn assert_stopped_safely(ended: &Ended, code: i32) {
    ended.assert_exit(code);
    assert!(
        ended.others.is_empty(),
        "lines that are neither reply nor state: {:?}",
        ended.others
    );
    assert!(
        ended.unclaimed_replies.is_empty(),
        "replies nobody asked for: {:?}",
        ended.unclaimed_replies
    );
    let last = ended.last_state();
    assert_eq!(last.phase(), "stopped", "{}", last.value);
    if code == 0 {
        assert_eq!(last.fault(), None, "{}", last.value);
    }
    assert!(
        !ended.stderr.contains("the safe stop:"),
        "the safe stop failed: {}",
        ended.stderr
    );
    let log = read_candump(&ended.candump);
    let events = session_log::events(ODRIVE, NODE, &log);
    let stop = session_log::assert_safe_stop(&events);
    assert!(
        events[stop.release.0..]
            .iter()
            .all(|e| !matches!(e.step, Step::Torque { zero: false })),
        "a torque command after the IDLE request"
    );
}

/// Waits for the end of the session (its cue given) and asserts the safe stop with `code`.
fn stopped_safely(serve: Serve, code: i32) -> Ended {
    let ended = serve.finish(STOP_LIMIT);
    assert_stopped_safely(&ended, code);
    ended
}

/// Closes stdin and asserts the safe stop with exit 0.
fn end_of_input(mut serve: Serve) -> Ended {
    serve.close_stdin();
    stopped_safely(serve, 0)
}

/// Brings the joint up and turns it at 0.2 rad/s; returns its states once it turns.
fn turning(serve: &mut Serve) -> Vec<Joint> {
    serve.until_running(&[NODE]);
    let id = serve.motion(&json!({"cmd":"velocity","vel_rad_s":0.2}));
    settled(serve, id, 0.3, 0.1)
}

#[test]
fn commands_on_the_embedded_sim_take_effect_in_one_session() {
    let _slot = exclusive();
    let scratch = Scratch::new("serve-sim-motions");
    let mut serve = start("sim", &scratch, "motions", &[]);
    exercise_motions(&mut serve);
    end_of_input(serve);
}

#[test]
fn commands_over_socketcand_take_effect_in_one_session() {
    let _slot = exclusive();
    let scratch = Scratch::new("serve-socketcand-motions");
    let mut sim_node = SimNodes::start(ODRIVE, &[NODE], None, &scratch);
    let mut serve = start(sim_node.bus(), &scratch, "motions", &[]);
    exercise_motions(&mut serve);
    let error = serve.refused(&json!({"cmd":"velocity","vel_rad_s":12.0}).to_string());
    assert!(error.contains("velocity limit"), "{error}");
    end_of_input(serve);
    assert!(
        sim_node.is_running(),
        "the sim-node died with the session: {}",
        sim_node.log()
    );
}

/// Lines that are not a valid command, and what the error must name.
fn bad_lines() -> Vec<(String, &'static str)> {
    let over = VELOCITY_LIMIT_RAD_S + 2.0;
    vec![
        ("garbage".into(), "expected value at line 1 column 1"),
        (
            r#"{"cmd":"velocity","vel_rad_s":0.1"#.into(),
            "EOF while parsing",
        ),
        (
            r#"{"cmd":"jump","height_m":1}"#.into(),
            "unknown variant `jump`",
        ),
        (r#"{"vel_rad_s":0.1}"#.into(), "missing field `cmd`"),
        (r#"{"cmd":"torque"}"#.into(), "missing field `torque_nm`"),
        (
            r#"{"cmd":"step","vel_rad_s":0.1}"#.into(),
            "missing field `duration_s`",
        ),
        (
            r#"{"cmd":"velocity","velocity":0.1}"#.into(),
            "unknown field `velocity`",
        ),
        (
            r#"{"cmd":"velocity","vel_rad_s":"fast"}"#.into(),
            "invalid type: string \"fast\"",
        ),
        // JSON has no NaN: the parser stops at it and names the spot.
        (r#"{"cmd":"velocity","vel_rad_s":NaN}"#.into(), "column 31"),
        (r#"{"cmd":"torque","torque_nm":NaN}"#.into(), "column 29"),
        (
            r#"{"cmd":"velocity","vel_rad_s":1e999}"#.into(),
            "number out of range",
        ),
        (
            r#"{"cmd":"torque","torque_nm":1e300}"#.into(),
            "the drive's torque limit",
        ),
        (
            r#"{"cmd":"velocity","vel_rad_s":1e300}"#.into(),
            "velocity limit",
        ),
        (
            r#"{"cmd":"position","q_rad":1e300}"#.into(),
            "following-error bound",
        ),
        (
            r#"{"cmd":"sine","amplitude_rad":1e300,"frequency_hz":1,"duration_s":1}"#.into(),
            "velocity limit",
        ),
        (
            r#"{"cmd":"step","vel_rad_s":0.1,"duration_s":1e300}"#.into(),
            "duration",
        ),
        (
            r#"{"cmd":"step","vel_rad_s":0.1,"duration_s":-1}"#.into(),
            "duration -1 s",
        ),
        (
            json!({"cmd":"velocity","vel_rad_s":over}).to_string(),
            "exceeds the joint's velocity limit 10 rad/s",
        ),
        (
            json!({"cmd":"step","vel_rad_s":-over,"duration_s":1}).to_string(),
            "exceeds the joint's velocity limit 10 rad/s",
        ),
        (
            r#"{"cmd":"velocity","joint":9,"vel_rad_s":0.1}"#.into(),
            "no joint with node id 9",
        ),
        (
            r#"{"cmd":"compensation","k_mu_per_s":-5}"#.into(),
            "k_mu_per_s -5",
        ),
        // Every motion gets the checks the CLI makes, on this path too.
        (
            r#"{"cmd":"points","points":[{"t_s":3,"q_rad":1e300}]}"#.into(),
            "following-error bound",
        ),
        (
            r#"{"cmd":"points","points":[{"t_s":1000,"q_rad":0},{"t_s":1000.1,"q_rad":1.2}]}"#
                .into(),
            "velocity limit",
        ),
        (r#"{"cmd":"points","points":[]}"#.into(), "empty"),
        (
            r#"{"cmd":"points","points":[{"t_s":1e300,"q_rad":0}]}"#.into(),
            "duration",
        ),
        (
            r#"{"cmd":"step","vel_rad_s":0,"duration_s":1}"#.into(),
            "`vel_rad_s` must be finite and non-zero",
        ),
        (
            r#"{"cmd":"sine","amplitude_rad":-0.1,"frequency_hz":1,"duration_s":2}"#.into(),
            "`amplitude_rad` must be finite and > 0",
        ),
        (r#"{"cmd":"compensation"}"#.into(), "nothing to change"),
        (
            r#"{"cmd":"impedance","stiffness_nm_per_rad":1e6,"damping_nm_s_per_rad":0,"duration_s":1}"#
                .into(),
            "renders at most",
        ),
        (
            r#"{"cmd":"step","vel_rad_s":0.1,"ramp_s":2,"duration_s":1}"#.into(),
            "ramp_s 2 s",
        ),
        (
            format!(r#"{{"cmd":"hold","pad":"{}"}}"#, "x".repeat(70_000)),
            "longer than 65536 bytes",
        ),
    ]
}

#[test]
fn bad_lines_get_one_error_each_move_nothing_and_the_server_stays_up() {
    let _slot = exclusive();
    let scratch = Scratch::new("serve-bad-lines");
    let mut serve = start("sim", &scratch, "bad", &[]);
    serve.until_running(&[NODE]);
    let hold = serve.motion(&json!({"cmd":"hold"}));
    let before = settled(&mut serve, hold, 0.3, 0.2);
    let q0 = mean(before.iter().map(|j| j.q_rad));

    let first_state = serve.states.len();
    for (line, names) in bad_lines() {
        // Each bad line gets the next reply, and it is an error naming the problem; the
        // `request` helper also asserts that no reply was waiting before it.
        let error = serve.refused(&line);
        let shown: String = line.chars().take(60).collect();
        assert!(
            error.contains(names),
            "{shown:?}: error {error:?} does not name {names:?}"
        );
    }
    // Blank lines are skipped without a reply: the next reply is the next command's.
    serve.write_line("");
    serve.write_line("   ");
    let reply = serve.request(&json!({"cmd":"compensation","k_mu_per_s":100.0}).to_string());
    assert_eq!(
        reply,
        json!({"ok":true,"cmd":"compensation"}),
        "the reply after blank lines"
    );
    let during = serve.watch(secs(0.3));

    // No motion: every state since the first bad line is still the hold, the joint in place.
    let states: Vec<&State> = serve.states[first_state..].iter().chain(&during).collect();
    assert!(
        states.len() >= 10,
        "only {} states during the bad lines",
        states.len()
    );
    for s in states {
        let j = s.joint(NODE);
        assert_eq!((s.phase(), j.motion_id), ("running", hold), "{}", s.value);
        assert!(
            (j.q_rad - q0).abs() < 5e-4 && j.qd_rad_s.abs() < 0.01,
            "the joint moved during the bad lines: q {} (was {q0}), q̇ {}",
            j.q_rad,
            j.qd_rad_s
        );
    }

    // Still up: a valid command is accepted and moves the joint.
    let id = serve.motion(&json!({"cmd":"velocity","vel_rad_s":0.1}));
    let joints = settled(&mut serve, id, 0.4, 0.3);
    let qd = mean(joints.iter().map(|j| j.qd_rad_s));
    assert!(
        (qd - 0.1).abs() < 0.01,
        "after the bad lines: mean q̇ {qd:.4} rad/s"
    );
    end_of_input(serve);
}

#[test]
fn end_of_input_mid_motion_stops_safely_with_exit_0() {
    let _slot = exclusive();
    let scratch = Scratch::new("serve-eof");
    let mut serve = start("sim", &scratch, "eof", &[]);
    let moving = turning(&mut serve);
    assert!(moving.iter().all(|j| j.qd_rad_s > 0.15), "{moving:?}");
    let ended = end_of_input(serve);
    assert!(
        ended.stop_time < Duration::from_secs(2),
        "the safe stop took {:?}",
        ended.stop_time
    );
}

#[test]
fn sigint_mid_motion_stops_safely_with_exit_130() {
    let _slot = exclusive();
    let scratch = Scratch::new("serve-sigint");
    let mut serve = start("sim", &scratch, "sigint", &[]);
    turning(&mut serve);
    // stdin stays open: the signal alone must end the session.
    serve.signal(libc::SIGINT);
    stopped_safely(serve, 130);
}

#[test]
fn sigterm_over_socketcand_stops_safely_with_exit_130() {
    let _slot = exclusive();
    let scratch = Scratch::new("serve-sigterm");
    let mut sim_node = SimNodes::start(ODRIVE, &[NODE], None, &scratch);
    let mut serve = start(sim_node.bus(), &scratch, "sigterm", &[]);
    turning(&mut serve);
    serve.signal(libc::SIGTERM);
    stopped_safely(serve, 130);
    assert!(sim_node.is_running(), "{}", sim_node.log());
}

#[test]
fn stop_with_idle_behaviour_idle_releases_the_drive_and_a_motion_brings_it_back() {
    let _slot = exclusive();
    let scratch = Scratch::new("serve-idle");
    let mut serve = start("sim", &scratch, "idle", &["--idle", "idle"]);
    let id = serve.motion(&json!({"cmd":"velocity","vel_rad_s":0.2}));
    let joints = settled(&mut serve, id, 0.4, 0.3);
    assert!(
        (mean(joints.iter().map(|j| j.qd_rad_s)) - 0.2).abs() < 0.01,
        "{joints:?}"
    );

    assert_eq!(serve.ok(&json!({"cmd":"stop"})), None);
    serve.until(secs(3.0), "phase idle after stop", |s| s.phase() == "idle");
    // Idle: no cycle runs, so no running state comes until the next motion; the idle server
    // is still heard, at the state rate (its 50 ms waits at most).
    let quiet = serve.watch(secs(0.3));
    assert!(
        quiet.iter().all(|s| s.phase() != "running"),
        "running states while idle: {:?}",
        quiet.iter().map(|s| s.phase()).collect::<Vec<_>>()
    );
    assert!(
        quiet.len() >= 3 && quiet.iter().all(|s| s.phase() == "idle"),
        "{} state lines in 0.3 s of idle: {:?}",
        quiet.len(),
        quiet.iter().map(|s| s.phase()).collect::<Vec<_>>()
    );

    let again = serve.motion(&json!({"cmd":"velocity","vel_rad_s":-0.2}));
    let joints = settled(&mut serve, again, 0.4, 0.3);
    let qd = mean(joints.iter().map(|j| j.qd_rad_s));
    assert!(
        (qd + 0.2).abs() < 0.01,
        "brought up again: mean q̇ {qd:.4} rad/s"
    );
    let ended = end_of_input(serve);

    // The log: brought up, released at the stop (zero torque, IDLE), brought up again.
    let events = session_log::events(ODRIVE, NODE, &read_candump(&ended.candump));
    let closed_loop_requests = events
        .windows(2)
        .filter(|w| w[1].step == Step::RequestClosedLoop && w[0].step != Step::RequestClosedLoop)
        .count();
    let release = events
        .iter()
        .position(|e| e.step == Step::Release)
        .expect("an IDLE request at the stop");
    let up_again = events[release..]
        .iter()
        .any(|e| e.step == Step::RequestClosedLoop);
    assert!(
        up_again && closed_loop_requests >= 2,
        "the second motion must bring the drive up again after the IDLE request"
    );
}

/// A MIT joint given the drive's full torque through `serve` turns no faster than 1 % over its
/// velocity limit (10 rad/s): the torque is bounded as the joint nears it. Before, it reached
/// 10.33 rad/s and the run stopped on the limit.
#[test]
fn a_full_torque_setpoint_keeps_the_true_velocity_within_one_percent_of_the_limit() {
    let _slot = exclusive();
    let scratch = Scratch::new("serve-mit-torque");
    let mut serve = ServeCommand::new(
        "sim",
        canjoint_system_tests::MIT,
        &[NODE],
        &test_config("", ""),
        500.0,
        &scratch,
        "mit-torque",
    )
    .spawn();
    serve.until_running(&[NODE]);
    let id = serve.motion(&json!({"cmd":"torque","torque_nm":90.0}));
    // At full torque the joint reaches 10 rad/s within 40 ms; 0.6 s of it stays well inside
    // the MIT position range (±12.5 rad).
    let states = serve.watch(secs(0.6));
    assert_eq!(serve.ok(&json!({"cmd":"stop"})), None);
    let of_torque: Vec<&State> = states
        .iter()
        .filter(|s| s.try_joint(NODE).is_some_and(|j| j.motion_id == id))
        .collect();
    assert!(of_torque.len() > 100, "{} states", of_torque.len());
    assert!(
        of_torque.iter().all(|s| s.fault().is_none()),
        "the run stopped"
    );
    let true_peak = of_torque
        .iter()
        .filter_map(|s| s.value["joints"][0]["probe"]["vel_rad_s"].as_f64())
        .fold(0.0, |peak: f64, v| peak.max(v.abs()));
    assert!(
        (9.0..=10.1).contains(&true_peak),
        "the joint's true velocity peaked at {true_peak:.3} rad/s against a limit of 10"
    );
    serve.write_line(r#"{"cmd":"shutdown"}"#);
    let ended = serve.finish(Duration::from_secs(15));
    assert_eq!(ended.code, 0, "serve: {}", ended.stderr);
}
