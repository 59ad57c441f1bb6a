//! The bench: a resolved configuration with the bus and drives it runs on, their firmware
//! known. Made by [`super::Setup::prepare`] only, so every bench has been through the
//! firmware detection and the listen for another master.

use std::path::PathBuf;

use canjoint_protocol::DriveProtocol;

use crate::Interrupt;
use crate::bus::BusSpec;
use crate::config::{GatewayArm, GatewayConfig};
use crate::server::rt::Realtime;
use crate::session::DetectedDrive;

use super::RigError;

/// The embedded simulator's part of the bench (feature `sim`).
#[cfg(feature = "sim")]
#[derive(Debug, Clone, Default)]
pub struct SimOptions {
    /// Faults to inject (`--fault`).
    pub faults: Vec<canjoint_sim::faults::FaultSpec>,
    /// The plant's payload for this bench, kg (overrides `[sim.plant.joint]`).
    pub payload_kg: Option<f64>,
    /// The simulator's seed (overrides `[sim] seed`).
    pub seed: Option<u64>,
    /// Run the simulated joint in real time (as `serve` does) instead of virtual time.
    pub real_time: bool,
    /// Give the plant the departures a working joint shows from its identified friction
    /// (warm, worn, rippled: `PlantConfig::with_realistic_departures`).
    pub realistic: bool,
    /// External torque on the plant's link over time (added to `[sim.plant] disturbance`).
    pub disturbance: Vec<canjoint_sim::plant::Disturbance>,
    /// A factor on the motor's true torque constant, over the one its drive converts with
    /// (multiplies `[sim.plant.motor] kt_true_factor`).
    pub kt_true_factor: Option<f64>,
}

/// How a run is made, beside where and on which drives: the embedded sim's settings, the
/// candump record, the stop request and the control thread's scheduling.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The embedded simulator's settings.
    #[cfg(feature = "sim")]
    pub sim: SimOptions,
    /// A candump record of every frame (`--candump FILE`).
    pub candump: Option<PathBuf>,
    /// Multi-run commands write one candump file per run, the run's label added to the name.
    pub candump_per_run: bool,
    /// The stop request: Ctrl-C and every other terminating signal
    /// ([`crate::terminating_signals`]), or a caller's own.
    pub interrupt: Interrupt,
    /// How the control thread is scheduled (`--rt`).
    pub realtime: Realtime,
}

impl RunOptions {
    /// No candump, no real-time scheduling, the embedded sim's own defaults.
    pub fn new(interrupt: Interrupt) -> Self {
        RunOptions {
            #[cfg(feature = "sim")]
            sim: SimOptions::default(),
            candump: None,
            candump_per_run: false,
            interrupt,
            realtime: Realtime::Off,
        }
    }
}

/// Everything needed to open a bus and its drives, every ODrive's firmware known.
#[derive(Debug, Clone)]
pub struct Bench {
    /// `--bus`.
    pub bus: BusSpec,
    /// `--protocol`, made certain: an ODrive's firmware is the one its drive runs.
    pub protocol: DriveProtocol,
    /// `--node`: one or several joints on the bus.
    pub node_ids: Vec<u8>,
    /// The configuration, resolved once for the run.
    pub config: GatewayConfig,
    /// How the runs are made.
    pub options: RunOptions,
    /// What the firmware detection found (ODrive joints only).
    pub(super) detected: Vec<DetectedDrive>,
}

impl Bench {
    /// What the firmware detection found: one entry per ODrive joint, in node order.
    pub fn detected(&self) -> &[DetectedDrive] {
        &self.detected
    }

    /// Whether the bus is the embedded sim (ground truth available, payload settable).
    pub fn is_sim(&self) -> bool {
        is_sim(&self.config, &self.bus)
    }

    /// Whether the runs are on the embedded sim's realistic plant (see [`SimOptions`]).
    pub fn sim_is_realistic(&self) -> bool {
        #[cfg(feature = "sim")]
        {
            self.is_sim() && self.options.sim.realistic
        }
        #[cfg(not(feature = "sim"))]
        {
            false
        }
    }

    /// Where the joints are: `--bus`, or an arm's buses joined with ` + `.
    pub fn bus_names(&self) -> String {
        bus_names(&self.config, &self.bus)
    }

    /// Each bus with its drives' protocol and nodes, e.g. `sim/can0 (odrive, nodes [1]) +
    /// sim/can1 (mit, nodes [2])`.
    pub fn drive_layout(&self) -> Result<String, RigError> {
        Ok(self
            .buses()?
            .iter()
            .map(|(spec, nodes, protocol)| format!("{spec} ({protocol}, nodes {nodes:?})"))
            .collect::<Vec<_>>()
            .join(" + "))
    }

    /// The node id of the first (or only) joint.
    pub fn first_node(&self) -> u8 {
        self.node_ids[0]
    }

    /// Why the drives' own watchdogs will not be armed, one note per joint whose cannot,
    /// with how to arm it; none on the embedded sim, which needs none.
    pub fn watchdog_notes(&self) -> Vec<String> {
        if self.is_sim() {
            return Vec::new();
        }
        self.node_ids
            .iter()
            .filter_map(|&node| self.config.watchdog_note(self.protocol, node))
            .collect()
    }

    /// The buses, each with its nodes and the protocol they speak: `--bus` with every node
    /// on it, or an arm's buses.
    pub(super) fn buses(&self) -> Result<Vec<(BusSpec, Vec<u8>, DriveProtocol)>, RigError> {
        match &self.config.arm {
            Some(arm) => arm
                .bus_protocols(&self.bus, self.protocol)
                .map_err(RigError::ArmBuses),
            None => Ok(vec![(
                self.bus.clone(),
                self.node_ids.clone(),
                self.protocol,
            )]),
        }
    }
}

/// Whether every joint of `config` on `bus` is on the embedded sim (an arm's joints may name
/// buses of their own).
pub(super) fn is_sim(config: &GatewayConfig, bus: &BusSpec) -> bool {
    match &config.arm {
        Some(arm) => arm.buses(bus).iter().all(|(spec, _)| spec.is_sim()),
        None => bus.is_sim(),
    }
}

/// `bus`, or the buses of `config`'s arm joined with ` + `.
pub(super) fn bus_names(config: &GatewayConfig, bus: &BusSpec) -> String {
    match &config.arm {
        Some(arm) => arm
            .buses(bus)
            .iter()
            .map(|(spec, _)| spec.to_string())
            .collect::<Vec<_>>()
            .join(" + "),
        None => bus.to_string(),
    }
}
