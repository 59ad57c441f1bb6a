//! The embedded simulated joint as the closed-loop tests use it, and their motions.

#![allow(dead_code)]

use canjoint_gateway::Interrupt;
use canjoint_gateway::bus::BusSpec;
use canjoint_gateway::config::GatewayConfig;
use canjoint_gateway::experiment::{LoopOwner, RunSpec};
use canjoint_gateway::rig::{Bench, Sends, Setup};
use canjoint_gateway::trajectory::Trajectory;
use canjoint_protocol::DriveProtocol;
use canjoint_protocol::odrive::Profile;

pub const ODRIVE: DriveProtocol = DriveProtocol::Odrive(Profile::Fw06);

/// Node 1 speaking `protocol` on the embedded sim, default configuration, virtual time.
pub fn bench(protocol: DriveProtocol) -> Bench {
    sim_bench(vec![1], protocol, GatewayConfig::default())
}

/// `nodes` speaking `protocol` (an arm's joints: their own) on the embedded sim with
/// `config`, virtual time, prepared as every run is.
pub fn sim_bench(nodes: Vec<u8>, protocol: DriveProtocol, config: GatewayConfig) -> Bench {
    Setup::new(
        BusSpec::Sim,
        protocol.into(),
        nodes,
        config,
        Interrupt::new(),
    )
    .prepare(Sends::Commands)
    .expect("the embedded sim's bench")
}

/// The paper's low-velocity sinusoid (peak 0.31 rad/s).
pub const LOW_SINE: Trajectory = Trajectory::Sine {
    amplitude_rad: 0.1,
    frequency_hz: 0.5,
};

/// The paper's high-velocity sinusoid (peak 3.1 rad/s).
pub const HIGH_SINE: Trajectory = Trajectory::Sine {
    amplitude_rad: 0.5,
    frequency_hz: 1.0,
};

/// A run of `trajectory` for `duration_s` with `owner` closing the loop, at `K_μ` = 100/s
/// without `K_μ` scheduling, the payload the bench's.
pub fn run_spec(label: &str, owner: LoopOwner, trajectory: Trajectory, duration_s: f64) -> RunSpec {
    RunSpec {
        label: label.into(),
        owner,
        k_mu_per_s: 100.0,
        reversal_k_mu_per_s: None,
        payload_kg: None,
        trajectory,
        per_joint: Vec::new(),
        impedance: None,
        duration_s,
    }
}
