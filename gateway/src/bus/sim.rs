//! The embedded simulated joint (`--bus sim`, feature `sim`): the simulator's in-process
//! [`VirtualBus`] behind the [`Bus`] trait. Waiting for a frame advances the plant. With
//! [`Pace::Fast`] a 10 s experiment takes a fraction of a second and is reproducible from its
//! seed; with [`Pace::RealTime`] the plant runs as fast as the wall clock, as a real joint
//! would (for `serve`).
//!
//! The plant's ground truth and its link encoder reach the experiments through [`SimProbe`],
//! a side channel beside the bus.
//!
//! ```
//! use canjoint_gateway::bus::Bus;
//! use canjoint_gateway::bus::sim::{Pace, SimBus, SimSection};
//! use canjoint_protocol::DriveProtocol;
//!
//! let (mut bus, _probe) = SimBus::new(
//!     &SimSection::default(),
//!     DriveProtocol::default(),
//!     &[0],
//!     &[],
//!     Pace::Fast,
//!     1e6,
//! )
//! .unwrap();
//! let heartbeat = bus.recv_until(0.2).unwrap().expect("the axis streams");
//! assert!(heartbeat.t_s <= 0.2);
//! ```

use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

use canjoint_protocol::{DriveProtocol, Frame, TimedFrame};
use canjoint_sim::bus_config::BusConfig;
use canjoint_sim::faults::FaultSpec;
use canjoint_sim::node::integration_for;
use canjoint_sim::node_config::NodeConfig;
use canjoint_sim::plant::{ArmJointConfig, ArmPlant, PlantConfig, SharedArmPlant};
use canjoint_sim::rig::Rig;
use canjoint_sim::virtual_bus::{SUB_STEP_S, VirtualBus};
use serde::{Deserialize, Serialize};

use super::{Bus, BusError, BusStats, ClockKind};
use crate::model::ArmModel;
use crate::probe::{Probe, ProbeSample};

/// How the simulated clock relates to the wall clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pace {
    /// As fast as the host computes: virtual time.
    Fast,
    /// Never ahead of the wall clock: the simulated joint behaves like a real one.
    RealTime,
}

/// `[sim]` of the gateway's configuration: the embedded simulated joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimSection {
    /// Plant parameters (`[sim.plant]`, the simulator's `[plant]`).
    pub plant: PlantConfig,
    /// Driver-node parameters (`[sim.node]`, the simulator's `[node]`).
    pub node: NodeConfig,
    /// The simulated bus (`[sim.bus]`, the simulator's `[bus]`): its one-way latency.
    pub bus: BusConfig,
    /// Seed of the plant noise and the fault RNG.
    pub seed: u64,
}

/// Why the embedded simulator could not be set up.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimSetupError {
    /// A drive node could not join its virtual bus.
    #[error("embedded sim node {node}: {error}")]
    Node {
        /// The node.
        node: u8,
        /// Why.
        error: canjoint_sim::virtual_bus::VirtualBusError,
    },
    /// More buses than one server joins.
    #[error("embedded sim arm: {0} buses: one server joins at most {max}", max = super::MAX_BUSES)]
    TooManyBuses(usize),
    /// The arm's plant refused its configuration.
    #[error("embedded sim arm: {0}")]
    Arm(canjoint_sim::plant::ConfigError),
    /// A `push` fault for an arm: it acts on a single joint's plant only.
    #[error("embedded sim arm: --fault push acts on the single simulated joint, not on an arm")]
    PushOnArm,
    /// `[sim.bus]` is out of range.
    #[error("embedded sim bus: {0}")]
    Bus(canjoint_sim::node_config::SimConfigError),
    /// A joint on a bus the arm does not have.
    #[error("embedded sim arm: joint {joint} is on bus {bus}, which the arm does not have")]
    NoSuchBus {
        /// The joint's index.
        joint: usize,
        /// Its bus index.
        bus: usize,
    },
}

impl Default for SimSection {
    fn default() -> Self {
        SimSection {
            plant: PlantConfig::default(),
            node: NodeConfig::default(),
            bus: BusConfig::default(),
            seed: 1,
        }
    }
}

/// Why a `[sim]` table is refused.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimSectionError {
    /// An unknown key, or a value of the wrong type.
    #[error("{}", .0.message())]
    Parse(#[source] toml::de::Error),
    /// `[sim.plant]` is out of range.
    #[error(transparent)]
    Plant(#[from] canjoint_sim::plant::ConfigError),
    /// `[sim.node]` or `[sim.bus]` is out of range.
    #[error(transparent)]
    Node(#[from] canjoint_sim::node_config::SimConfigError),
}

impl SimSection {
    /// Parses and checks the `[sim]` table of a configuration file.
    pub fn from_table(table: &toml::Table) -> Result<Self, SimSectionError> {
        let section: SimSection = table.clone().try_into().map_err(SimSectionError::Parse)?;
        section.plant.validate()?;
        section.node.validate()?;
        section.bus.validate()?;
        Ok(section)
    }
}

/// An arm for the embedded sim: its true model and, per joint, the drive's node id and the
/// joint's drive and friction, and the pose it starts in.
#[derive(Debug)]
pub struct SimArm {
    /// The true rigid-body model (with the payload the plant carries).
    pub model: Arc<dyn ArmModel>,
    /// Per joint, in the model's order.
    pub joints: Vec<SimArmJoint>,
    /// Joint angles at the start, rad.
    pub start_rad: Vec<f64>,
    /// The simulated buses' names (`sim`, or `sim/can0`, `sim/can1`, …), each joint on one.
    pub buses: Vec<String>,
}

/// One joint of a [`SimArm`]: its drive's node id, protocol and bus, its drive and friction.
#[derive(Debug, Clone)]
pub struct SimArmJoint {
    /// Node (motor) id.
    pub node: u8,
    /// The protocol its drive speaks.
    pub protocol: DriveProtocol,
    /// Which of [`SimArm::buses`] the drive is on.
    pub bus: usize,
    /// A MIT motor's range preset, if not `[sim.node.mit]`'s.
    pub mit_preset: Option<String>,
    /// Gear, motor, friction, sensors, mounting.
    pub drive: ArmJointConfig,
}

/// How far the simulation may run ahead of the wall clock at real-time pace before it
/// sleeps, s: frames still carry their exact simulated times.
const PACE_SLACK_S: f64 = 0.5e-3;

type Shared = Arc<Mutex<Rig>>;

fn lock(rig: &Shared) -> MutexGuard<'_, Rig> {
    rig.lock().unwrap_or_else(PoisonError::into_inner)
}

/// One simulated bus as the host sees it: its name and its drives, whose protocol says
/// which frames are addressed to them.
#[derive(Debug)]
struct Channel {
    name: String,
    nodes: Vec<(u8, DriveProtocol)>,
}

/// The in-process simulated bus (or buses: every bus of a [`Rig`], in lockstep).
#[derive(Debug)]
pub struct SimBus {
    rig: Shared,
    channels: Vec<Channel>,
    /// The bus read first next time (no bus starves the others).
    next: usize,
    stats: BusStats,
    pace: Pace,
    started: Instant,
    /// The latest deadline `recv_until` waited out. The virtual bus steps in floating-point
    /// sub-steps and may stop a rounding error short of it; the bus clock never reads earlier
    /// than a deadline already reached, so callers can compare times exactly.
    reached_s: f64,
}

/// The simulated plants' ground truth and link encoders, read beside the bus.
#[derive(Debug, Clone)]
pub struct SimProbe {
    rig: Shared,
}

impl SimBus {
    /// The virtual bus at `bitrate_bit_s` with one node per id speaking `protocol`, and its
    /// probe.
    pub fn new(
        section: &SimSection,
        protocol: DriveProtocol,
        node_ids: &[u8],
        faults: &[FaultSpec],
        pace: Pace,
        bitrate_bit_s: f64,
    ) -> Result<(Self, SimProbe), BusError> {
        let mut bus = VirtualBus::new(section.seed);
        for &id in node_ids {
            bus.add_node(protocol, id, section.plant.clone(), section.node.clone())
                .map_err(|error| SimSetupError::Node { node: id, error })?;
        }
        let channel = Channel {
            name: "sim".to_owned(),
            nodes: node_ids.iter().map(|&id| (id, protocol)).collect(),
        };
        Self::finish(
            vec![bus],
            Vec::new(),
            vec![channel],
            &section.bus,
            faults,
            pace,
            bitrate_bit_s,
        )
    }

    /// The virtual buses of `arm` (each at `bitrate_bit_s`, with the faults): one node per
    /// joint on its bus, speaking its protocol, all acting on one arm.
    pub fn with_arm(
        section: &SimSection,
        arm: SimArm,
        faults: &[FaultSpec],
        pace: Pace,
        bitrate_bit_s: f64,
    ) -> Result<(Self, SimProbe), BusError> {
        if arm.buses.len() > super::MAX_BUSES {
            return Err(SimSetupError::TooManyBuses(arm.buses.len()).into());
        }
        if faults.iter().any(FaultSpec::pushes) {
            return Err(SimSetupError::PushOnArm.into());
        }
        let joints: Vec<_> = arm.joints.iter().map(|j| j.drive.clone()).collect();
        // Integrated fast enough for every drive's loop (a MIT drive's 40 kHz PD).
        let integration = arm
            .joints
            .iter()
            .try_fold(section.plant.integration.clone(), |i, j| {
                integration_for(&i, j.protocol)
            })
            .map_err(SimSetupError::Arm)?;
        let mut plant = ArmPlant::new(arm.model, &joints, &integration, section.seed)
            .map_err(SimSetupError::Arm)?;
        plant
            .set_state(&arm.start_rad, &vec![0.0; joints.len()])
            .map_err(SimSetupError::Arm)?;
        let plant = Arc::new(Mutex::new(plant));
        let mut buses: Vec<VirtualBus> = (0..arm.buses.len() as u64)
            .map(|k| VirtualBus::new(section.seed.wrapping_add(k)))
            .collect();
        let mut channels: Vec<Channel> = arm
            .buses
            .iter()
            .map(|name| Channel {
                name: name.clone(),
                nodes: Vec::new(),
            })
            .collect();
        for (joint, j) in arm.joints.iter().enumerate() {
            let bus = buses
                .get_mut(j.bus)
                .ok_or(SimSetupError::NoSuchBus { joint, bus: j.bus })?;
            let mut node = section.node.clone();
            if let Some(preset) = &j.mit_preset {
                node.mit.preset = preset.clone();
            }
            bus.add_arm_node(j.protocol, j.node, Arc::clone(&plant), joint, node)
                .map_err(|error| SimSetupError::Node {
                    node: j.node,
                    error,
                })?;
            channels[j.bus].nodes.push((j.node, j.protocol));
        }
        Self::finish(
            buses,
            vec![plant],
            channels,
            &section.bus,
            faults,
            pace,
            bitrate_bit_s,
        )
    }

    #[allow(clippy::too_many_arguments)]
    fn finish(
        mut buses: Vec<VirtualBus>,
        arms: Vec<SharedArmPlant>,
        channels: Vec<Channel>,
        bus_config: &BusConfig,
        faults: &[FaultSpec],
        pace: Pace,
        bitrate_bit_s: f64,
    ) -> Result<(Self, SimProbe), BusError> {
        for bus in &mut buses {
            bus.set_bitrate(Some(bitrate_bit_s));
            bus.configure(bus_config).map_err(SimSetupError::Bus)?;
            for fault in faults {
                bus.inject(*fault);
            }
        }
        let rig = Arc::new(Mutex::new(Rig::new(buses, arms)));
        Ok((
            SimBus {
                rig: rig.clone(),
                channels,
                next: 0,
                stats: BusStats::default(),
                pace,
                started: Instant::now(),
                reached_s: 0.0,
            },
            SimProbe { rig },
        ))
    }

    /// Which bus carries the drive `frame` is addressed to (the only one, with one).
    fn route(&self, frame: &Frame) -> Result<usize, BusError> {
        if self.channels.len() == 1 {
            return Ok(0);
        }
        self.channels
            .iter()
            .position(|c| {
                c.nodes
                    .iter()
                    .any(|&(id, protocol)| protocol.addressee(frame) == Some(id))
            })
            .ok_or_else(|| BusError::NoRoute {
                frame: canjoint_protocol::candump::frame_text(frame).to_string(),
                bus: self.describe(),
            })
    }

    fn bus_off(&self, k: usize) -> BusError {
        BusError::BusOff {
            bus: self.channels[k].name.clone(),
        }
    }

    fn channel_of(&self, node_id: u8) -> Option<usize> {
        self.channels
            .iter()
            .position(|c| c.nodes.iter().any(|&(id, _)| id == node_id))
    }

    /// Holds the caller until the wall clock is at most [`PACE_SLACK_S`] behind bus time
    /// `t_s` (real-time pace).
    fn keep_pace(&self, t_s: f64) {
        if self.pace == Pace::RealTime {
            let ahead_s = t_s - self.started.elapsed().as_secs_f64();
            if ahead_s > PACE_SLACK_S {
                std::thread::sleep(Duration::from_secs_f64(ahead_s));
            }
        }
    }
}

impl Bus for SimBus {
    fn carries_fd(&self) -> bool {
        true
    }

    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        let k = self.route(frame)?;
        let mut rig = lock(&self.rig);
        let bus = &mut rig.buses_mut()[k];
        if bus.bus_off() {
            return Err(self.bus_off(k));
        }
        bus.send(*frame);
        self.stats.tx_frames += 1;
        Ok(())
    }

    fn recv_until(&mut self, deadline_s: f64) -> Result<Option<TimedFrame>, BusError> {
        let mut rig = lock(&self.rig);
        let n = self.channels.len();
        loop {
            for i in 0..n {
                let k = (self.next + i) % n;
                if let Some(mut timed) = rig.buses_mut()[k].recv() {
                    self.next = (k + 1) % n;
                    self.stats.rx_frames += 1;
                    timed.bus = k as u8;
                    return Ok(Some(timed));
                }
            }
            if let Some(k) = rig.buses().iter().position(VirtualBus::bus_off) {
                return Err(self.bus_off(k));
            }
            let left_s = deadline_s - rig.now_s();
            if left_s <= 1e-12 {
                self.reached_s = self.reached_s.max(deadline_s);
                return Ok(None);
            }
            let h_s = left_s.min(SUB_STEP_S);
            self.keep_pace(rig.now_s() + h_s);
            let before_s = rig.now_s();
            rig.step(h_s);
            if rig.now_s() <= before_s {
                // A step too short for the bus to take (a rounding error above the threshold
                // above): the deadline is as good as reached.
                self.reached_s = self.reached_s.max(deadline_s);
                return Ok(None);
            }
        }
    }

    fn now_s(&self) -> f64 {
        lock(&self.rig).now_s().max(self.reached_s)
    }

    fn clock(&self) -> ClockKind {
        match self.pace {
            Pace::Fast => ClockKind::Virtual,
            Pace::RealTime => ClockKind::Wall,
        }
    }

    fn describe(&self) -> String {
        self.channels
            .iter()
            .map(|c| c.name.as_str())
            .collect::<Vec<_>>()
            .join(" + ")
    }

    fn stats(&self) -> BusStats {
        self.stats
    }

    fn bus_index_of(&self, node_id: u8) -> u8 {
        self.channel_of(node_id).map_or(0, |k| k as u8)
    }

    fn bus_index_of_frame(&self, frame: &Frame) -> u8 {
        self.route(frame).map_or(0, |k| k as u8)
    }

    fn bus_of(&self, node_id: u8) -> String {
        self.channel_of(node_id)
            .map_or_else(|| self.describe(), |k| self.channels[k].name.clone())
    }
}

impl Probe for SimProbe {
    fn sample(&mut self, node_id: u8) -> ProbeSample {
        let rig = lock(&self.rig);
        let Some(node) = rig.buses().iter().find_map(|bus| bus.node(node_id)) else {
            return ProbeSample::default();
        };
        let truth = node.plant().truth();
        let sensors = node.plant().sensors();
        ProbeSample {
            friction_nm: Some(truth.tau_f_total_nm),
            vel_rad_s: Some(truth.qd_rad_s),
            link_encoder: Some((sensors.link_pos_rad, sensors.link_vel_rad_s)),
            external_torque_nm: Some(truth.tau_external_nm),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn section(text: &str) -> Result<SimSection, SimSectionError> {
        let table: toml::Table = toml::from_str(text).unwrap();
        SimSection::from_table(&table)
    }

    #[test]
    fn the_bus_latency_is_read_checked_and_delays_the_drives_frames() {
        let first_heartbeat_s = |section: &SimSection| {
            let (mut bus, _probe) = SimBus::new(
                section,
                DriveProtocol::default(),
                &[0],
                &[],
                Pace::Fast,
                1e6,
            )
            .unwrap();
            bus.recv_until(0.05)
                .unwrap()
                .expect("the heartbeat at 0")
                .t_s
        };
        let slow = section("[bus]\nlatency_s = 0.002\n").unwrap();
        assert_eq!(slow.bus.latency_s, 0.002);
        let lag_s = first_heartbeat_s(&slow) - first_heartbeat_s(&SimSection::default());
        assert!((lag_s - 0.002).abs() < 1e-9, "{lag_s}");
        for (text, needle) in [
            ("[bus]\nlatency_s = 0.5\n", "bus.latency_s = 0.5"),
            ("[bus]\nlatency_s = -1e-3\n", "bus.latency_s = -0.001"),
            ("[bus]\ndelay_s = 0.001\n", "delay_s"),
        ] {
            let e = section(text).unwrap_err().to_string();
            assert!(e.contains(needle), "{e}");
        }
    }

    #[test]
    fn a_push_into_the_wall_of_sim_plant_contact_shows_in_the_probes_external_torque() {
        use crate::probe::Probe;

        let section = section(
            "[plant.contact]\nwall_rad = 0.1\nstiffness_nm_per_rad = 1000.0\n\
             damping_nm_s_per_rad = 50.0\n",
        )
        .unwrap();
        let push = "push=0.2:12".parse().unwrap();
        let (mut bus, mut probe) = SimBus::new(
            &section,
            DriveProtocol::default(),
            &[0],
            &[push],
            Pace::Fast,
            1e6,
        )
        .unwrap();
        while bus.recv_until(0.1).unwrap().is_some() {}
        assert_eq!(probe.sample(0).external_torque_nm, Some(0.0));
        while bus.recv_until(3.0).unwrap().is_some() {}
        // The idle joint rests in the wall: the wall's torque and the push balance but for what
        // the dry friction holds (its 3.5 N·m stiction at most, either way).
        let sample = probe.sample(0);
        let (pos_rad, vel_rad_s) = sample.link_encoder.unwrap();
        let external_nm = sample.external_torque_nm.unwrap();
        assert!(vel_rad_s.abs() < 0.01, "{vel_rad_s}");
        let wall_nm = external_nm - 12.0;
        assert!(
            (wall_nm + 1000.0 * (pos_rad - 0.1)).abs() < 0.05,
            "the wall's {wall_nm} N·m at {pos_rad} rad"
        );
        assert!((-15.5..=-8.5).contains(&wall_nm), "{wall_nm}");
    }

    #[test]
    fn a_push_on_an_arm_is_refused_and_a_mit_joint_gets_the_arm_at_its_pd_rate() {
        let arm = |protocol: DriveProtocol| SimArm {
            model: Arc::new(canjoint_dynamics::Planar2::default()),
            joints: (1..=2)
                .map(|node| SimArmJoint {
                    node,
                    protocol,
                    bus: 0,
                    mit_preset: None,
                    drive: ArmJointConfig::default(),
                })
                .collect(),
            start_rad: vec![0.0, 0.0],
            buses: vec!["sim".into()],
        };
        let push = "push=1:2".parse().unwrap();
        let odrive = DriveProtocol::default();
        let e = SimBus::with_arm(
            &SimSection::default(),
            arm(odrive),
            &[push],
            Pace::Fast,
            1e6,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("push"), "{e}");
        // A MIT joint's PD needs the arm at 40 kHz: without a rate given it gets it.
        let section = SimSection::default();
        let (mut bus, _) =
            SimBus::with_arm(&section, arm(DriveProtocol::Mit), &[], Pace::Fast, 1e6).unwrap();
        assert!(bus.recv_until(0.01).is_ok());
        let rig = lock(&bus.rig);
        assert!((rig.buses()[0].sub_step_s() - 25e-6).abs() < 1e-15);
    }

    #[test]
    fn a_deadline_a_rounding_error_away_is_reached_not_spun_on() {
        let (mut bus, _probe) = SimBus::new(
            &SimSection::default(),
            DriveProtocol::default(),
            &[0],
            &[],
            Pace::Fast,
            1e6,
        )
        .unwrap();
        while bus.recv_until(4.0).unwrap().is_some() {}
        // Just over the bus's own threshold: at t ≈ 4 s the step it asks for rounds away.
        for k in 1..200 {
            let deadline_s = bus.now_s() + 1e-12 + f64::from(k) * 1e-16;
            while bus.recv_until(deadline_s).unwrap().is_some() {}
            assert!(bus.now_s() >= deadline_s);
        }
    }
}
