//! The inverse-dynamics controller: gains, the control law, the link-torque clamp and
//! anti-windup, the friction-compensation modes, and closed-loop tracking on simulated joints.

use canjoint_gateway::controller::{
    Compensation, ControllerError, Gains, InverseDynamicsController, Reference,
};
use canjoint_gateway::friction_model::CoulombViscous;
use canjoint_gateway::model::{Planar2, RigidBodyModel, SingleJoint, bench_joint};
use canjoint_gateway::session::DriveUnits;
use canjoint_gateway::trajectory::Trajectory;
use nalgebra::{SVector, Vector1, Vector2};

const PERIOD_S: f64 = 1e-3;
/// Link torque limit in N·m: 20 A at the default drive units, η·N·K_t = 0.9·50·0.1 = 4.5 N·m/A.
const TORQUE_LIMIT_NM: f64 = 90.0;

const FRICTION: CoulombViscous = CoulombViscous {
    coulomb_nm: 2.5,
    viscous_nm_s_per_rad: 1.0,
    smoothing_rad_s: 0.01,
};

fn controller<const N: usize>(
    gains: Gains,
    compensation: Compensation,
    friction_model: Option<[CoulombViscous; N]>,
) -> InverseDynamicsController<N> {
    InverseDynamicsController::new(
        [gains; N],
        SVector::repeat(TORQUE_LIMIT_NM),
        compensation,
        friction_model,
    )
    .unwrap()
}

#[test]
fn critically_damped_10_hz_is_3948_and_126() {
    let g = Gains::critically_damped(10.0);
    assert!((g.kp_per_s2 - 3948.0).abs() < 1.0, "{g:?}");
    assert!((g.kd_per_s - 126.0).abs() < 1.0, "{g:?}");
    assert_eq!(g.ki_per_s3, 0.0);
    // Critical damping: K_D² = 4·K_P.
    assert!((g.kd_per_s * g.kd_per_s - 4.0 * g.kp_per_s2).abs() < 1e-9);
}

#[test]
fn command_is_total_inertia_times_pd_plus_gravity_plus_friction() {
    // The bench joint (J_l 0.05, B 0.25) with a 1 kg payload at 0.3 m, in a vertical plane.
    let joint = SingleJoint {
        payload_kg: 1.0,
        gravity_m_s2: 9.81,
        ..bench_joint()
    };
    let gains = Gains {
        kp_per_s2: 400.0,
        kd_per_s: 40.0,
        ki_per_s3: 0.0,
    };
    let mut c = controller::<1>(gains, Compensation::Observer, None);
    let reference = Reference {
        q_rad: Vector1::new(0.52),
        qd_rad_s: Vector1::new(0.3),
        qdd_rad_s2: Vector1::new(-2.0),
    };
    let (q, qd) = (0.5, 0.1);
    let out = c
        .update(
            &joint,
            &reference,
            &Vector1::new(q),
            &Vector1::new(qd),
            &Vector1::new(1.5),
            PERIOD_S,
        )
        .unwrap();
    let inertia = 0.05 + 1.0 * 0.09 + 0.25;
    let gravity = (1.0 * 0.15 + 1.0 * 0.3) * 9.81 * q.sin();
    let tau = inertia * (-2.0 + 40.0 * 0.2 + 400.0 * 0.02) + gravity + 1.5;
    assert!((out.tau_cmd_nm[0] - tau).abs() < 1e-12);
    // Well inside the limit: the commanded link torque is τ_cmd itself, not a drive unit.
    assert!(tau.abs() < TORQUE_LIMIT_NM);
    assert!((out.torque_nm[0] - tau).abs() < 1e-12);
    assert_eq!(out.saturated, [false]);
    assert_eq!(out.tau_comp_nm[0], 1.5);
}

#[test]
fn compensation_modes_pick_their_friction_term() {
    let gains = Gains::critically_damped(10.0);
    let estimate = Vector1::new(1.7);
    let reference = Reference {
        q_rad: Vector1::new(0.0),
        qd_rad_s: Vector1::new(-0.004),
        qdd_rad_s2: Vector1::new(0.0),
    };
    let none = controller::<1>(gains, Compensation::None, Some([FRICTION]));
    assert_eq!(none.friction_compensation_nm(&estimate, &reference)[0], 0.0);
    let observer = controller::<1>(gains, Compensation::Observer, None);
    assert_eq!(
        observer.friction_compensation_nm(&estimate, &reference)[0],
        1.7
    );
    let model = controller::<1>(gains, Compensation::Model, Some([FRICTION]));
    // Evaluated at the desired velocity, −0.004 rad/s: F_c·tanh(−0.4) + F_v·(−0.004).
    let expected = 2.5 * (-0.4_f64).tanh() - 0.004;
    let got = model.friction_compensation_nm(&estimate, &reference)[0];
    assert!((got - expected).abs() < 1e-12, "{got} vs {expected}");
    assert_eq!(model.compensation(), Compensation::Model);
    assert_eq!(model.friction_model(), Some(&[FRICTION]));
    assert_eq!(observer.friction_model(), None);

    // Whatever the term, update adds exactly it to the command.
    let mut c = controller::<1>(gains, Compensation::Observer, None);
    let run = |c: &mut InverseDynamicsController<1>, comp: f64| {
        c.update(
            &bench_joint(),
            &reference,
            &Vector1::new(0.001),
            &Vector1::new(0.0),
            &Vector1::new(comp),
            PERIOD_S,
        )
        .unwrap()
        .tau_cmd_nm[0]
    };
    let without = run(&mut c, 0.0);
    assert!((run(&mut c, got) - without - got).abs() < 1e-12);
}

#[test]
fn model_with_observer_adds_the_residual_to_the_model_and_shows_the_observer_the_rest() {
    let gains = Gains::critically_damped(10.0);
    let reference = Reference {
        q_rad: Vector1::new(0.0),
        qd_rad_s: Vector1::new(0.5),
        qdd_rad_s2: Vector1::new(0.0),
    };
    let c = controller::<1>(gains, Compensation::ModelObserver, Some([FRICTION]));
    assert_eq!(c.compensation(), Compensation::ModelObserver);
    assert_eq!(c.friction_model(), Some(&[FRICTION]));
    let f_d = FRICTION.torque_nm(0.5);
    let residual = Vector1::new(0.3);
    // The command: the model at the desired velocity plus the residual.
    let got = c.friction_compensation_nm(&residual, &reference)[0];
    assert!((got - (f_d + 0.3)).abs() < 1e-12, "{got}");
    // The observer sees the motor torque less the model at the measured velocity, and its
    // estimate stands for that much more friction.
    let qd = Vector1::new(0.45);
    let f_m = FRICTION.torque_nm(0.45);
    let seen = c.observer_torque_nm(&Vector1::new(4.0), &qd)[0];
    assert!((seen - (4.0 - f_m)).abs() < 1e-12, "{seen}");
    let total = c.total_friction_estimate_nm(&residual, &qd)[0];
    assert!((total - (f_m + 0.3)).abs() < 1e-12, "{total}");
    // Without a model it is refused by name.
    let err = InverseDynamicsController::<1>::new(
        [gains],
        Vector1::new(TORQUE_LIMIT_NM),
        Compensation::ModelObserver,
        None,
    )
    .unwrap_err();
    assert!(err.to_string().contains("model+observer"), "{err}");
    // The other modes show the observer the motor torque itself.
    let observer = controller::<1>(gains, Compensation::Observer, None);
    assert_eq!(observer.observer_torque_nm(&Vector1::new(4.0), &qd)[0], 4.0);
    assert_eq!(observer.total_friction_estimate_nm(&residual, &qd)[0], 0.3);
}

#[test]
fn set_compensation_switches_the_term_and_keeps_the_integral() {
    let gains = Gains {
        ki_per_s3: 100.0,
        ..Gains::critically_damped(10.0)
    };
    let mut c = controller::<1>(gains, Compensation::Observer, None);
    let reference = Reference {
        qd_rad_s: Vector1::new(0.3),
        ..Reference::hold(Vector1::new(0.01))
    };
    let estimate = Vector1::new(1.7);
    for _ in 0..5 {
        c.update(
            &bench_joint(),
            &reference,
            &Vector1::zeros(),
            &Vector1::zeros(),
            &Vector1::zeros(),
            PERIOD_S,
        )
        .unwrap();
    }
    let integral = c.integral_rad_s()[0];
    assert!(integral > 0.0);

    // `model` without a model, or with an invalid one, is refused and changes nothing.
    assert_eq!(
        c.set_compensation(Compensation::Model, None),
        Err(ControllerError::MissingFrictionModel(Compensation::Model))
    );
    let bad_model = CoulombViscous::new(f64::NAN, 1.0);
    assert!(matches!(
        c.set_compensation(Compensation::Model, Some([bad_model])),
        Err(ControllerError::InvalidFrictionModel { joint: 0, .. })
    ));
    assert_eq!(c.compensation(), Compensation::Observer);
    assert_eq!(c.friction_compensation_nm(&estimate, &reference)[0], 1.7);

    // Observer → model: the term is the model at the desired velocity; the integral is kept.
    c.set_compensation(Compensation::Model, Some([FRICTION]))
        .unwrap();
    assert_eq!(c.compensation(), Compensation::Model);
    assert_eq!(c.friction_model(), Some(&[FRICTION]));
    let got = c.friction_compensation_nm(&estimate, &reference)[0];
    assert!((got - FRICTION.torque_nm(0.3)).abs() < 1e-12, "{got}");
    assert_eq!(c.integral_rad_s()[0], integral);

    // Model → none.
    c.set_compensation(Compensation::None, None).unwrap();
    assert_eq!(c.compensation(), Compensation::None);
    assert_eq!(c.friction_model(), None);
    assert_eq!(c.friction_compensation_nm(&estimate, &reference)[0], 0.0);
    assert_eq!(c.integral_rad_s()[0], integral);
}

#[test]
fn torque_is_clamped_and_saturation_reported() {
    let mut c = controller::<2>(Gains::critically_damped(10.0), Compensation::None, None);
    let reference = Reference::hold(Vector2::new(5.0, -5.0));
    let out = c
        .update(
            &Planar2::default(),
            &reference,
            &Vector2::zeros(),
            &Vector2::zeros(),
            &Vector2::zeros(),
            PERIOD_S,
        )
        .unwrap();
    assert_eq!(out.saturated, [true, true]);
    assert_eq!(
        out.torque_nm,
        Vector2::new(TORQUE_LIMIT_NM, -TORQUE_LIMIT_NM)
    );
    // The request before the clamp is reported unchanged, beyond the limit.
    assert!(out.tau_cmd_nm[0] > TORQUE_LIMIT_NM && out.tau_cmd_nm[1] < -TORQUE_LIMIT_NM);
}

#[test]
fn integral_is_frozen_while_saturated_in_the_direction_of_the_error() {
    let gains = Gains {
        ki_per_s3: 1000.0,
        ..Gains::critically_damped(10.0)
    };
    let mut c = controller::<1>(gains, Compensation::None, None);
    let step_dt = |c: &mut InverseDynamicsController<1>, reference: &Reference<1>, dt_s: f64| {
        c.update(
            &bench_joint(),
            reference,
            &Vector1::zeros(),
            &Vector1::zeros(),
            &Vector1::zeros(),
            dt_s,
        )
        .unwrap()
    };
    let step = |c: &mut InverseDynamicsController<1>, reference: &Reference<1>| {
        step_dt(c, reference, PERIOD_S)
    };
    // Unsaturated: the integral grows by e·T per cycle.
    let small = Reference::hold(Vector1::new(0.01));
    for k in 1..=10 {
        assert_eq!(step(&mut c, &small).saturated, [false]);
        assert!((c.integral_rad_s()[0] - 0.01 * PERIOD_S * k as f64).abs() < 1e-15);
    }
    // It integrates over the measured time step: after a lost sample (dt = 2 T) by e·2T.
    let before = c.integral_rad_s()[0];
    assert_eq!(step_dt(&mut c, &small, 2.0 * PERIOD_S).saturated, [false]);
    assert!((c.integral_rad_s()[0] - before - 0.01 * 2.0 * PERIOD_S).abs() < 1e-15);
    let held = c.integral_rad_s()[0];
    // Saturated positive with a positive error: frozen.
    let far = Reference::hold(Vector1::new(10.0));
    for _ in 0..100 {
        assert_eq!(step(&mut c, &far).saturated, [true]);
        assert_eq!(c.integral_rad_s()[0], held);
    }
    // Saturated negative (a large velocity error) while the position error is positive:
    // integrating reduces the saturation, so the integral moves.
    let braking = Reference {
        qd_rad_s: Vector1::new(-500.0),
        ..small
    };
    let out = step(&mut c, &braking);
    assert_eq!(out.saturated, [true]);
    assert_eq!(out.torque_nm[0], -TORQUE_LIMIT_NM);
    assert!((c.integral_rad_s()[0] - held - 0.01 * PERIOD_S).abs() < 1e-15);
    c.reset();
    assert_eq!(c.integral_rad_s()[0], 0.0);
}

#[test]
fn bad_configuration_and_inputs_are_named_errors() {
    let gains = Gains::critically_damped(10.0);
    let limit = Vector1::new(TORQUE_LIMIT_NM);
    assert_eq!(
        InverseDynamicsController::new([gains], limit, Compensation::Model, None).unwrap_err(),
        ControllerError::MissingFrictionModel(Compensation::Model)
    );
    let negative = Gains {
        kd_per_s: -1.0,
        ..gains
    };
    let err =
        InverseDynamicsController::new([negative], limit, Compensation::None, None).unwrap_err();
    assert!(err.to_string().contains("kd_per_s"), "{err}");
    for bad_limit in [0.0, -90.0, f64::NAN, f64::INFINITY] {
        let err = InverseDynamicsController::new(
            [gains],
            Vector1::new(bad_limit),
            Compensation::None,
            None,
        )
        .unwrap_err();
        assert!(err.to_string().contains("torque_limit_nm"), "{err}");
    }
    // The error names the joint whose limit is bad.
    assert!(matches!(
        InverseDynamicsController::new(
            [gains; 2],
            Vector2::new(TORQUE_LIMIT_NM, 0.0),
            Compensation::None,
            None,
        ),
        Err(ControllerError::InvalidTorqueLimit { joint: 1, .. })
    ));
    let bad_model = CoulombViscous::new(f64::NAN, 1.0);
    let err = InverseDynamicsController::new([gains], limit, Compensation::None, Some([bad_model]))
        .unwrap_err();
    assert!(err.to_string().contains("coulomb_nm"), "{err}");

    let mut c = controller::<1>(
        Gains {
            ki_per_s3: 10.0,
            ..gains
        },
        Compensation::None,
        None,
    );
    let reference = Reference::hold(Vector1::new(0.1));
    let update = |c: &mut InverseDynamicsController<1>, qd: f64, dt_s: f64| {
        c.update(
            &bench_joint(),
            &reference,
            &Vector1::zeros(),
            &Vector1::new(qd),
            &Vector1::zeros(),
            dt_s,
        )
    };
    assert_eq!(
        update(&mut c, f64::NAN, PERIOD_S).unwrap_err(),
        ControllerError::NonFinite {
            what: "qd_rad_s",
            joint: 0
        }
    );
    for dt_s in [0.0, -PERIOD_S, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            update(&mut c, 0.0, dt_s),
            Err(ControllerError::InvalidPeriod { .. })
        ));
    }
    assert_eq!(c.integral_rad_s()[0], 0.0, "errors change no state");
}

#[test]
fn compensation_parses_prints_and_serialises() {
    for (text, mode) in [
        ("none", Compensation::None),
        ("observer", Compensation::Observer),
        ("model", Compensation::Model),
        ("model+observer", Compensation::ModelObserver),
    ] {
        assert_eq!(text.parse::<Compensation>().unwrap(), mode);
        assert_eq!(mode.to_string(), text);
        assert_eq!(serde_json::to_string(&mode).unwrap(), format!("\"{text}\""));
    }
    let err = "Observer".parse::<Compensation>().unwrap_err();
    assert!(err.to_string().contains("Observer"));
    let gains: Gains = toml::from_str("kp_per_s2 = 100.0\nkd_per_s = 20.0").unwrap();
    assert_eq!(gains.ki_per_s3, 0.0);
}

/// Closed loop on a simulated 1-DOF joint: the controller runs at 1 kHz; its link torque becomes
/// a q-axis current (as a drive session turns it, default drive units) that the drive holds
/// while the plant is integrated at 20 kHz. `friction_term` chooses what the controller
/// adds (given the true friction at the sampled velocity and the reference). Returns the RMS
/// position error after the first second.
fn track_sine_1dof(friction_term: impl Fn(f64, &Reference<1>) -> f64) -> f64 {
    let joint = bench_joint();
    let units = DriveUnits::default();
    let mut c = controller::<1>(Gains::critically_damped(10.0), Compensation::Observer, None);
    let sine = Trajectory::Sine {
        amplitude_rad: 0.5,
        frequency_hz: 1.0,
    };
    // Start on the reference at the first sample (the sinusoid starts with its full speed).
    let start = sine.reference(PERIOD_S);
    let (mut q, mut qd) = (start.q_rad[0], start.qd_rad_s[0]);
    let substeps = 20;
    let h_s = PERIOD_S / substeps as f64;
    let mut sq_sum = 0.0;
    let mut count = 0;
    for k in 1..=3000 {
        let t_s = k as f64 * PERIOD_S;
        let reference = sine.reference(t_s);
        if t_s >= 1.0 {
            sq_sum += (reference.q_rad[0] - q) * (reference.q_rad[0] - q);
            count += 1;
        }
        let tau_f = friction_term(qd, &reference);
        let out = c
            .update(
                &joint,
                &reference,
                &Vector1::new(q),
                &Vector1::new(qd),
                &Vector1::new(tau_f),
                PERIOD_S,
            )
            .unwrap();
        assert_eq!(out.saturated, [false]);
        let iq_a = units.current_for_link_torque_a(out.torque_nm[0]);
        let tau_m = units.link_torque_from_current_nm(iq_a);
        for _ in 0..substeps {
            let acc = (tau_m - FRICTION.torque_nm(qd)) / joint.total_inertia_kg_m2();
            q += h_s * qd;
            qd += h_s * acc;
        }
    }
    (sq_sum / count as f64).sqrt()
}

#[test]
fn exact_model_and_friction_track_a_sine_with_tiny_error() {
    let exact = track_sine_1dof(|qd, _| FRICTION.torque_nm(qd));
    let none = track_sine_1dof(|_, _| 0.0);
    let model_at_reference = track_sine_1dof(|_, r| FRICTION.torque_nm(r.qd_rad_s[0]));
    assert!(exact < 1e-4, "exact compensation: RMS error {exact} rad");
    // Uncompensated, 2.5 N·m of Coulomb friction against K_P·M̂ ≈ 1200 N·m/rad.
    assert!(none > 1e-3, "no compensation: RMS error {none} rad");
    assert!(exact < none / 50.0);
    assert!(model_at_reference < none / 10.0, "{model_at_reference}");
}

/// The 2-DOF arm in a vertical plane with friction on both joints, tracking sinusoids with
/// the exact model and exact friction compensation; RK4 plant driven with the controller's link
/// torque directly, `M̂⁻¹` used by the plant only.
#[test]
fn exact_model_tracks_the_2dof_arm() {
    let arm = Planar2::default();
    let friction = |qd: &Vector2<f64>| {
        Vector2::new(FRICTION.torque_nm(qd[0]), 0.5 * FRICTION.torque_nm(qd[1]))
    };
    let accel = |q: &Vector2<f64>, qd: &Vector2<f64>, tau: &Vector2<f64>| {
        let rhs = tau - arm.coriolis_matrix(q, qd) * qd - arm.gravity_nm(q) - friction(qd);
        arm.total_inertia(q).try_inverse().unwrap() * rhs
    };
    let desired = |t: f64| {
        let w = std::f64::consts::TAU;
        Reference {
            q_rad: Vector2::new(0.5 * (w * t).sin(), 1.0 + 0.8 * (0.5 * w * t).sin()),
            qd_rad_s: Vector2::new(0.5 * w * (w * t).cos(), 0.4 * w * (0.5 * w * t).cos()),
            qdd_rad_s2: Vector2::new(
                -0.5 * w * w * (w * t).sin(),
                -0.2 * w * w * (0.5 * w * t).sin(),
            ),
        }
    };
    let mut c = controller::<2>(Gains::critically_damped(10.0), Compensation::Observer, None);
    let start = desired(0.0);
    let (mut q, mut qd) = (start.q_rad, start.qd_rad_s);
    let h_s = PERIOD_S / 10.0;
    let mut worst = 0.0_f64;
    for k in 0..3000 {
        let reference = desired(k as f64 * PERIOD_S);
        worst = worst.max((reference.q_rad - q).abs().max());
        let out = c
            .update(&arm, &reference, &q, &qd, &friction(&qd), PERIOD_S)
            .unwrap();
        assert_eq!(out.saturated, [false, false]);
        let tau = out.torque_nm;
        for _ in 0..10 {
            let a1 = accel(&q, &qd, &tau);
            let (q2, qd2) = (q + 0.5 * h_s * qd, qd + 0.5 * h_s * a1);
            let a2 = accel(&q2, &qd2, &tau);
            let (q3, qd3) = (q + 0.5 * h_s * qd2, qd + 0.5 * h_s * a2);
            let a3 = accel(&q3, &qd3, &tau);
            let (q4, qd4) = (q + h_s * qd3, qd + h_s * a3);
            let a4 = accel(&q4, &qd4, &tau);
            q += h_s / 6.0 * (qd + 2.0 * qd2 + 2.0 * qd3 + qd4);
            qd += h_s / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
        }
    }
    assert!(worst < 2e-4, "worst position error {worst} rad");
}
