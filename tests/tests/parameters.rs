//! A fw 0.6 drive's settings by name over socketcand on 127.0.0.1: `gateway param` and
//! `gateway config backup|restore` against the sim-node's endpoint table.

use canjoint_system_tests::scenarios::parameters;
use canjoint_system_tests::sim_node::Transport;

#[test]
fn backup_change_restore_gives_back_every_sim_endpoint() {
    parameters::backup_change_restore_round_trips(&Transport::Socketcand);
}

#[test]
fn restore_with_save_keeps_the_values_through_the_restart() {
    parameters::saved_values_survive_the_restart(&Transport::Socketcand);
}

#[test]
fn other_firmware_bad_values_and_fw_0_5_are_refused_before_writing() {
    parameters::wrong_files_values_and_firmware_are_refused(&Transport::Socketcand);
}

#[test]
fn a_run_in_the_drives_position_loop_leaves_the_drive_its_own_gains() {
    parameters::the_drive_loop_gives_the_drive_its_gains_back(&Transport::Socketcand);
}
