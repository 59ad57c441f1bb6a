//! Fault runs of the real `gateway` against the real `sim-node` over socketcand on 127.0.0.1:
//! the node killed mid-run, dropped frames, a drive error in the heartbeat, a silent node,
//! Ctrl-C and a bus-off. Bounds and their reasons: `canjoint_system_tests::scenarios::faults`.

use canjoint_system_tests::scenarios::faults;
use canjoint_system_tests::sim_node::Transport;

#[test]
fn killing_the_sim_node_stops_the_gateway_with_complete_records() {
    faults::node_killed(&Transport::Socketcand);
}

#[test]
fn dropped_frames_complete_or_stop_safely() {
    faults::frames_dropped(&Transport::Socketcand);
}

#[test]
fn an_error_heartbeat_stops_the_run_in_the_cycle_that_receives_it() {
    faults::error_heartbeat(&Transport::Socketcand);
}

#[test]
fn a_silent_node_stops_the_run_after_the_silence_limit() {
    faults::node_falls_silent(&Transport::Socketcand);
}

#[test]
fn ctrl_c_stops_safely_with_exit_130() {
    faults::interrupted(&Transport::Socketcand);
}

#[test]
fn a_bus_off_ends_the_run_by_name_and_the_next_run_goes_after_clear() {
    faults::bus_off_is_named_and_recovered(&Transport::Socketcand);
}

#[test]
fn jittered_feedback_is_late_not_implausible() {
    faults::jittered_feedback_is_no_implausible_sample(&Transport::Socketcand);
}
