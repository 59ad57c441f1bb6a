//! Closed-loop tests on the embedded simulated joint, in virtual time: the observer and the
//! compensation must measurably work, and faults must end in a safe stop.

use canjoint_gateway::config::GatewayConfig;
use canjoint_gateway::controller::Compensation;
use canjoint_gateway::experiment::{
    DEFAULT_REVERSAL_K_MU_PER_S, LoopOwner, RunMetrics, RunResult, RunSpec, step_metrics,
    tracking_metrics,
};
use canjoint_gateway::metrics::{StepMetrics, TrackingMetrics};
use canjoint_gateway::rig::Bench;
use canjoint_gateway::trajectory::Trajectory;
use canjoint_protocol::DriveProtocol;
use canjoint_protocol::odrive::Profile;

mod sim_bench;

use sim_bench::{HIGH_SINE, LOW_SINE, ODRIVE, bench};

/// A run with the gateway closing the loop with `compensation`.
fn spec(
    label: &str,
    compensation: Compensation,
    trajectory: Trajectory,
    duration_s: f64,
) -> RunSpec {
    sim_bench::run_spec(
        label,
        LoopOwner::Gateway(compensation),
        trajectory,
        duration_s,
    )
}

/// Runs `spec`, which must start and end without a fault.
fn run_clean(bench: &Bench, spec: &RunSpec) -> RunResult {
    let result = bench.run(spec, None, &mut |_| {}).expect("the run starts");
    assert!(result.fault.is_none(), "run stopped: {:?}", result.fault);
    result
}

fn run(
    bench: &Bench,
    compensation: Compensation,
    trajectory: Trajectory,
    duration_s: f64,
    payload_kg: f64,
) -> RunResult {
    let spec = RunSpec {
        payload_kg: Some(payload_kg),
        ..spec("test", compensation, trajectory, duration_s)
    };
    run_clean(bench, &spec)
}

/// Tracking metrics of a run, the first second skipped.
fn tracking(run: &RunResult) -> RunMetrics<TrackingMetrics> {
    tracking_metrics(&run.rows, 1.0, 100.0).unwrap()
}

/// The observer's friction RMSE against the sim's true friction, N·m.
fn friction_rmse_nm(run: &RunResult) -> f64 {
    tracking(run).observer_friction.unwrap().rmse_nm
}

/// Tracking metrics of a 6 s low-velocity sinusoid without payload (first second skipped).
fn low_sine_motion(bench: &Bench, compensation: Compensation) -> TrackingMetrics {
    tracking(&run(bench, compensation, LOW_SINE, 6.0, 0.0)).motion
}

/// Step metrics of a 1.5 s step to 0.1 rad/s without payload.
fn low_step_motion(bench: &Bench, compensation: Compensation) -> StepMetrics {
    step_metrics(
        &run(bench, compensation, LOW_STEP, 1.5, 0.0).rows,
        0.1,
        100.0,
    )
    .unwrap()
    .motion
}

const LOW_STEP: Trajectory = Trajectory::VelocityStep {
    vel_rad_s: 0.1,
    ramp_s: 0.0,
    start_s: 0.0,
};

#[test]
fn observer_estimate_tracks_the_true_total_friction() {
    let b = bench(ODRIVE);
    let r = run(&b, Compensation::Observer, LOW_SINE, 4.0, 0.0);
    let f = tracking(&r)
        .observer_friction
        .expect("the sim provides ground truth");
    assert!(
        f.normalised < 0.35,
        "observer RMSE {} of RMS friction",
        f.normalised
    );
}

#[test]
fn observer_compensation_improves_low_velocity_tracking() {
    let b = bench(ODRIVE);
    let none = low_sine_motion(&b, Compensation::None);
    let obs = low_sine_motion(&b, Compensation::Observer);
    let improvement =
        100.0 * (none.rms_vel_error_rad_s - obs.rms_vel_error_rad_s) / none.rms_vel_error_rad_s;
    assert!(
        improvement >= 30.0,
        "velocity tracking improvement {improvement:.1} % (none {}, observer {})",
        none.rms_vel_error_rad_s,
        obs.rms_vel_error_rad_s
    );
}

#[test]
fn compensation_speeds_up_a_low_velocity_step() {
    let b = bench(ODRIVE);
    let (none, obs) = (
        low_step_motion(&b, Compensation::None),
        low_step_motion(&b, Compensation::Observer),
    );
    let (t_none, t_obs) = (
        none.rise_time_s.expect("none rises"),
        obs.rise_time_s.expect("observer rises"),
    );
    assert!(
        t_none - t_obs >= 6e-3,
        "rise time none {t_none} s, observer {t_obs} s"
    );
}

#[test]
fn runs_are_reproducible_from_the_seed() {
    let b = bench(ODRIVE);
    let a = run(&b, Compensation::Observer, LOW_SINE, 1.5, 0.0);
    let c = run(&b, Compensation::Observer, LOW_SINE, 1.5, 0.0);
    // Debug text compares NaN columns (no ground truth / no model) as equal, bit for bit otherwise.
    assert_eq!(format!("{:?}", a.rows), format!("{:?}", c.rows));
    assert!(a.rows.len() > 1000);
}

#[test]
fn every_protocol_closes_the_loop() {
    for protocol in [
        ODRIVE,
        DriveProtocol::Odrive(Profile::Fw05),
        DriveProtocol::Mit,
        DriveProtocol::Damiao,
    ] {
        let b = bench(protocol);
        let r = run(&b, Compensation::Observer, HIGH_SINE, 2.0, 0.0);
        let m = tracking(&r).motion;
        let none = tracking(&run(&b, Compensation::None, HIGH_SINE, 2.0, 0.0)).motion;
        // Measured: 0.65 mrad (ODrive) and 0.85 mrad (MIT) against 3.9 mrad without compensation.
        assert!(
            m.rms_pos_error_rad < 1.5e-3 && m.rms_pos_error_rad < 0.5 * none.rms_pos_error_rad,
            "{protocol}: RMS position error {} (none: {})",
            m.rms_pos_error_rad,
            none.rms_pos_error_rad
        );
        assert!(
            r.timing.cycles > 1900,
            "{protocol}: {} cycles",
            r.timing.cycles
        );
    }
}

#[test]
fn a_silent_node_stops_the_run_safely_within_a_bounded_time() {
    let r = faulted_run("silent-after=1s");
    let fault = r.fault.expect("the run must stop").to_string();
    assert!(fault.contains("silent"), "{fault}");
    let last_s = r.rows.last().unwrap().t_s;
    assert!((0.7..1.0).contains(&last_s), "last cycle at {last_s} s");
    assert!(
        r.timing.missed_deadlines <= 21,
        "{} missed",
        r.timing.missed_deadlines
    );
}

fn faulted_run(fault: &str) -> RunResult {
    faulted_run_with(fault, GatewayConfig::default())
}

fn faulted_run_with(fault: &str, config: GatewayConfig) -> RunResult {
    let mut b = bench(ODRIVE);
    b.config = config;
    b.options.sim.faults = vec![fault.parse().unwrap()];
    let spec = spec("fault", Compensation::Observer, LOW_SINE, 3.0);
    b.run(&spec, None, &mut |_| {}).unwrap()
}

#[test]
fn a_drive_error_in_the_heartbeat_stops_the_run() {
    let r = faulted_run("drive-error=motor-over-temp@1s");
    let fault = r.fault.expect("the run must stop").to_string();
    assert!(fault.contains("MOTOR_OVER_TEMP"), "{fault}");
    let last_s = r.rows.last().unwrap().t_s;
    assert!(last_s < 1.0, "last cycle at {last_s} s");
}

#[test]
fn a_damiao_motor_in_an_error_state_stops_the_run_naming_it() {
    let mut b = bench(DriveProtocol::Damiao);
    b.options.sim.faults = vec!["drive-error=over-current@1s".parse().unwrap()];
    let spec = spec("fault", Compensation::Observer, LOW_SINE, 3.0);
    let r = b.run(&spec, None, &mut |_| {}).unwrap();
    let fault = r.fault.expect("the run must stop").to_string();
    assert!(fault.contains("OVER_CURRENT"), "{fault}");
    let last_s = r.rows.last().unwrap().t_s;
    // The error comes at bus time 1 s; the trajectory started after the bring-up.
    assert!((0.8..1.0).contains(&last_s), "last cycle at {last_s} s");
}

#[test]
fn bus_off_stops_the_run() {
    let r = faulted_run("bus-off@1s");
    let fault = r.fault.expect("the run must stop").to_string();
    assert!(fault.contains("bus-off"), "{fault}");
}

#[test]
fn dropped_frames_are_survived_without_a_stop() {
    let r = faulted_run("drop=0.05");
    assert!(r.fault.is_none(), "{:?}", r.fault);
    assert!(
        r.timing.missed_deadlines > 0,
        "5 % drops must cost some cycles"
    );
}

#[test]
fn k_mu_scheduling_sharpens_the_estimate_at_low_velocity_reversals() {
    let b = bench(ODRIVE);
    let score = |k: Option<f64>| {
        let spec = RunSpec {
            reversal_k_mu_per_s: k,
            payload_kg: Some(0.0),
            ..spec("test", Compensation::Observer, LOW_SINE, 4.0)
        };
        friction_rmse_nm(&run_clean(&b, &spec))
    };
    let (plain, scheduled) = (score(None), score(Some(DEFAULT_REVERSAL_K_MU_PER_S)));
    assert!(
        scheduled < 0.7 * plain,
        "RMSE plain {plain} N·m, scheduled {scheduled} N·m"
    );
}

#[test]
fn compensation_still_helps_with_a_payload_the_model_does_not_know() {
    let b = bench(ODRIVE);
    let rms = |c| {
        tracking(&run(&b, c, LOW_SINE, 4.0, 2.0))
            .motion
            .rms_vel_error_rad_s
    };
    let (none, obs) = (rms(Compensation::None), rms(Compensation::Observer));
    assert!(
        obs < 0.75 * none,
        "payload 2 kg: none {none}, observer {obs}"
    );
}

#[test]
fn dual_encoder_momentum_beats_the_rigid_assumption_on_an_elastic_joint() {
    let score = |dual_encoder: bool| {
        let mut b = bench(ODRIVE);
        b.config = GatewayConfig::from_toml_str(
            &format!("[control]\ndual_encoder = {dual_encoder}\n[sim.plant.elastic]\nstiffness_nm_per_rad = 500.0\ndamping_nm_s_per_rad = 1.0\nlink_encoder_bits = 19\n"),
            "test",
        )
        .unwrap();
        friction_rmse_nm(&run(&b, Compensation::Observer, HIGH_SINE, 3.0, 0.0))
    };
    let (rigid, dual) = (score(false), score(true));
    assert!(
        dual < 0.92 * rigid,
        "friction RMSE rigid {rigid} N·m, dual encoder {dual} N·m"
    );
}

#[test]
fn two_joints_on_one_bus_each_close_their_loop() {
    let mut b = bench(ODRIVE);
    b.node_ids = vec![1, 2];
    let r = run(&b, Compensation::Observer, LOW_SINE, 2.0, 0.0);
    for node in [1, 2] {
        let rows = r.rows_of(node);
        assert!(rows.len() > 1900, "node {node}: {} rows", rows.len());
        let m = tracking_metrics(&rows, 1.0, 100.0).unwrap();
        assert!(
            m.motion.rms_vel_error_rad_s < 0.012,
            "node {node}: {}",
            m.motion.rms_vel_error_rad_s
        );
    }
    // Per joint and cycle: encoder, Iq and the torque command.
    assert!(
        r.timing.bus_frames_per_s > 5000.0,
        "two joints' traffic: {}",
        r.timing.bus_frames_per_s
    );
}

#[test]
fn a_loop_that_loses_half_its_cycles_stops_on_an_overrun() {
    // 35 % of frames lost: a sample needs two frames, so more than half the cycles follow a
    // lost one, yet 20 losses in a row (a silent node) are rare. The heartbeat timeout is
    // widened so that lost heartbeats do not stop the run first.
    let config =
        GatewayConfig::from_toml_str("[drive]\nheartbeat_timeout_s = 1.0\n", "test").unwrap();
    let r = faulted_run_with("drop=0.35", config);
    let fault = r.fault.expect("the run must stop");
    assert!(
        matches!(fault, canjoint_gateway::session::Fault::LoopOverrun { .. }),
        "{fault}"
    );
    assert!(r.rows.len() > 500, "it ran first: {} rows", r.rows.len());
}

#[test]
fn a_drive_torque_constant_other_than_the_gateway_s_refuses_the_start() {
    // With the fw 0.6 endpoint file the gateway reads the drive's torque constant back before
    // closed loop: the sim's drive converts with 0.1 N·m/A.
    let file =
        std::env::temp_dir().join(format!("canjoint-kt-endpoints-{}.json", std::process::id()));
    std::fs::write(
        &file,
        canjoint_sim::node::odrive::sdo::endpoint_file("0.6.10", "4.4.58"),
    )
    .unwrap();
    let run_with_kt = |kt_nm_per_a: f64| {
        let mut b = bench(ODRIVE);
        b.config.drive.endpoints_file = Some(file.clone());
        b.config.drive.units.kt_nm_per_a = kt_nm_per_a;
        b.run(
            &spec("kt", Compensation::Observer, LOW_STEP, 0.5),
            None,
            &mut |_| {},
        )
        .unwrap()
    };
    let refused = run_with_kt(0.11);
    let agreed = run_with_kt(0.1005);
    std::fs::remove_file(&file).unwrap();
    let fault = refused.fault.expect("the start-up must be refused");
    let text = fault.to_string();
    assert!(
        text.contains("check the drive's torque constant") && text.contains("10.0 % from"),
        "{text}"
    );
    assert!(
        refused.rows.is_empty(),
        "no cycle ran: {}",
        refused.rows.len()
    );
    assert!(
        agreed.fault.is_none(),
        "0.5 % apart runs: {:?}",
        agreed.fault
    );
    assert!(agreed.rows.len() > 400, "{} cycles", agreed.rows.len());
}

/// A model of the joint 20 % off in inertia and in K_t, against the simulated plant.
fn mismatched(inertia_factor: f64, kt_factor: f64) -> GatewayConfig {
    GatewayConfig::from_toml_str(
        &format!(
            "[model]\nlink_inertia_kg_m2 = {}\nrotor_inertia_kg_m2 = {}\nlink_mass_kg = 1.0\nlink_com_m = 0.15\npayload_kg = 0.0\npayload_arm_m = 0.3\ngravity_m_s2 = 0.0\n[drive]\nkt_nm_per_a = {}\n",
            0.05 * inertia_factor,
            0.25 * inertia_factor,
            0.1 * kt_factor
        ),
        "test",
    )
    .unwrap()
}

#[test]
fn the_observer_absorbs_a_twenty_percent_model_error() {
    // Targets (README, "Model errors"): with inertia and K_t each 20 % off, in every
    // combination, observer compensation still improves the low-velocity sinusoid's RMS
    // velocity error by at least 35 % over no compensation with the same wrong model, and cuts
    // the 0.1 rad/s step's rise time by at least 15 ms. Measured: 40.9–55.9 %, 20.2–25.8 ms.
    for (inertia, kt) in [(0.8, 0.8), (0.8, 1.2), (1.2, 0.8), (1.2, 1.2)] {
        let mut b = bench(ODRIVE);
        b.config = mismatched(inertia, kt);
        let none = low_sine_motion(&b, Compensation::None).rms_vel_error_rad_s;
        let obs = low_sine_motion(&b, Compensation::Observer).rms_vel_error_rad_s;
        let improvement = 100.0 * (none - obs) / none;
        eprintln!("inertia ×{inertia}, K_t ×{kt}: sine improvement {improvement:.1} %");
        assert!(
            improvement >= 35.0,
            "inertia ×{inertia}, K_t ×{kt}: improvement {improvement:.1} % (none {none}, observer {obs})"
        );
        let rise = |c| low_step_motion(&b, c).rise_time_s.expect("the step rises");
        let gain_s = rise(Compensation::None) - rise(Compensation::Observer);
        eprintln!(
            "inertia ×{inertia}, K_t ×{kt}: rise time gain {:.1} ms",
            gain_s * 1e3
        );
        assert!(
            gain_s >= 15e-3,
            "inertia ×{inertia}, K_t ×{kt}: rise time only {:.1} ms faster",
            gain_s * 1e3
        );
    }
}

#[test]
fn corrupted_feedback_never_drives_more_than_one_cycle_of_wrong_torque() {
    // 5 % of the frames (the drive's only, then both ways) have one payload bit flipped. A
    // flip the supervisor can see (a velocity change or position jump the joint cannot make,
    // an impossible torque, a garbled heartbeat, a drive torque away from the command) stops
    // the run before a command is computed from it; one it cannot see changes the command by
    // little. With the drive's frames corrupted, against the clean run of the same seed, no
    // cycle may command a torque 2 N·m off, except at most one. With the commands corrupted
    // too, the drive may apply a wrong torque the gateway did not send, and the joint's path
    // differs from the clean run's; then no cycle but one may command more than 2 N·m beyond
    // the clean run's largest torque.
    let mut stopped = 0;
    for (seed, fault) in (1..=10).zip(["corrupt-feedback=0.05", "corrupt=0.05"].iter().cycle()) {
        let mut b = bench(ODRIVE);
        b.options.sim.seed = Some(seed);
        let clean = run(&b, Compensation::Observer, LOW_STEP, 2.0, 0.0);
        b.options.sim.faults = vec![fault.parse().unwrap()];
        let spec = spec("corrupt", Compensation::Observer, LOW_STEP, 2.0);
        let corrupt = b.run(&spec, None, &mut |_| {}).unwrap();
        if let Some(fault) = &corrupt.fault {
            stopped += 1;
            let text = fault.to_string();
            assert!(
                text.contains("implausible")
                    || text.contains("not finite")
                    || text.contains("drive errors")
                    || text.contains("left closed-loop")
                    || text.contains("another master")
                    || text.contains("following error"),
                "seed {seed}, {fault}: {text}"
            );
        }
        let wrong = if fault.starts_with("corrupt-feedback") {
            corrupt
                .rows
                .iter()
                .zip(&clean.rows)
                .filter(|(c, k)| (c.torque_out_nm - k.torque_out_nm).abs() > 2.0)
                .count()
        } else {
            let largest_nm = clean
                .rows
                .iter()
                .map(|k| k.torque_out_nm.abs())
                .fold(0.0, f64::max);
            corrupt
                .rows
                .iter()
                .filter(|c| c.torque_out_nm.abs() > largest_nm + 2.0)
                .count()
        };
        assert!(
            wrong <= 1,
            "seed {seed}, {fault}: {wrong} cycles of wrong torque"
        );
    }
    assert_eq!(stopped, 10, "5 % corruption for 2 s is always seen");
}

#[test]
fn a_bus_that_cannot_carry_the_joints_is_named_before_any_motion() {
    let spec = spec("load", Compensation::Observer, LOW_SINE, 0.5);
    let config = |text: &str| GatewayConfig::from_toml_str(text, "test").unwrap();
    let streams_4ms = "[sim.node.cyclic]\nencoder_s = 0.004\niq_s = 0.004\n";
    // Three joints at 1 kHz: 9 frames of 123 bits per ms, 1107 kbit/s on a 1 Mbit/s bus. The
    // rate it names keeps the loop's frames under 90 % at worst-case stuffing.
    let mut b = bench(ODRIVE);
    b.node_ids = vec![1, 2, 3];
    let err = b.run(&spec, None, &mut |_| {}).unwrap_err().to_string();
    assert!(
        err.contains("1107 kbit/s") && err.contains("740 Hz"),
        "{err}"
    );
    // Eight joints at 250 Hz: a joint's feedback and command may each wait 3.24 ms behind
    // the others' frames, more delay than 10 Hz of bandwidth tolerates.
    b.node_ids = (1..=8).collect();
    b.config = config(&format!("[control]\nrate_hz = 250.0\n{streams_4ms}"));
    let err = b.run(&spec, None, &mut |_| {}).unwrap_err().to_string();
    assert!(
        err.contains("3.24 ms on the wire") && err.contains("bandwidth_hz` to at most 7.2 Hz"),
        "{err}"
    );
    // At 5 Hz the loop fits, but drives streaming encoder and Iq at 1 kHz do not: listening
    // before the bring-up measures their traffic and names it.
    b.config = config("[control]\nrate_hz = 250.0\nbandwidth_hz = 5.0\n");
    let r = b.run(&spec, None, &mut |_| {}).unwrap();
    let fault = r
        .fault
        .expect("an overloaded bus stops the start")
        .to_string();
    assert!(fault.contains("bus overloaded"), "{fault}");
    assert!(r.rows.is_empty(), "no cycle ran");
    // With the drives streaming at the loop's 250 Hz, all eight joints run.
    b.config = config(&format!(
        "[control]\nrate_hz = 250.0\nbandwidth_hz = 5.0\n{streams_4ms}"
    ));
    let r = b.run(&spec, None, &mut |_| {}).unwrap();
    assert!(r.fault.is_none(), "{:?}", r.fault);
    let nodes: std::collections::BTreeSet<u8> = r.rows.iter().map(|row| row.node).collect();
    assert_eq!(nodes.len(), 8);
}

/// The fastest true velocity of a run, rad/s.
fn true_peak_rad_s(run: &RunResult) -> f64 {
    run.rows
        .iter()
        .map(|r| r.qd_true_rad_s.abs())
        .fold(0.0, f64::max)
}

#[test]
fn the_true_velocity_stays_within_one_percent_of_the_limit() {
    // A sinusoid starts with a velocity jump to 1.885 rad/s, and a step jumps to 1.95: the
    // tracking overshoot carried the joint to 2.11 rad/s before the supervisor stopped it.
    // Bounded near the limit, the runs go on, the joint never faster than 2.02 rad/s.
    let cases = [
        (
            ODRIVE,
            Trajectory::Sine {
                amplitude_rad: 0.3,
                frequency_hz: 1.0,
            },
        ),
        (
            DriveProtocol::Mit,
            Trajectory::VelocityStep {
                vel_rad_s: 1.95,
                ramp_s: 0.0,
                start_s: 0.0,
            },
        ),
    ];
    for (protocol, trajectory) in cases {
        let mut bench = bench(protocol);
        bench.config.limits.velocity_rad_s = 2.0;
        let result = run_clean(
            &bench,
            &spec("limit", Compensation::Observer, trajectory, 2.0),
        );
        let peak = true_peak_rad_s(&result);
        assert!(
            peak <= 2.02,
            "{protocol}: the joint reached {peak:.4} rad/s against a limit of 2"
        );
    }
}

#[test]
fn a_loop_that_chatters_at_the_torque_limit_stops_within_a_fifth_of_a_second() {
    // The controller's model 33 times the joint's inertia: its PD acts 33 times too hard and
    // the loop goes unstable, full torque one way and the other each few cycles, while every
    // sample stays plausible (the velocity-noise allowance opened wide, so that nothing but the
    // chatter stops it).
    let mut bench = bench(ODRIVE);
    bench.config.model.link_inertia_kg_m2 = 10.0;
    bench.config.limits.velocity_noise_rad_s = 100.0;
    let result = bench
        .run(
            &spec("chatter", Compensation::Observer, LOW_SINE, 3.0),
            None,
            &mut |_| {},
        )
        .expect("the run starts");
    let fault = result
        .fault
        .expect("the chatter must stop the run")
        .to_string();
    assert!(
        fault.contains("oscillates at the drive's limit"),
        "stopped for another reason: {fault}"
    );
    assert!(
        result.rows.len() <= 300,
        "{} cycles of chatter before the stop",
        result.rows.len()
    );
}
