//! What stops the joint when the gateway cannot: SIGKILL mid-run. With `[drive]
//! endpoints_file` the gateway arms the ODrive fw 0.6 watchdog over SDO (endpoint ids from the
//! firmware's flat_endpoints.json: 233 watchdog_timeout, 234 enable_watchdog, 593
//! watchdog_feed), so the drive disarms itself `watchdog_timeout_s` after the last frame:
//! its heartbeat goes to IDLE with WATCHDOG_TIMER_EXPIRED (0x01000000) and its current to
//! zero. Without it the axis stays in closed loop with the last torque applied: the negative
//! case documents what the watchdog covers.
//!
//! A second socketcand client (the [`Observer`]) watches the sim-node; times are the
//! sim-node's own frame stamps (Unix time), against the Unix time of the kill.

use std::path::PathBuf;
use std::time::Duration;

use canjoint_protocol::odrive::{AxisErrorV06, AxisState, Message};
use canjoint_system_tests::gateway::Gateway;
use canjoint_system_tests::observer::{Observer, Stamped, currents, heartbeats, unix_now_s};
use canjoint_system_tests::process::{Scratch, Signal, exclusive};
use canjoint_system_tests::scenarios::NODE;
use canjoint_system_tests::sim_node::{SimNode, Transport};
use canjoint_system_tests::{ODRIVE, build_binaries};

/// The watchdog timeout the gateway arms, s.
const TIMEOUT_S: f64 = 0.1;
/// Allowed beyond the timeout for the current to reach zero: the sim-node's 100 µs steps,
/// 1 ms cyclic Iq, the current loop's 0.2 ms and a wake-up late on a loaded machine.
const MARGIN_S: f64 = 0.03;
/// The heartbeat naming the expiry comes within one heartbeat period (100 ms) more.
const HEARTBEAT_PERIOD_S: f64 = 0.1;
/// |Iq| below this counts as no current (the sim's current noise is σ = 0.05 A).
const ZERO_CURRENT_A: f32 = 0.25;
/// How long the test watches after the kill.
const WATCH_AFTER: Duration = Duration::from_millis(700);

fn endpoints_file() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/flat_endpoints.json")
}

/// Runs a step, waits until the drive is in closed loop under torque, SIGKILLs the gateway
/// and returns the node's messages seen from the sim-node, the kill's Unix time and the
/// gateway's candump log up to the kill.
fn killed_mid_run(label: &str, arm: bool) -> (Vec<Stamped>, f64) {
    let _slot = exclusive();
    build_binaries();
    let scratch = Scratch::new(label);
    let node = SimNode::start(&Transport::Socketcand, ODRIVE, NODE, &[], &scratch);
    let observer = Observer::connect(node.address());
    let args = ["step", "--velocity", "0.1", "--duration", "10"];
    let mut gateway = Gateway::new(node.bus(), ODRIVE, NODE, &args, &scratch, label);
    if arm {
        let file = endpoints_file();
        gateway = gateway
            .config(
                "drive",
                &format!("endpoints_file = {:?}", file.to_str().unwrap()),
            )
            .config("drive", &format!("watchdog_timeout_s = {TIMEOUT_S}"));
    }
    let running = gateway.spawn();
    let streaming = observer.wait_for(NODE, Duration::from_secs(10), |messages| {
        let closed_loop = heartbeats(messages)
            .iter()
            .any(|(_, hb)| hb.axis_state == AxisState::ClosedLoopControl);
        let driven = currents(messages)
            .iter()
            .filter(|(_, set, _)| *set != 0.0)
            .count();
        closed_loop && driven > 300
    });
    assert!(streaming, "the drive never got to closed loop under torque");
    let kill_s = unix_now_s();
    running.signal(Signal::Kill);
    let run = running.wait(Duration::from_secs(5));
    assert_eq!(
        run.code,
        128 + libc::SIGKILL,
        "the gateway should have been killed"
    );
    std::thread::sleep(WATCH_AFTER);
    let messages = observer.odrive(NODE);
    drop(observer);
    drop(node);
    (messages, kill_s)
}

#[test]
fn sigkill_with_the_watchdog_armed_stops_the_joint_within_the_timeout() {
    let (messages, kill_s) = killed_mid_run("watchdog-armed", true);
    // The gateway armed it over SDO: timeout (float) then enable, written before the kill.
    let writes: Vec<(u16, u32)> = messages
        .iter()
        .filter(|m| m.stamp_s < kill_s)
        .filter_map(|m| match m.message {
            Message::RxSdo {
                opcode: 1,
                endpoint_id,
                value,
            } => Some((endpoint_id, value)),
            _ => None,
        })
        .collect();
    assert!(
        writes.contains(&(233, (TIMEOUT_S as f32).to_bits())) && writes.contains(&(234, 1)),
        "no SDO writes arming the watchdog before the kill: {writes:?}"
    );
    let driven_until = currents(&messages)
        .iter()
        .rev()
        .find(|(t, set, _)| *t < kill_s && *set != 0.0)
        .map(|(t, _, _)| *t);
    assert!(
        driven_until.is_some_and(|t| kill_s - t < 0.05),
        "the drive was not under torque at the kill"
    );
    let disarmed_s = currents(&messages)
        .iter()
        .find(|(t, set, _)| *t > kill_s && *set == 0.0)
        .map(|(t, _, _)| *t)
        .expect("the current setpoint never went to zero after the kill");
    let settled: Vec<f32> = currents(&messages)
        .iter()
        .filter(|(t, _, _)| *t > disarmed_s + 0.01)
        .map(|(_, _, measured)| *measured)
        .collect();
    let hb = heartbeats(&messages)
        .into_iter()
        .find(|(t, hb)| *t > kill_s && hb.axis_state == AxisState::Idle)
        .expect("no IDLE heartbeat after the kill");
    eprintln!(
        "watchdog: current setpoint zero {:.1} ms after the kill, IDLE heartbeat {:.1} ms after, \
         error {:#010x}",
        (disarmed_s - kill_s) * 1e3,
        (hb.0 - kill_s) * 1e3,
        hb.1.axis_error
    );
    assert!(
        disarmed_s - kill_s <= TIMEOUT_S + MARGIN_S,
        "the current went to zero {:.1} ms after the kill (timeout {:.0} ms)",
        (disarmed_s - kill_s) * 1e3,
        TIMEOUT_S * 1e3
    );
    assert!(
        disarmed_s - kill_s >= TIMEOUT_S * 0.5,
        "the drive disarmed {:.1} ms after the kill: something else than the watchdog",
        (disarmed_s - kill_s) * 1e3
    );
    assert!(
        !settled.is_empty() && settled.iter().all(|i| i.abs() < ZERO_CURRENT_A),
        "current after the expiry: {settled:?}"
    );
    assert_eq!(
        hb.1.errors_v06(),
        AxisErrorV06::WATCHDOG_TIMER_EXPIRED,
        "the IDLE heartbeat should name the watchdog"
    );
    assert_eq!(hb.1.axis_error, 0x0100_0000);
    assert!(
        hb.0 - kill_s <= TIMEOUT_S + MARGIN_S + HEARTBEAT_PERIOD_S,
        "the expiry was named {:.1} ms after the kill",
        (hb.0 - kill_s) * 1e3
    );
}

#[test]
fn sigkill_without_the_watchdog_leaves_the_joint_in_closed_loop() {
    let (messages, kill_s) = killed_mid_run("watchdog-off", false);
    let arming = messages.iter().any(|m| {
        matches!(
            m.message,
            Message::RxSdo {
                endpoint_id: 233 | 234,
                ..
            }
        )
    });
    assert!(
        !arming,
        "the gateway armed the watchdog without endpoints_file"
    );
    // Well after an armed watchdog would have expired, up to the end of the watch.
    let later: Vec<_> = heartbeats(&messages)
        .into_iter()
        .filter(|(t, _)| *t > kill_s + 2.0 * TIMEOUT_S)
        .collect();
    assert!(!later.is_empty(), "no heartbeat after the kill");
    assert!(
        later
            .iter()
            .all(|(_, hb)| hb.axis_state == AxisState::ClosedLoopControl && hb.axis_error == 0),
        "without the watchdog the axis should stay in closed loop: {later:?}"
    );
    let driven = currents(&messages)
        .iter()
        .filter(|(t, _, _)| *t > kill_s + 2.0 * TIMEOUT_S)
        .all(|(_, set, _)| *set != 0.0);
    assert!(driven, "the last torque should still be applied");
}
