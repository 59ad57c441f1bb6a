//! Several in-process buses stepped in lockstep, with the arms whose joints they share: an arm
//! on two buses (two socketcand channels, one joint each) moves as one plant. Sans-IO, like
//! [`VirtualBus`]: the caller steps it with explicit time.

use crate::plant::{SharedArmPlant, lock_arm};
use crate::virtual_bus::{SUB_STEP_S, VirtualBus};

/// The buses (index = channel) and the arms they share.
#[derive(Debug)]
pub struct Rig {
    buses: Vec<VirtualBus>,
    arms: Vec<SharedArmPlant>,
}

impl Rig {
    /// One bus (its arms, if any, stepped by the bus itself).
    pub fn single(bus: VirtualBus) -> Self {
        Rig {
            buses: vec![bus],
            arms: Vec::new(),
        }
    }

    /// `buses` in channel order, and `arms` whose joints' drives sit on them (not stepped by
    /// any of the buses: the rig steps them, every sub-step, before the drives act).
    pub fn new(buses: Vec<VirtualBus>, arms: Vec<SharedArmPlant>) -> Self {
        Rig { buses, arms }
    }

    /// Advances every arm and bus by `dt_s`, in sub-steps of at most [`SUB_STEP_S`] (or the
    /// shortest any bus takes, [`VirtualBus::sub_step_s`]).
    pub fn step(&mut self, dt_s: f64) {
        let end_s = self.now_s() + dt_s.max(0.0);
        let sub_step_s = self
            .buses
            .iter()
            .map(VirtualBus::sub_step_s)
            .fold(SUB_STEP_S, f64::min);
        while self.now_s() < end_s - 1e-12 {
            let h_s = sub_step_s.min(end_s - self.now_s());
            for arm in &self.arms {
                lock_arm(arm).step(h_s);
            }
            for bus in &mut self.buses {
                bus.step(h_s);
            }
        }
    }

    /// Bus time, s (every bus's).
    pub fn now_s(&self) -> f64 {
        self.buses.first().map_or(0.0, VirtualBus::now_s)
    }

    /// The buses, in channel order.
    pub fn buses(&self) -> &[VirtualBus] {
        &self.buses
    }

    /// The buses, mutable.
    pub fn buses_mut(&mut self) -> &mut [VirtualBus] {
        &mut self.buses
    }
}
