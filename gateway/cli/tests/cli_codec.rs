//! `gateway decode` / `gateway encode` end to end, on the sample logs in tests/data.

use std::path::PathBuf;

use assert_cmd::Command;
use serde_json::{Value, json};

fn gateway() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gateway"))
}

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/data")
        .join(name)
}

/// Decodes a file and returns one JSON value per output line.
fn decode(protocol: &str, file: &str) -> Vec<Value> {
    decode_with(&["--protocol", protocol], file)
}

/// [`decode`] with more arguments (`--protocol` among them).
fn decode_with(args: &[&str], file: &str) -> Vec<Value> {
    let output = gateway()
        .arg("decode")
        .args(args)
        .arg(data(file))
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    parse_lines(&output.stdout)
}

/// Decodes candump lines given on standard input (fw 0.6).
fn decode_stdin(input: &str) -> Vec<Value> {
    let output = gateway()
        .args(["decode", "-"])
        .write_stdin(input)
        .output()
        .unwrap();
    assert!(output.status.success());
    parse_lines(&output.stdout)
}

fn parse_lines(stdout: &[u8]) -> Vec<Value> {
    String::from_utf8(stdout.to_vec())
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn find<'a>(values: &'a [Value], message: &str, request: bool) -> &'a Value {
    values
        .iter()
        .find(|v| v["message"] == message && v["request"] == request)
        .unwrap_or_else(|| panic!("no {message} (request {request}) in the output"))
}

fn encode(args: &[&str]) -> String {
    let output = gateway().arg("encode").args(args).output().unwrap();
    assert!(
        output.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8(output.stdout)
        .unwrap()
        .trim_end()
        .to_owned()
}

fn encode_error(args: &[&str]) -> String {
    let output = gateway().arg("encode").args(args).output().unwrap();
    assert!(!output.status.success(), "{args:?} succeeded");
    let stderr = String::from_utf8(output.stderr).unwrap();
    assert_eq!(
        stderr.trim_end().lines().count(),
        1,
        "one-line reason expected: {stderr}"
    );
    stderr
}

#[test]
fn decodes_every_fw06_line() {
    let values = decode("odrive", "odrive-v06.log");
    let lines = std::fs::read_to_string(data("odrive-v06.log"))
        .unwrap()
        .lines()
        .count();
    assert_eq!(values.len(), lines);
    assert!(
        values.iter().all(|v| v.get("error").is_none()),
        "{values:?}"
    );

    let encoder = find(&values, "Get_Encoder_Estimates", false);
    assert_eq!(encoder["id"], "0x029");
    assert_eq!(encoder["node"], 1);
    assert_eq!(encoder["dlc"], 8);
    assert_eq!(encoder["extended"], false);
    assert_eq!(encoder["interface"], "can0");
    assert_eq!(encoder["fields"]["pos_turn"], 1.25);
    assert_eq!(encoder["fields"]["vel_turn_s"], -3.5);
    let t_s = encoder["timestamp_s"].as_f64().unwrap();
    assert!((t_s - 1_700_000_000.0).abs() < 1.0, "{t_s}");

    let request = find(&values, "Get_Encoder_Estimates", true);
    assert_eq!(request["rtr"], true);
    assert_eq!(request["fields"], serde_json::json!({}));

    let heartbeat = find(&values, "Heartbeat", false);
    assert_eq!(heartbeat["fields"]["axis_state"], "CLOSED_LOOP_CONTROL");
    assert_eq!(heartbeat["fields"]["procedure_result"], "SUCCESS");
    assert_eq!(heartbeat["fields"]["trajectory_done"], true);
    assert_eq!(
        heartbeat["fields"]["axis_error_names"],
        serde_json::json!(["CURRENT_LIMIT_VIOLATION", "WATCHDOG_TIMER_EXPIRED"])
    );
    assert!(heartbeat["fields"].get("motor_error_flag").is_none());

    assert_eq!(
        find(&values, "Set_Input_Torque", false)["fields"]["torque_nm"],
        1.0
    );
    let pos = &find(&values, "Set_Input_Pos", false)["fields"];
    assert_eq!(
        (pos["pos_turn"].as_f64(), pos["vel_ff_turn_s"].as_f64()),
        (Some(2.0), Some(1.5))
    );
    assert_eq!(
        find(&values, "Set_Axis_State", false)["fields"]["axis_state"],
        "CLOSED_LOOP_CONTROL"
    );
    assert_eq!(
        find(&values, "Get_Temperature", false)["fields"]["motor_c"],
        42.0
    );
    assert_eq!(
        find(&values, "Clear_Errors", false)["fields"]["identify"],
        true
    );
    assert_eq!(
        find(&values, "Reboot", false)["fields"]["action"],
        "SAVE_CONFIGURATION"
    );
    assert_eq!(
        find(&values, "Get_Error", false)["fields"]["active_errors"],
        "ESTOP_REQUESTED"
    );
}

#[test]
fn decodes_every_fw05_line() {
    let values = decode("odrive-v3", "odrive-v05.log");
    assert!(
        values.iter().all(|v| v.get("error").is_none()),
        "{values:?}"
    );
    let heartbeat = find(&values, "Heartbeat", false);
    assert_eq!(heartbeat["fields"]["axis_state"], "IDLE");
    assert_eq!(heartbeat["fields"]["motor_error_flag"], true);
    assert_eq!(
        heartbeat["fields"]["axis_error_names"],
        serde_json::json!(["ESTOP_REQUESTED"])
    );
    assert!(heartbeat["fields"].get("procedure_result").is_none());
    assert_eq!(
        find(&values, "Get_Motor_Error", false)["fields"]["motor_error"],
        0x1000
    );
    assert_eq!(
        find(&values, "Get_Encoder_Count", false)["fields"]["shadow"],
        -8192
    );
    assert_eq!(
        find(&values, "Set_Linear_Count", false)["fields"]["linear_count"],
        -4096
    );
    assert_eq!(find(&values, "Get_ADC_Voltage", false)["fields"]["gpio"], 3);
    // The empty data frame at the end is a fw 0.5 request.
    let last = values.last().unwrap();
    assert_eq!(
        (
            last["message"].as_str(),
            last["request"].as_bool(),
            last["rtr"].as_bool()
        ),
        (Some("Get_Encoder_Estimates"), Some(true), Some(false))
    );
}

#[test]
fn decodes_mit_frames_by_shape() {
    // A CubeMars log: replies under the motor's own id, so only the shape tells them.
    let values = decode_with(&["--protocol", "mit", "--reply-id", "motor"], "mit.log");
    assert!(
        values.iter().all(|v| v["direction_by"] == "shape"),
        "{values:?}"
    );
    let messages: Vec<&str> = values
        .iter()
        .map(|v| v["message"].as_str().unwrap())
        .collect();
    assert_eq!(
        messages,
        [
            "Enter_Motor_Mode",
            "Set_Zero_Position",
            "Command",
            "Reply",
            "Reply",
            "Reply",
            "Command",
            "Exit_Motor_Mode"
        ]
    );
    let command = &values[2]["fields"];
    assert!((command["pos_rad"].as_f64().unwrap() - 1.0).abs() < 25.0 / 65535.0);
    assert!((command["kp"].as_f64().unwrap() - 50.0).abs() < 500.0 / 4095.0);
    let reply = &values[3]["fields"];
    assert_eq!(values[3]["node"], 1);
    assert!((reply["torque_nm"].as_f64().unwrap() + 0.5).abs() < 24.0 / 4095.0);
    assert_eq!(reply["temperature_c"], 31.0);
    assert_eq!(reply["error"], 0);
    assert_eq!(values[4]["fields"]["temperature_c"], Value::Null);
}

#[test]
fn mit_frames_under_the_master_id_are_replies_and_any_other_is_a_command() {
    // The same log under the default convention (replies under the master id 0): every
    // 8-byte frame under motor 1's id is a host frame, even one that starts with its id.
    let values = decode("mit", "mit.log");
    let messages: Vec<&str> = values
        .iter()
        .map(|v| v["message"].as_str().unwrap())
        .collect();
    assert_eq!(messages[3], "Command", "{values:?}");
    assert_eq!(
        (
            values[3]["direction"].as_str(),
            values[3]["direction_by"].as_str()
        ),
        (Some("to_motor"), Some("can_id"))
    );
    assert_eq!(
        values[4]["direction"], "from_motor",
        "6 bytes are a reply anyway"
    );
    // A zero command to motor 127 begins with 0x7F, its id: still a command.
    let encoded = gateway()
        .args([
            "encode",
            "--protocol",
            "mit",
            "--node",
            "127",
            "command",
            "0",
            "0",
            "0",
            "0",
            "0",
        ])
        .output()
        .unwrap();
    let frame = String::from_utf8(encoded.stdout).unwrap();
    let output = gateway()
        .args(["decode", "--protocol", "mit", "-"])
        .write_stdin(format!("(1700000000.000001) can0 {}", frame.trim()))
        .output()
        .unwrap();
    let values = parse_lines(&output.stdout);
    assert_eq!(
        (values[0]["message"].as_str(), values[0]["node"].as_u64()),
        (Some("Command"), Some(127))
    );
    // And a Damiao reply under master id 0x11: motor 1's, state ENABLED, both temperatures.
    let output = gateway()
        .args(["decode", "--protocol", "damiao", "--reply-id", "0x11", "-"])
        .write_stdin("(1700000000.000001) can0 011#1180008007FF1E23\n(1700000000.000002) can0 001#FFFFFFFFFFFFFFFB\n")
        .output()
        .unwrap();
    let values = parse_lines(&output.stdout);
    let reply = &values[0];
    assert_eq!(
        (reply["message"].as_str(), reply["node"].as_u64()),
        (Some("Reply"), Some(1)),
        "{reply}"
    );
    assert_eq!(reply["fields"]["state"], "ENABLED", "{reply}");
    assert_eq!(
        (
            reply["fields"]["mos_temperature_c"].as_f64(),
            reply["fields"]["rotor_temperature_c"].as_f64()
        ),
        (Some(30.0), Some(35.0))
    );
    assert_eq!(values[1]["message"], "Clear_Error");
}

#[test]
fn bad_lines_give_error_objects_and_decoding_goes_on() {
    let input = "(1700000000.000001) can0 02E#0000803F\nnot a candump line\n\n(1700000000.000002) can0 02E#0000\n(1700000000.000003) can0 029#0000A03F000060C0\n(1700000000.000004) can0 20000004#0000000000000000\n";
    let values = decode_stdin(input);
    assert_eq!(values.len(), 5, "{values:?}");
    assert_eq!(values[0]["message"], "Set_Input_Torque");
    assert_eq!(values[1]["line"], 2);
    assert!(
        values[1]["error"].as_str().unwrap().contains("column 1"),
        "{}",
        values[1]
    );
    assert_eq!(values[2]["line"], 4);
    let error = values[2]["error"].as_str().unwrap();
    assert!(
        error.contains("Set_Input_Torque needs 4 payload bytes, got 2"),
        "{error}"
    );
    assert_eq!(values[3]["line"], 5);
    assert_eq!(values[3]["fields"]["vel_turn_s"], -3.5);
    assert_eq!(values[4]["error_frame"]["class"], "0x00000004");
}

#[test]
fn non_finite_floats_print_by_name_and_negative_numbers_need_no_dashes() {
    // Encoder estimates of NaN and -inf, then +inf and -0.5 (a drive can send them).
    let input = "(1700000000.000001) can0 029#0000C07F000080FF\n(1700000000.000002) can0 029#0000807F000000BF\n";
    let values = decode_stdin(input);
    let fields = |i: usize| {
        (
            values[i]["fields"]["pos_turn"].clone(),
            values[i]["fields"]["vel_turn_s"].clone(),
        )
    };
    assert_eq!(fields(0), (json!("NaN"), json!("-inf")));
    assert_eq!(fields(1), (json!("inf"), json!(-0.5)));
    // The same frames back from the command line: a negative value is a value, not an option.
    assert_eq!(encode(&["set-input-torque", "-1.5"]), "00E#0000C0BF");
    let mit = |values: &[&str]| {
        let mut args = vec!["--protocol", "mit", "--node", "1", "command"];
        args.extend_from_slice(values);
        encode(&args)
    };
    assert_eq!(
        mit(&["-1", "-2", "0", "0", "-3"]),
        mit(&["--", "-1", "-2", "0", "0", "-3"])
    );
}

#[test]
fn unreadable_file_fails_with_one_line() {
    let output = gateway()
        .args(["decode", "/nonexistent/log"])
        .output()
        .unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8(output.stderr).unwrap();
    assert!(
        stderr.contains("/nonexistent/log") && stderr.trim_end().lines().count() == 1,
        "{stderr}"
    );
}

/// Asserts that `gateway encode` with each case's arguments (split at spaces) prints its frame.
fn assert_encodes(cases: &[(&str, &str)]) {
    for (args, frame) in cases {
        let args: Vec<&str> = args.split_whitespace().collect();
        assert_eq!(encode(&args), *frame, "{args:?}");
    }
}

#[test]
fn encodes_odrive_messages() {
    assert_encodes(&[
        (
            "--protocol odrive --node 1 set-input-torque 1.0",
            "02E#0000803F",
        ),
        ("--node 1 request get-encoder-estimates", "029#R"),
        ("--node 1 --rtr get-encoder-estimates", "029#R"),
        (
            "--node 1 set-axis-state closed_loop_control",
            "027#08000000",
        ),
        ("--node 1 set-axis-state 8", "027#08000000"),
        (
            "--node 1 set-controller-mode torque passthrough",
            "02B#0100000001000000",
        ),
        ("--node 1 set-input-pos 2 1.5 -0.25", "02C#00000040DC0506FF"),
        ("--node 1 clear-errors", "038#00"),
        ("--protocol odrive-v3 --node 1 clear-errors", "038#"),
        (
            "--protocol odrive-v3 --node 1 request get-motor-error",
            "023#R",
        ),
        (
            "--protocol odrive-v3 --node 1 set-linear-count -4096",
            "039#00F0FFFF",
        ),
    ]);
}

#[test]
fn encode_reproduces_the_host_lines_of_the_logs() {
    // Every host command in the sample logs is re-encoded from its decoded fields.
    let cases: [(&str, &[&str]); 6] = [
        ("odrive", &["estop"]),
        ("odrive", &["set-vel-gains", "0.16", "0.32"]),
        ("odrive", &["reboot", "save"]),
        ("odrive", &["address", "1", "61925648380978"]),
        ("odrive-v3", &["get-adc-voltage", "3"]),
        ("odrive-v3", &["start-anticogging"]),
    ];
    for (protocol, args) in cases {
        let log = std::fs::read_to_string(data(if protocol == "odrive" {
            "odrive-v06.log"
        } else {
            "odrive-v05.log"
        }))
        .unwrap();
        let mut full = vec!["--protocol", protocol, "--node", "1"];
        full.extend_from_slice(args);
        let text = encode(&full);
        assert!(
            log.lines().any(|line| line.ends_with(&format!(" {text}"))),
            "{args:?} -> {text} not in the log"
        );
    }
}

#[test]
fn encodes_mit_frames() {
    assert_encodes(&[
        ("--protocol mit --node 1 enter", "001#FFFFFFFFFFFFFFFC"),
        ("--protocol mit --node 1 exit", "001#FFFFFFFFFFFFFFFD"),
        ("--protocol mit --node 1 zero", "001#FFFFFFFFFFFFFFFE"),
        (
            "--protocol mit --node 1 command 0 0 0 0 0 --ranges ak80-6-v2",
            "001#7FFF7FF0000007FF",
        ),
        (
            "--protocol mit --node 1 --ranges ak80-6-v2 command 1 2 50 1 0.5",
            "001#8A3C835199333854",
        ),
    ]);
}

#[test]
fn bad_arguments_name_the_value() {
    // The arguments (split at spaces) and what the one-line reason must quote.
    let cases = [
        ("set-input-torque abc", "'abc'"),
        ("set-axis-state flying", "'flying'"),
        ("set-input-torqe 1", "'set-input-torqe'"),
        ("set-input-torque", "TORQUE_NM"),
        ("--node 64 estop", "64"),
        ("request set-input-torque", "'set-input-torque'"),
        ("--protocol mit command 1 2 3 4 5 --ranges ak99", "'ak99'"),
        (
            "--protocol odrive-v3 set-absolute-position 1",
            "'set-absolute-position'",
        ),
    ];
    for (args, named) in cases {
        let args: Vec<&str> = args.split_whitespace().collect();
        let reason = encode_error(&args);
        assert!(reason.contains(named), "{args:?}: {reason}");
    }
}
