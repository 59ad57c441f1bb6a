//! The real `gateway` against the real `sim-node` over socketcand on 127.0.0.1: step and sine
//! match the in-process quality (tolerances and their reasons in
//! `canjoint_system_tests::scenarios::quality`), and each run's candump log shows the start-up
//! sequence, ≈ 1 kHz torque streaming with encoder feedback, and the final zero torque and
//! IDLE request (MIT and Damiao: enter, commands, exit).

use canjoint_system_tests::scenarios::quality::{Experiment, matches_in_process};
use canjoint_system_tests::sim_node::Transport;
use canjoint_system_tests::{DAMIAO, MIT, ODRIVE, ODRIVE_V3};

const STEP: Experiment = Experiment::Step {
    velocity_rad_s: 0.1,
    duration_s: 1.5,
};
const SINE: Experiment = Experiment::Sine {
    amplitude_rad: 0.5,
    frequency_hz: 1.0,
    duration_s: 2.0,
};

#[test]
fn odrive_step_over_socketcand_matches_in_process() {
    matches_in_process(&Transport::Socketcand, ODRIVE, STEP);
}

#[test]
fn odrive_sine_over_socketcand_matches_in_process() {
    matches_in_process(&Transport::Socketcand, ODRIVE, SINE);
}

#[test]
fn odrive_v3_sine_over_socketcand_matches_in_process() {
    matches_in_process(&Transport::Socketcand, ODRIVE_V3, SINE);
}

#[test]
fn mit_sine_over_socketcand_matches_in_process() {
    matches_in_process(&Transport::Socketcand, MIT, SINE);
}

#[test]
fn damiao_step_over_socketcand_matches_in_process() {
    matches_in_process(&Transport::Socketcand, DAMIAO, STEP);
}
