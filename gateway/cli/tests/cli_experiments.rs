//! The experiment, status and monitor commands through the real `gateway` binary on the
//! embedded simulated joint: outputs, records, exit codes and error messages.

use std::path::PathBuf;
use std::process::{Command, Output};

use serde_json::Value;

fn gateway(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gateway"))
        .args(args)
        .output()
        .expect("gateway runs")
}

/// Runs the gateway and asserts that it succeeded (its stderr otherwise).
fn succeed(args: &[&str]) -> Output {
    let out = gateway(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn json_of(output: &Output) -> Value {
    assert!(
        output.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).expect("one JSON object on stdout")
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("canjoint-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn step_writes_json_record_plot_and_a_complete_candump_log() {
    let dir = temp_dir("step");
    let (csv, svg, log) = (dir.join("r.csv"), dir.join("p.svg"), dir.join("c.log"));
    let out = gateway(&[
        "--node",
        "1",
        "step",
        "--velocity",
        "0.1",
        "--duration",
        "1",
        "--json",
        "--quiet",
        "--record",
        csv.to_str().unwrap(),
        "--plot",
        svg.to_str().unwrap(),
        "--candump",
        log.to_str().unwrap(),
    ]);
    let j = json_of(&out);
    assert_eq!(j["command"], "step");
    let rise = j["metrics"]["rise_time_s"].as_f64().unwrap();
    assert!(rise > 0.002 && rise < 0.03, "rise time {rise}");
    let cycles = j["timing"]["cycles"].as_u64().unwrap();
    assert!((950..=1010).contains(&cycles), "{cycles} cycles");
    assert!(j["timing"]["bus_load_pct"].as_f64().unwrap() > 20.0);

    let csv = std::fs::read_to_string(&csv).unwrap();
    assert!(csv.starts_with("node,t_s,q_ref_rad,"));
    assert_eq!(
        csv.lines().count() as u64,
        cycles + 1,
        "one row per cycle plus the header"
    );
    let svg = std::fs::read_to_string(&svg).unwrap();
    assert!(
        svg.contains("<svg") && svg.contains("polyline"),
        "an SVG with lines"
    );

    let decoded = Command::new(env!("CARGO_BIN_EXE_gateway"))
        .args(["decode", log.to_str().unwrap()])
        .output()
        .unwrap();
    let messages: Vec<Value> = String::from_utf8(decoded.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let names: Vec<&str> = messages
        .iter()
        .filter_map(|m| m["message"].as_str())
        .collect();
    let first = |name: &str| {
        names
            .iter()
            .position(|n| *n == name)
            .unwrap_or_else(|| panic!("{name} in the log"))
    };
    assert!(first("Clear_Errors") < first("Set_Controller_Mode"));
    assert!(first("Set_Limits") < first("Set_Axis_State"));
    assert!(first("Set_Axis_State") < first("Set_Input_Torque"));
    let torques = names.iter().filter(|n| **n == "Set_Input_Torque").count();
    assert!(
        torques as u64 >= cycles,
        "{torques} torque commands for {cycles} cycles"
    );
    // The safe stop: zero torque, then IDLE, then a heartbeat in IDLE that confirms it.
    let idle_request = messages
        .iter()
        .rposition(|m| m["message"] == "Set_Axis_State" && m["fields"]["axis_state"] == "IDLE")
        .expect("an IDLE request");
    let last_torque = messages
        .iter()
        .rposition(|m| m["message"] == "Set_Input_Torque")
        .expect("torque commands");
    assert!(last_torque < idle_request, "no torque command after IDLE");
    assert_eq!(
        messages[last_torque]["fields"]["torque_nm"], 0.0,
        "ends with zero torque"
    );
    assert!(
        messages[idle_request..]
            .iter()
            .any(|m| m["message"] == "Heartbeat" && m["fields"]["axis_state"] == "IDLE"),
        "the drive confirms IDLE after the request"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn sine_reports_tracking_and_friction_scores() {
    let j = json_of(&gateway(&[
        "sine",
        "--amplitude",
        "0.1",
        "--frequency",
        "0.5",
        "--duration",
        "3",
        "--json",
        "--quiet",
    ]));
    let m = &j["metrics"];
    assert!(m["rms_vel_error_rad_s"].as_f64().unwrap() < 0.012);
    assert!(m["observer_friction"]["rmse_nm"].as_f64().unwrap() < 0.5);
    assert!((j["parameters"]["peak_velocity_rad_s"].as_f64().unwrap() - 0.314).abs() < 1e-3);
}

#[test]
fn a_silent_node_ends_the_run_with_exit_code_2_and_a_reason() {
    let out = gateway(&[
        "step",
        "--velocity",
        "0.1",
        "--duration",
        "3",
        "--fault",
        "silent-after=0.5s",
        "--quiet",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("silent"), "{stderr}");
}

#[test]
fn status_and_monitor_read_the_drive() {
    let j = json_of(&gateway(&["status", "--json"]));
    assert_eq!(j["axis_state"], "IDLE");
    assert_eq!(j["firmware_version"], "0.6.10");
    assert!(j["bus_voltage_v"].as_f64().unwrap() > 10.0);
    let out = gateway(&["monitor", "--json", "--duration", "0.0105"]);
    assert!(out.status.success());
    let lines: Vec<Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let encoders = lines
        .iter()
        .filter(|l| l["message"] == "Get_Encoder_Estimates")
        .count();
    assert_eq!(encoders, 10, "1 kHz encoder stream over 10 ms");
    assert!(lines.iter().any(|l| l["message"] == "Heartbeat"));
}

#[test]
fn status_checks_the_drive_torque_constant_against_the_gateway_s() {
    // The sim's fw 0.6 drive converts with 0.1 N·m/A and serves it over SDO.
    let dir = temp_dir("kt");
    let endpoints = dir.join("flat_endpoints.json");
    std::fs::write(
        &endpoints,
        canjoint_sim::node::odrive::sdo::endpoint_file("0.6.10", "4.4.58"),
    )
    .unwrap();
    for (kt_nm_per_a, agrees) in [(0.1, true), (0.12, false)] {
        let config = dir.join(format!("kt-{kt_nm_per_a}.toml"));
        std::fs::write(
            &config,
            format!(
                "[drive]\nendpoints_file = {:?}\nkt_nm_per_a = {kt_nm_per_a}\n",
                endpoints.to_str().unwrap()
            ),
        )
        .unwrap();
        let j = json_of(&gateway(&[
            "status",
            "--json",
            "--config",
            config.to_str().unwrap(),
        ]));
        let drive_kt = j["drive_kt_nm_per_a"].as_f64().expect("read over SDO");
        assert!((drive_kt - 0.1).abs() < 1e-7, "{j}");
        let check = j["kt_check"].as_str().unwrap();
        assert_eq!(check.contains("agrees"), agrees, "{check}");
        if !agrees {
            assert!(check.contains("20.0 % from the drive's"), "{check}");
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn status_names_each_drive_s_bus_its_protocol_and_the_loop_s_load_on_it() {
    // The planar arm with an ODrive on sim/can0 and a MIT motor on sim/can1.
    let arm = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../arms/planar2-mixed.toml");
    let out = succeed(&["--arm", arm.to_str().unwrap(), "status", "--json"]);
    let reports: Vec<Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(reports.len(), 2);
    let (odrive, mit) = (&reports[0], &reports[1]);
    assert_eq!(
        (odrive["node"].as_u64(), odrive["can_bus"].as_str()),
        (Some(1), Some("sim/can0"))
    );
    assert_eq!(
        odrive["axis_state"], "IDLE",
        "an ODrive's heartbeat: {odrive}"
    );
    assert_eq!(
        (mit["node"].as_u64(), mit["can_bus"].as_str()),
        (Some(2), Some("sim/can1"))
    );
    assert_eq!(mit["position_unit"], "rad", "a MIT reply: {mit}");
    // Per cycle an ODrive puts a command and two feedback frames on its bus, a MIT motor a
    // poll and a command with their replies: 3 and 4 frames of 8 bytes at 1 kHz, 135 bits
    // each at worst.
    for (report, frames) in [(odrive, 3.0), (mit, 4.0)] {
        let pct = report["can_bus_planned_load_pct"].as_f64().unwrap();
        assert!((pct - frames * 13.5).abs() < 1e-9, "{report}");
    }
    // A run's JSON has each bus's planned load and what it measured (over the whole run,
    // the bring-up's quieter traffic included).
    let run = json_of(&gateway(&[
        "--arm",
        arm.to_str().unwrap(),
        "sine",
        "--amplitude",
        "0.1",
        "--frequency",
        "0.5",
        "--duration",
        "3",
        "--json",
        "--quiet",
    ]));
    let buses = run["timing"]["buses"].as_array().unwrap();
    assert_eq!(buses.len(), 2, "{buses:?}");
    for (bus, name) in buses.iter().zip(["sim/can0", "sim/can1"]) {
        assert_eq!(bus["bus"], name);
        let planned = bus["planned_load_pct"].as_f64().unwrap();
        let measured = bus["measured_load_pct"].as_f64().unwrap();
        assert!(
            (0.7 * planned..=1.1 * planned).contains(&measured),
            "{name}: measured {measured} % vs planned {planned} %"
        );
    }
}

#[test]
fn a_candump_log_of_two_buses_names_each_frame_s_bus() {
    // The ODrive shoulder's frames (ids 0x020–0x03F) are on can0, the MIT elbow's (id 2, its
    // commands and replies) on can1.
    let arm = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../arms/planar2-mixed.toml");
    let log = temp_dir("candump-two-buses").join("step.log");
    succeed(&[
        "--arm",
        arm.to_str().unwrap(),
        "step",
        "--velocity",
        "0.1",
        "--duration",
        "2",
        "--quiet",
        "--candump",
        log.to_str().unwrap(),
    ]);
    let text = std::fs::read_to_string(&log).unwrap();
    let mut seen = [0usize; 2];
    for line in text.lines() {
        let mut parts = line.split_whitespace().skip(1);
        let (interface, frame) = (parts.next().unwrap(), parts.next().unwrap());
        let id = u16::from_str_radix(&frame[..3], 16).unwrap();
        let expected = if (0x20..0x40).contains(&id) {
            "can0"
        } else {
            "can1"
        };
        assert_eq!(interface, expected, "{line}");
        seen[usize::from(expected == "can1")] += 1;
    }
    assert!(
        seen[0] > 1000 && seen[1] > 1000,
        "{seen:?} frames on can0, can1"
    );
}

#[test]
fn simulator_options_are_refused_for_an_arm_on_real_buses() {
    // `--bus sim` is the default, but these joints name socketcand buses of their own.
    let shipped = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../arms/planar2-mixed.toml"),
    )
    .unwrap();
    let arm = temp_dir("arm-on-sockets").join("net.toml");
    std::fs::write(
        &arm,
        shipped.replace("sim/can", "socketcand://127.0.0.1:9/can"),
    )
    .unwrap();
    for (option, value) in [("--payload", "1"), ("--fault", "silent-after=1s")] {
        let out = gateway(&[
            "--arm",
            arm.to_str().unwrap(),
            "step",
            "--velocity",
            "0.1",
            option,
            value,
        ]);
        assert!(!out.status.success());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            stderr.contains(option) && stderr.contains("socketcand://127.0.0.1:9/can1"),
            "{option}: {stderr}"
        );
    }
}

#[test]
fn identify_writes_a_model_that_model_compensation_reads() {
    let dir = temp_dir("identify");
    let file = dir.join("friction.toml");
    succeed(&[
        "identify",
        "--plateaus",
        "0.2,1.0,2.0",
        "--dwell",
        "0.8",
        "--quiet",
        "--output",
        file.to_str().unwrap(),
    ]);
    let text = std::fs::read_to_string(&file).unwrap();
    let value: toml::Value = toml::from_str(&text).unwrap();
    let coulomb = value["friction_model"]["coulomb_nm"].as_float().unwrap();
    let viscous = value["friction_model"]["viscous_nm_s_per_rad"]
        .as_float()
        .unwrap();
    // The plant's totals: Coulomb 2.5 N·m, viscous 1.0 N·m·s/rad.
    assert!(
        (coulomb - 2.5).abs() < 0.15 && (viscous - 1.0).abs() < 0.1,
        "F_c {coulomb}, F_v {viscous}"
    );
    // The external-torque estimate's noise beside the model: the collision detector's
    // threshold (6 × its largest excess, at least 0.5 N·m), which the step below runs with.
    let rms = value["external_torque_noise"]["rms_nm"].as_float().unwrap();
    let peak = value["external_torque_noise"]["peak_nm"]
        .as_float()
        .unwrap();
    assert!(
        rms > 0.0 && (0.01..0.5).contains(&peak),
        "rms {rms}, peak {peak}"
    );
    let out = gateway(&[
        "--config",
        file.to_str().unwrap(),
        "step",
        "--velocity",
        "0.1",
        "--duration",
        "1",
        "--compensation",
        "model",
        "--json",
        "--quiet",
    ]);
    assert!(
        !String::from_utf8_lossy(&out.stderr).contains("identified"),
        "the model came from the file"
    );
    json_of(&out);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn tune_names_a_k_mu_from_its_ladder_and_why() {
    let tune = |ladder: &str| {
        let j = json_of(&gateway(&[
            "tune",
            "--ladder",
            ladder,
            "--duration",
            "1",
            "--json",
            "--quiet",
        ]));
        j["result"].clone()
    };
    // 100 → 120 1/s shortens the rise time by less than 1 ms: the knee is at 100.
    let r = tune("20,100,120");
    assert_eq!(r["chosen_k_mu_per_s"].as_f64(), Some(100.0), "{r}");
    assert!(
        r["reason"]
            .as_str()
            .unwrap()
            .contains("stops improving after K_μ = 100"),
        "{r}"
    );
    let rise = |r: &Value, i: usize| r["ladder"][i]["rise_time_s"].as_f64().unwrap();
    assert!(rise(&r, 1) < rise(&r, 0), "a larger K_μ responds faster");
    // At 1 kHz, K_μ = 400 1/s has K_μ·T = 0.4 > 0.3: not admissible, so 300 is the largest.
    let r = tune("20,100,300,400");
    assert_eq!(r["ladder"][3]["admissible"], false, "{r}");
    assert_eq!(r["chosen_k_mu_per_s"].as_f64(), Some(300.0), "{r}");
}

#[test]
fn the_planar2_study_gets_more_accurate_with_k_mu() {
    let j = json_of(&gateway(&[
        "compare",
        "--model",
        "planar2",
        "--planar2-duration",
        "2",
        "--json",
        "--quiet",
    ]));
    let ladder = j["result"]["ladder"].as_array().unwrap();
    let rmse = |i: usize| ladder[i]["friction"][0]["rmse_nm"].as_f64().unwrap();
    assert!(
        rmse(ladder.len() - 1) < 0.5 * rmse(0),
        "K_μ ladder RMSE {} → {}",
        rmse(0),
        rmse(ladder.len() - 1)
    );
}

#[test]
fn bad_input_is_named_in_one_line() {
    let cases: [(&[&str], &str); 4] = [
        (&["step", "--velocity", "0"], "--velocity 0"),
        (
            &["--bus", "socketcand://127.0.0.1/vcan0", "status"],
            "socketcand://127.0.0.1/vcan0",
        ),
        (
            &["step", "--velocity", "0.1", "--k-mu=-3"],
            "control.k_mu_per_s",
        ),
        (
            &["step", "--velocity", "0.1", "--fault", "explode"],
            "explode",
        ),
    ];
    for (args, needle) in cases {
        let out = gateway(args);
        assert!(!out.status.success(), "{args:?} must fail");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    }
}

#[test]
fn runaway_references_are_refused_before_any_motion() {
    // MIT has no velocity limit of its own on the wire: the gateway's supervisor refuses.
    for args in [
        &["--protocol", "mit", "step", "--velocity", "100"][..],
        &["step", "--velocity", "1e9"],
        &["sine", "--amplitude", "0.1", "--frequency", "1000"],
    ] {
        let out = gateway(args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(stderr.contains("velocity limit"), "{args:?}: {stderr}");
    }
    // A rate too low for the control bandwidth: the sampled loop would be unstable.
    let out = gateway(&["step", "--velocity", "0.1", "--rate", "10"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("too low for the 10 Hz control bandwidth"),
        "{stderr}"
    );
}

#[test]
fn five_ms_of_delay_at_250_hz_stops_on_the_following_error_within_half_a_second() {
    // 5 ms of link delay makes the 10 Hz loop at 250 Hz diverge; the supervisor stops it on
    // its following-error bound long before it runs away.
    let out = gateway(&[
        "step",
        "--velocity",
        "0.1",
        "--rate",
        "250",
        "--fault",
        "delay=5ms",
        "--json",
        "--quiet",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    let j: Value = serde_json::from_slice(&out.stdout).expect("the JSON report");
    let fault = j["fault"].as_str().unwrap_or_default();
    assert!(fault.contains("following error"), "{fault}");
    let cycles = j["timing"]["cycles"].as_f64().unwrap();
    assert!(
        cycles <= 0.5 * 250.0,
        "{cycles} cycles at 250 Hz before the stop"
    );
}
