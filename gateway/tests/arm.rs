//! The coupled arm in the live loop, on the embedded simulator in virtual time: the observer's
//! compensation must improve tracking, the coupled observer must beat per-joint ones on the
//! same samples, and a bus that cannot carry the arm's frames must be refused before it moves.

use std::path::Path;

use canjoint_gateway::Interrupt;
use canjoint_gateway::bus::BusSpec;
use canjoint_gateway::config::GatewayConfig;
use canjoint_gateway::experiment::{
    ArmMotion, Bench, PLANAR2_AMPLITUDE_RAD, PLANAR2_FREQUENCY_HZ, RigError, SimOptions,
    compare_arm,
};
use canjoint_protocol::DriveProtocol;
use canjoint_protocol::odrive::Profile;

const ODRIVE: DriveProtocol = DriveProtocol::Odrive(Profile::Odrive);

fn arm_bench(file: &str, rate_hz: f64) -> Bench {
    let mut config = GatewayConfig::default();
    config.control.rate_hz = rate_hz;
    config
        .set_arm_file(
            &Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("arms")
                .join(file),
        )
        .unwrap();
    Bench {
        bus: BusSpec::Sim,
        protocol: ODRIVE,
        node_ids: config.arm.as_ref().unwrap().node_ids(),
        config,
        sim: SimOptions::default(),
        candump: None,
        candump_per_run: false,
        interrupt: Interrupt::new(),
        realtime: canjoint_gateway::server::rt::Realtime::Off,
    }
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

#[test]
fn urdf_arm_under_gravity_tracks_better_with_the_observer() {
    // Three ODrive axes share one 1 Mbit/s bus: 600 Hz is what it carries.
    let bench = arm_bench("arm3.toml", 600.0);
    let report = compare_arm(&bench, &ArmMotion::default_for(3), 100.0, &mut |_, _| {}).unwrap();
    let names: Vec<&str> = report.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, ["base_yaw", "shoulder", "elbow"]);
    for j in &report.joints {
        assert!(
            j.improvement_pct > 20.0,
            "{}: RMS velocity error {} → {} rad/s",
            j.name,
            j.rms_vel_none_rad_s,
            j.rms_vel_observer_rad_s
        );
    }
    // The shoulder carries the forearm: coupling matters there.
    let shoulder = &report.joints[1];
    assert!(shoulder.per_joint.unwrap().rmse_nm > 1.15 * shoulder.coupled.unwrap().rmse_nm);
}

#[test]
fn a_bus_that_cannot_carry_the_arm_is_refused_before_it_moves() {
    let bench = arm_bench("arm3.toml", 1000.0);
    let err = compare_arm(&bench, &ArmMotion::default_for(3), 100.0, &mut |_, _| {}).unwrap_err();
    let RigError::Server(e) = &err else {
        panic!("expected a refusal, got {err}");
    };
    let message = e.to_string();
    assert!(
        message.contains("3 joints at 1000 Hz") && message.contains("at most 740 Hz"),
        "{message}"
    );
}
