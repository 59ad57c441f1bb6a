//! Two real gateways on the same node over one sim-node. The newcomer listens before it sends
//! any command (after asking the firmware, a request no drive obeys and no master minds),
//! hears the running one's commands, and refuses with exit 1 having commanded nothing:
//! a run, a reboot or an error clearing of the second must not reach a drive that another
//! host is running. The running gateway never hears it and runs to the end.

use std::time::Duration;

use canjoint_system_tests::cli;
use canjoint_system_tests::gateway::Gateway;
use canjoint_system_tests::process::{Scratch, exclusive};
use canjoint_system_tests::scenarios::NODE;
use canjoint_system_tests::sim_node::{SimNode, Transport};
use canjoint_system_tests::{ODRIVE, build_binaries};

#[test]
fn a_second_gateway_on_the_same_node_is_refused_before_it_sends_a_command() {
    let _slot = exclusive();
    build_binaries();
    let scratch = Scratch::new("second-master");
    let node = SimNode::start(&Transport::Socketcand, ODRIVE, NODE, &[], &scratch);
    let args = ["step", "--velocity", "0.1", "--duration", "4"];
    let first = Gateway::new(node.bus(), ODRIVE, NODE, &args, &scratch, "first").spawn();
    std::thread::sleep(Duration::from_millis(1000));
    let node_arg = NODE.to_string();
    let commands: [&[&str]; 4] = [
        &["step", "--velocity", "0.1", "--duration", "1"],
        &["reboot"],
        &["clear"],
        &["serve"],
    ];
    for command in commands {
        let mut argv = vec![
            "--bus",
            node.bus(),
            "--protocol",
            "odrive",
            "--node",
            &node_arg,
        ];
        argv.extend_from_slice(command);
        let second = cli::gateway(&argv, &scratch, Duration::from_secs(10));
        eprintln!(
            "second {command:?}: exit {}: {}",
            second.code,
            second.stderr.trim()
        );
        second.assert_exit(1, Duration::from_secs(10));
        assert!(
            second.stderr.contains("another master")
                && second.stderr.contains("no command was sent"),
            "{command:?}: the refusal should name the running master: {:?}",
            second.stderr
        );
    }
    let first = first.wait(Duration::from_secs(15));
    drop(node);
    eprintln!("first: exit {} ({})", first.code, first.reason());
    first.assert_exit(0);
    assert!(
        !first.stderr.contains("another master"),
        "the running gateway heard the second: {}",
        first.stderr
    );
}
