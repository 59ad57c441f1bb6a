//! Plant physics and configuration: every test checks a number the physics fixes.

use std::f64::consts::TAU;

use canjoint_dynamics::RigidBodyModel;
use canjoint_sim::plant::{
    ConfigError, ContactConfig, ContactSide, ElasticConfig, FrictionConfig, LinkFrictionConfig,
    LuGreConfig, Planar2Config, Plant, PlantConfig, STANDARD_GRAVITY_M_S2, Truth,
};
use nalgebra::Vector2;

const DT_S: f64 = 0.001;

fn frictionless() -> FrictionConfig {
    FrictionConfig {
        motor: LuGreConfig {
            coulomb_nm: 0.0,
            stiction_nm: 0.0,
            bristle_stiffness_nm_per_rad: 0.0,
            bristle_damping_nm_s_per_rad: 0.0,
            viscous_nm_s_per_rad: 0.0,
            ..LuGreConfig::default()
        },
        link: LinkFrictionConfig {
            coulomb_nm: 0.0,
            stiction_nm: 0.0,
            viscous_nm_s_per_rad: 0.0,
            load_coefficient: 0.0,
            ..LinkFrictionConfig::default()
        },
    }
}

/// Current giving `torque_nm` at the link.
fn current_for_a(config: &PlantConfig, torque_nm: f64) -> f64 {
    torque_nm / (config.motor.efficiency * config.joint.gear_ratio * config.motor.kt_nm_per_a)
}

fn run(plant: &mut Plant, duration_s: f64) {
    for _ in 0..(duration_s / DT_S).round() as usize {
        plant.step(DT_S);
    }
}

/// Sliding far above the Stribeck velocities: τ = F_cm + F_cl + μ_l·τ_load + (σ₂ + F_v)·v.
fn expected_sliding_velocity_rad_s(config: &PlantConfig, torque_nm: f64) -> f64 {
    let f = &config.friction;
    let coulomb_nm = f.motor.coulomb_nm
        + f.link.coulomb_nm
        + f.link.load_coefficient * config.friction_load_nm();
    (torque_nm - coulomb_nm) / (f.motor.viscous_nm_s_per_rad + f.link.viscous_nm_s_per_rad)
}

#[test]
fn torque_above_stiction_reaches_friction_balance_velocity() {
    let config = PlantConfig::default();
    let torque_nm = 5.0;
    let expected = expected_sliding_velocity_rad_s(&config, torque_nm);
    assert!((expected - 2.5).abs() < 1e-12);
    let mut plant = Plant::new(config.clone(), 1).unwrap();
    plant.set_current_command_a(current_for_a(&config, torque_nm));
    run(&mut plant, 5.0); // time constant (J_l + B)/F_v = 0.3 s
    let truth = plant.truth();
    assert!(
        (truth.qd_rad_s - expected).abs() < 1e-4,
        "v = {} rad/s, expected {expected}",
        truth.qd_rad_s
    );
    assert!((truth.tau_m_nm - torque_nm).abs() < 1e-9);
    assert!(
        (truth.tau_f_total_nm - torque_nm).abs() < 1e-4,
        "τ_f = {}",
        truth.tau_f_total_nm
    );
    // Split: LuGre F_c + σ₂v and link F_c + F_v·v.
    assert!((truth.tau_f_motor_nm - (1.0 + 0.4 * expected)).abs() < 1e-4);
    assert!((truth.tau_f_link_nm - (1.5 + 0.6 * expected)).abs() < 1e-4);
    // The drive's PLL agrees with the truth once settled (quantisation ±1 LSB per sub-step).
    let sensors = plant.sensors();
    assert!(
        (sensors.link_vel_rad_s - expected).abs() < 0.01 * expected,
        "PLL {}",
        sensors.link_vel_rad_s
    );
    assert!((sensors.motor_vel_rad_s - 50.0 * sensors.link_vel_rad_s).abs() < 1e-9);
}

#[test]
fn a_motor_weaker_than_its_drive_assumes_makes_less_torque_per_ampere() {
    // The drive converts 5 N·m into current with the datasheet's K_t; a motor whose true
    // K_t is 10 % lower gives 4.5 N·m for it, and slides at that torque's balance velocity.
    let config = PlantConfig::default();
    let mut weak = config.clone();
    weak.motor.kt_true_factor = 0.9;
    assert_eq!(
        weak.torque_per_amp_nm_per_a(),
        config.torque_per_amp_nm_per_a()
    );
    let mut plant = Plant::new(weak.clone(), 1).unwrap();
    plant.set_current_command_a(current_for_a(&weak, 5.0));
    run(&mut plant, 5.0);
    let truth = plant.truth();
    assert!(
        (truth.tau_m_nm - 4.5).abs() < 1e-9,
        "τ_m = {}",
        truth.tau_m_nm
    );
    let expected = expected_sliding_velocity_rad_s(&weak, 4.5);
    assert!(
        (truth.qd_rad_s - expected).abs() < 1e-4,
        "v = {} rad/s, expected {expected}",
        truth.qd_rad_s
    );
}

#[test]
fn negative_torque_slides_the_other_way() {
    let config = PlantConfig::default();
    let mut plant = Plant::new(config.clone(), 1).unwrap();
    plant.set_current_command_a(current_for_a(&config, -4.0));
    run(&mut plant, 5.0);
    assert!(
        (plant.truth().qd_rad_s + 1.5).abs() < 1e-4,
        "{}",
        plant.truth().qd_rad_s
    );
}

fn assert_stays_stuck(config: PlantConfig, torque_nm: f64) {
    let presliding_rad =
        config.friction.motor.coulomb_nm / config.friction.motor.bristle_stiffness_nm_per_rad;
    let mut plant = Plant::new(config.clone(), 2).unwrap();
    plant.set_current_command_a(current_for_a(&config, torque_nm));
    let mut sign_changes = 0;
    let mut previous_qd = 0.0_f64;
    for k in 0..2000 {
        plant.step(DT_S);
        let qd = plant.truth().qd_rad_s;
        if k >= 1000 && qd.signum() != previous_qd.signum() {
            sign_changes += 1;
        }
        previous_qd = qd;
        assert!(
            qd.abs() < 0.05,
            "joint broke loose: q̇ = {qd} at {} s",
            plant.time_s()
        );
    }
    let truth = plant.truth();
    assert!(
        truth.q_rad.abs() < 3.0 * presliding_rad,
        "crept to q = {} rad (F_c/σ₀ = {presliding_rad})",
        truth.q_rad
    );
    assert!(
        sign_changes == 0,
        "velocity chattered: {sign_changes} sign changes in the last second"
    );
    assert!(truth.qd_rad_s.abs() < 1e-4, "q̇ = {}", truth.qd_rad_s);
    assert!(
        (truth.tau_f_total_nm - torque_nm).abs() < 1e-3,
        "stuck friction {} must balance the torque",
        truth.tau_f_total_nm
    );
}

#[test]
fn below_stiction_the_joint_stays_put() {
    // Total stiction 1.4 + 2.1 = 3.5 N·m: 80 % of it, both directions, and a small torque.
    assert_stays_stuck(PlantConfig::default(), 2.8);
    assert_stays_stuck(PlantConfig::default(), -2.8);
    assert_stays_stuck(PlantConfig::default(), 0.5);
}

#[test]
fn stiff_bristle_damping_does_not_chatter() {
    // σ₁·h/(J_l + B) ≈ 17 and 5: an explicit update of the σ₁ż term would diverge (limit 2).
    let mut config = PlantConfig::default();
    config.friction.motor.bristle_damping_nm_s_per_rad = 1.0e5;
    assert_stays_stuck(config.clone(), 2.8);
    // σ₁ is a presliding damper: above stiction it delays breakaway (creep at ≈ (τ − F_s)/σ₁)
    // but leaves the sliding balance alone.
    config.friction.motor.bristle_damping_nm_s_per_rad = 3.0e4;
    let mut plant = Plant::new(config.clone(), 3).unwrap();
    plant.set_current_command_a(current_for_a(&config, 5.0));
    run(&mut plant, 10.0);
    assert!(
        (plant.truth().qd_rad_s - 2.5).abs() < 1e-4,
        "{}",
        plant.truth().qd_rad_s
    );
}

#[test]
fn frictionless_coasting_conserves_kinetic_energy() {
    let config = PlantConfig {
        friction: frictionless(),
        ..PlantConfig::default()
    };
    let inertia = config.single_joint_model().total_inertia_kg_m2();
    let mut plant = Plant::new(config, 4).unwrap();
    plant.set_state(0.0, 2.0).unwrap();
    let energy0_j = 0.5 * inertia * 4.0;
    run(&mut plant, 10.0);
    let truth = plant.truth();
    let energy_j = 0.5 * inertia * truth.qd_rad_s.powi(2);
    assert!(
        ((energy_j - energy0_j) / energy0_j).abs() < 1e-6,
        "E {energy0_j} → {energy_j}"
    );
    assert!((truth.q_rad - 20.0).abs() < 1e-6, "q = {}", truth.q_rad);
}

#[test]
fn frictionless_pendulum_conserves_energy() {
    let mut config = PlantConfig {
        friction: frictionless(),
        ..PlantConfig::default()
    };
    config.joint.gravity_m_s2 = 9.81;
    config.joint.payload_kg = 1.0;
    let model = config.single_joint_model();
    let energy = |t: &Truth| {
        0.5 * model.total_inertia_kg_m2() * t.qd_rad_s.powi(2) + model.potential_energy_j(t.q_rad)
    };
    let mut plant = Plant::new(config, 5).unwrap();
    plant.set_state(1.0, 0.0).unwrap();
    let energy0_j = energy(&plant.truth());
    let swing_j = energy0_j - model.potential_energy_j(0.0);
    let mut worst = 0.0_f64;
    for _ in 0..10_000 {
        plant.step(DT_S);
        worst = worst.max((energy(&plant.truth()) - energy0_j).abs() / swing_j);
    }
    // Symplectic Euler: bounded O(h·ω) error, no drift.
    assert!(worst < 1e-4, "energy error {worst} of the swing energy");
}

#[test]
fn planar_arm_conserves_total_energy_without_friction() {
    let mut config = Planar2Config::default();
    for joint in &mut config.joints {
        joint.friction = frictionless();
    }
    let arm = config.arm;
    let energy = |q: [f64; 2], qd: [f64; 2]| {
        let (q, qd) = (Vector2::from(q), Vector2::from(qd));
        0.5 * (qd.transpose() * arm.total_inertia(&q) * qd)[0] + arm.potential_energy_j(&q)
    };
    let mut plant = config.plant(6).unwrap();
    plant.set_state(&[-0.3, 0.8], &[2.0, -3.0]).unwrap();
    let energy0_j = energy([-0.3, 0.8], [2.0, -3.0]);
    let kinetic0_j = energy0_j - arm.potential_energy_j(&Vector2::new(-0.3, 0.8));
    let mut worst = 0.0_f64;
    for _ in 0..10_000 {
        plant.step(DT_S);
        let (t0, t1) = (plant.truth(0), plant.truth(1));
        let (q, qd) = ([t0.q_rad, t1.q_rad], [t0.qd_rad_s, t1.qd_rad_s]);
        worst = worst.max((energy(q, qd) - energy0_j).abs() / kinetic0_j);
    }
    assert!(
        worst < 2e-3,
        "energy error {worst} of the initial kinetic energy over 10 s"
    );
}

#[test]
fn planar_arm_friction_balances_torque_at_steady_velocity() {
    // Horizontal arm, elbow held by its own friction: the shoulder slides at the balance velocity.
    let mut config = Planar2Config::default();
    config.arm.gravity_m_s2 = 0.0;
    let k = 0.9 * 50.0 * 0.1;
    let mut plant = config.plant(7).unwrap();
    plant.set_current_command_a(0, 5.0 / k);
    for _ in 0..8000 {
        plant.step(DT_S);
    }
    let (shoulder, elbow) = (plant.truth(0), plant.truth(1));
    // The elbow feels the shoulder's centrifugal and Coriolis torques but they stay below its stiction.
    assert!(elbow.qd_rad_s.abs() < 1e-3, "elbow {}", elbow.qd_rad_s);
    assert!(
        (shoulder.qd_rad_s - 2.5).abs() < 1e-3,
        "shoulder {}",
        shoulder.qd_rad_s
    );
    assert!((shoulder.tau_f_total_nm - 5.0).abs() < 1e-3);
}

#[test]
fn payload_scales_inertia() {
    let mut config = PlantConfig {
        friction: frictionless(),
        ..PlantConfig::default()
    };
    config.motor.current_loop_tau_s = 0.0;
    let torque_nm = 4.5;
    let acceleration = |payload_kg: f64| {
        let mut plant = Plant::new(config.clone(), 8).unwrap();
        plant.set_payload_kg(payload_kg).unwrap();
        plant.set_current_command_a(current_for_a(&config, torque_nm));
        run(&mut plant, 0.1);
        plant.truth().qd_rad_s / 0.1
    };
    let a0 = acceleration(0.0);
    let a2 = acceleration(2.0);
    assert!((a0 - torque_nm / 0.30).abs() < 1e-9 * a0, "a0 = {a0}");
    assert!(
        (a2 - torque_nm / (0.30 + 2.0 * 0.09)).abs() < 1e-9 * a2,
        "a2 = {a2}"
    );
    assert!((a0 / a2 - 0.48 / 0.30).abs() < 1e-9);
}

#[test]
fn payload_raises_link_friction_by_load_coefficient_times_weight_moment() {
    let config = PlantConfig::default();
    let torque_nm = 5.0;
    let mut plant = Plant::new(config.clone(), 9).unwrap();
    plant.set_current_command_a(current_for_a(&config, torque_nm));
    run(&mut plant, 5.0);
    let without = plant.truth();
    plant.set_payload_kg(2.0).unwrap();
    run(&mut plant, 8.0); // time constant 0.48 s with the payload
    let with = plant.truth();
    let extra_nm = config.friction.link.load_coefficient * 2.0 * STANDARD_GRAVITY_M_S2 * 0.3;
    assert!((extra_nm - 0.294).abs() < 1e-3);
    // Friction above its velocity-proportional part: F_c,total (+ μ_l·τ_load).
    let dry = |t: &Truth| t.tau_f_total_nm - 1.0 * t.qd_rad_s;
    assert!((dry(&without) - 2.5).abs() < 1e-4, "{}", dry(&without));
    assert!((dry(&with) - 2.5 - extra_nm).abs() < 1e-4, "{}", dry(&with));
    assert!((with.qd_rad_s - (without.qd_rad_s - extra_nm)).abs() < 1e-4);
    assert_eq!(with.payload_kg, 2.0);
    assert!(
        matches!(plant.set_payload_kg(-1.0), Err(ConfigError::Invalid { key, .. }) if key == "joint.payload_kg")
    );
    assert!(plant.set_payload_kg(f64::NAN).is_err());
}

#[test]
fn viscous_friction_drifts_with_temperature() {
    let mut config = PlantConfig::default();
    config.friction.link.viscous_temperature_coefficient_per_k = -0.01;
    config.thermal.motor_thermal_time_constant_s = 1.0; // fast, for the test
    let mut plant = Plant::new(config.clone(), 10).unwrap();
    plant.set_current_command_a(current_for_a(&config, 4.0));
    run(&mut plant, 10.0);
    let s = plant.sensors();
    let t = plant.truth();
    let rise_k = s.motor_temperature_c - 25.0;
    // Steady: friction power ≈ τ·v, copper 1.5·R·i², R_th = 1.5 K/W.
    let heat_w = 4.0 * t.qd_rad_s + 1.5 * 0.05 * t.iq_a.powi(2);
    assert!(
        (rise_k - 1.5 * heat_w).abs() < 0.02 * rise_k,
        "ΔT = {rise_k} K for {heat_w} W"
    );
    let viscous = 0.4 + 0.6 * (1.0 - 0.01 * rise_k);
    assert!(rise_k > 5.0, "ΔT = {rise_k} K");
    let expected_v = (4.0 - 2.5) / viscous;
    assert!(
        (t.qd_rad_s - expected_v).abs() < 1e-3 * expected_v,
        "v {} vs {expected_v}",
        t.qd_rad_s
    );
    assert!(s.fet_temperature_c > 25.0 && s.bus_current_a > 0.0);
}

#[test]
fn elastic_joint_slides_with_spring_deflection_carrying_link_friction() {
    let elastic = ElasticConfig::default();
    let config = PlantConfig {
        elastic: Some(elastic.clone()),
        ..PlantConfig::default()
    };
    let mut plant = Plant::new(config.clone(), 11).unwrap();
    plant.set_current_command_a(current_for_a(&config, 5.0));
    run(&mut plant, 5.0);
    let t = plant.truth();
    assert!(
        (t.qd_rad_s - 2.5).abs() < 1e-4 && (t.theta_dot_rad_s - 2.5).abs() < 1e-4,
        "{t:?}"
    );
    // The spring carries the link friction (+ damper at zero relative velocity).
    let deflection_rad = (1.5 + 0.6 * 2.5) / elastic.stiffness_nm_per_rad;
    assert!(((t.theta_rad - t.q_rad) - deflection_rad).abs() < 1e-3 * deflection_rad);
    let s = plant.sensors();
    let link_lsb = TAU / 2f64.powi(19);
    assert!((s.link_pos_rad - t.q_rad).abs() <= link_lsb);
    assert!((s.motor_pos_rad / 50.0 - t.theta_rad).abs() <= TAU / 2f64.powi(14) / 50.0);
    assert!((s.link_vel_rad_s - 2.5).abs() < 0.01);
}

#[test]
fn encoder_reading_is_quantised_to_its_bits() {
    let config = PlantConfig::default();
    let lsb_rad = TAU / 2f64.powi(14);
    let mut plant = Plant::new(config.clone(), 12).unwrap();
    plant.set_current_command_a(current_for_a(&config, 4.0));
    for _ in 0..500 {
        plant.step(DT_S);
        let s = plant.sensors();
        let motor_rad = 50.0 * plant.truth().theta_rad;
        let counts = s.motor_pos_rad / lsb_rad;
        assert!(
            (counts - counts.round()).abs() < 1e-6,
            "not on the count grid: {counts}"
        );
        assert!(motor_rad - s.motor_pos_rad >= 0.0 && motor_rad - s.motor_pos_rad < lsb_rad);
        assert_eq!(s.link_pos_rad, s.motor_pos_rad / 50.0);
    }
}

#[test]
fn current_loop_lags_and_saturates() {
    let config = PlantConfig::default();
    let mut plant = Plant::new(config, 13).unwrap();
    plant.set_current_command_a(50.0);
    plant.step(2.0e-4); // one time constant
    let t = plant.truth();
    assert!(
        (t.iq_a - 20.0 * (1.0 - (-1.0f64).exp())).abs() < 1e-9,
        "{}",
        t.iq_a
    );
    assert_eq!(plant.sensors().iq_setpoint_a, 20.0);
    plant.set_current_command_a(f64::NAN);
    assert_eq!(plant.sensors().iq_setpoint_a, 0.0);
}

#[test]
fn current_noise_has_configured_spread() {
    let config = PlantConfig::default();
    let mut plant = Plant::new(config, 14).unwrap();
    let samples: Vec<f64> = (0..20_000)
        .map(|_| {
            plant.step(DT_S);
            plant.sensors().iq_measured_a - plant.truth().iq_a
        })
        .collect();
    let mean = samples.iter().sum::<f64>() / samples.len() as f64;
    let std =
        (samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / samples.len() as f64).sqrt();
    assert!(
        mean.abs() < 0.002 && (std - 0.05).abs() < 0.002,
        "mean {mean}, std {std}"
    );
}

fn sensor_stream(seed: u64) -> Vec<canjoint_sim::plant::Sensors> {
    let mut plant = Plant::new(PlantConfig::default(), seed).unwrap();
    (0..2000)
        .map(|k| {
            plant.set_current_command_a(1.5 * (k as f64 * 0.005).sin());
            plant.step(DT_S);
            plant.sensors()
        })
        .collect()
}

#[test]
fn same_seed_same_stream_different_seed_different_noise() {
    let a = sensor_stream(42);
    assert_eq!(a, sensor_stream(42));
    let b = sensor_stream(43);
    assert!(
        a.iter()
            .zip(&b)
            .all(|(x, y)| x.motor_pos_rad == y.motor_pos_rad),
        "noise must not move the joint"
    );
    assert!(
        a.iter()
            .zip(&b)
            .filter(|(x, y)| x.iq_measured_a != y.iq_measured_a)
            .count()
            > 1900
    );
}

#[test]
fn time_carries_the_remainder_exactly() {
    let mut config = PlantConfig::default();
    config.sensors.current_noise_std_a = 0.0;
    let mut a = Plant::new(config.clone(), 15).unwrap();
    let mut b = Plant::new(config.clone(), 15).unwrap();
    let mut c = Plant::new(config, 15).unwrap();
    for plant in [&mut a, &mut b, &mut c] {
        plant.set_current_command_a(1.0);
    }
    for _ in 0..1000 {
        a.step(0.001);
    }
    assert!((a.time_s() - 1.0).abs() < 1e-9, "t = {}", a.time_s());
    // Steps that are no multiple of the 50 µs sub-step land on the same grid.
    let dt_s: f64 = 7.3e-5;
    let whole = (1.0 / dt_s).floor() as usize;
    for _ in 0..whole {
        b.step(dt_s);
    }
    b.step(1.0 - whole as f64 * dt_s);
    assert!((b.time_s() - 1.0).abs() < 1e-9, "t = {}", b.time_s());
    assert_eq!(a.truth().q_rad, b.truth().q_rad);
    c.step(1.0);
    assert_eq!(a.truth().qd_rad_s, c.truth().qd_rad_s);
    assert_eq!(c.truth().t_s, c.time_s());
}

#[test]
fn truth_csv_row_matches_header() {
    let mut plant = Plant::new(PlantConfig::default(), 16).unwrap();
    plant.set_current_command_a(2.0);
    plant.set_external_torque_nm(1.25);
    plant.step(0.01);
    let mut out = Vec::new();
    plant.truth().write_csv_row(&mut out).unwrap();
    let row = String::from_utf8(out).unwrap();
    assert!(row.ends_with('\n'));
    let fields: Vec<f64> = row
        .trim_end()
        .split(',')
        .map(|f| f.parse().unwrap())
        .collect();
    let header: Vec<&str> = Truth::CSV_HEADER.split(',').collect();
    assert_eq!(header.len(), fields.len());
    let t = plant.truth();
    assert_eq!(
        fields[header.iter().position(|h| *h == "tau_f_total_nm").unwrap()],
        t.tau_f_total_nm
    );
    assert_eq!(
        fields[header.iter().position(|h| *h == "t_s").unwrap()],
        t.t_s
    );
    assert_eq!(
        fields[header.iter().position(|h| *h == "tau_external_nm").unwrap()],
        1.25
    );
}

fn invalid_key(toml_text: &str) -> String {
    match PlantConfig::from_toml_str(toml_text) {
        Err(ConfigError::Invalid { key, .. }) => key,
        other => panic!("expected an Invalid error for {toml_text:?}, got {other:?}"),
    }
}

#[test]
fn example_toml_is_the_default() {
    let text = include_str!("../plant.example.toml");
    assert_eq!(
        PlantConfig::from_toml_str(text).unwrap(),
        PlantConfig::default()
    );
    assert_eq!(
        PlantConfig::from_toml_str("").unwrap(),
        PlantConfig::default()
    );
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("plant.example.toml");
    assert_eq!(PlantConfig::load(&path).unwrap(), PlantConfig::default());
    let elastic = PlantConfig::from_toml_str("[elastic]\nstiffness_nm_per_rad = 2000.0").unwrap();
    assert_eq!(elastic.elastic.unwrap().stiffness_nm_per_rad, 2000.0);
    let round_trip = toml::to_string(&PlantConfig::default()).unwrap();
    assert_eq!(
        PlantConfig::from_toml_str(&round_trip).unwrap(),
        PlantConfig::default()
    );
}

#[test]
fn bad_values_name_their_key() {
    assert_eq!(invalid_key("[joint]\ngear_ratio = 0.0"), "joint.gear_ratio");
    assert_eq!(invalid_key("[joint]\ngear_ratio = nan"), "joint.gear_ratio");
    assert_eq!(
        invalid_key("[joint]\nlink_inertia_kg_m2 = -0.1"),
        "joint.link_inertia_kg_m2"
    );
    assert_eq!(
        invalid_key("[motor]\nrotor_inertia_motor_kg_m2 = -1e-4"),
        "motor.rotor_inertia_motor_kg_m2"
    );
    assert_eq!(invalid_key("[motor]\nefficiency = 1.2"), "motor.efficiency");
    assert_eq!(
        invalid_key("[motor]\nkt_true_factor = 0.0"),
        "motor.kt_true_factor"
    );
    assert_eq!(invalid_key("[motor]\nefficiency = 0.0"), "motor.efficiency");
    assert_eq!(
        invalid_key("[friction.motor]\nstiction_nm = inf"),
        "friction.motor.stiction_nm"
    );
    assert_eq!(
        invalid_key("[friction.link]\ntanh_velocity_rad_s = 0.0"),
        "friction.link.tanh_velocity_rad_s"
    );
    assert_eq!(
        invalid_key("[sensors]\nencoder_bits = 0"),
        "sensors.encoder_bits"
    );
    assert_eq!(
        invalid_key("[integration]\nrate_hz = -1.0"),
        "integration.rate_hz"
    );
    for rate_hz in ["1e9", "100001.0", "999.0", "nan"] {
        let message = PlantConfig::from_toml_str(&format!("[integration]\nrate_hz = {rate_hz}"))
            .unwrap_err()
            .to_string();
        assert!(
            message.contains("integration.rate_hz")
                && message.contains("must be 1000 to 100000 Hz"),
            "{rate_hz}: {message}"
        );
    }
    for rate_hz in [1e3, 1e5] {
        let mut config = PlantConfig::default();
        config.integration.rate_hz = Some(rate_hz);
        assert!(config.validate().is_ok(), "{rate_hz}");
    }
    assert_eq!(
        invalid_key("[elastic]\nstiffness_nm_per_rad = 1e9"),
        "elastic.stiffness_nm_per_rad"
    );
    let message = PlantConfig::from_toml_str("[joint]\ngear_ratio = 0.0")
        .unwrap_err()
        .to_string();
    assert!(
        message.contains("joint.gear_ratio") && message.contains('0'),
        "{message}"
    );
    let mut config = PlantConfig::default();
    config.joint.link_inertia_kg_m2 = f64::NAN;
    assert!(
        matches!(Plant::new(config, 0), Err(ConfigError::Invalid { key, .. }) if key == "joint.link_inertia_kg_m2")
    );
}

#[test]
fn unknown_keys_and_bad_files_are_rejected() {
    for text in [
        "[joint]\ngear = 50.0",
        "[jiont]\ngear_ratio = 50.0",
        "[friction.motor]\nfriction = 1.0",
        "[joint]\ngear_ratio = \"fifty\"",
    ] {
        let err = PlantConfig::from_toml_str(text).unwrap_err();
        assert!(
            matches!(err, ConfigError::Parse { .. }),
            "{text:?} gave {err:?}"
        );
    }
    let message = PlantConfig::from_toml_str("[joint]\ngear = 50.0")
        .unwrap_err()
        .to_string();
    assert!(message.contains("gear"), "{message}");
    let missing = std::path::Path::new("/nonexistent/plant.toml");
    let message = PlantConfig::load(missing).unwrap_err().to_string();
    assert!(message.contains("/nonexistent/plant.toml"), "{message}");
}

#[test]
fn planar_config_errors_name_the_joint() {
    let mut config = Planar2Config::default();
    config.joints[1].friction.link.coulomb_nm = -1.0;
    assert!(
        matches!(config.plant(0), Err(ConfigError::Invalid { key, .. }) if key == "joints[1].friction.link.coulomb_nm")
    );
    let mut config = Planar2Config::default();
    config.arm.m2_kg = f64::NAN;
    assert!(
        matches!(config.validate(), Err(ConfigError::Invalid { key, .. }) if key == "arm.m2_kg")
    );
    let mut config = Planar2Config::default();
    config.arm.m1_kg = -0.5;
    let message = config.validate().unwrap_err().to_string();
    assert_eq!(
        message,
        "invalid arm.m1_kg = -0.5: must be a finite number ≥ 0"
    );
    let mut config = Planar2Config::default();
    config.integration.rate_hz = Some(1e9);
    assert!(
        matches!(config.plant(0), Err(ConfigError::Invalid { key, value, .. }) if key == "integration.rate_hz" && value == "1000000000")
    );
}

#[test]
fn a_wall_pushes_back_with_penetration_times_stiffness_and_shows_as_external_torque() {
    let (wall_rad, k, d, push_nm) = (0.2, 2000.0, 30.0, 20.0);
    for side in [ContactSide::Above, ContactSide::Below] {
        let sign = if side == ContactSide::Above {
            1.0
        } else {
            -1.0
        };
        let config = PlantConfig {
            friction: frictionless(),
            contact: Some(ContactConfig {
                wall_rad: sign * wall_rad,
                side,
                stiffness_nm_per_rad: k,
                damping_nm_s_per_rad: d,
            }),
            ..PlantConfig::default()
        };
        let mut plant = Plant::new(config, 1).unwrap();
        plant.set_external_torque_nm(sign * push_nm);
        let mut touched = false;
        for _ in 0..3000 {
            plant.step(DT_S);
            let t = plant.truth();
            let penetration_rad = sign * (t.q_rad - sign * wall_rad);
            if penetration_rad <= 0.0 {
                // Out of the wall (before it, or bounced off): only the push acts.
                assert_eq!(t.tau_external_nm, sign * push_nm, "{side:?}: {t:?}");
            } else {
                touched = true;
            }
        }
        let t = plant.truth();
        // At rest against the wall the push and the wall's spring cancel: k·penetration = push.
        let penetration_rad = sign * (t.q_rad - sign * wall_rad);
        assert!(touched && t.qd_rad_s.abs() < 1e-6, "{side:?}: {t:?}");
        assert!(
            (k * penetration_rad - push_nm).abs() < 1e-6,
            "{side:?}: {penetration_rad} rad into the wall"
        );
        assert!(t.tau_external_nm.abs() < 1e-6, "{side:?}: {t:?}");
    }
}

#[test]
fn a_wall_too_stiff_for_the_sub_step_is_refused_naming_it() {
    let text = "[contact]\nwall_rad = 0.5\nstiffness_nm_per_rad = 1e8\n";
    let e = PlantConfig::from_toml_str(text).unwrap_err().to_string();
    assert!(
        e.contains("contact.stiffness_nm_per_rad = 100000000"),
        "{e}"
    );
    let e = PlantConfig::from_toml_str("[contact]\nwall_rad = 0.5\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("stiffness_nm_per_rad"), "{e}");
    let e = PlantConfig::from_toml_str(
        "[contact]\nwall_rad = 0.5\nstiffness_nm_per_rad = 100.0\nside = \"left\"\n",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("left"), "{e}");
    let wall = PlantConfig::from_toml_str(
        "[contact]\nwall_rad = -0.5\nstiffness_nm_per_rad = 100.0\nside = \"below\"\n",
    )
    .unwrap();
    let contact = wall.contact.unwrap();
    assert_eq!(
        (contact.side, contact.damping_nm_s_per_rad),
        (ContactSide::Below, 0.0)
    );
}
