//! Plant cost: one 50 µs sub-step and one 1 ms control period (20 sub-steps), sliding and stuck.

use std::hint::black_box;

use canjoint_sim::plant::{Planar2Config, Plant, PlantConfig};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};

/// A plant sliding at ≈ 1.5 rad/s (4 N·m) or held below stiction (2 N·m).
fn plant_at(torque_nm: f64) -> Plant {
    let mut plant = Plant::new(PlantConfig::default(), 1).expect("default config is valid");
    plant.set_current_command_a(torque_nm / 4.5);
    plant.step(2.0);
    plant
}

fn single_joint(c: &mut Criterion) {
    let mut group = c.benchmark_group("plant");
    group.throughput(Throughput::Elements(1));
    for (name, torque_nm) in [("sliding", 4.0), ("stuck", 2.0)] {
        let mut plant = plant_at(torque_nm);
        group.bench_function(format!("substep_50us_{name}"), |b| {
            b.iter(|| plant.step(black_box(50e-6)))
        });
        let mut plant = plant_at(torque_nm);
        group.bench_function(format!("period_1ms_{name}"), |b| {
            b.iter(|| {
                plant.step(black_box(1e-3));
                black_box(plant.sensors())
            })
        });
    }
    group.finish();
}

fn planar_arm(c: &mut Criterion) {
    let mut plant = Planar2Config::default()
        .plant(1)
        .expect("default config is valid");
    plant.set_current_command_a(0, 4.0);
    plant.set_current_command_a(1, 1.0);
    plant.step(0.5);
    c.bench_function("planar2/period_1ms", |b| {
        b.iter(|| {
            plant.step(black_box(1e-3));
            black_box(plant.truth(1))
        })
    });
}

fn urdf_arm(c: &mut Criterion) {
    use canjoint_dynamics::UrdfArm;
    use canjoint_sim::plant::{ArmJointConfig, ArmPlant, IntegrationConfig};
    let urdf = include_str!("../../gateway/arms/arm3.urdf");
    let model = UrdfArm::from_urdf_str(
        urdf,
        &["base_yaw", "shoulder", "elbow"],
        &[0.25; 3],
        [0.0, 0.0, -9.81],
    )
    .expect("the example arm parses");
    let mut plant = ArmPlant::new(
        std::sync::Arc::new(model),
        &[
            ArmJointConfig::default(),
            ArmJointConfig::default(),
            ArmJointConfig::default(),
        ],
        &IntegrationConfig::default(),
        1,
    )
    .expect("default joints are valid");
    plant.set_state(&[0.0, -1.5, 0.0], &[0.0; 3]).unwrap();
    for j in 0..3 {
        plant.set_current_command_a(j, 1.0);
    }
    plant.step(0.5);
    c.bench_function("arm3_urdf/period_1ms", |b| {
        b.iter(|| {
            plant.step(black_box(1e-3));
            black_box(plant.truth(2))
        })
    });
}

criterion_group!(benches, single_joint, planar_arm, urdf_arm);
criterion_main!(benches);
