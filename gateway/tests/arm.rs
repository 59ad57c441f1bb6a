//! The coupled arm in the live loop, on the embedded simulator in virtual time: the observer's
//! compensation must improve tracking, the coupled observer must beat per-joint ones on the
//! same samples, and a bus that cannot carry the arm's frames must be refused before it moves.

use std::path::Path;

use canjoint_gateway::Interrupt;
use canjoint_gateway::bus::BusSpec;
use canjoint_gateway::config::GatewayConfig;
use canjoint_gateway::experiment::{
    ArmMotion, PLANAR2_AMPLITUDE_RAD, PLANAR2_FREQUENCY_HZ, compare_arm,
};
use canjoint_gateway::rig::{Bench, RigError, Sends, Setup};
use canjoint_protocol::DriveProtocol;
use canjoint_protocol::odrive::Profile;

const ODRIVE: DriveProtocol = DriveProtocol::Odrive(Profile::Fw06);

/// The shipped arm `file` on the embedded sim at `rate_hz`.
fn arm_bench(file: &str, rate_hz: f64) -> Bench {
    try_arm_bench(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("arms")
            .join(file),
        rate_hz,
    )
    .unwrap()
}

/// The arm file at `path` on the embedded sim at `rate_hz`, prepared as every run is.
fn try_arm_bench(path: &Path, rate_hz: f64) -> Result<Bench, RigError> {
    let mut config = GatewayConfig::default();
    config.control.rate_hz = rate_hz;
    config.set_arm_file(path).unwrap();
    Setup::new(
        BusSpec::Sim,
        ODRIVE.into(),
        Vec::new(),
        config,
        Interrupt::new(),
    )
    .prepare(Sends::Commands)
}

#[test]
fn planar_arm_coupled_observer_compensates_and_beats_per_joint_observers() {
    let bench = arm_bench("planar2.toml", 1000.0);
    let motion = ArmMotion {
        amplitude_rad: PLANAR2_AMPLITUDE_RAD.to_vec(),
        frequency_hz: PLANAR2_FREQUENCY_HZ.to_vec(),
        duration_s: 4.0,
    };
    let report = compare_arm(&bench, &motion, 100.0, &mut |_, _| {}).unwrap();
    for j in &report.joints {
        assert!(
            j.improvement_pct > 30.0,
            "{}: RMS velocity error {} → {} rad/s",
            j.name,
            j.rms_vel_none_rad_s,
            j.rms_vel_observer_rad_s
        );
        let (coupled, per_joint) = (j.coupled.unwrap().rmse_nm, j.per_joint.unwrap().rmse_nm);
        assert!(
            per_joint > 1.25 * coupled,
            "{}: coupled {coupled} N·m vs per-joint {per_joint} N·m",
            j.name
        );
    }
}

/// The shipped 3-joint arm with its three joints on one bus: its file without the `bus` keys.
fn arm3_on_one_bus(rate_hz: f64) -> Bench {
    let buses = [
        ("bus = \"sim/can0\"\n", ""),
        ("bus = \"sim/can1\"\n", ""),
        ("bus = \"sim/can2\"\n", ""),
    ];
    let bench = edited_arm_bench("arm3.toml", &buses, rate_hz);
    assert_eq!(bench.bus_names(), "sim", "the shipped arm3's buses changed");
    bench
}

#[test]
fn urdf_arm_under_gravity_tracks_better_with_the_observer() {
    // Three ODrive axes share one 1 Mbit/s bus: 600 Hz is what it carries.
    let bench = arm3_on_one_bus(600.0);
    let report = compare_arm(&bench, &ArmMotion::default_for(3), 100.0, &mut |_, _| {}).unwrap();
    let names: Vec<&str> = report.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, ["base_yaw", "shoulder", "elbow"]);
    for j in &report.joints {
        assert!(
            j.improvement_pct > 30.0,
            "{}: RMS velocity error {} → {} rad/s",
            j.name,
            j.rms_vel_none_rad_s,
            j.rms_vel_observer_rad_s
        );
    }
    let rmse = |i: usize| {
        let j = &report.joints[i];
        (j.coupled.unwrap().rmse_nm, j.per_joint.unwrap().rmse_nm)
    };
    // The turret's inertia does not change with its own angle and its axis is square to the
    // others': nothing couples into its momentum, and both observers agree.
    let (coupled, per_joint) = rmse(0);
    assert!(
        (coupled - per_joint).abs() < 1e-3 * coupled,
        "{coupled} vs {per_joint}"
    );
    // The shoulder carries the forearm, the elbow swings under the shoulder: coupling helps.
    for i in [1, 2] {
        let (coupled, per_joint) = rmse(i);
        assert!(
            per_joint > 1.01 * coupled,
            "joint {i}: {coupled} vs {per_joint}"
        );
    }
}

#[test]
fn a_bus_that_cannot_carry_the_arm_is_refused_before_it_moves() {
    let bench = arm3_on_one_bus(1000.0);
    let err = compare_arm(&bench, &ArmMotion::default_for(3), 100.0, &mut |_, _| {}).unwrap_err();
    let RigError::Server(e) = &err else {
        panic!("expected a refusal, got {err}");
    };
    let message = e.to_string();
    assert!(
        message.starts_with("sim: 3 joints at 1000 Hz") && message.contains("at most 740 Hz"),
        "{message}"
    );
}

#[test]
fn a_reversed_drive_with_a_zero_offset_is_mounted_not_mistaken() {
    // The elbow's drive turns the joint the other way and reads 0.3 rad short: the sim emulates
    // that mounting, the gateway undoes it, and the arm tracks as with straight drives.
    let dir = tempdir();
    let shipped =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("arms/planar2.toml"))
            .unwrap();
    let mounted = dir.join("mounted.toml");
    std::fs::write(
        &mounted,
        shipped.replace(
            "name = \"elbow\"",
            "name = \"elbow\"\ndirection = -1\nzero_offset_rad = 0.3",
        ),
    )
    .unwrap();
    let motion = ArmMotion {
        duration_s: 3.0,
        ..ArmMotion::default_for(2)
    };
    let straight = compare_arm(
        &arm_bench("planar2.toml", 1000.0),
        &motion,
        100.0,
        &mut |_, _| {},
    )
    .unwrap();
    let mut bench = try_arm_bench(&mounted, 1000.0).unwrap();
    let reversed = compare_arm(&bench, &motion, 100.0, &mut |_, _| {}).unwrap();
    for (s, r) in straight.joints.iter().zip(&reversed.joints) {
        for (a, b) in [
            (s.rms_vel_none_rad_s, r.rms_vel_none_rad_s),
            (s.rms_vel_observer_rad_s, r.rms_vel_observer_rad_s),
        ] {
            assert!(
                (a - b).abs() < 0.05 * a,
                "{}: {a} straight vs {b} mounted",
                s.name
            );
        }
    }
    let bad = shipped.replace("name = \"elbow\"", "name = \"elbow\"\ndirection = 2");
    std::fs::write(&mounted, bad).unwrap();
    let err = bench.config.set_arm_file(&mounted).unwrap_err().to_string();
    assert!(err.contains("direction 2: must be 1 or -1"), "{err}");
}

/// A shipped arm file with `edits` (text replacements) applied, as a bench at `rate_hz`.
fn edited_arm_bench(file: &str, edits: &[(&str, &str)], rate_hz: f64) -> Bench {
    try_arm_bench(&edited_arm_file(file, edits), rate_hz).unwrap()
}

/// A copy of the shipped arm file with `edits` (text replacements) applied.
fn edited_arm_file(file: &str, edits: &[(&str, &str)]) -> std::path::PathBuf {
    let arms = Path::new(env!("CARGO_MANIFEST_DIR")).join("arms");
    let mut text = std::fs::read_to_string(arms.join(file)).unwrap();
    // The copy lives elsewhere: its URDF is the shipped one.
    text = text.replace(
        "urdf = \"arm3.urdf\"",
        &format!("urdf = \"{}\"", arms.join("arm3.urdf").display()),
    );
    for (from, to) in edits {
        text = text.replace(from, to);
    }
    let path = tempdir().join(format!("edited-{}-{file}", text.len()));
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn an_arm_on_three_simulated_buses_runs_at_the_rate_one_bus_refuses() {
    // The same 1 kHz that one bus cannot carry for three ODrive axes (the test above) fits a
    // bus per joint, as the shipped file has them; the embedded sim moves one arm under all
    // three.
    let bench = arm_bench("arm3.toml", 1000.0);
    assert_eq!(bench.bus_names(), "sim/can0 + sim/can1 + sim/can2");
    let report = compare_arm(&bench, &ArmMotion::default_for(3), 100.0, &mut |_, _| {}).unwrap();
    for j in &report.joints {
        assert!(
            j.improvement_pct > 30.0,
            "{}: RMS velocity error {} → {} rad/s",
            j.name,
            j.rms_vel_none_rad_s,
            j.rms_vel_observer_rad_s
        );
    }
}

#[test]
fn an_odrive_and_a_mit_motor_on_two_buses_make_one_coupled_arm() {
    // Different protocols on different buses: a MIT motor's replies and an ODrive's frames
    // can share CAN ids, and each session hears its own bus only.
    let bench = arm_bench("planar2-mixed.toml", 1000.0);
    // The arm's `protocol = "odrive"`: the shoulder's firmware is asked, the MIT elbow not.
    let found = bench.detected();
    assert_eq!(found.len(), 1, "{found:?}");
    assert_eq!((found[0].node, found[0].protocol), (1, "odrive-0.6"));
    assert_eq!(
        bench.drive_layout().unwrap(),
        "sim/can0 (odrive-0.6, nodes [1]) + sim/can1 (mit, nodes [2])"
    );
    let motion = ArmMotion {
        duration_s: 4.0,
        ..ArmMotion::default_for(2)
    };
    let report = compare_arm(&bench, &motion, 100.0, &mut |_, _| {}).unwrap();
    for j in &report.joints {
        assert!(
            j.improvement_pct > 30.0,
            "{}: RMS velocity error {} → {} rad/s",
            j.name,
            j.rms_vel_none_rad_s,
            j.rms_vel_observer_rad_s
        );
    }

    // Both on one bus, the two protocols are refused before anything moves.
    let mixed = edited_arm_file(
        "planar2.toml",
        &[("name = \"elbow\"", "name = \"elbow\"\nprotocol = \"mit\"")],
    );
    let err = try_arm_bench(&mixed, 1000.0)
        .and_then(|bench| compare_arm(&bench, &motion, 100.0, &mut |_, _| {}))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("nodes 1 (odrive-0.6) and 2 (mit) are both on sim")
            && err.contains("must speak one protocol"),
        "{err}"
    );
}

fn tempdir() -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("canjoint-arm-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
