//! Fault runs of an ODrive (fw 0.6) session over a bus: the sim-node killed mid-run, dropped
//! frames, a heartbeat carrying a drive error, a node that falls silent, Ctrl-C, a bus-off. Each checks
//! how fast the gateway stops, what it says, its exit code, the safe stop in the candump log
//! and that its records are complete.
//!
//! Bounds (the loop runs at 1 kHz; a cycle is 1 ms):
//! - killed sim-node: the gateway exits within [`STOP_WITHIN`] of the kill. Over socketcand
//!   the closed connection ends the run at once (≈ 10 ms measured); over SocketCAN the node
//!   goes silent and the silence limit applies.
//! - error heartbeat: no non-zero torque command follows it in the log, i.e. the stop comes in
//!   the cycle that receives it (N = 1), and the IDLE request follows within
//!   [`REACTION_WALL_S`] of its receive time (≈ 50 µs on an idle machine).
//! - silent node: the stop follows the last feedback after the silence limit,
//!   `TEST_MAX_MISSED_CYCLES` cycles (N = 250, 250 ms), and within [`REACTION_WALL_S`] more
//!   (measured from the frame's arrival in the record, which can be up to `DELIVERY_S` after
//!   the bus stamp the gateway counts from).
//! - Ctrl-C: exit 130 within [`STOP_WITHIN`] of SIGINT, with zero torque and IDLE logged.
//!
//! [`REACTION_WALL_S`] is wide because a loaded 2-core machine delays a thread's wake-up by
//! tens of ms (up to 21 ms measured while other builds ran); cycle counts are exact.

use std::time::Duration;

use crate::gateway::{
    EXIT_BUS, EXIT_FAULT, EXIT_INTERRUPTED, Finished, Gateway, Running, TEST_MAX_MISSED_CYCLES,
};
use crate::process::{Scratch, exclusive};
use crate::records::{Logged, odrive_messages};
use crate::sim_node::{SimNode, Transport};
use crate::{ODRIVE, Protocol, build_binaries};
use canjoint_protocol::odrive::{Message, Profile};

use super::session_log::{Step, assert_safe_stop, assert_stop_sent};
use super::{NODE, RATE_HZ, Records, assert_records_complete, run_limit};

/// The protocol of the fault runs.
const PROTOCOL: Protocol = ODRIVE;
/// Nominal length of a fault run, s (faults come earlier).
const DURATION_S: f64 = 3.0;
/// How long a run streams before the test kills or interrupts something.
const STREAM_BEFORE_FAULT: Duration = Duration::from_millis(1200);
/// Fewest CSV rows once it has streamed for [`STREAM_BEFORE_FAULT`] (start-up takes ≈ 0.2 s).
const MIN_ROWS_BEFORE_FAULT: usize = 300;
/// Bound on the gateway's exit after a kill or SIGINT.
pub const STOP_WITHIN: Duration = Duration::from_secs(1);
/// Bound on the wall time from the cause (error heartbeat, end of the silence limit) to the
/// logged safe stop, s.
pub const REACTION_WALL_S: f64 = 0.1;

fn step_args() -> Vec<String> {
    ["step", "--velocity", "0.1", "--duration"]
        .iter()
        .map(|s| s.to_string())
        .chain([DURATION_S.to_string()])
        .collect()
}

fn gateway(node: &SimNode, scratch: &Scratch, label: &str) -> Gateway {
    let args = step_args();
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    Gateway::new(node.bus(), PROTOCOL, NODE, &args, scratch, label)
}

fn run_with_fault(transport: &Transport, fault: &str, label: &str) -> (Finished, Scratch) {
    build_binaries();
    let scratch = Scratch::new(label);
    let node = SimNode::start(transport, PROTOCOL, NODE, &[fault], &scratch);
    let run = gateway(&node, &scratch, label).run(run_limit(DURATION_S));
    (run, scratch)
}

fn assert_reason(run: &Finished, words: &[&str]) {
    let reason = run.reason();
    assert!(
        reason.starts_with("gateway: ") && words.iter().all(|w| reason.contains(w)),
        "the last stderr line should name {words:?}: {reason:?}"
    );
}

/// Lets the run stream for [`STREAM_BEFORE_FAULT`], does `act` and waits for the end.
fn streamed_then(running: Running, act: impl FnOnce(&Running)) -> Finished {
    std::thread::sleep(STREAM_BEFORE_FAULT);
    act(&running);
    running.wait(STOP_WITHIN + Duration::from_secs(5))
}

fn assert_streamed_before(records: &Records) {
    assert!(
        records.csv.rows.len() >= MIN_ROWS_BEFORE_FAULT,
        "only {} CSV rows before the fault",
        records.csv.rows.len()
    );
}

/// The sim-node is killed (SIGKILL by PID) mid-run.
pub fn node_killed(transport: &Transport) {
    let _slot = exclusive();
    build_binaries();
    let scratch = Scratch::new("killed");
    let mut node = SimNode::start(transport, PROTOCOL, NODE, &[], &scratch);
    let running = gateway(&node, &scratch, "killed").spawn();
    let run = streamed_then(running, |_| node.kill());
    eprintln!(
        "killed node over {transport:?}: exit {} after {:?}",
        run.code, run.waited
    );
    assert!(
        run.waited < STOP_WITHIN,
        "the gateway took {:?} to stop after the kill",
        run.waited
    );
    let records = assert_records_complete(&run, PROTOCOL);
    assert_streamed_before(&records);
    match transport {
        Transport::Socketcand => {
            run.assert_exit(EXIT_BUS);
            // A FIN reads as "closed the connection", an RST (the server died with our
            // commands unread) as "Connection reset by peer".
            let reason = run.reason();
            assert!(
                reason.contains("socketcand://")
                    && (reason.contains("closed the connection") || reason.contains("reset")),
                "the last stderr line should name the lost socketcand server: {reason:?}"
            );
        }
        Transport::SocketCan(_) => {
            run.assert_exit(EXIT_FAULT);
            assert_reason(&run, &[&format!("node {NODE}"), "silent"]);
            // A dead node confirms nothing: the stop goes out twice, unconfirmed.
            let stop = assert_stop_sent(&records.events);
            assert!(
                stop.confirmed.is_none() && stop.repeated,
                "a killed node's stop: {stop:?}"
            );
        }
    }
}

/// The sim-node drops 5 % of the frames both ways: the run completes, or stops safely.
pub fn frames_dropped(transport: &Transport) {
    let _slot = exclusive();
    let (run, _scratch) = run_with_fault(transport, "drop=0.05", "dropped");
    let records = assert_records_complete(&run, PROTOCOL);
    assert_safe_stop(&records.events);
    eprintln!(
        "5 % drops over {transport:?}: exit {}, {} cycles, {} missed",
        run.code,
        run.timing("cycles"),
        run.timing("missed_deadlines")
    );
    match run.code {
        0 => {
            assert!(
                run.timing("missed_deadlines") > 0.0,
                "5 % drops must cost some cycles"
            );
            assert!(
                run.timing("cycles") > 0.7 * RATE_HZ * DURATION_S,
                "{} cycles",
                run.timing("cycles")
            );
        }
        EXIT_FAULT => assert_reason(&run, &[&format!("node {NODE}")]),
        _ => run.assert_exit(0),
    }
}

/// Every frame of the drive held up a further 0..4 ms (in order, so that they arrive late and
/// then in bursts, each still a period of motion after the one before, as a loaded host or a
/// socketcand server in a VM delivers them). Feedback from such a link is late, not wrong: the
/// run may end on the lateness (an overrun) or complete, but no sample is implausible. Before,
/// 3 of 3 runs stopped on "implausible feedback: velocity change".
pub fn jittered_feedback_is_no_implausible_sample(transport: &Transport) {
    let _slot = exclusive();
    for k in 0..3 {
        let label = format!("jitter-{k}");
        let (run, _scratch) = run_with_fault(transport, "jitter=4ms", &label);
        eprintln!(
            "jitter 4 ms over {transport:?}: exit {}: {}",
            run.code,
            run.reason()
        );
        assert!(
            !run.reason().contains("implausible"),
            "a burst after a gap is no implausible sample: {}",
            run.reason()
        );
        let records = assert_records_complete(&run, PROTOCOL);
        assert_safe_stop(&records.events);
    }
}

/// The drive raises MOTOR_OVER_TEMP 1 s into the sim-node's life, i.e. mid-run. Like the
/// firmware, it disarms at once (its current setpoint drops to zero) and names the error in
/// its next heartbeat, up to a heartbeat period later. The gateway may see the symptom first
/// (the measured torque no longer follows the command) and stop then; either way the
/// reason is the drive's error, the stop comes after the onset, and no non-zero torque
/// command follows the error heartbeat.
pub fn error_heartbeat(transport: &Transport) {
    let _slot = exclusive();
    let (run, _scratch) =
        run_with_fault(transport, "drive-error=motor-over-temp@1s", "drive-error");
    run.assert_exit(EXIT_FAULT);
    assert_reason(&run, &[&format!("node {NODE}"), "MOTOR_OVER_TEMP"]);
    let records = assert_records_complete(&run, PROTOCOL);
    let events = &records.events;
    let error = events
        .iter()
        .position(|e| matches!(e.step, Step::ErrorHeartbeat { .. }))
        .expect("no heartbeat with an error in the log");
    let onset_s = disarmed_at_s(&records.log).expect("the drive's setpoint never dropped");
    let stop = assert_safe_stop(events);
    assert!(
        stop.last_torque.0 < error,
        "a non-zero torque command after the error heartbeat (log positions: error {error}, \
         last torque {})",
        stop.last_torque.0
    );
    assert!(
        stop.zero.1 >= onset_s,
        "the stop at {} s came before the drive disarmed at {onset_s} s: another cause",
        stop.zero.1
    );
    if stop.zero.0 > error {
        let reaction_s = stop.release.1 - events[error].t_s;
        eprintln!("error heartbeat over {transport:?}: IDLE requested {reaction_s:.6} s after it");
        assert!(
            (0.0..REACTION_WALL_S).contains(&reaction_s),
            "IDLE requested {reaction_s} s after the error heartbeat"
        );
    } else {
        let reaction_s = stop.zero.1 - onset_s;
        eprintln!(
            "drive error over {transport:?}: stopped on the symptom {reaction_s:.6} s after the \
             drive disarmed, before the error heartbeat"
        );
        assert!(
            reaction_s < HEARTBEAT_PERIOD_S + REACTION_WALL_S,
            "zero torque {reaction_s} s after the drive disarmed"
        );
    }
}

/// The sim-node's heartbeat period, s: a drive error is named this long after it at most.
const HEARTBEAT_PERIOD_S: f64 = 0.1;

/// Log time of the first Get_Iq with a zero current setpoint once the drive was applying
/// the gateway's non-zero torque commands (a non-zero setpoint seen), while they went on: the
/// drive disarmed.
fn disarmed_at_s(log: &[Logged]) -> Option<f64> {
    let mut applying = false;
    let mut commanding = false;
    odrive_messages(log, Profile::Fw06, NODE)
        .iter()
        .find_map(|m| match m.message {
            Message::SetInputTorque { torque_nm } => {
                commanding = torque_nm != 0.0;
                None
            }
            Message::Iq { setpoint_a, .. } if setpoint_a != 0.0 => {
                applying = true;
                None
            }
            Message::Iq { .. } if applying && commanding => Some(m.t_s),
            _ => None,
        })
}

/// The node stops sending (and hearing) anything 1 s into its life.
pub fn node_falls_silent(transport: &Transport) {
    let _slot = exclusive();
    let (run, _scratch) = run_with_fault(transport, "silent-after=1s", "silent");
    run.assert_exit(EXIT_FAULT);
    assert_reason(&run, &[&format!("node {NODE}"), "silent"]);
    let records = assert_records_complete(&run, PROTOCOL);
    let events = &records.events;
    // The silent node cannot confirm: the stop goes out twice and is reported unconfirmed.
    let stop = assert_stop_sent(events);
    assert!(
        stop.confirmed.is_none() && stop.repeated,
        "a silent node's stop: {stop:?}"
    );
    assert!(
        run.stderr.contains("not confirmed"),
        "the unconfirmed stop is not reported: {}",
        run.stderr
    );
    let last_feedback_s = events[..stop.zero.0]
        .iter()
        .rev()
        .find(|e| e.step == Step::Feedback)
        .expect("no feedback before the stop")
        .t_s;
    let limit_s = f64::from(TEST_MAX_MISSED_CYCLES) / RATE_HZ;
    let silence_s = stop.zero.1 - last_feedback_s;
    eprintln!(
        "silent node over {transport:?}: zero torque {silence_s:.6} s after the last feedback"
    );
    // The record has the last feedback at its arrival; the gateway counts the silence from
    // the frame's own bus stamp, up to a delivery latency earlier (37 µs seen beside the hogs).
    assert!(
        (limit_s - DELIVERY_S..limit_s + REACTION_WALL_S).contains(&silence_s),
        "zero torque {silence_s} s after the last feedback (silence limit {limit_s} s)"
    );
}

/// How much earlier than its arrival a frame can carry its bus stamp, s.
const DELIVERY_S: f64 = 0.001;

/// SIGINT (Ctrl-C) to the gateway mid-run.
pub fn interrupted(transport: &Transport) {
    let _slot = exclusive();
    build_binaries();
    let scratch = Scratch::new("interrupted");
    let node = SimNode::start(transport, PROTOCOL, NODE, &[], &scratch);
    let running = gateway(&node, &scratch, "interrupted").spawn();
    let run = streamed_then(running, Running::interrupt);
    eprintln!(
        "SIGINT over {transport:?}: exit {} after {:?}",
        run.code, run.waited
    );
    drop(node);
    assert!(
        run.waited < STOP_WITHIN,
        "the gateway took {:?} to stop after SIGINT",
        run.waited
    );
    run.assert_exit(EXIT_INTERRUPTED);
    assert_reason(&run, &["interrupted"]);
    let records = assert_records_complete(&run, PROTOCOL);
    assert_streamed_before(&records);
    assert_safe_stop(&records.events);
}

/// A bus-off mid-run, reported by the sim-node as a CAN controller reports it (an error frame
/// on SocketCAN, `< error 40 … >` over socketcand), the controller restarting 0.1 s later as
/// with `restart-ms 100`: the run ends naming the bus-off with the bus exit code, the drive
/// is left IDLE, and after `gateway clear` the next run completes.
pub fn bus_off_is_named_and_recovered(transport: &Transport) {
    let _slot = exclusive();
    build_binaries();
    let scratch = Scratch::new("bus-off");
    let node = SimNode::start(transport, PROTOCOL, NODE, &["bus-off@1.5"], &scratch);
    let run = gateway(&node, &scratch, "bus-off").run(run_limit(DURATION_S));
    run.assert_exit(EXIT_BUS);
    assert_reason(&run, &["bus-off"]);
    let limit = Duration::from_secs(20);
    let id = NODE.to_string();
    let look = |command: &str| {
        let args = ["--bus", node.bus(), "--node", &id, command, "--json"];
        let ended = crate::cli::gateway(&args, &scratch, limit);
        ended.assert_exit(0, limit);
        let line = ended.stdout.lines().next().expect("a JSON line").to_owned();
        serde_json::from_str::<serde_json::Value>(&line).expect("JSON")
    };
    let status = look("status");
    assert_eq!(
        status["axis_state"], "IDLE",
        "left after the bus-off: {status}"
    );
    look("clear");
    let again = gateway(&node, &scratch, "after-bus-off").run(run_limit(DURATION_S));
    again.assert_exit(0);
}
