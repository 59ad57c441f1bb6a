//! canjoint-gateway: drives robot joints over CAN and estimates and compensates their friction
//! with a total-momentum virtual sensor (design.md §1–§4).
//!
//! Everything in the control core is sans-IO: plain structs stepped with explicit time and
//! measurements, no clocks, sockets or threads, so virtual-time tests are fast and exact.
//!
//! Module map:
//! - [`units`]: drive-unit conversions (turns ↔ link rad, current ↔ link torque, `τ = η·N·K_t·i`).
//! - [`dynamics`]: the rigid-body models shared with the simulated plant (re-exported).
//! - [`observer`]: the total-momentum friction observer (`r → +τ_f`).
//! - [`controller`]: inverse-dynamics control with `none | observer | model` friction
//!   compensation, current clamp and anti-windup.
//! - [`friction_model`]: the Coulomb + viscous baseline model and its least-squares fit.
//! - [`trajectory`]: 1-DOF references: velocity steps, sinusoids, identification plateaus.
//! - [`metrics`]: the one definition of every experiment metric.
//!
//! At the edges, thin adapters:
//! - [`bus`]: one [`bus::Bus`] trait for the embedded sim (virtual time), SocketCAN and
//!   socketcand, chosen at run time from `--bus`; a candump recorder wraps any of them.
//! - [`session`]: ODrive and MIT drive sessions (sans-IO state machines), start-up, safe stop,
//!   faults, status.
//! - [`control`]: the deadline-driven control loop and its timing statistics.
//! - [`experiment`]: step, sine, tune, identify and compare on any bus; records, plots.
//! - [`config`]: the TOML configuration.
//!
//! # Example
//!
//! Estimating a constant 2 N·m friction on a 1-DOF joint that turns at a constant speed,
//! where the motor torque exactly balances friction:
//!
//! ```
//! use canjoint_gateway::dynamics::RigidBodyModel;
//! use canjoint_gateway::observer::{MomentumObserver, ObserverInput};
//! use nalgebra::{SMatrix, SVector, Vector1};
//!
//! /// A flywheel of 0.3 kg·m² link inertia and 0.25 kg·m² reflected rotor inertia.
//! struct Flywheel;
//! impl RigidBodyModel<1> for Flywheel {
//!     fn mass_matrix(&self, _q: &SVector<f64, 1>) -> SMatrix<f64, 1, 1> {
//!         SMatrix::<f64, 1, 1>::new(0.3)
//!     }
//!     fn coriolis_matrix(&self, _q: &SVector<f64, 1>, _qd: &SVector<f64, 1>) -> SMatrix<f64, 1, 1> {
//!         SMatrix::zeros()
//!     }
//!     fn gravity_nm(&self, _q: &SVector<f64, 1>) -> SVector<f64, 1> {
//!         SVector::zeros()
//!     }
//!     fn rotor_inertia(&self) -> SVector<f64, 1> {
//!         Vector1::new(0.25)
//!     }
//! }
//!
//! let period_s = 1e-3;
//! let mut observer = MomentumObserver::new(Vector1::new(100.0), period_s).unwrap();
//! let vel_rad_s = 0.5;
//! for k in 0..100 {
//!     let input = ObserverInput {
//!         q_rad: Vector1::new(vel_rad_s * period_s * k as f64),
//!         qd_rad_s: Vector1::new(vel_rad_s),
//!         theta_dot_rad_s: None,
//!         tau_m_nm: Vector1::new(2.0),
//!     };
//!     observer.update(&Flywheel, &input);
//! }
//! // After 100 ms = 10/K_μ the estimate has converged to the friction.
//! assert!((observer.estimate_nm()[0] - 2.0).abs() < 1e-3);
//! ```

pub mod bus;
pub mod config;
pub mod control;
pub mod controller;
pub mod experiment;
pub mod friction_model;
pub mod metrics;
pub mod observer;
pub mod session;
pub mod trajectory;
pub mod units;

/// Rigid-body models `M(q)`, `C(q, q̇)`, `g(q)`, `B` shared with the simulated plant.
pub mod dynamics {
    pub use canjoint_sim::dynamics::*;
}
