//! Compensation through the drive's own position loop, on the embedded simulated joint in
//! virtual time: the drive tracks the reference with its gains, and the friction compensation
//! rides in its torque feed-forward. It must do what the gateway's own loop does for the
//! paper's low sinusoid; a MIT motor's PD must hold a commanded spring–damper; and what the
//! drive cannot take is refused before anything moves.

mod sim_bench;

use canjoint_gateway::controller::{Compensation, PositionLoop};
use canjoint_gateway::experiment::{
    CompareReport, Comparison, DEFAULT_REVERSAL_K_MU_PER_S, default_cases, default_push,
    impedance_spec, run_impedance, score_impedance,
};
use canjoint_gateway::friction_model::CoulombViscous;
use canjoint_gateway::impedance::Impedance;
use canjoint_gateway::rig::{Bench, RigError};
use canjoint_gateway::server::MotionRefused;
use canjoint_protocol::DriveProtocol;
use sim_bench::ODRIVE;

/// What `gateway identify` finds on the plain (cold) simulated joint.
const IDENTIFIED_COLD: CoulombViscous = CoulombViscous {
    coulomb_nm: 2.513,
    viscous_nm_s_per_rad: 0.995,
    smoothing_rad_s: canjoint_gateway::friction_model::DEFAULT_SMOOTHING_RAD_S,
};

fn realistic_sine_low() -> CompareReport {
    let mut bench = sim_bench::bench(ODRIVE);
    bench.options.sim.realistic = true;
    let cases: Vec<_> = default_cases(&[0.0])
        .into_iter()
        .filter(|c| c.label == "sine-low")
        .collect();
    Comparison {
        bench: &bench,
        cases: &cases,
        k_mu_per_s: 100.0,
        reversal_k_mu_per_s: DEFAULT_REVERSAL_K_MU_PER_S,
        friction_model: IDENTIFIED_COLD,
    }
    .run(&mut |_, _, _| {})
    .expect("the runs start")
}

#[test]
fn the_drive_loop_with_compensation_tracks_as_well_as_the_gateway_loop() {
    // Target: on the realistic joint the best compensation through the drive's loop is within
    // 5 points of the gateway loop's model+observer on the low sinusoid, and at least 50
    // points better than the drive's loop without compensation.
    let report = realistic_sine_low();
    let pct = |mode: &str| {
        let row = report
            .rows
            .iter()
            .find(|r| r.mode == mode)
            .unwrap_or_else(|| panic!("a {mode} row"));
        assert!(row.fault.is_none(), "{mode}: {:?}", row.fault);
        row.vel_improvement_pct
    };
    let host = pct("model+observer");
    let drive_none = pct("drive");
    let best = [
        "drive+model",
        "drive+model+observer",
        "drive+observer",
        "drive+observer+",
    ]
    .into_iter()
    .map(pct)
    .fold(f64::NEG_INFINITY, f64::max);
    eprintln!("host model+observer {host:.1} %, drive {drive_none:.1} %, best drive {best:.1} %");
    assert!(best >= host - 5.0, "{}", report.to_text());
    assert!(best >= drive_none + 50.0, "{}", report.to_text());
    // Each compensation does in the drive's loop about what it does in the gateway's.
    for mode in ["model", "model+observer", "observer"] {
        let (gateway, drive) = (pct(mode), pct(&format!("drive+{mode}")));
        assert!(
            (gateway - drive).abs() < 10.0,
            "{mode}: {gateway} vs {drive}"
        );
    }
}

fn mit_bench(position_loop: PositionLoop) -> Bench {
    let mut bench = sim_bench::bench(DriveProtocol::Mit);
    bench.config.friction_model = Some(IDENTIFIED_COLD);
    bench.config.control.position_loop = position_loop;
    bench
}

#[test]
fn an_odrive_holds_the_commanded_spring_in_its_cascade() {
    // The gains go out as Set_Pos_Gain = K/D and Set_Vel_Gains = D (no integrator) when the
    // motion starts; the bring-up gains come back with the next tracking setpoint.
    let mut bench = sim_bench::bench(ODRIVE);
    bench.config.friction_model = Some(IDENTIFIED_COLD);
    bench.config.control.position_loop = PositionLoop::Drive;
    bench.options.sim.disturbance = default_push();
    let law = Impedance {
        stiffness_nm_per_rad: 20.0,
        damping_nm_s_per_rad: 2.0,
    };
    let result = run_impedance(&bench, law, 12.0, Compensation::Model, None, &mut |_| {})
        .expect("the run starts");
    assert!(result.fault.is_none(), "{:?}", result.fault);
    let m = score_impedance(&bench, 1, &result.rows_of(1), law).expect("the push moves the joint");
    eprintln!("{m:?}");
    let error = m.stiffness_nm_per_rad / law.stiffness_nm_per_rad - 1.0;
    assert!(error.abs() < 0.05, "stiffness off by {error}: {m:?}");
    let error = m.damping_nm_s_per_rad / law.damping_nm_s_per_rad - 1.0;
    assert!(error.abs() < 0.15, "damping off by {error}: {m:?}");
}

#[test]
fn a_mit_motor_holds_the_commanded_spring_in_its_own_pd() {
    // The spring–damper goes to the motor's kp and kd, the model torque and the friction
    // compensation to its feed-forward; scored against the push the simulated joint got.
    let mut bench = mit_bench(PositionLoop::Drive);
    bench.options.sim.disturbance = default_push();
    for law in [
        Impedance {
            stiffness_nm_per_rad: 20.0,
            damping_nm_s_per_rad: 2.0,
        },
        Impedance {
            stiffness_nm_per_rad: 100.0,
            damping_nm_s_per_rad: 2.0,
        },
    ] {
        let result = run_impedance(&bench, law, 12.0, Compensation::Model, None, &mut |_| {})
            .expect("the run starts");
        assert!(result.fault.is_none(), "{law:?}: {:?}", result.fault);
        let rows = result.rows_of(1);
        // The drive closed the loop: every cycle sent only the feed-forward (on this horizontal
        // joint at rest in the command, the friction compensation), not the spring's torque.
        assert!(
            rows.iter()
                .all(|r| (r.torque_out_nm - r.friction_comp_nm).abs() < 1e-9),
            "{law:?}"
        );
        let m = score_impedance(&bench, 1, &rows, law).expect("the push moves the joint");
        let error = m.stiffness_nm_per_rad / law.stiffness_nm_per_rad - 1.0;
        eprintln!("{law:?}: {m:?}");
        assert!(
            error.abs() < 0.05,
            "{law:?}: stiffness off by {error}: {m:?}"
        );
        let error = m.damping_nm_s_per_rad / law.damping_nm_s_per_rad - 1.0;
        assert!(error.abs() < 0.15, "{law:?}: damping off by {error}: {m:?}");
    }
}

fn refusal(bench: &Bench, law: Impedance) -> MotionRefused {
    match bench.check(&impedance_spec(bench, law, 1.0, Compensation::None)) {
        Err(RigError::Motion { refusal, .. }) => refusal,
        other => panic!("{law:?}: {other:?}"),
    }
}

#[test]
fn what_the_drive_cannot_take_is_refused_before_anything_moves() {
    // Beyond the motor's 12-bit kp and kd ranges (0–500 N·m/rad, 0–5 N·m·s/rad by default).
    for (stiffness_nm_per_rad, damping_nm_s_per_rad, named, shown) in [
        (600.0, 1.0, "stiffness", "600"),
        (10.0, 6.0, "damping", "6"),
    ] {
        let law = Impedance {
            stiffness_nm_per_rad,
            damping_nm_s_per_rad,
        };
        let e = refusal(&mit_bench(PositionLoop::Drive), law);
        assert!(
            matches!(e, MotionRefused::DriveGainOverRange { what, .. } if what == named),
            "{e}"
        );
        assert!(e.to_string().contains(shown), "{e}");
    }
    // An ODrive's stiffness is its velocity gain times its position gain: a spring needs a
    // damper there.
    let mut odrive = sim_bench::bench(ODRIVE);
    odrive.config.control.position_loop = PositionLoop::Drive;
    let undamped = Impedance {
        stiffness_nm_per_rad: 20.0,
        damping_nm_s_per_rad: 0.0,
    };
    let e = refusal(&odrive, undamped);
    assert_eq!(e, MotionRefused::ImpedanceNeedsDamping, "{e}");
}

/// The RMS of the drive's velocity estimate against the simulated joint's true velocity over
/// the low sinusoid, with `[drive] encoder_bandwidth_rad_s` written at bring-up.
fn velocity_estimate_error(bandwidth_rad_s: f64) -> f64 {
    let endpoints = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/data/flat_endpoints.json");
    let config = canjoint_gateway::config::GatewayConfig::from_toml_str(
        &format!(
            "[drive]\nendpoints_file = {:?}\nencoder_bandwidth_rad_s = {bandwidth_rad_s}\n",
            endpoints.to_str().unwrap()
        ),
        "test",
    )
    .expect("the configuration parses");
    let bench = sim_bench::sim_bench(vec![1], ODRIVE, config);
    let spec = sim_bench::run_spec(
        "drive-loop",
        canjoint_gateway::experiment::LoopOwner::Gateway(Compensation::None),
        sim_bench::LOW_SINE,
        2.0,
    );
    let result = bench.run(&spec, None, &mut |_| {}).expect("the run starts");
    assert!(result.fault.is_none(), "{:?}", result.fault);
    let rows = result.rows_of(1);
    let sum: f64 = rows
        .iter()
        .map(|r| (r.qd_rad_s - r.qd_true_rad_s).powi(2))
        .sum();
    (sum / rows.len() as f64).sqrt()
}

#[test]
fn bring_up_writes_the_velocity_estimate_bandwidth_over_sdo() {
    // The simulated fw 0.6 drive retunes its velocity estimate when axis0.config.encoder_bandwidth
    // is written over RxSdo: a slow estimate lags the joint by more.
    let (slow, fast) = (
        velocity_estimate_error(400.0),
        velocity_estimate_error(3000.0),
    );
    eprintln!("velocity estimate RMS error: 400 rad/s {slow:.5}, 3000 rad/s {fast:.5} rad/s");
    assert!(slow > 2.0 * fast, "400 rad/s: {slow}, 3000 rad/s: {fast}");
}

#[test]
fn a_bandwidth_without_the_endpoint_file_is_refused_naming_the_key() {
    let config = canjoint_gateway::config::GatewayConfig::from_toml_str(
        "[drive]\nencoder_bandwidth_rad_s = 500\n",
        "test",
    )
    .expect("the configuration parses");
    let e = canjoint_gateway::rig::Setup::new(
        canjoint_gateway::bus::BusSpec::Sim,
        ODRIVE.into(),
        vec![1],
        config,
        canjoint_gateway::Interrupt::new(),
    )
    .prepare(canjoint_gateway::rig::Sends::Commands)
    .and_then(|bench| {
        bench
            .run(
                &sim_bench::run_spec(
                    "drive-loop",
                    canjoint_gateway::experiment::LoopOwner::Gateway(Compensation::None),
                    sim_bench::HIGH_SINE,
                    0.5,
                ),
                None,
                &mut |_| {},
            )
            .map(|_| ())
    })
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("drive.encoder_bandwidth_rad_s") && e.contains("endpoints_file"),
        "{e}"
    );
}

#[test]
fn a_joint_pushed_off_its_setpoint_in_the_drives_loop_is_a_following_error_and_a_safe_stop() {
    // A push growing at 50 N·m/s to 150 N·m: past the drive's 90 N·m its position loop gives
    // way, the joint leaves its setpoint by more than the 0.05 rad following-error limit, and
    // the supervisor stops the run as it would in the gateway's loop.
    let mut bench = sim_bench::bench(ODRIVE);
    bench.config.control.position_loop = PositionLoop::Drive;
    bench.options.sim.disturbance = vec![canjoint_sim::plant::Disturbance::Ramp {
        at_s: 1.0,
        rate_nm_per_s: 50.0,
        max_nm: 150.0,
    }];
    let spec = sim_bench::run_spec(
        "drive-loop",
        canjoint_gateway::experiment::LoopOwner::Drive(Compensation::None),
        sim_bench::LOW_SINE,
        5.0,
    );
    let result = bench.run(&spec, None, &mut |_| {}).expect("the run starts");
    let fault = result.fault.expect("a fault");
    assert!(
        matches!(fault, canjoint_gateway::session::Fault::FollowingError(_)),
        "{fault}"
    );
    let last = result.rows.last().expect("rows");
    assert!(last.t_s < 4.0, "stopped at {} s", last.t_s);
}
