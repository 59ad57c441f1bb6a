//! canjoint-gateway: drives robot joints over CAN, estimates their total friction with a
//! total-momentum virtual sensor and compensates it, as a long-running joint server that any
//! client can use.
//!
//! Layers, from the bottom (see `ARCHITECTURE.md` in the repository for the whole picture):
//! - the pure core, sans-IO (plain structs stepped with explicit time and measurements; no
//!   clocks, sockets or threads): [`model`] (rigid-body models), [`observer`] (the
//!   total-momentum friction observer, `r → +τ_f`), [`controller`] (inverse dynamics with
//!   `none | observer | model` compensation and a torque clamp), [`impedance`] (a virtual
//!   spring–damper with friction compensation), [`friction_model`] (the
//!   Coulomb + viscous baseline and its least-squares fit), [`trajectory`], [`metrics`];
//! - [`session`]: the drive protocols' state machines (ODrive CANSimple fw 0.6 and 0.5, MIT
//!   mode), also sans-IO: frames in, frames out, link-side SI units at their edge;
//! - [`server`]: the joint server — the deadline loop on its own thread, the safety
//!   supervisor, commands from clients, snapshots to subscribers, the safe stop;
//! - at the edge, thin adapters: [`bus`] (SocketCAN, socketcand, and with the `sim` feature
//!   the embedded simulated joint), [`record`] (CSV and candump writers off the control
//!   thread), [`probe`] (measurements no drive protocol carries);
//! - [`rig`], the composition root: from a resolved configuration and a bus spec to a
//!   running joint server (the bus opened, the firmware detected, the sessions and the
//!   server built); every front end opens its runs through it;
//! - clients: [`experiment`] (the paper's experiments on any bus).
//!
//! The `sim` feature (on by default) adds the embedded simulated joint (`--bus sim`); without
//! it the crate has no simulator code at all.
//!
//! # Example
//!
//! Estimating a constant 2 N·m friction on a 1-DOF joint that turns at a constant speed,
//! where the motor torque exactly balances friction:
//!
//! ```
//! use canjoint_gateway::model::SingleJoint;
//! use canjoint_gateway::observer::{MomentumObserver, ObserverInput};
//! use nalgebra::Vector1;
//!
//! let joint = SingleJoint {
//!     link_inertia_kg_m2: 0.05,
//!     rotor_inertia_kg_m2: 0.25,
//!     link_mass_kg: 1.0,
//!     link_com_m: 0.15,
//!     payload_kg: 0.0,
//!     payload_arm_m: 0.3,
//!     gravity_m_s2: 0.0,
//! };
//! let dt_s = 1e-3;
//! let mut observer = MomentumObserver::new(Vector1::new(100.0)).unwrap();
//! let vel_rad_s = 0.5;
//! for k in 0..100 {
//!     let input = ObserverInput {
//!         q_rad: Vector1::new(vel_rad_s * dt_s * k as f64),
//!         qd_rad_s: Vector1::new(vel_rad_s),
//!         theta_dot_rad_s: None,
//!         tau_m_nm: Vector1::new(2.0),
//!     };
//!     observer.update(&joint, &input, dt_s);
//! }
//! // After 100 ms = 10/K_μ the estimate has converged to the friction.
//! assert!((observer.estimate_nm()[0] - 2.0).abs() < 1e-3);
//! ```
//!
//! Embedding the joint server: see [`rig`], `examples/embed.rs` and [`server`].

#![deny(missing_docs)]

pub mod bus;
pub mod collision;
pub mod config;
pub mod controller;
pub mod experiment;
pub mod friction_model;
pub mod impedance;
mod interrupt;
pub mod metrics;
pub mod model;
pub mod observer;
pub mod probe;
mod rate_limit;
pub mod record;
pub mod rig;
pub mod server;
pub mod session;
pub mod trajectory;

pub use interrupt::{Interrupt, terminating_signals};
