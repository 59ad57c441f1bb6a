//! The embedded simulated joint as a [`Bus`]: the sim-node library's in-process
//! [`VirtualBus`], stepped in lockstep virtual time. Waiting for a frame advances the plant,
//! so a 10 s experiment takes a fraction of a second and is reproducible from its seed.

use canjoint_protocol::Frame;
use canjoint_protocol::odrive::Profile;
use canjoint_sim::faults::FaultSpec;
use canjoint_sim::node_config::NodeConfig;
use canjoint_sim::plant::{PlantConfig, Truth};
use canjoint_sim::virtual_bus::{SUB_STEP_S, VirtualBus};

use super::{Bus, BusError, BusStats, ClockKind, TimedFrame};

/// Which driver the embedded sim emulates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimDriver {
    /// An ODrive axis of this firmware profile.
    Odrive(Profile),
    /// A MIT-mode motor.
    Mit,
}

/// Everything needed to build the embedded simulated joint(s).
#[derive(Debug, Clone)]
pub struct SimSetup {
    /// The emulated driver.
    pub driver: SimDriver,
    /// Node (or motor) ids on the bus.
    pub node_ids: Vec<u8>,
    /// Plant parameters (payload included).
    pub plant: PlantConfig,
    /// Driver-node parameters (cyclic rates, watchdog, gains).
    pub node: NodeConfig,
    /// Seed of the plant noise and the fault RNG.
    pub seed: u64,
    /// Faults to inject.
    pub faults: Vec<FaultSpec>,
}

/// The in-process simulated bus.
#[derive(Debug)]
pub struct SimBus {
    bus: VirtualBus,
    stats: BusStats,
    /// The latest deadline `recv_until` waited out. The virtual bus steps in floating-point
    /// sub-steps and may stop a rounding error short of it; the bus clock never reads earlier
    /// than a deadline already reached, so callers can compare times exactly.
    reached_s: f64,
}

impl SimBus {
    /// Build the virtual bus with its nodes.
    pub fn new(setup: &SimSetup) -> Result<Self, BusError> {
        let mut bus = VirtualBus::new(setup.seed);
        for &id in &setup.node_ids {
            let added = match setup.driver {
                SimDriver::Odrive(profile) => {
                    bus.add_odrive(id, profile, setup.plant.clone(), setup.node.clone())
                }
                SimDriver::Mit => bus.add_mit(id, setup.plant.clone(), setup.node.clone()),
            };
            added.map_err(|e| BusError::Invalid(format!("embedded sim node {id}: {e}")))?;
        }
        for fault in &setup.faults {
            bus.inject(*fault);
        }
        Ok(SimBus {
            bus,
            stats: BusStats::default(),
            reached_s: 0.0,
        })
    }

    /// The virtual bus, e.g. to change the payload or add an external torque mid-run.
    pub fn virtual_bus_mut(&mut self) -> &mut VirtualBus {
        &mut self.bus
    }
}

impl Bus for SimBus {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        if self.bus.bus_off() {
            return Err(BusError::BusOff {
                bus: "sim".to_owned(),
            });
        }
        self.bus.send(*frame);
        self.stats.tx_frames += 1;
        Ok(())
    }

    fn recv_until(&mut self, deadline_s: f64) -> Result<Option<TimedFrame>, BusError> {
        loop {
            if let Some(timed) = self.bus.recv() {
                self.stats.rx_frames += 1;
                return Ok(Some(timed));
            }
            if self.bus.bus_off() {
                return Err(BusError::BusOff {
                    bus: "sim".to_owned(),
                });
            }
            let left_s = deadline_s - self.bus.now_s();
            if left_s <= 1e-12 {
                self.reached_s = self.reached_s.max(deadline_s);
                return Ok(None);
            }
            self.bus.step(left_s.min(SUB_STEP_S));
        }
    }

    fn now_s(&self) -> f64 {
        self.bus.now_s().max(self.reached_s)
    }

    fn clock(&self) -> ClockKind {
        ClockKind::Virtual
    }

    fn describe(&self) -> String {
        "sim".to_owned()
    }

    fn stats(&self) -> BusStats {
        self.stats
    }

    fn truth(&self, node_id: u8) -> Option<Truth> {
        self.bus.truth(node_id)
    }

    fn link_encoder(&self, node_id: u8) -> Option<(f64, f64)> {
        let sensors = self.bus.node(node_id)?.plant().sensors();
        Some((sensors.link_pos_rad, sensors.link_vel_rad_s))
    }
}
