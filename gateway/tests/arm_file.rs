//! One arm file, two readers: the gateway (`--arm FILE`) and the simulator (`sim-node --arm
//! FILE`) read it through one schema ([`canjoint_dynamics::arm_file`]). A file with every key
//! loads in both to the same section, every shipped arm file loads in both and makes a
//! simulator rig, and a key the schema does not know is refused by both with one message.

use std::path::{Path, PathBuf};

use canjoint_gateway::config::GatewayConfig;
use canjoint_protocol::DriveProtocol;
use canjoint_protocol::mit::ReplyId;
use canjoint_sim::arm_file;
use canjoint_sim::node_config::NodeConfig;

/// A scratch directory of this test process.
fn scratch() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("canjoint-arm-file-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn shipped_arms() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("arms")
}

/// Every key of `[arm]` and of `[[arm.joints]]` (`planar2` aside: it excludes `urdf`).
fn every_key() -> String {
    let urdf = shipped_arms().join("arm3.urdf");
    format!(
        r#"[arm]
urdf = "{}"
gravity_m_s2 = [0.0, 0.0, -9.81]
payload_kg = 0.5
payload_at_m = [0.1, 0.0, 0.0]
protocol = "odrive"
sim_start_rad = [0.0, -1.5, 0.0]

[[arm.joints]]
name = "base_yaw"
node = 1
bus = "sim/can0"
protocol = "odrive-0.6"
gear_ratio = 40
kt_nm_per_a = 0.12
efficiency = 0.85
current_limit_a = 15
rotor_inertia_kg_m2 = 0.2
direction = -1
zero_offset_rad = 0.25
limits = {{ position_rad = [-3.0, 3.0] }}

[[arm.joints]]
name = "shoulder"
node = 2
bus = "sim/can1"
protocol = "mit"
mit_preset = "ak70-10"
reply_id = 0x12
rotor_inertia_kg_m2 = 0.25

[[arm.joints]]
name = "elbow"
node = 3
bus = "socketcand://127.0.0.1:29536/can2"
rotor_inertia_kg_m2 = 0.25
"#,
        urdf.display()
    )
}

#[test]
fn an_arm_file_with_every_key_loads_alike_in_the_gateway_and_the_simulator() {
    let path = scratch().join("every-key.toml");
    std::fs::write(&path, every_key()).unwrap();

    let mut config = GatewayConfig::default();
    config.set_arm_file(&path).unwrap();
    let gateway = config.arm.clone().unwrap();
    let sim = arm_file::load(&path).unwrap();
    assert_eq!(gateway, sim, "the two readers read the file differently");

    let shoulder = &sim.joints[1];
    assert_eq!(shoulder.reply_id, Some(ReplyId::Master(0x12)));
    assert_eq!(shoulder.mit_preset.as_deref(), Some("ak70-10"));
    assert_eq!(sim.joints[0].direction, -1.0);
    assert_eq!(sim.joints[2].direction, 1.0, "the default direction");
    assert_eq!(
        arm_file::channels(&sim),
        ["can0", "can1", "can2"],
        "a joint's channel is its bus's last part"
    );

    let rig = arm_file::rig(
        &sim,
        DriveProtocol::default(),
        &NodeConfig::default(),
        0.0,
        1,
    )
    .unwrap();
    let buses = rig.buses();
    assert_eq!(buses.len(), 3);
    for (bus, node) in buses.iter().zip([1, 2, 3]) {
        assert!(bus.node(node).is_some(), "node {node} on its own bus");
    }
}

#[test]
fn every_shipped_arm_file_loads_in_the_gateway_and_the_simulator() {
    let mut files: Vec<PathBuf> = std::fs::read_dir(shipped_arms())
        .unwrap()
        .map(|entry| entry.unwrap().path())
        .filter(|path| path.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 3, "{files:?}");
    for path in files {
        let mut config = GatewayConfig::default();
        config
            .set_arm_file(&path)
            .unwrap_or_else(|e| panic!("the gateway refuses {}: {e}", path.display()));
        let sim = arm_file::load(&path)
            .unwrap_or_else(|e| panic!("the simulator refuses {}: {e}", path.display()));
        assert_eq!(config.arm.as_ref(), Some(&sim), "{}", path.display());
        arm_file::rig(
            &sim,
            DriveProtocol::default(),
            &NodeConfig::default(),
            0.0,
            1,
        )
        .unwrap_or_else(|e| panic!("no simulator rig of {}: {e}", path.display()));
    }
}

#[test]
fn a_key_the_schema_does_not_know_is_refused_by_both_with_one_message() {
    let dir = scratch();
    for (what, from, to) in [
        (
            "a joint's key",
            "reply_id = 0x12",
            "reply_id = 0x12\nreply_to = 0x13",
        ),
        (
            "an arm's key",
            "payload_kg = 0.5",
            "payload_kg = 0.5\npayload = 1.0",
        ),
    ] {
        let text = every_key();
        assert!(text.contains(from), "{what}");
        let path = dir.join(format!("unknown-{}.toml", to.len()));
        std::fs::write(&path, text.replace(from, to)).unwrap();

        let gateway = GatewayConfig::default()
            .set_arm_file(&path)
            .unwrap_err()
            .to_string();
        let sim = arm_file::load(&path).unwrap_err().to_string();
        let prefix = format!("config {}: ", path.display());
        let message = gateway
            .strip_prefix(&prefix)
            .unwrap_or_else(|| panic!("{what}: {gateway}"));
        assert!(message.starts_with("unknown field `"), "{what}: {gateway}");
        assert!(
            sim.starts_with(&format!("--arm {}: ", path.display())),
            "{what}: {sim}"
        );
        assert!(
            sim.contains(message),
            "{what}: the simulator says\n{sim}\nthe gateway says\n{message}"
        );
    }
}
