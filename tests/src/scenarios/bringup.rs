//! Bringing up a drive through the real binaries, on fw 0.6 and fw 0.5: `--protocol odrive`
//! tells the firmware before anything else, `gateway enumerate`
//! finds the drives and tells their firmware, `gateway clear` against a sim-node whose drive
//! has latched an error, `gateway reboot` against one that reboots (silent for its 0.2 s
//! reboot delay, heartbeat every 0.1 s).

use std::time::Duration;

use serde_json::Value;

use super::NODE;
use crate::cli::gateway;
use crate::process::{Scratch, exclusive};
use crate::sim_node::{Options, SimNode, Transport};
use crate::{DAMIAO, ODRIVE, ODRIVE_V3, build_binaries};

/// How long one command may take (a few heartbeats at 0.1 s, and a loaded machine).
const LIMIT: Duration = Duration::from_secs(20);

/// Runs `gateway --bus B --protocol P --node NODE COMMAND --json`, which must succeed, and
/// returns its first JSON line.
fn json_of(sim: &SimNode, protocol: &str, command: &str, scratch: &Scratch) -> Value {
    let node = NODE.to_string();
    let args = [
        "--bus",
        sim.bus(),
        "--protocol",
        protocol,
        "--node",
        &node,
        command,
        "--json",
    ];
    let ended = gateway(&args, scratch, LIMIT);
    ended.assert_exit(0, LIMIT);
    let line = ended.stdout.lines().next().expect("a JSON line");
    serde_json::from_str(line).expect("JSON")
}

/// `clear` names the latched error it cleared, and a second `clear` finds none.
pub fn clear_names_what_it_cleared(transport: &Transport) {
    build_binaries();
    let _slot = exclusive();
    for (protocol, error) in [(ODRIVE, "MOTOR_OVER_TEMP"), (ODRIVE_V3, "MOTOR_FAILED")] {
        let scratch = Scratch::new(&format!("clear-{protocol}"));
        let sim = SimNode::start(
            transport,
            protocol,
            NODE,
            &["drive-error=motor-over-temp"],
            &scratch,
        );
        let name = protocol.to_string();
        let clear = || json_of(&sim, &name, "clear", &scratch);
        let first = clear();
        assert_eq!(first["node"], NODE, "{first}");
        assert_eq!(
            first["cleared"],
            serde_json::json!([error]),
            "{name}: {first}"
        );
        assert_eq!(first["remaining"], serde_json::json!([]), "{name}: {first}");
        assert_eq!(first["axis_state"], "IDLE", "{name}: {first}");
        let second = clear();
        assert_eq!(second["cleared"], serde_json::json!([]), "{name}: {second}");
    }
}

/// `reboot` sees the drive fall silent and come back IDLE.
pub fn reboot_comes_back(transport: &Transport) {
    build_binaries();
    let _slot = exclusive();
    for protocol in [ODRIVE, ODRIVE_V3] {
        let scratch = Scratch::new(&format!("reboot-{protocol}"));
        let sim = SimNode::start(transport, protocol, NODE, &[], &scratch);
        let name = protocol.to_string();
        let back = json_of(&sim, &name, "reboot", &scratch);
        let number = |key: &str| {
            back[key]
                .as_f64()
                .unwrap_or_else(|| panic!("{key}: {back}"))
        };
        let period_s = number("heartbeat_period_s");
        let silent_s = number("silent_s");
        assert!((0.05..0.2).contains(&period_s), "{name}: {back}");
        // Silent for the reboot delay, and at most a period and some delivery more.
        assert!(
            (0.15..0.2 + period_s + 0.2).contains(&silent_s),
            "{name}: {back}"
        );
        assert!(number("back_after_s") >= silent_s - 1e-9, "{name}: {back}");
        assert_eq!(back["axis_state"], "IDLE", "{name}: {back}");
    }
}

/// `enumerate` lists every drive of a bus with the protocol of its firmware: fw 0.6 with its
/// version (the sim's 0.6.10 on hardware 4.4.58), fw 0.5 by its silence to `Get_Version`.
pub fn enumerate_tells_the_firmwares(transport: &Transport) {
    build_binaries();
    let _slot = exclusive();
    for (protocol, nodes) in [(ODRIVE, &[1u8, 2][..]), (ODRIVE_V3, &[5][..])] {
        let scratch = Scratch::new(&format!("enumerate-{protocol}"));
        let sim = SimNode::start_nodes(transport, protocol, nodes, &Options::default(), &scratch);
        // No --node and no --protocol: the drives are found, not named.
        let ended = gateway(
            &["--bus", sim.bus(), "enumerate", "--json"],
            &scratch,
            LIMIT,
        );
        ended.assert_exit(0, LIMIT);
        let found: Vec<Value> = ended
            .stdout
            .lines()
            .map(|l| serde_json::from_str(l).expect("JSON"))
            .collect();
        let ids: Vec<u64> = found.iter().filter_map(|d| d["node"].as_u64()).collect();
        let wanted: Vec<u64> = nodes.iter().map(|&n| u64::from(n)).collect();
        assert_eq!(ids, wanted, "{protocol}: {found:?}");
        for drive in &found {
            assert_eq!(drive["protocol"], protocol.to_string(), "{drive}");
            if protocol == ODRIVE {
                assert_eq!(drive["firmware"], "0.6.10", "{drive}");
                assert_eq!(drive["hardware_version"], "4.4.58", "{drive}");
            } else {
                assert_eq!(drive["firmware"], "0.5", "{drive}");
            }
        }
    }
}

/// `--protocol odrive` finds each sim profile's firmware, in `status` and before a run; a
/// named profile that the drive contradicts is refused, naming both, before anything moves.
pub fn detection_picks_the_firmware(transport: &Transport) {
    build_binaries();
    let _slot = exclusive();
    for (protocol, other, firmware) in [(ODRIVE, ODRIVE_V3, "0.6.10"), (ODRIVE_V3, ODRIVE, "0.5")] {
        let scratch = Scratch::new(&format!("detect-{protocol}"));
        let sim = SimNode::start(transport, protocol, NODE, &[], &scratch);
        let status = json_of(&sim, "odrive", "status", &scratch);
        assert_eq!(status["protocol"], protocol.cli_name(), "{status}");
        assert_eq!(status["firmware_version"], firmware, "{status}");

        let node = NODE.to_string();
        let wrong = other.cli_name();
        let refused = gateway(
            &[
                "--bus",
                sim.bus(),
                "--protocol",
                wrong,
                "--node",
                &node,
                "status",
            ],
            &scratch,
            LIMIT,
        );
        refused.assert_exit(1, LIMIT);
        for named in [
            format!("--protocol {wrong}"),
            format!("use --protocol {}", protocol.cli_name()),
        ] {
            assert!(
                refused.stderr.contains(&named),
                "{named}: {}",
                refused.stderr
            );
        }
        assert!(refused.stdout.is_empty(), "{}", refused.stdout);

        let step = [
            "--bus",
            sim.bus(),
            "--protocol",
            "odrive",
            "--node",
            &node,
            "step",
            "--velocity",
            "0.5",
            "--duration",
            "0.5",
            "--json",
            "--quiet",
        ];
        let ended = gateway(&step, &scratch, LIMIT);
        ended.assert_exit(0, LIMIT);
        let run: Value = serde_json::from_str(&ended.stdout).expect("the run's JSON");
        assert_eq!(run["parameters"]["protocol"], protocol.cli_name(), "{run}");
        assert_eq!(run["fault"], Value::Null, "{run}");
    }
}

/// `calibrate` follows FULL_CALIBRATION_SEQUENCE through its two phases (the sim's 1 s motor
/// and 2 s encoder offset calibration) back to IDLE, and names the failure the sim raises on
/// request (`calibration-fails`): fw 0.6 by its procedure result, fw 0.5 by its motor error;
/// `clear` then clears it.
pub fn calibrate_reports_success_and_failure(transport: &Transport) {
    build_binaries();
    let _slot = exclusive();
    for protocol in [ODRIVE, ODRIVE_V3] {
        let scratch = Scratch::new(&format!("calibrate-{protocol}"));
        let name = protocol.cli_name();
        let sim = SimNode::start(transport, protocol, NODE, &[], &scratch);
        let done = json_of(&sim, name, "calibrate", &scratch);
        assert_eq!(done["succeeded"], true, "{done}");
        let phases: Vec<&str> = done["phases"]
            .as_array()
            .expect("phases")
            .iter()
            .filter_map(|p| p["state"].as_str())
            .collect();
        assert_eq!(
            phases,
            ["MOTOR_CALIBRATION", "ENCODER_OFFSET_CALIBRATION"],
            "{done}"
        );
        let duration_s = done["duration_s"].as_f64().expect("duration");
        // 3 s of calibration, seen at the next heartbeat (0.1 s), plus delivery.
        assert!((2.95..3.6).contains(&duration_s), "{done}");
        assert_eq!(done["axis_state"], "IDLE", "{done}");
        drop(sim);

        let sim = SimNode::start(transport, protocol, NODE, &["calibration-fails"], &scratch);
        let node = NODE.to_string();
        let args = [
            "--bus",
            sim.bus(),
            "--protocol",
            name,
            "--node",
            &node,
            "calibrate",
            "--json",
        ];
        let ended = gateway(&args, &scratch, LIMIT);
        ended.assert_exit(2, LIMIT);
        let failed: Value = serde_json::from_str(ended.stdout.trim()).expect("the report");
        assert_eq!(failed["succeeded"], false, "{failed}");
        let (error, detail) = if protocol == ODRIVE {
            assert_eq!(
                failed["procedure_result"], "PHASE_RESISTANCE_OUT_OF_RANGE",
                "{failed}"
            );
            ("CALIBRATION_ERROR", None)
        } else {
            ("MOTOR_FAILED", Some("PHASE_RESISTANCE_OUT_OF_RANGE"))
        };
        assert_eq!(failed["errors"], serde_json::json!([error]), "{failed}");
        if let Some(detail) = detail {
            assert_eq!(
                failed["motor_errors"],
                serde_json::json!([detail]),
                "{failed}"
            );
        }
        assert!(
            ended.stderr.contains("calibration failed"),
            "{}",
            ended.stderr
        );
        let cleared = json_of(&sim, name, "clear", &scratch);
        assert_eq!(cleared["cleared"], serde_json::json!([error]), "{cleared}");
    }
}

/// A Damiao motor's error state, by name: `status` shows it (without enabling the motor),
/// `clear` clears it and names it.
pub fn damiao_error_is_shown_and_cleared(transport: &Transport) {
    build_binaries();
    let _slot = exclusive();
    let scratch = Scratch::new("damiao-clear");
    let sim = SimNode::start(
        transport,
        DAMIAO,
        NODE,
        &["drive-error=over-current"],
        &scratch,
    );
    let status = json_of(&sim, "damiao", "status", &scratch);
    assert_eq!(status["axis_state"], "OVER_CURRENT", "{status}");
    assert_eq!(
        status["errors"],
        serde_json::json!(["OVER_CURRENT"]),
        "{status}"
    );
    assert!(status["fet_temperature_c"].is_number(), "{status}");
    let cleared = json_of(&sim, "damiao", "clear", &scratch);
    assert_eq!(
        cleared["cleared"],
        serde_json::json!(["OVER_CURRENT"]),
        "{cleared}"
    );
    assert_eq!(cleared["remaining"], serde_json::json!([]), "{cleared}");
    assert_eq!(cleared["axis_state"], "DISABLED", "{cleared}");
}
