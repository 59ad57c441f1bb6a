//! Bringing up a drive over socketcand on 127.0.0.1: `gateway enumerate`, `clear`, `reboot`,
//! calibration and firmware detection against the sim-node.

use canjoint_system_tests::scenarios::bringup;
use canjoint_system_tests::sim_node::Transport;

#[test]
fn clear_names_the_errors_it_cleared_on_both_firmwares() {
    bringup::clear_names_what_it_cleared(&Transport::Socketcand);
}

#[test]
fn reboot_waits_until_the_drive_is_back_on_both_firmwares() {
    bringup::reboot_comes_back(&Transport::Socketcand);
}

#[test]
fn enumerate_finds_the_drives_and_tells_their_firmware() {
    bringup::enumerate_tells_the_firmwares(&Transport::Socketcand);
}

#[test]
fn detection_picks_each_firmware_and_refuses_the_wrong_profile() {
    bringup::detection_picks_the_firmware(&Transport::Socketcand);
}

#[test]
fn calibrate_reports_success_and_the_failure_asked_for_on_both_firmwares() {
    bringup::calibrate_reports_success_and_failure(&Transport::Socketcand);
}

#[test]
fn a_damiao_error_state_is_shown_and_cleared_by_name() {
    bringup::damiao_error_is_shown_and_cleared(&Transport::Socketcand);
}
