//! The key multi-process tests over SocketCAN: `sim-node --bus vcan0` and
//! `gateway --bus vcan0`. Behind the `vcan_tests` feature, for machines with a vcan0
//! interface (see scripts/vcan-up.sh); the same checks as over socketcand.

#![cfg(feature = "vcan_tests")]

use canjoint_system_tests::scenarios::quality::{Experiment, matches_in_process};
use canjoint_system_tests::scenarios::{bringup, faults, parameters};
use canjoint_system_tests::sim_node::Transport;
use canjoint_system_tests::{DAMIAO, MIT, ODRIVE};

fn vcan0() -> Transport {
    Transport::SocketCan("vcan0".into())
}

#[test]
fn odrive_step_over_vcan_matches_in_process() {
    let step = Experiment::Step {
        velocity_rad_s: 0.1,
        duration_s: 1.5,
    };
    matches_in_process(&vcan0(), ODRIVE, step);
}

#[test]
fn mit_sine_over_vcan_matches_in_process() {
    let sine = Experiment::Sine {
        amplitude_rad: 0.5,
        frequency_hz: 1.0,
        duration_s: 2.0,
    };
    matches_in_process(&vcan0(), MIT, sine);
}

#[test]
fn damiao_step_over_vcan_matches_in_process() {
    let step = Experiment::Step {
        velocity_rad_s: 0.1,
        duration_s: 1.5,
    };
    matches_in_process(&vcan0(), DAMIAO, step);
}

#[test]
fn killing_the_sim_node_stops_the_gateway_over_vcan() {
    faults::node_killed(&vcan0());
}

#[test]
fn an_error_heartbeat_stops_the_run_over_vcan() {
    faults::error_heartbeat(&vcan0());
}

#[test]
fn a_silent_node_stops_the_run_over_vcan() {
    faults::node_falls_silent(&vcan0());
}

#[test]
fn clear_names_the_errors_it_cleared_over_vcan() {
    bringup::clear_names_what_it_cleared(&vcan0());
}

#[test]
fn reboot_waits_until_the_drive_is_back_over_vcan() {
    bringup::reboot_comes_back(&vcan0());
}

#[test]
fn enumerate_finds_the_drives_and_tells_their_firmware_over_vcan() {
    bringup::enumerate_tells_the_firmwares(&vcan0());
}

#[test]
fn detection_picks_each_firmware_and_refuses_the_wrong_profile_over_vcan() {
    bringup::detection_picks_the_firmware(&vcan0());
}

#[test]
fn calibrate_reports_success_and_the_failure_asked_for_over_vcan() {
    bringup::calibrate_reports_success_and_failure(&vcan0());
}

#[test]
fn a_damiao_error_state_is_shown_and_cleared_over_vcan() {
    bringup::damiao_error_is_shown_and_cleared(&vcan0());
}

#[test]
fn backup_change_restore_gives_back_every_sim_endpoint_over_vcan() {
    parameters::backup_change_restore_round_trips(&vcan0());
}

#[test]
fn restore_with_save_keeps_the_values_through_the_restart_over_vcan() {
    parameters::saved_values_survive_the_restart(&vcan0());
}

#[test]
fn other_firmware_bad_values_and_fw_0_5_are_refused_over_vcan() {
    parameters::wrong_files_values_and_firmware_are_refused(&vcan0());
}

#[test]
fn a_bus_off_ends_the_run_by_name_and_the_next_run_goes_after_clear_over_vcan() {
    faults::bus_off_is_named_and_recovered(&vcan0());
}

#[test]
fn ctrl_c_stops_safely_over_vcan() {
    faults::interrupted(&vcan0());
}
