//! The in-process CAN bus: several emulated nodes and a host, in lockstep **virtual** time (no
//! wall clock). The gateway's `sim` bus and the tests step it; the sim-node binary's realtime
//! runner steps it by elapsed wall time.
//!
//! The bus is one wire: every frame, in either direction, occupies it for its transmission
//! time at the bitrate ([`frame_time_s`]: 123 µs for 8 data bytes at 1 Mbit/s), one after the
//! other, so a bus loaded near its capacity delivers late and one loaded beyond it falls
//! further behind with every frame, as a real one does. Host frames ([`VirtualBus::send`])
//! reach the nodes when their transmission ends (plus injected latency); node frames come out
//! of [`VirtualBus::recv`] in order with the time they reached the host.
//! [`VirtualBus::step`] advances every node and its plant in sub-steps of 50 µs.
//! Faults ([`crate::faults`]) apply to frames in both directions (`corrupt-feedback` to the
//! nodes' frames only), with the bus's seeded RNG:
//! a run is reproducible from its seed. Frames from one sender keep their order under jitter.
//!
//! ```
//! use canjoint_protocol::odrive::{self, AxisState, Body, Message, Profile};
//! use canjoint_sim::node_config::NodeConfig;
//! use canjoint_sim::plant::PlantConfig;
//! use canjoint_sim::virtual_bus::VirtualBus;
//!
//! let mut bus = VirtualBus::new(1);
//! bus.add_node(canjoint_protocol::DriveProtocol::Odrive(Profile::Fw06), 3, PlantConfig::default(), NodeConfig::default()).unwrap();
//! bus.send(odrive::encode(Profile::Fw06, 3, &Message::SetAxisState(AxisState::ClosedLoopControl)).unwrap());
//! bus.step(0.25);
//! let mut states = Vec::new();
//! while let Some(timed) = bus.recv() {
//!     if let Ok(d) = odrive::decode(Profile::Fw06, &timed.frame) {
//!         if let Body::Message(Message::Heartbeat(hb)) = d.body {
//!             assert_eq!(d.node_id, 3);
//!             states.push(hb.axis_state);
//!         }
//!     }
//! }
//! // At t ≈ 0 the request is still on the wire; then the state changes, and the heartbeats at
//! // 0.1 and 0.2 s confirm it.
//! assert_eq!(states.first(), Some(&AxisState::Idle));
//! assert_eq!(&states[states.len() - 2..], [AxisState::ClosedLoopControl; 2]);
//! ```

use std::collections::VecDeque;

use canjoint_protocol::wire::{Stuffing, frame_bits};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use canjoint_protocol::{DriveProtocol, Frame};

use crate::faults::{FaultSpec, LinkFaults};
use crate::node::{MitNode, Node, OdriveNode, mit::MitNodeError};
use crate::node_config::{NodeConfig, SimConfigError};
use crate::plant::{ConfigError, DrivenJoint, Plant, PlantConfig, SharedArmPlant, Truth, lock_arm};

/// Default sub-step of [`VirtualBus::step`], s (the plant's 20 kHz).
pub const SUB_STEP_S: f64 = 50e-6;

/// Default bitrate of the wire, bit/s.
pub const DEFAULT_BITRATE_BIT_S: f64 = 1e6;

/// Time a classic standard frame with `dlc` data bytes occupies the wire at `bitrate_bit_s`,
/// with the stuff bits random data needs: at 1 Mbit/s an 8-byte frame takes 123 µs (111 µs
/// unstuffed, 135 µs at worst).
pub fn frame_time_s(dlc: u8, bitrate_bit_s: f64) -> f64 {
    frame_bits(dlc, Stuffing::Typical) / bitrate_bit_s
}

/// The one wire all frames share.
#[derive(Debug, Clone, Copy)]
struct Wire {
    bitrate_bit_s: f64,
    free_at_s: f64,
}

impl Wire {
    /// Puts a frame on the wire at `now_s` (or when it is free); returns when it has been sent.
    fn transmit(&mut self, now_s: f64, dlc: u8) -> f64 {
        let end_s = now_s.max(self.free_at_s) + frame_time_s(dlc, self.bitrate_bit_s);
        self.free_at_s = end_s;
        end_s
    }
}

/// Frames reach the host with the bus time at which they arrived.
pub use canjoint_protocol::TimedFrame;

/// Why a node cannot be added.
#[derive(Debug, thiserror::Error)]
pub enum VirtualBusError {
    /// A node with this id (ODrive node id or MIT motor id) is already on the bus.
    #[error("node id {0} is already on the bus")]
    DuplicateNode(u8),
    /// The bus has already been stepped; the value is its bus time, s.
    #[error("nodes must be added before the bus is first stepped (bus time {0} s)")]
    AlreadyRunning(f64),
    /// The node settings failed validation.
    #[error(transparent)]
    Config(#[from] SimConfigError),
    /// The plant configuration failed validation.
    #[error(transparent)]
    Plant(#[from] ConfigError),
    /// The MIT motor could not be built from its settings.
    #[error(transparent)]
    Mit(#[from] MitNodeError),
    /// The protocol has no emulated node (the simulator emulates ODrive and MIT drives only).
    #[error("the simulator has no node for protocol {0}")]
    Unsupported(DriveProtocol),
}

#[derive(Debug, Clone, Copy)]
struct InFlight {
    due_s: f64,
    frame: Frame,
}

/// A timed node fault waiting for its moment.
#[derive(Debug, Clone, Copy)]
struct Scheduled {
    at_s: f64,
    spec: FaultSpec,
}

/// Nodes and host on one in-process bus, in virtual time.
#[derive(Debug)]
pub struct VirtualBus {
    seed: u64,
    now_s: f64,
    rng: ChaCha8Rng,
    nodes: Vec<Node>,
    arms: Vec<SharedArmPlant>,
    link: LinkFaults,
    wire: Option<Wire>,
    scheduled: Vec<Scheduled>,
    silent_after_s: Option<f64>,
    no_heartbeat: bool,
    calibration_fails: bool,
    bus_off: bool,
    restart_after_s: Option<f64>,
    restart_at_s: Option<f64>,
    error_reports: Vec<ErrorReport>,
    to_nodes: VecDeque<InFlight>,
    to_host: VecDeque<InFlight>,
    received: VecDeque<TimedFrame>,
    scratch: Vec<Frame>,
}

/// The error class of a bus-off (`CAN_ERR_BUSOFF`, linux/can/error.h).
pub const CAN_ERR_BUSOFF: u32 = 0x40;
/// The error class of a controller restart (`CAN_ERR_RESTARTED`).
pub const CAN_ERR_RESTARTED: u32 = 0x100;

/// A controller event on the bus, as an error frame reports it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorReport {
    /// Bus time, s.
    pub t_s: f64,
    /// The error class bits (`CAN_ERR_BUSOFF`, `CAN_ERR_RESTARTED`).
    pub class: u32,
}

impl VirtualBus {
    /// An empty bus at time 0; `seed` drives fault injection and the nodes' plants.
    pub fn new(seed: u64) -> Self {
        VirtualBus {
            seed,
            now_s: 0.0,
            rng: ChaCha8Rng::seed_from_u64(seed),
            nodes: Vec::new(),
            arms: Vec::new(),
            link: LinkFaults::default(),
            wire: Some(Wire {
                bitrate_bit_s: DEFAULT_BITRATE_BIT_S,
                free_at_s: 0.0,
            }),
            scheduled: Vec::new(),
            silent_after_s: None,
            no_heartbeat: false,
            calibration_fails: false,
            bus_off: false,
            restart_after_s: None,
            restart_at_s: None,
            error_reports: Vec::new(),
            to_nodes: VecDeque::new(),
            to_host: VecDeque::new(),
            received: VecDeque::new(),
            scratch: Vec::new(),
        }
    }

    fn check_new_id(&self, id: u8) -> Result<u64, VirtualBusError> {
        if self.now_s > 0.0 {
            return Err(VirtualBusError::AlreadyRunning(self.now_s));
        }
        if self.nodes.iter().any(|n| n.id() == id) {
            return Err(VirtualBusError::DuplicateNode(id));
        }
        // A distinct, reproducible plant seed per node.
        Ok(self.seed ^ (u64::from(id) + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15))
    }

    fn push_node(&mut self, mut node: Node) {
        if self.no_heartbeat {
            node.stop_heartbeat();
        }
        if self.calibration_fails {
            node.fail_calibrations();
        }
        self.nodes.push(node);
    }

    /// Adds a node speaking `protocol` with id `id` (ODrive node id, or MIT motor id).
    pub fn add_node(
        &mut self,
        protocol: DriveProtocol,
        id: u8,
        plant: PlantConfig,
        config: NodeConfig,
    ) -> Result<(), VirtualBusError> {
        let seed = self.check_new_id(id)?;
        self.push_drive(protocol, id, DrivenJoint::single(plant, seed)?, config)
    }

    /// Adds a node speaking `protocol` with id `id` that drives joint `joint` of `arm`. The
    /// arm moves when its owner steps it: this bus, after [`add_arm`](Self::add_arm), or the
    /// runner of several buses that share it.
    pub fn add_arm_node(
        &mut self,
        protocol: DriveProtocol,
        id: u8,
        arm: SharedArmPlant,
        joint: usize,
        config: NodeConfig,
    ) -> Result<(), VirtualBusError> {
        self.check_new_id(id)?;
        self.push_drive(protocol, id, DrivenJoint::arm(arm, joint)?, config)
    }

    /// Makes this bus step `arm` every sub-step, before its nodes act.
    pub fn add_arm(&mut self, arm: SharedArmPlant) {
        self.arms.push(arm);
    }

    fn push_drive(
        &mut self,
        protocol: DriveProtocol,
        id: u8,
        plant: DrivenJoint,
        config: NodeConfig,
    ) -> Result<(), VirtualBusError> {
        config.validate()?;
        let node = match protocol {
            DriveProtocol::Odrive(profile) => {
                Node::Odrive(OdriveNode::new(id, profile, plant, config)?)
            }
            DriveProtocol::Mit => Node::Mit(MitNode::new(id, plant, &config, false)?),
            DriveProtocol::Damiao => Node::Mit(MitNode::new(id, plant, &config, true)?),
            other => return Err(VirtualBusError::Unsupported(other)),
        };
        self.push_node(node);
        Ok(())
    }

    /// Sets the wire's bitrate in bit/s; `None` makes frames instantaneous (an ideal bus,
    /// for tests of exact timing).
    pub fn set_bitrate(&mut self, bitrate_bit_s: Option<f64>) {
        self.wire = bitrate_bit_s
            .filter(|b| b.is_finite() && *b > 0.0)
            .map(|bitrate_bit_s| Wire {
                bitrate_bit_s,
                free_at_s: self.now_s,
            });
    }

    /// When the wire finishes a frame of `dlc` bytes put on it now.
    fn on_wire(&mut self, dlc: u8) -> f64 {
        match &mut self.wire {
            Some(wire) => wire.transmit(self.now_s, dlc),
            None => self.now_s,
        }
    }

    /// Puts a fault into force. Link faults act from now on; node faults at their time
    /// (`silent-after`, `reboot-at`, `drive-error`, `bus-off` are bus times); `no-heartbeat` and
    /// `calibration-fails` at once.
    pub fn inject(&mut self, spec: FaultSpec) {
        if self.link.apply_spec(spec) {
            return;
        }
        match spec {
            FaultSpec::NoHeartbeat => {
                self.no_heartbeat = true;
                self.nodes.iter_mut().for_each(Node::stop_heartbeat);
            }
            FaultSpec::CalibrationFails => {
                self.calibration_fails = true;
                self.nodes.iter_mut().for_each(Node::fail_calibrations);
            }
            FaultSpec::SilentAfter { t_s } => self.silent_after_s = Some(t_s),
            FaultSpec::RebootAt { t_s: at_s }
            | FaultSpec::DriveError { at_s, .. }
            | FaultSpec::BusOff { at_s } => {
                self.scheduled.push(Scheduled { at_s, spec });
            }
            _ => {}
        }
    }

    /// Bus time, s.
    pub fn now_s(&self) -> f64 {
        self.now_s
    }

    /// True once a bus-off fault has struck: no frame moves (until the restart, where
    /// [`Self::restart_after`] set one).
    pub fn bus_off(&self) -> bool {
        self.bus_off
    }

    /// Makes a bus-off end after `delay_s`, as a SocketCAN controller configured with
    /// `restart-ms` restarts itself; without it (the default) a bus-off lasts.
    pub fn restart_after(&mut self, delay_s: f64) {
        self.restart_after_s = Some(delay_s.max(0.0));
    }

    /// The controller events since the last call, in order: what a SocketCAN interface
    /// reports as error frames.
    pub fn take_error_reports(&mut self) -> Vec<ErrorReport> {
        std::mem::take(&mut self.error_reports)
    }

    /// The ids of the nodes, in the order they were added.
    pub fn node_ids(&self) -> Vec<u8> {
        self.nodes.iter().map(Node::id).collect()
    }

    /// A node by id.
    pub fn node(&self, id: u8) -> Option<&Node> {
        self.nodes.iter().find(|n| n.id() == id)
    }

    /// Ground truth of a node's plant.
    pub fn truth(&self, id: u8) -> Option<Truth> {
        self.node(id).map(|n| n.plant().truth())
    }

    /// A node's own single-joint plant, to set payload or external torque (`None` for an
    /// arm's joint: set those on the arm).
    pub fn plant_mut(&mut self, id: u8) -> Option<&mut Plant> {
        self.nodes
            .iter_mut()
            .find(|n| n.id() == id)
            .and_then(|n| n.plant_mut().single_mut())
    }

    fn silent(&self) -> bool {
        self.bus_off || self.silent_after_s.is_some_and(|t_s| self.now_s >= t_s)
    }

    /// Sends a frame from the host; it reaches the nodes at the current time plus injected
    /// latency. Lost while the bus is off or the nodes are silent.
    pub fn send(&mut self, frame: Frame) {
        if self.bus_off {
            return;
        }
        if let Some((frame, latency_s)) = self.link.transmit(frame, false, &mut self.rng) {
            let sent_s = self.on_wire(frame.dlc());
            enqueue(&mut self.to_nodes, sent_s + latency_s, frame);
        }
    }

    /// The next frame that reached the host, in order.
    pub fn recv(&mut self) -> Option<TimedFrame> {
        self.received.pop_front()
    }

    /// Advances every node, its plant and the arms this bus steps by `dt_s` in sub-steps of at
    /// most [`SUB_STEP_S`] (each arm first, then the drives act on what it did).
    pub fn step(&mut self, dt_s: f64) {
        let end_s = self.now_s + dt_s.max(0.0);
        while self.now_s < end_s - 1e-12 {
            let h_s = SUB_STEP_S.min(end_s - self.now_s);
            self.fire_scheduled();
            self.deliver_to_nodes();
            for arm in &self.arms {
                lock_arm(arm).step(h_s);
            }
            let mut out = std::mem::take(&mut self.scratch);
            for node in &mut self.nodes {
                node.advance(h_s, &mut out);
            }
            self.now_s += h_s;
            self.transmit_from_nodes(&mut out);
            self.scratch = out;
            while self
                .to_host
                .front()
                .is_some_and(|f| f.due_s <= self.now_s + 1e-12)
            {
                let InFlight { due_s, frame } = self.to_host.pop_front().expect("front exists");
                self.received.push_back(TimedFrame::received(due_s, frame));
            }
        }
    }

    fn fire_scheduled(&mut self) {
        let now_s = self.now_s;
        if self.restart_at_s.is_some_and(|t_s| t_s <= now_s + 1e-12) {
            tracing::warn!(t_s = now_s, "controller restarted after bus-off");
            self.restart_at_s = None;
            self.bus_off = false;
            self.error_reports.push(ErrorReport {
                t_s: now_s,
                class: CAN_ERR_RESTARTED,
            });
        }
        let (due, rest): (Vec<_>, Vec<_>) =
            self.scheduled.iter().partition(|s| s.at_s <= now_s + 1e-12);
        if due.is_empty() {
            return;
        }
        self.scheduled = rest;
        for Scheduled { spec, .. } in due {
            match spec {
                FaultSpec::RebootAt { .. } => self.nodes.iter_mut().for_each(Node::reboot),
                FaultSpec::DriveError { kind, .. } => self
                    .nodes
                    .iter_mut()
                    .for_each(|n| n.raise_drive_error(kind)),
                FaultSpec::BusOff { .. } => {
                    tracing::warn!(t_s = now_s, "bus-off");
                    self.bus_off = true;
                    self.to_nodes.clear();
                    self.to_host.clear();
                    self.error_reports.push(ErrorReport {
                        t_s: now_s,
                        class: CAN_ERR_BUSOFF,
                    });
                    self.restart_at_s = self.restart_after_s.map(|d| now_s + d);
                }
                _ => {}
            }
        }
    }

    fn deliver_to_nodes(&mut self) {
        let mut replies = std::mem::take(&mut self.scratch);
        while self
            .to_nodes
            .front()
            .is_some_and(|f| f.due_s <= self.now_s + 1e-12)
        {
            let InFlight { frame, .. } = self.to_nodes.pop_front().expect("front exists");
            if self.silent() {
                continue;
            }
            for node in &mut self.nodes {
                node.handle_frame(&frame, self.now_s, &mut replies);
            }
        }
        self.transmit_from_nodes(&mut replies);
        self.scratch = replies;
    }

    fn transmit_from_nodes(&mut self, frames: &mut Vec<Frame>) {
        let silent = self.silent();
        for frame in frames.drain(..) {
            if silent {
                continue;
            }
            if let Some((frame, latency_s)) = self.link.transmit(frame, true, &mut self.rng) {
                let sent_s = self.on_wire(frame.dlc());
                enqueue(&mut self.to_host, sent_s + latency_s, frame);
            }
        }
    }
}

/// Queues a frame, never before the frame queued ahead of it (CAN keeps a sender's order).
fn enqueue(queue: &mut VecDeque<InFlight>, due_s: f64, frame: Frame) {
    let due_s = queue.back().map_or(due_s, |last| due_s.max(last.due_s));
    queue.push_back(InFlight { due_s, frame });
}
