//! SIGTERM, SIGQUIT, SIGUSR1, SIGUSR2 and SIGALRM to the real `gateway` mid-run against the
//! real `sim-node` over socketcand give the same safe stop as Ctrl-C: exit 130 (README: "130
//! a signal"; gateway/cli/src/exit.rs: 130 for a signal), a reason naming the signal, and a
//! candump log that ends with zero torque ×2 then IDLE ×2, confirmed by an IDLE heartbeat.
//! Without a handler, SIGQUIT would kill the process (exit 131, core), SIGTERM exit 143 and
//! SIGUSR1 138, the axis left in closed loop.
//!
//! A signal delivered twice (Ctrl-C pressed twice, `timeout` forwarding one and then
//! signalling the process group) never skips the stop: two signals at many points of the
//! start-up and of the run, against a sim-node whose frames come late, leave the drive IDLE.

use std::time::Duration;

use canjoint_system_tests::cli;
use canjoint_system_tests::gateway::{EXIT_INTERRUPTED, Gateway};
use canjoint_system_tests::process::{Scratch, Signal, exclusive};
use canjoint_system_tests::records::read_candump;
use canjoint_system_tests::scenarios::session_log::{Step, assert_safe_stop, events};
use canjoint_system_tests::scenarios::{NODE, assert_records_complete};
use canjoint_system_tests::sim_node::{Options, SimNode, Transport};
use canjoint_system_tests::{ODRIVE, build_binaries};

/// How long after its start the signal comes (the start-up, with the firmware detection and
/// the 0.2 s listen for another master, takes about 0.45 s of it).
const STREAM: Duration = Duration::from_millis(1500);
/// Bound on the exit after the signal (the stop waits for a heartbeat: ≤ 100 ms).
const STOP_WITHIN: Duration = Duration::from_secs(1);

fn signalled(signal: Signal, name: &str) {
    let _slot = exclusive();
    build_binaries();
    let label = format!("signal-{name}");
    let scratch = Scratch::new(&label);
    let node = SimNode::start(&Transport::Socketcand, ODRIVE, NODE, &[], &scratch);
    let args = ["step", "--velocity", "0.1", "--duration", "5"];
    let running = Gateway::new(node.bus(), ODRIVE, NODE, &args, &scratch, &label).spawn();
    std::thread::sleep(STREAM);
    running.signal(signal);
    let run = running.wait(STOP_WITHIN + Duration::from_secs(5));
    drop(node);
    eprintln!(
        "{name}: exit {} after {:?}: {}",
        run.code,
        run.waited,
        run.reason()
    );
    run.assert_exit(EXIT_INTERRUPTED);
    assert!(
        run.waited < STOP_WITHIN,
        "the gateway took {:?} to stop after {name}",
        run.waited
    );
    assert!(
        run.reason().contains("interrupted") && run.reason().contains(name),
        "the reason should name {name}: {:?}",
        run.reason()
    );
    let records = assert_records_complete(&run, ODRIVE);
    assert!(
        records.csv.rows.len() > 500,
        "only {} cycles before {name}",
        records.csv.rows.len()
    );
    let stop = assert_safe_stop(&records.events);
    assert!(
        !stop.repeated,
        "the sim-node confirms within a heartbeat: the stop should go out once ({stop:?})"
    );
}

#[test]
fn sigterm_gives_the_safe_stop_and_exit_130() {
    signalled(Signal::Term, "SIGTERM");
}

#[test]
fn sigquit_gives_the_safe_stop_and_exit_130() {
    signalled(Signal::Quit, "SIGQUIT");
}

#[test]
fn sigusr1_gives_the_safe_stop_and_exit_130() {
    signalled(Signal::Usr1, "SIGUSR1");
}

#[test]
fn sigusr2_gives_the_safe_stop_and_exit_130() {
    signalled(Signal::Usr2, "SIGUSR2");
}

#[test]
fn sigalrm_gives_the_safe_stop_and_exit_130() {
    signalled(Signal::Alrm, "SIGALRM");
}

/// The axis state `gateway status` reads from the node.
fn axis_state(bus: &str, scratch: &Scratch) -> String {
    let node = NODE.to_string();
    let args = [
        "--bus",
        bus,
        "--protocol",
        "odrive",
        "--node",
        &node,
        "status",
        "--json",
    ];
    let ended = cli::gateway(&args, scratch, Duration::from_secs(20));
    ended.assert_exit(0, Duration::from_secs(20));
    let report: serde_json::Value =
        serde_json::from_str(ended.stdout.trim()).expect("status --json prints one object");
    report["axis_state"]
        .as_str()
        .unwrap_or_else(|| panic!("no axis_state in {report}"))
        .to_owned()
}

/// Two signals, `gap` apart, `after` the gateway started: whatever point of detection,
/// start-up or run they hit, the gateway exits 130 with the drive IDLE, and if it ever asked
/// for closed loop its log ends in the confirmed safe stop.
fn signalled_twice(after: Duration, gap: Duration, first: Signal, second: Signal) {
    let _slot = exclusive();
    build_binaries();
    let label = format!("twice-{}ms", after.as_millis());
    let scratch = Scratch::new(&label);
    // Every frame of the drive comes 3 ms late, so the start-up's waits are longer.
    let options = Options {
        faults: vec!["delay=3ms".into()],
        ..Options::default()
    };
    let node = SimNode::start_with(&Transport::Socketcand, ODRIVE, NODE, &options, &scratch);
    let args = ["step", "--velocity", "0.1", "--duration", "5"];
    let running = Gateway::new(node.bus(), ODRIVE, NODE, &args, &scratch, &label).spawn();
    std::thread::sleep(after);
    running.signal(first);
    std::thread::sleep(gap);
    running.signal(second);
    let run = running.wait(Duration::from_secs(10));
    eprintln!(
        "{label}: exit {} after {:?}: {}",
        run.code,
        run.waited,
        run.reason()
    );
    run.assert_exit(EXIT_INTERRUPTED);
    assert_eq!(
        axis_state(node.bus(), &scratch),
        "IDLE",
        "two signals {after:?} into the run left the drive out of IDLE"
    );
    // The drive's own log of the exchange: every closed-loop request is followed by the
    // gateway's IDLE request and the drive's IDLE heartbeat.
    if run.candump.exists() {
        let events = events(ODRIVE, NODE, &read_candump(&run.candump));
        if let Some(asked) = events
            .iter()
            .rposition(|e| e.step == Step::RequestClosedLoop)
        {
            let release = (asked..events.len())
                .find(|&i| events[i].host && events[i].step == Step::Release)
                .unwrap_or_else(|| panic!("{label}: no IDLE request after closed loop"));
            assert!(
                events[release..]
                    .iter()
                    .any(|e| e.step == Step::IdleHeartbeat),
                "{label}: the IDLE request was not confirmed"
            );
        }
    }
}

#[test]
fn two_signals_at_any_point_never_skip_the_safe_stop() {
    // Detection, the bus-load listen, each start-up step, and the run; both signals the same
    // (Ctrl-C twice) or different (`timeout`'s TERM, then a group's INT).
    let points_ms = [30, 80, 130, 180, 230, 280, 350, 450, 700, 1200];
    for (i, after_ms) in points_ms.into_iter().enumerate() {
        let (first, second) = if i % 2 == 0 {
            (Signal::Int, Signal::Int)
        } else {
            (Signal::Term, Signal::Int)
        };
        signalled_twice(
            Duration::from_millis(after_ms),
            Duration::from_millis(5),
            first,
            second,
        );
    }
}
