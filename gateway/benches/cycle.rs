//! Per-cycle compute of the control core: one observer update, the friction-compensation
//! pick and one controller update, for the 1-DOF bench joint (the observer alone, and the
//! model with the observer on its residual), the 1-DOF joint under impedance control, and
//! the 2-DOF planar arm.

use std::hint::black_box;

use canjoint_gateway::controller::{Compensation, Gains, InverseDynamicsController, Reference};
use canjoint_gateway::friction_model::CoulombViscous;
use canjoint_gateway::impedance::Impedance;
use canjoint_gateway::model::{Planar2, RigidBodyModel, SingleJoint, bench_joint};
use canjoint_gateway::observer::{MomentumObserver, ObserverInput};
use canjoint_gateway::session::DriveUnits;
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::SVector;

const PERIOD_S: f64 = 1e-3;

/// Observer and controller of `N` joints with the reference settings of the paper's experiments.
struct Cycle<const N: usize> {
    observer: MomentumObserver<N>,
    controller: InverseDynamicsController<N>,
    units: DriveUnits,
}

impl<const N: usize> Cycle<N> {
    fn new(compensation: Compensation) -> Self {
        Cycle {
            observer: MomentumObserver::new(SVector::repeat(100.0)).unwrap(),
            controller: InverseDynamicsController::new(
                [Gains::critically_damped(10.0); N],
                SVector::repeat(90.0),
                compensation,
                Some([CoulombViscous::new(2.5, 1.0); N]),
            )
            .unwrap(),
            units: DriveUnits::default(),
        }
    }

    /// One 1 kHz cycle: measured `q`, `q̇`, `i_q` in, torque command out.
    fn run<M: RigidBodyModel<N>>(
        &mut self,
        model: &M,
        reference: &Reference<N>,
        q_rad: &SVector<f64, N>,
        qd_rad_s: &SVector<f64, N>,
        iq_a: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        let tau_m_nm = iq_a.map(|i| self.units.link_torque_from_current_nm(i));
        let input = ObserverInput {
            q_rad: *q_rad,
            qd_rad_s: *qd_rad_s,
            theta_dot_rad_s: None,
            tau_m_nm: self.controller.observer_torque_nm(&tau_m_nm, qd_rad_s),
        };
        let estimate_nm = self.observer.update(model, &input, PERIOD_S);
        let friction_nm = self
            .controller
            .friction_compensation_nm(&estimate_nm, reference);
        self.controller
            .update(model, reference, q_rad, qd_rad_s, &friction_nm, PERIOD_S)
            .map(|out| out.torque_nm)
            .unwrap_or_else(|_| SVector::zeros())
    }

    /// One 1 kHz cycle under impedance control around `rest_rad`: the observer still runs
    /// (it is reported), the command is the spring–damper, the model's gravity and Coriolis
    /// torque and the friction model at the measured velocity, clamped.
    #[allow(clippy::too_many_arguments)]
    fn run_impedance<M: RigidBodyModel<N>>(
        &mut self,
        model: &M,
        law: &Impedance,
        friction: &CoulombViscous,
        rest_rad: &SVector<f64, N>,
        q_rad: &SVector<f64, N>,
        qd_rad_s: &SVector<f64, N>,
        iq_a: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        let tau_m_nm = iq_a.map(|i| self.units.link_torque_from_current_nm(i));
        let input = ObserverInput {
            q_rad: *q_rad,
            qd_rad_s: *qd_rad_s,
            theta_dot_rad_s: None,
            tau_m_nm,
        };
        black_box(self.observer.update(model, &input, PERIOD_S));
        let tau_cmd_nm = model.coriolis_matrix(q_rad, qd_rad_s) * qd_rad_s
            + model.gravity_nm(q_rad)
            + SVector::<f64, N>::from_fn(|j, _| {
                law.torque_nm(rest_rad[j], q_rad[j], qd_rad_s[j]) + friction.torque_nm(qd_rad_s[j])
            });
        self.controller
            .clamp(&tau_cmd_nm)
            .map(|(torque_nm, _)| torque_nm)
            .unwrap_or_else(|_| SVector::zeros())
    }
}

fn bench_cycles(c: &mut Criterion) {
    // The reference bench joint, vertical and with a 2 kg payload: every term of the model
    // is computed.
    let joint = SingleJoint {
        payload_kg: 2.0,
        gravity_m_s2: 9.81,
        ..bench_joint()
    };
    let reference1 = Reference {
        q_rad: SVector::from([0.3]),
        qd_rad_s: SVector::from([0.5]),
        qdd_rad_s2: SVector::from([0.0]),
    };
    let mut k = 0u32;
    for (name, compensation) in [
        ("cycle/single_joint", Compensation::Observer),
        (
            "cycle/single_joint_model_observer",
            Compensation::ModelObserver,
        ),
    ] {
        let mut cycle1 = Cycle::<1>::new(compensation);
        c.bench_function(name, |b| {
            b.iter(|| {
                k = k.wrapping_add(1);
                let q = SVector::from([0.3 + 1e-4 * f64::from(k % 100)]);
                cycle1.run(
                    &joint,
                    black_box(&reference1),
                    black_box(&q),
                    black_box(&SVector::from([0.49])),
                    black_box(&SVector::from([1.2])),
                )
            })
        });
    }

    let mut impedance = Cycle::<1>::new(Compensation::Model);
    let law = Impedance::new(20.0, 2.0).unwrap();
    let friction = CoulombViscous::new(2.5, 1.0);
    c.bench_function("cycle/single_joint_impedance", |b| {
        b.iter(|| {
            k = k.wrapping_add(1);
            let q = SVector::from([0.3 + 1e-4 * f64::from(k % 100)]);
            impedance.run_impedance(
                &joint,
                &law,
                &friction,
                black_box(&SVector::from([0.2])),
                black_box(&q),
                black_box(&SVector::from([0.49])),
                black_box(&SVector::from([1.2])),
            )
        })
    });

    let arm = Planar2::default();
    let mut cycle2 = Cycle::<2>::new(Compensation::Observer);
    let reference2 = Reference {
        q_rad: SVector::from([0.3, 1.0]),
        qd_rad_s: SVector::from([0.5, -0.2]),
        qdd_rad_s2: SVector::from([0.1, 0.0]),
    };
    c.bench_function("cycle/planar2", |b| {
        b.iter(|| {
            k = k.wrapping_add(1);
            let q = SVector::from([0.3 + 1e-4 * f64::from(k % 100), 1.0]);
            cycle2.run(
                &arm,
                black_box(&reference2),
                black_box(&q),
                black_box(&SVector::from([0.49, -0.21])),
                black_box(&SVector::from([1.2, 0.4])),
            )
        })
    });
}

criterion_group!(benches, bench_cycles);
criterion_main!(benches);
