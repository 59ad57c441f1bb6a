//! Impedance control on the embedded simulated joint, in virtual time, pushed by the
//! default push (a ramp from rest, then a sinusoid): the spring must feel like the command,
//! friction compensation must take the drag and most of the breakaway away, and the
//! observer-learned friction must beat the cold model on a joint that has drifted from it.

mod sim_bench;

use canjoint_gateway::controller::Compensation;
use canjoint_gateway::experiment::{
    FrictionLearning, default_push, learn_friction, run_impedance, score_impedance,
};
use canjoint_gateway::friction_model::CoulombViscous;
use canjoint_gateway::impedance::Impedance;
use canjoint_gateway::metrics::ImpedanceMetrics;
use canjoint_gateway::rig::Bench;
use canjoint_gateway::server::{Command, JointConfig, MotionRefused, check_command};
use canjoint_gateway::session::DriveReach;
use sim_bench::ODRIVE;

/// What `gateway identify` finds on the plain (cold) simulated joint.
const IDENTIFIED_COLD: CoulombViscous = CoulombViscous {
    coulomb_nm: 2.513,
    viscous_nm_s_per_rad: 0.995,
    smoothing_rad_s: canjoint_gateway::friction_model::DEFAULT_SMOOTHING_RAD_S,
};

const LAW: Impedance = Impedance {
    stiffness_nm_per_rad: 20.0,
    damping_nm_s_per_rad: 2.0,
};

fn bench(realistic: bool) -> Bench {
    let mut bench = sim_bench::bench(ODRIVE);
    bench.config.friction_model = Some(IDENTIFIED_COLD);
    bench.options.sim.realistic = realistic;
    bench
}

/// The metrics of a 12 s hold under the default push with `compensation` (`none` or `model`,
/// the bench's model).
fn hold(bench: &Bench, compensation: Compensation) -> ImpedanceMetrics {
    let mut pushed = bench.clone();
    pushed.options.sim.disturbance = default_push();
    let result =
        run_impedance(&pushed, LAW, 12.0, compensation, None, &mut |_| {}).expect("the run starts");
    assert!(result.fault.is_none(), "run stopped: {:?}", result.fault);
    score_impedance(&pushed, 1, &result.rows_of(1), LAW).expect("the push moves the joint")
}

/// The bench with the friction model the observer learns on it.
fn learned(bench: &Bench) -> Bench {
    let found = learn_friction(bench, &FrictionLearning::default(), 100.0, &mut |_| {})
        .expect("the observer learns");
    let mut learned = bench.clone();
    learned.config.friction_model = Some(found.model);
    learned
}

#[test]
fn compensation_keeps_the_commanded_stiffness_and_takes_the_drag_and_breakaway_away() {
    let plain = bench(false);
    let none = hold(&plain, Compensation::None);
    let observer = hold(&learned(&plain), Compensation::Model);
    for (name, m) in [("none", &none), ("observer", &observer)] {
        let error = m.stiffness_nm_per_rad / LAW.stiffness_nm_per_rad - 1.0;
        assert!(error.abs() < 0.1, "{name}: stiffness off by {error}: {m:?}");
    }
    // The drag felt while moving: 2.7 N·m without compensation, under 0.1 with it.
    assert!(none.friction_nm > 2.0, "{none:?}");
    assert!(
        observer.friction_nm.abs() < 0.1 * none.friction_nm,
        "{observer:?}"
    );
    // Breakaway: 3.4 N·m without; with it the link side's stiction (2.1 N·m), which moves
    // no encoder count before it gives, is what remains.
    let (b_none, b_obs) = (none.breakaway_nm.unwrap(), observer.breakaway_nm.unwrap());
    assert!(b_none > 3.0, "{b_none}");
    assert!(b_obs < 0.7 * b_none, "{b_obs} vs {b_none}");
    assert!(
        observer.rms_deviation_rad < 0.5 * none.rms_deviation_rad,
        "{observer:?} vs {none:?}"
    );
}

#[test]
fn on_a_drifted_joint_the_observer_learned_friction_beats_the_cold_model() {
    let drifted = bench(true);
    let model = hold(&drifted, Compensation::Model);
    let observer = hold(&learned(&drifted), Compensation::Model);
    // The cold model leaves 0.43 N·m of drag and takes 0.56 N·m·s/rad of the damping; the
    // learned one leaves half the drag.
    assert!(
        observer.friction_nm.abs() < 0.6 * model.friction_nm.abs(),
        "{observer:?} vs {model:?}"
    );
    let damping_error =
        |m: &ImpedanceMetrics| (m.damping_nm_s_per_rad - LAW.damping_nm_s_per_rad).abs();
    assert!(
        damping_error(&observer) < damping_error(&model),
        "{observer:?} vs {model:?}"
    );
    assert!(
        observer.rms_deviation_rad < model.rms_deviation_rad,
        "{observer:?} vs {model:?}"
    );
    let error = observer.stiffness_nm_per_rad / LAW.stiffness_nm_per_rad - 1.0;
    assert!(error.abs() < 0.1, "stiffness off by {error}");
}

#[test]
fn impedance_refuses_the_raw_observer_which_would_hold_the_push() {
    let command = Command::Impedance {
        joint: None,
        stiffness_nm_per_rad: 20.0,
        damping_nm_s_per_rad: 2.0,
        duration_s: 5.0,
        then: Default::default(),
    };
    let server = canjoint_gateway::rig::server_config(&bench(false).config, &[1], false);
    let joint = |compensation| JointConfig {
        compensation,
        ..server.joints[0]
    };
    for mode in [Compensation::Observer, Compensation::ModelObserver] {
        let e = check_command(
            &joint(mode),
            DriveReach::odrive(90.0),
            1000.0,
            10.0,
            &command,
        )
        .unwrap_err();
        assert!(
            matches!(e, MotionRefused::ImpedanceWithObserver { mode: m } if m == mode),
            "{mode}: {e}"
        );
        assert!(e.to_string().contains("rigid"), "{mode}: {e}");
    }
    check_command(
        &joint(Compensation::Model),
        DriveReach::odrive(90.0),
        1000.0,
        10.0,
        &command,
    )
    .unwrap();
    let bad = Command::Impedance {
        joint: None,
        stiffness_nm_per_rad: -1.0,
        damping_nm_s_per_rad: 2.0,
        duration_s: 5.0,
        then: Default::default(),
    };
    let e = check_command(
        &joint(Compensation::None),
        DriveReach::odrive(90.0),
        1000.0,
        10.0,
        &bad,
    )
    .unwrap_err();
    assert!(matches!(e, MotionRefused::Impedance(_)), "{e}");
    assert!(e.to_string().contains("stiffness_nm_per_rad -1"), "{e}");
}
