//! The embedded simulated joint as the closed-loop tests use it, and their motions.

#![allow(dead_code)]

use canjoint_gateway::Interrupt;
use canjoint_gateway::bus::BusSpec;
use canjoint_gateway::config::GatewayConfig;
use canjoint_gateway::experiment::{Bench, SimOptions};
use canjoint_gateway::trajectory::Trajectory;
use canjoint_protocol::DriveProtocol;
use canjoint_protocol::odrive::Profile;

pub const ODRIVE: DriveProtocol = DriveProtocol::Odrive(Profile::Fw06);

/// Node 1 speaking `protocol` on the embedded sim, default configuration, virtual time.
pub fn bench(protocol: DriveProtocol) -> Bench {
    Bench {
        bus: BusSpec::Sim,
        protocol,
        node_ids: vec![1],
        config: GatewayConfig::default(),
        sim: SimOptions::default(),
        candump: None,
        candump_per_run: false,
        interrupt: Interrupt::new(),
        realtime: canjoint_gateway::server::rt::Realtime::Off,
    }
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
