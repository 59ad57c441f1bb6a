//! A fw 0.6 drive's settings by name through the real binaries: `gateway param get|set` and
//! `gateway config backup|restore` against the sim-node's own endpoint table (written by
//! `sim-node --write-endpoints`). A backup, a change of every value, and a restore must give
//! back every value; `--save` must keep them through the restart; an endpoint file of other
//! firmware and a fw 0.5 drive are refused before anything is written.

use std::time::Duration;

use serde_json::Value;

use super::NODE;
use crate::cli::{Ended, gateway, sim_node};
use crate::process::{Scratch, exclusive};
use crate::sim_node::{SimNode, Transport};
use crate::{ODRIVE, ODRIVE_V3, build_binaries};

/// How long one command may take (an SDO round trip per endpoint, on a loaded machine).
const LIMIT: Duration = Duration::from_secs(30);

struct Drive<'a> {
    sim: &'a SimNode,
    endpoints: String,
    scratch: &'a Scratch,
}

impl Drive<'_> {
    fn gateway(&self, command: &[&str]) -> Ended {
        let node = NODE.to_string();
        let mut args = vec!["--bus", self.sim.bus(), "--node", &node];
        args.extend_from_slice(command);
        if matches!(command.first(), Some(&("param" | "config"))) {
            args.extend_from_slice(&["--endpoints", &self.endpoints]);
        }
        gateway(&args, self.scratch, LIMIT)
    }

    fn backup(&self, name: &str) -> Value {
        let file = self.scratch.path(name);
        let file = file.to_str().expect("a UTF-8 path");
        self.gateway(&["config", "backup", file])
            .assert_exit(0, LIMIT);
        serde_json::from_str(&std::fs::read_to_string(file).expect("the backup")).expect("JSON")
    }
}

/// A fw 0.6 sim-node to run the binaries against, with its endpoint file.
struct OnSim {
    sim: SimNode,
    endpoints: String,
    scratch: Scratch,
    _slot: std::sync::MutexGuard<'static, ()>,
}

impl OnSim {
    fn start(transport: &Transport, name: &str) -> Self {
        build_binaries();
        let slot = exclusive();
        let scratch = Scratch::new(name);
        let sim = SimNode::start(transport, ODRIVE, NODE, &[], &scratch);
        OnSim {
            endpoints: endpoint_file(&scratch),
            sim,
            scratch,
            _slot: slot,
        }
    }

    fn drive(&self) -> Drive<'_> {
        Drive {
            sim: &self.sim,
            endpoints: self.endpoints.clone(),
            scratch: &self.scratch,
        }
    }
}

/// The sim's endpoint file, as `sim-node --write-endpoints` writes it.
fn endpoint_file(scratch: &Scratch) -> String {
    let path = scratch.path("flat_endpoints.json");
    let path = path.to_str().expect("a UTF-8 path").to_owned();
    sim_node(&["--write-endpoints", &path], scratch, LIMIT).assert_exit(0, LIMIT);
    path
}

/// Every value of a backup changed: bools flipped, numbers moved.
fn changed(values: &Value) -> Vec<(String, String)> {
    values
        .as_object()
        .expect("values")
        .iter()
        .map(|(path, v)| {
            let new = match v {
                Value::Bool(b) => (!b).to_string(),
                Value::Number(n) if n.is_u64() || n.is_i64() => {
                    (n.as_i64().unwrap() + 1).to_string()
                }
                Value::Number(n) => (n.as_f64().unwrap() * 0.5 + 0.25).to_string(),
                other => panic!("{path}: {other}"),
            };
            (path.clone(), new)
        })
        .collect()
}

/// Backup → change every value with `param set` → restore gives back every value, and
/// `param get` reads them by name.
pub fn backup_change_restore_round_trips(transport: &Transport) {
    let on_sim = OnSim::start(transport, "parameters");
    let drive = on_sim.drive();
    let original = drive.backup("before.json");
    assert_eq!(original["fw_version"], "0.6.10", "{original}");
    assert_eq!(original["node"], NODE, "{original}");
    let values = &original["values"];
    // The sim's configuration: 19 values, no read-only ones, no functions.
    assert_eq!(values.as_object().unwrap().len(), 19, "{original}");
    assert!(values.get("vbus_voltage").is_none(), "{original}");
    assert_eq!(
        values["axis0.config.can.heartbeat_msg_rate_ms"], 100,
        "{original}"
    );

    for (path, new) in changed(values) {
        let ended = drive.gateway(&["param", "set", &path, &new, "--json"]);
        ended.assert_exit(0, LIMIT);
        let j: Value = serde_json::from_str(ended.stdout.trim()).expect("JSON");
        assert_eq!(j["was"], values[&path], "{path}: {j}");
    }
    let after_change = drive.backup("changed.json");
    for (path, v) in values.as_object().unwrap() {
        assert_ne!(&after_change["values"][path], v, "{path} did not change");
    }

    let before = on_sim.scratch.path("before.json");
    let before = before.to_str().unwrap();
    let restored = drive.gateway(&["config", "restore", before]);
    restored.assert_exit(0, LIMIT);
    assert!(
        restored.stdout.contains("19 values written and read back"),
        "{}",
        restored.stdout
    );
    assert_eq!(drive.backup("after.json")["values"], *values);

    // param get by name, as JSON and as text.
    let got = drive.gateway(&[
        "param",
        "get",
        "axis0.controller.config.vel_limit",
        "vbus_voltage",
    ]);
    got.assert_exit(0, LIMIT);
    assert!(
        got.stdout.contains("vbus_voltage = 24.0 (float)"),
        "{}",
        got.stdout
    );
}

/// `--save` keeps the restored values through the drive's restart; without it a reboot
/// loses them.
pub fn saved_values_survive_the_restart(transport: &Transport) {
    let on_sim = OnSim::start(transport, "parameters-save");
    let drive = on_sim.drive();
    let base = drive.backup("base.json");
    let mut backup = base.clone();
    backup["values"]["axis0.controller.config.vel_limit"] = 3.5.into();
    backup["values"]["axis0.config.can.heartbeat_msg_rate_ms"] = 20.into();
    let file = on_sim.scratch.path("edited.json");
    std::fs::write(&file, backup.to_string()).unwrap();
    let file = file.to_str().unwrap();

    drive
        .gateway(&["config", "restore", file])
        .assert_exit(0, LIMIT);
    drive.gateway(&["reboot"]).assert_exit(0, LIMIT);
    let lost = drive.backup("lost.json");
    assert_eq!(lost["values"], base["values"], "{lost}");

    let saved = drive.gateway(&["config", "restore", file, "--save"]);
    saved.assert_exit(0, LIMIT);
    assert!(
        saved.stdout.contains("saved; back after"),
        "{}",
        saved.stdout
    );
    drive.gateway(&["reboot"]).assert_exit(0, LIMIT);
    let kept = drive.backup("kept.json");
    assert_eq!(kept["values"], backup["values"], "{kept}");
}

/// Refusals, each before anything is written: an endpoint file of other firmware, a value
/// out of its type's range, a read-only endpoint, a fw 0.5 drive.
pub fn wrong_files_values_and_firmware_are_refused(transport: &Transport) {
    build_binaries();
    let _slot = exclusive();
    let scratch = Scratch::new("parameters-refused");
    let sim = SimNode::start(transport, ODRIVE, NODE, &[], &scratch);
    let endpoints = endpoint_file(&scratch);
    let text = std::fs::read_to_string(&endpoints).unwrap();
    let other = scratch.path("other.json");
    std::fs::write(&other, text.replace("\"0.6.10\"", "\"0.6.11\"")).unwrap();
    let mut drive = Drive {
        sim: &sim,
        endpoints: other.to_str().unwrap().to_owned(),
        scratch: &scratch,
    };
    drive
        .gateway(&["param", "get", "axis0.controller.config.vel_limit"])
        .assert_exit(1, LIMIT)
        .assert_one_line_naming(&["0.6.11", "0.6.10", "node 3"]);
    drive.endpoints = endpoints;
    let path = "axis0.config.can.heartbeat_msg_rate_ms";
    drive
        .gateway(&["param", "set", path, "-1"])
        .assert_exit(1, LIMIT)
        .assert_one_line_naming(&[path, "-1", "out of range"]);
    drive
        .gateway(&["param", "set", "vbus_voltage", "12"])
        .assert_exit(1, LIMIT)
        .assert_one_line_naming(&["vbus_voltage", "read-only"]);
    let endpoints = drive.endpoints;
    drop(sim);

    let sim = SimNode::start(transport, ODRIVE_V3, NODE, &[], &scratch);
    let drive = Drive {
        sim: &sim,
        endpoints,
        scratch: &scratch,
    };
    drive
        .gateway(&["param", "get", path])
        .assert_exit(1, LIMIT)
        .assert_one_line_naming(&["fw 0.5", "no SDO"]);
}

/// The drive's own position loop: the bring-up reads the drive's cascade gains before it sets
/// its own, and the stop writes them back once the drive is idle, so a run leaves the drive's
/// tuning as it found it.
pub fn the_drive_loop_gives_the_drive_its_gains_back(transport: &Transport) {
    let on_sim = OnSim::start(transport, "parameters-gains");
    let drive = on_sim.drive();
    // The user's tuning, unlike both the sim's defaults and the gains the run sets.
    let tuning = [
        ("axis0.controller.config.pos_gain", 31.5),
        ("axis0.controller.config.vel_gain", 0.1875),
        ("axis0.controller.config.vel_integrator_gain", 0.4375),
    ];
    for (path, value) in tuning {
        drive
            .gateway(&["param", "set", path, &value.to_string()])
            .assert_exit(0, LIMIT);
    }
    let config = on_sim.scratch.path("drive-loop.toml");
    std::fs::write(
        &config,
        format!("[drive]\nendpoints_file = {:?}\n", drive.endpoints),
    )
    .unwrap();
    let config = config.to_str().unwrap();
    let node = NODE.to_string();
    let run = gateway(
        &[
            "--bus",
            on_sim.sim.bus(),
            "--node",
            &node,
            "--config",
            config,
            "step",
            "--velocity",
            "1",
            "--position-loop",
            "drive",
            "--duration",
            "1",
        ],
        &on_sim.scratch,
        LIMIT,
    );
    run.assert_exit(0, LIMIT);
    for (path, value) in tuning {
        let got = drive.gateway(&["param", "get", path, "--json"]);
        got.assert_exit(0, LIMIT);
        let j: Value = serde_json::from_str(got.stdout.trim()).expect("JSON");
        assert_eq!(j["value"], value, "{path} after the run: {j}");
    }
}
