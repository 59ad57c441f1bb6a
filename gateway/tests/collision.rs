//! The observer as a collision sensor on the embedded simulated joint, in virtual time: the
//! model and the noise `identify` finds on the plain joint (cold, unloaded), then runs on the
//! joint as it is after a while of work (warm, worn, rippled) carrying the 2 kg payload its
//! model does not know, pushed by the plant's `step:T:NM` external torque. At the threshold
//! `identify`'s noise gives, a 2 N·m push is detected within 30 ms and the whole
//! `compare --realistic` suite raises nothing; each reaction does what it says.

mod sim_bench;

use std::sync::OnceLock;

use canjoint_gateway::collision::{ExternalTorqueNoise, Reaction};
use canjoint_gateway::config::GatewayConfig;
use canjoint_gateway::controller::Compensation;
use canjoint_gateway::experiment::{
    Comparison, DEFAULT_DWELL_S, DEFAULT_PLATEAUS_RAD_S, DEFAULT_REVERSAL_K_MU_PER_S, LoopOwner,
    PAYLOAD_KG, RunResult, RunSpec, default_cases, identify,
};
use canjoint_gateway::friction_model::CoulombViscous;
use canjoint_gateway::record::CycleRow;
use canjoint_gateway::rig::Bench;
use canjoint_gateway::server::{Command, Phase, Subscription, Then};
use canjoint_gateway::session::Fault;
use canjoint_gateway::trajectory::Trajectory;
use sim_bench::ODRIVE;

/// When the push starts, plant time, s (the run's time is about 0.2 s behind: the bring-up).
const PUSH_AT_S: f64 = 1.5;
/// The push, N·m: against the motion (+0.5 rad/s), as an obstacle in the way pushes.
const PUSH_NM: f64 = -2.0;
/// How long a push lasts, s.
const PUSH_S: f64 = 0.5;
const VEL_RAD_S: f64 = 0.5;
/// The detection must come this soon after the push starts, s.
const DETECTED_WITHIN_S: f64 = 0.030;

/// The simulated joint as `gateway` runs it by default: node 0 (its noise is its own).
fn plain_joint() -> Bench {
    sim_bench::sim_bench(vec![0], ODRIVE, GatewayConfig::default())
}

/// What `identify` finds on the plain joint: the model and the estimate's noise.
fn identified() -> (CoulombViscous, ExternalTorqueNoise) {
    static IDENTIFIED: OnceLock<(CoulombViscous, ExternalTorqueNoise)> = OnceLock::new();
    *IDENTIFIED.get_or_init(|| {
        let report = identify(&plain_joint(), &DEFAULT_PLATEAUS_RAD_S, DEFAULT_DWELL_S)
            .expect("identify on the plain joint");
        eprintln!(
            "identified: {:?}; noise {:?}: threshold {:.3} N·m",
            report.model,
            report.noise,
            report.noise.threshold_nm()
        );
        (report.model, report.noise)
    })
}

/// The joint as it is after a while of work, with what `identify` wrote for it, the
/// detector reacting with `reaction`, and pushed with `push_nm` from [`PUSH_AT_S`] for
/// [`PUSH_S`].
fn worked_joint(reaction: Reaction, push_nm: Option<f64>) -> Bench {
    let (model, noise) = identified();
    let mut bench = plain_joint();
    bench.config.friction_model = Some(model);
    bench.config.external_torque_noise = Some(noise);
    bench.config.collision.reaction = reaction;
    bench.options.sim.realistic = true;
    if let Some(push_nm) = push_nm {
        bench.options.sim.disturbance = [
            format!("step:{PUSH_AT_S}:{push_nm}"),
            format!("step:{}:{}", PUSH_AT_S + PUSH_S, -push_nm),
        ]
        .iter()
        .map(|spec| spec.parse().expect("a push"))
        .collect();
    }
    bench
}

/// A 2 s run at [`VEL_RAD_S`] with the payload, `owner` closing the loop.
fn run(bench: &Bench, owner: LoopOwner) -> RunResult {
    let spec = RunSpec {
        label: "collision".into(),
        owner,
        k_mu_per_s: 100.0,
        reversal_k_mu_per_s: None,
        payload_kg: Some(PAYLOAD_KG),
        trajectory: Trajectory::VelocityStep {
            vel_rad_s: VEL_RAD_S,
            ramp_s: 0.0,
            start_s: 0.0,
        },
        per_joint: Vec::new(),
        impedance: None,
        duration_s: 2.0,
    };
    bench.run(&spec, None, &mut |_| {}).expect("the run starts")
}

/// The first row the push acts in.
fn push_onset(rows: &[CycleRow]) -> &CycleRow {
    rows.iter()
        .find(|r| r.tau_ext_true_nm != 0.0)
        .expect("the push starts within the run")
}

#[test]
fn a_two_nm_push_is_detected_within_30_ms_of_its_start_in_every_mode() {
    let bench = worked_joint(Reaction::Report, Some(PUSH_NM));
    for owner in [
        LoopOwner::Gateway(Compensation::None),
        LoopOwner::Gateway(Compensation::Model),
        LoopOwner::Gateway(Compensation::Observer),
        LoopOwner::Gateway(Compensation::ModelObserver),
        LoopOwner::Drive(Compensation::None),
        LoopOwner::Drive(Compensation::ModelObserver),
    ] {
        let result = run(&bench, owner);
        let what = format!("{owner:?}");
        assert!(result.fault.is_none(), "{what}: {:?}", result.fault);
        let onset = push_onset(&result.rows);
        let raised: Vec<&CycleRow> = result.rows.iter().filter(|r| r.collision).collect();
        assert_eq!(raised.len(), 1, "{what}: one collision, the push");
        let latency_s = raised[0].t_s - onset.t_s;
        eprintln!(
            "{what}: the push at t = {:.3} s detected {:.1} ms later, τ_ext {:.3} N·m",
            onset.t_s,
            1e3 * latency_s,
            raised[0].tau_ext_est_nm
        );
        assert!(
            (0.0..=DETECTED_WITHIN_S).contains(&latency_s),
            "{what}: detected {latency_s} s after the push"
        );
        assert!(raised[0].tau_ext_est_nm < 0.0, "{what}: the push's sign");
        // Settled, the estimate reads the push (less the worked joint's departures from its
        // model: warmer, worn, loaded bearings).
        let settled: Vec<f64> = result
            .rows
            .iter()
            .filter(|r| (onset.t_s + 0.1..onset.t_s + 0.4).contains(&r.t_s))
            .map(|r| r.tau_ext_est_nm)
            .collect();
        let mean = settled.iter().sum::<f64>() / settled.len() as f64;
        assert!(
            (mean - PUSH_NM).abs() < 0.8,
            "{what}: τ_ext {mean} N·m for a {PUSH_NM} N·m push"
        );
    }
}

#[test]
fn the_realistic_comparison_suite_raises_no_collision_at_the_default_threshold() {
    let (model, noise) = identified();
    let threshold_nm = noise.threshold_nm();
    let bench = worked_joint(Reaction::Report, None);
    let cases = default_cases(&[0.0, PAYLOAD_KG]);
    let report = Comparison {
        bench: &bench,
        cases: &cases,
        k_mu_per_s: 100.0,
        reversal_k_mu_per_s: DEFAULT_REVERSAL_K_MU_PER_S,
        friction_model: model,
    }
    .run(&mut |_, _, _| {})
    .expect("the suite runs");
    assert_eq!(report.rows.len(), 120);
    let mut quietest_nm = f64::NEG_INFINITY;
    for row in &report.rows {
        let e = row.external_torque;
        eprintln!(
            "{:<18} {:<15} |τ_ext| peak {:>5.2} N·m, quiet from {:>5.2} N·m, collisions {}",
            row.case,
            row.mode,
            e.peak_nm.unwrap_or(f64::NAN),
            e.quiet_threshold_nm.unwrap_or(f64::NAN),
            e.collisions
        );
        assert!(
            row.fault.is_none(),
            "{} {}: {:?}",
            row.case,
            row.mode,
            row.fault
        );
        assert_eq!(e.collisions, 0, "{} {}", row.case, row.mode);
        assert!(
            e.peak_nm.is_some(),
            "{} {}: the estimate ran",
            row.case,
            row.mode
        );
        quietest_nm = quietest_nm.max(e.quiet_threshold_nm.unwrap_or(f64::NEG_INFINITY));
    }
    eprintln!("threshold {threshold_nm:.3} N·m; the suite is quiet from {quietest_nm:.3} N·m");
    assert!(
        // Measured: the threshold 1.16 × where the suite goes quiet (the drive's loop on the
        // slow step with payload is the closest); docs/collision.md has the table.
        threshold_nm >= 1.1 * quietest_nm,
        "the margin: threshold {threshold_nm} N·m, the suite quiet from {quietest_nm} N·m"
    );
}

/// Runs a 3 s step on the worked joint pushed with `push_nm`, the detector's `reaction`;
/// every snapshot.
fn pushed_step(
    reaction: Reaction,
    push_nm: f64,
    drive_closes_loop: bool,
) -> (Vec<canjoint_gateway::server::Snapshot>, Option<Fault>) {
    let mut bench = worked_joint(reaction, Some(push_nm));
    bench.options.sim.payload_kg = Some(PAYLOAD_KG);
    let mut builder = bench
        .server_builder(drive_closes_loop)
        .queue(Command::Step {
            joint: None,
            vel_rad_s: VEL_RAD_S,
            ramp_s: 0.0,
            duration_s: 3.0,
            then: Then::Shutdown,
        });
    let snapshots = builder.subscribe(Subscription::record());
    let server = bench.serve(builder).expect("the server starts");
    let snapshots: Vec<_> = snapshots.iter().map(|s| (*s).clone()).collect();
    let outcome = server.join();
    assert!(outcome.stop_error.is_none(), "{:?}", outcome.stop_error);
    (snapshots, outcome.fault)
}

#[test]
fn stop_ends_in_the_safe_stop_within_the_stop_time() {
    let stop_timeout_s = GatewayConfig::default().control.stop_timeout_s;
    let (snapshots, fault) = pushed_step(Reaction::Stop, PUSH_NM, false);
    let Some(Fault::Collision(event)) = fault else {
        panic!("a collision fault, got {fault:?}");
    };
    let message = Fault::Collision(event).to_string();
    assert!(
        message.starts_with("node 0: collision: external torque -") && message.contains(" ms"),
        "{message}"
    );
    let stopped = snapshots.last().expect("snapshots");
    assert_eq!(stopped.phase, Phase::Stopped);
    assert_eq!(stopped.fault.as_deref(), Some(message.as_str()));
    let stop_s = stopped.t_s - event.t_s;
    eprintln!(
        "{message}; the drives confirmed the stop {:.1} ms later",
        1e3 * stop_s
    );
    assert!(
        stop_s > 0.0 && stop_s <= stop_timeout_s,
        "the stop took {stop_s} s (stop timeout {stop_timeout_s} s)"
    );
    // Nothing was commanded after the detection: the last cycle's state is before it.
    let last_cycle = snapshots
        .iter()
        .rev()
        .find(|s| s.phase == Phase::Running && !s.joints.is_empty())
        .unwrap();
    assert!(last_cycle.joints[0].t_s < event.t_s);
}

/// A push the joint's static friction cannot hold at rest (3.5 N·m on the simulated joint;
/// a floating joint at rest under a smaller one stays where the contact stopped it). It
/// lasts [`PUSH_S`]: a floating joint under a push that never ends runs away, until the
/// velocity limit stops it.
const STRONG_PUSH_NM: f64 = -5.0;

#[test]
fn float_yields_to_the_push_and_report_keeps_the_motion_going() {
    let mut moved = Vec::new();
    // In the gateway's loop, and in the drive's (its gains zero, the feed-forward alone).
    for (reaction, drive_closes_loop) in [
        (Reaction::Float, false),
        (Reaction::Report, false),
        (Reaction::Float, true),
    ] {
        let (snapshots, fault) = pushed_step(reaction, STRONG_PUSH_NM, drive_closes_loop);
        assert!(fault.is_none(), "{reaction}: {fault:?}");
        let states: Vec<_> = snapshots
            .iter()
            .filter(|s| s.phase == Phase::Running)
            .filter_map(|s| s.joints.first().copied())
            .filter(|j| j.fresh)
            .collect();
        let detected = states
            .iter()
            .find(|j| j.collision_raised())
            .unwrap_or_else(|| panic!("{reaction}: the push is detected"));
        let event = detected.collision.unwrap();
        assert_eq!(event.reaction, reaction);
        let after = |dt_s: f64| {
            states
                .iter()
                .find(|j| j.t_s >= event.t_s + dt_s)
                .copied()
                .unwrap()
        };
        let later = after(0.3);
        let kind = later.motion.kind;
        let travel_rad = later.q_rad - detected.q_rad;
        eprintln!(
            "{reaction}: 0.3 s after the detection the motion is `{kind}` at {:.3} rad/s, {travel_rad:+.4} rad from where it was",
            later.qd_rad_s
        );
        match reaction {
            Reaction::Float => {
                assert_eq!(kind, "float");
                assert!(later.reference.is_none(), "no reference to hold to");
                // It gives way: it moves with the push, against its former motion.
                assert!(later.qd_rad_s < -0.3, "{:?}", later);
                assert!(travel_rad < -0.02, "{travel_rad}");
                // The floating joint raised nothing more.
                assert!(states.iter().filter(|j| j.collision_raised()).count() == 1);
            }
            Reaction::Report => {
                assert_eq!(kind, "run");
                let r = later.reference.unwrap();
                assert!((later.qd_rad_s - VEL_RAD_S).abs() < 0.1, "{later:?}");
                assert!((later.q_rad - r.q_rad).abs() < 0.05, "{later:?}");
                assert!(travel_rad > 0.1, "{travel_rad}");
            }
            Reaction::Stop => unreachable!(),
        }
        moved.push(travel_rad);
    }
    assert!(moved[0] < moved[1]);
}

#[test]
fn without_a_friction_model_there_is_no_estimate_and_no_detection() {
    let mut bench = worked_joint(Reaction::Stop, Some(PUSH_NM));
    bench.config.friction_model = None;
    let result = run(&bench, LoopOwner::Gateway(Compensation::Observer));
    assert!(result.fault.is_none(), "{:?}", result.fault);
    assert!(
        result
            .rows
            .iter()
            .all(|r| r.tau_ext_est_nm.is_nan() && r.collision_excess_nm.is_nan() && !r.collision)
    );
    assert!(bench.config.collision_note().is_some());
}
