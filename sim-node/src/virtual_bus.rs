//! The in-process CAN bus: several emulated nodes and a host, in lockstep **virtual** time (no
//! wall clock). The gateway's `sim` bus and the tests step it; the sim-node binary's realtime
//! runner steps it by elapsed wall time.
//!
//! The bus is one wire that carries classic and CAN FD frames: every frame, in either
//! direction, occupies it for its transmission time ([`any_frame_time_s`]: 123 µs for 8 data
//! bytes with an 11-bit id at 1 Mbit/s; an FD frame with BRS sends its data phase at the data
//! bit rate, `[bus] data_bitrate_bit_s`, 5 Mbit/s by default), one after the other, so a bus loaded near its capacity delivers late. At most [`WIRE_QUEUE_FRAMES`] frames
//! of the host and [`NODE_QUEUE_FRAMES`] of the nodes wait for the wire: a bus loaded beyond
//! its capacity falls that far behind and then loses the frames that find their side's queue
//! full, as a real controller refuses a frame when its transmit queue is full; they are counted
//! ([`VirtualBus::dropped`]) and warned about at most once a second of bus time. Host frames
//! ([`VirtualBus::send`]) reach the nodes when their transmission ends (plus injected
//! latency); node frames come out of [`VirtualBus::recv`] in order with the time they reached
//! the host.
//! [`VirtualBus::step`] advances every node and its plant in sub-steps of 50 µs ([`SUB_STEP_S`];
//! a drive's loop runs at its own instants within them), or of 25 µs on a bus with a MIT drive
//! on a shared arm, whose 40 kHz PD must find the arm moved at each evaluation.
//! A configured one-way latency ([`VirtualBus::configure`], `[bus] latency_s`: a USB-CAN
//! adapter's) delays every frame in both directions after the wire, as an injected `delay` does.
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

use canjoint_protocol::wire::{Stuffing, fd_frame_bits, frame_bits};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use canjoint_protocol::{DriveProtocol, FdFlags, Frame};

use crate::bus_config::BusConfig;
use crate::faults::{FaultSpec, LinkFaults};
use crate::node::moteus::MoteusNodeError;
use crate::node::robstride::RobstrideNodeError;
use crate::node::{
    MitNode, MoteusNode, Node, OdriveNode, RobstrideNode, integration_for_node, mit::MitNodeError,
};
use crate::node_config::{NodeConfig, SimConfigError};
use crate::plant::{ConfigError, DrivenJoint, Plant, PlantConfig, SharedArmPlant, Truth, lock_arm};

/// Longest sub-step of [`VirtualBus::step`], s (the plant's default 20 kHz).
pub const SUB_STEP_S: f64 = 50e-6;

/// Default bitrate of the wire, bit/s.
pub const DEFAULT_BITRATE_BIT_S: f64 = 1e6;

/// Time a classic standard frame with `dlc` data bytes occupies the wire at `bitrate_bit_s`,
/// with the stuff bits random data needs: at 1 Mbit/s an 8-byte frame takes 123 µs (111 µs
/// unstuffed, 135 µs at worst).
pub fn frame_time_s(dlc: u8, bitrate_bit_s: f64) -> f64 {
    frame_bits(dlc, Stuffing::Typical) / bitrate_bit_s
}

/// Bits a 29-bit id adds to a classic frame: the 18 id bits of its extension, SRR and IDE.
const EXTENDED_ID_EXTRA_BITS: f64 = 20.0;

/// Time `frame` occupies the wire, with the stuff bits random data needs: a classic frame at
/// `bitrate_bit_s` (a 29-bit id adds 20 bits and their stuff bits), an FD frame's arbitration
/// phase at `bitrate_bit_s` and, if it switches (BRS), its data phase at `data_bitrate_bit_s`
/// ([`fd_frame_bits`]): a 24-byte moteus reply with an 11-bit id takes 82.6 µs at 1 and 5 Mbit/s.
pub fn any_frame_time_s(frame: &Frame, bitrate_bit_s: f64, data_bitrate_bit_s: f64) -> f64 {
    let extended = frame.id().is_extended();
    match frame.fd_flags() {
        Some(flags) => fd_frame_bits(usize::from(frame.dlc()), extended, Stuffing::Typical)
            .duration_s(
                bitrate_bit_s,
                data_bitrate_bit_s,
                flags.contains(FdFlags::BRS),
            ),
        None if extended => {
            // 67 + 8·dlc bits; stuff bits in the 54 + 8·dlc from start of frame to the CRC's
            // end, half the worst case as for an 11-bit id.
            let data_bits = 8.0 * f64::from(frame.dlc().min(8));
            let worst_stuff_bits = ((53.0 + data_bits) / 4.0).floor();
            (47.0 + EXTENDED_ID_EXTRA_BITS + data_bits + (0.5 * worst_stuff_bits).floor())
                / bitrate_bit_s
        }
        None => frame_time_s(frame.dlc(), bitrate_bit_s),
    }
}

/// Host frames waiting for the wire, at most (its controller's transmit queue, SocketCAN's
/// `txqueuelen`). A frame that finds the queue full is dropped, as a controller refuses a
/// frame then (`ENOBUFS`): a host that offers more than the bus carries (a flood of clients)
/// is that many frame times ahead (≈ 16 ms at 1 Mbit/s) and loses the rest.
pub const WIRE_QUEUE_FRAMES: usize = 128;

/// The emulated drives' frames waiting for the wire, at most, all of them together. Drives
/// configured to stream more than the bus carries deliver later and later, as their frames
/// queue up (up to about a second at 1 Mbit/s), and only then lose frames. The bound keeps the
/// memory finite; that the lateness shows first is what lets a gateway measure the overload
/// and name it. (A real bus would instead starve the drives with the highest ids, which lose
/// arbitration.)
pub const NODE_QUEUE_FRAMES: usize = 8192;

/// Bus time between two warnings of dropped frames, at least, s.
const DROP_WARN_INTERVAL_S: f64 = 1.0;

/// Frames dropped because their side's queue for the wire was full.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WireDrops {
    /// Sent by the host.
    pub host_frames: u64,
    /// Sent by the nodes.
    pub node_frames: u64,
}

/// Who puts a frame on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Side {
    Host = 0,
    Nodes = 1,
}

/// The one wire all frames share, in the order they were put on it.
#[derive(Debug, Clone)]
struct Wire {
    bitrate_bit_s: f64,
    data_bitrate_bit_s: f64,
    free_at_s: f64,
    /// Per [`Side`]: when each of its frames waiting for the wire (or on it) will have been
    /// sent, in order.
    waiting_end_s: [VecDeque<f64>; 2],
}

impl Wire {
    fn new(bitrate_bit_s: f64, data_bitrate_bit_s: f64, now_s: f64) -> Self {
        Wire {
            bitrate_bit_s,
            data_bitrate_bit_s,
            free_at_s: now_s,
            waiting_end_s: [
                VecDeque::with_capacity(WIRE_QUEUE_FRAMES),
                VecDeque::with_capacity(WIRE_QUEUE_FRAMES),
            ],
        }
    }

    /// Puts a frame of `side` on the wire at `now_s` (or when it is free); returns when it has
    /// been sent, or `None` if that side's queue ([`WIRE_QUEUE_FRAMES`], [`NODE_QUEUE_FRAMES`])
    /// is full.
    fn transmit(&mut self, now_s: f64, frame: &Frame, side: Side) -> Option<f64> {
        let waiting = &mut self.waiting_end_s[side as usize];
        while waiting.front().is_some_and(|end_s| *end_s <= now_s) {
            waiting.pop_front();
        }
        let most = match side {
            Side::Host => WIRE_QUEUE_FRAMES,
            Side::Nodes => NODE_QUEUE_FRAMES,
        };
        if waiting.len() >= most {
            return None;
        }
        let end_s = now_s.max(self.free_at_s)
            + any_frame_time_s(frame, self.bitrate_bit_s, self.data_bitrate_bit_s);
        self.free_at_s = end_s;
        waiting.push_back(end_s);
        Some(end_s)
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
    /// The moteus could not be built (its id or settings).
    #[error(transparent)]
    Moteus(#[from] MoteusNodeError),
    /// The RobStride / CyberGear motor could not be built (its id or settings).
    #[error(transparent)]
    Robstride(#[from] RobstrideNodeError),
    /// The protocol has no emulated node.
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
    sub_step_s: f64,
    link: LinkFaults,
    wire: Option<Wire>,
    data_bitrate_bit_s: f64,
    scheduled: Vec<Scheduled>,
    silent_after_s: Option<f64>,
    no_heartbeat: bool,
    calibration_fails: bool,
    bus_off: bool,
    restart_after_s: Option<f64>,
    restart_at_s: Option<f64>,
    error_reports: Vec<ErrorReport>,
    drops: WireDrops,
    /// The drops at the last warning, and its bus time.
    drops_warned: (WireDrops, Option<f64>),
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
            sub_step_s: SUB_STEP_S,
            link: LinkFaults::default(),
            wire: Some(Wire::new(
                DEFAULT_BITRATE_BIT_S,
                crate::bus_config::DEFAULT_DATA_BITRATE_BIT_S,
                0.0,
            )),
            data_bitrate_bit_s: crate::bus_config::DEFAULT_DATA_BITRATE_BIT_S,
            scheduled: Vec::new(),
            silent_after_s: None,
            no_heartbeat: false,
            calibration_fails: false,
            bus_off: false,
            restart_after_s: None,
            restart_at_s: None,
            error_reports: Vec::new(),
            drops: WireDrops::default(),
            drops_warned: (WireDrops::default(), None),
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

    /// Adds a node speaking `protocol` with id `id` (ODrive node id, or MIT motor id). A MIT
    /// or Damiao drive's plant integrates at 40 kHz at least, its PD's rate
    /// ([`integration_for`]).
    pub fn add_node(
        &mut self,
        protocol: DriveProtocol,
        id: u8,
        plant: PlantConfig,
        config: NodeConfig,
    ) -> Result<(), VirtualBusError> {
        let seed = self.check_new_id(id)?;
        let plant = PlantConfig {
            integration: integration_for_node(&plant.integration, protocol, &config)?,
            ..plant
        };
        self.push_drive(protocol, id, DrivenJoint::single(plant, seed)?, config)
    }

    /// Adds a node speaking `protocol` with id `id` that drives joint `joint` of `arm`. The
    /// arm moves when its owner steps it: this bus, after [`add_arm`](Self::add_arm), or the
    /// runner of several buses that share it. A MIT drive needs the arm integrated at its PD's
    /// rate at least ([`integration_for`]), and makes the bus sub-step at its PD's period, so
    /// that the arm moves between two of its evaluations.
    pub fn add_arm_node(
        &mut self,
        protocol: DriveProtocol,
        id: u8,
        arm: SharedArmPlant,
        joint: usize,
        config: NodeConfig,
    ) -> Result<(), VirtualBusError> {
        self.check_new_id(id)?;
        let integration = crate::plant::IntegrationConfig {
            rate_hz: Some(lock_arm(&arm).rate_hz()),
        };
        integration_for_node(&integration, protocol, &config)?;
        self.push_drive(protocol, id, DrivenJoint::arm(arm, joint)?, config)?;
        let period_s = self.nodes.last().map_or(SUB_STEP_S, Node::loop_period_s);
        self.sub_step_s = self.sub_step_s.min(period_s);
        Ok(())
    }

    /// The longest sub-step [`step`](Self::step) takes, s: [`SUB_STEP_S`], or a MIT drive's PD
    /// period where one drives a shared arm.
    pub fn sub_step_s(&self) -> f64 {
        self.sub_step_s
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
            DriveProtocol::Moteus => Node::Moteus(MoteusNode::new(id, plant, &config)?),
            DriveProtocol::Robstride => {
                Node::Robstride(RobstrideNode::new(id, plant, &config, false)?)
            }
            DriveProtocol::Cybergear => {
                Node::Robstride(RobstrideNode::new(id, plant, &config, true)?)
            }
            other => return Err(VirtualBusError::Unsupported(other)),
        };
        self.push_node(node);
        Ok(())
    }

    /// Sets the wire's (nominal) bitrate in bit/s; `None` makes frames instantaneous (an
    /// ideal bus, for tests of exact timing).
    pub fn set_bitrate(&mut self, bitrate_bit_s: Option<f64>) {
        let data_bitrate_bit_s = self.data_bitrate_bit_s;
        self.wire = bitrate_bit_s
            .filter(|b| b.is_finite() && *b > 0.0)
            .map(|bitrate_bit_s| Wire::new(bitrate_bit_s, data_bitrate_bit_s, self.now_s));
    }

    /// Takes the bus's settings into force (checked first: an invalid value changes nothing):
    /// every frame sent from now on, either way, arrives `latency_s` after the wire carried it,
    /// and FD frames with BRS send their data phase at `data_bitrate_bit_s`.
    pub fn configure(&mut self, config: &BusConfig) -> Result<(), SimConfigError> {
        config.validate()?;
        self.link.latency_s = config.latency_s;
        self.data_bitrate_bit_s = config.data_bitrate_bit_s;
        if let Some(wire) = &mut self.wire {
            wire.data_bitrate_bit_s = config.data_bitrate_bit_s;
        }
        Ok(())
    }

    /// When the wire finishes `frame` put on it now, or `None` (counted) if the wire's queue
    /// is full.
    fn on_wire(&mut self, frame: &Frame, side: Side) -> Option<f64> {
        let Some(wire) = &mut self.wire else {
            return Some(self.now_s);
        };
        let sent_s = wire.transmit(self.now_s, frame, side);
        if sent_s.is_none() {
            self.note_drop(side);
        }
        sent_s
    }

    /// Counts a frame dropped for a full wire queue; warns at most once per
    /// `DROP_WARN_INTERVAL_S` of bus time, with the drops since the last warning.
    fn note_drop(&mut self, side: Side) {
        match side {
            Side::Host => self.drops.host_frames += 1,
            Side::Nodes => self.drops.node_frames += 1,
        }
        let (warned, at_s) = self.drops_warned;
        if at_s.is_some_and(|t_s| self.now_s - t_s < DROP_WARN_INTERVAL_S) {
            return;
        }
        tracing::warn!(
            t_s = self.now_s,
            host_frames = self.drops.host_frames - warned.host_frames,
            node_frames = self.drops.node_frames - warned.node_frames,
            "bus overloaded: frames dropped, their side's queue for the wire full"
        );
        self.drops_warned = (self.drops, Some(self.now_s));
    }

    /// The frames dropped so far because the wire's queue was full.
    pub fn dropped(&self) -> WireDrops {
        self.drops
    }

    /// Puts a fault into force. Link faults act from now on; node faults at their time
    /// (`silent-after`, `reboot-at`, `drive-error`, `bus-off` are bus times); `no-heartbeat` and
    /// `calibration-fails` at once; `push` joins the disturbance of each single joint's plant
    /// (on the plant's clock, the bus's; an arm's joints have none: a push there is ignored and
    /// warned about, which is why the sim-node and the gateway refuse one for an arm).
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
            FaultSpec::Push { disturbance } => {
                for node in &mut self.nodes {
                    let id = node.id();
                    match node.plant_mut().single_mut() {
                        Some(plant) => plant.add_disturbance(disturbance),
                        None => tracing::warn!(
                            node = id,
                            "push acts on a single joint's plant, not on an arm's joint: ignored"
                        ),
                    }
                }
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

    /// Sends a frame from the host; it reaches the nodes when the wire has carried it, plus
    /// injected latency. Lost while the bus is off or the nodes are silent (or by a `drop`
    /// fault), yet taken, as a controller takes a frame that is lost on the bus later.
    /// Returns `false` if the frame was not taken because the wire's queue was full: it is
    /// dropped and counted ([`Self::dropped`]).
    pub fn send(&mut self, frame: Frame) -> bool {
        if self.bus_off {
            return true;
        }
        if let Some((frame, latency_s)) = self.link.transmit(frame, false, &mut self.rng) {
            let Some(sent_s) = self.on_wire(&frame, Side::Host) else {
                return false;
            };
            enqueue(&mut self.to_nodes, sent_s + latency_s, frame);
        }
        true
    }

    /// The next frame that reached the host, in order.
    pub fn recv(&mut self) -> Option<TimedFrame> {
        self.received.pop_front()
    }

    /// Advances every node, its plant and the arms this bus steps by `dt_s` in sub-steps of at
    /// most [`Self::sub_step_s`] (each arm first, then the drives act on what it did).
    pub fn step(&mut self, dt_s: f64) {
        let end_s = self.now_s + dt_s.max(0.0);
        while self.now_s < end_s - 1e-12 {
            let h_s = self.sub_step_s.min(end_s - self.now_s);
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
                if let Some(sent_s) = self.on_wire(&frame, Side::Nodes) {
                    enqueue(&mut self.to_host, sent_s + latency_s, frame);
                }
            }
        }
    }
}

/// Queues a frame, never before the frame queued ahead of it (CAN keeps a sender's order).
fn enqueue(queue: &mut VecDeque<InFlight>, due_s: f64, frame: Frame) {
    let due_s = queue.back().map_or(due_s, |last| due_s.max(last.due_s));
    queue.push_back(InFlight { due_s, frame });
}

#[cfg(test)]
mod tests {
    use canjoint_protocol::CanId;
    use canjoint_protocol::odrive::{self, Body, CmdId, Message, Profile};

    use super::*;

    /// The longest a frame takes on the wire at the default bitrate, s (8 bytes, worst stuffing).
    fn worst_frame_time_s() -> f64 {
        frame_bits(8, Stuffing::Worst) / DEFAULT_BITRATE_BIT_S
    }

    #[test]
    fn fd_frames_spend_their_data_phase_at_the_data_bit_rate() {
        let id = CanId::standard(0x100).unwrap();
        let reply = Frame::fd_padded(id, &[0x21; 22], FdFlags::BRS, 0x50).unwrap();
        let bits = fd_frame_bits(24, false, Stuffing::Typical);
        let brs_s = any_frame_time_s(&reply, 1e6, 5e6);
        assert!((brs_s - (bits.nominal / 1e6 + bits.data / 5e6)).abs() < 1e-15);
        assert!((brs_s - 82.6e-6).abs() < 1e-9, "{brs_s} s");
        let slow = Frame::fd_padded(id, &[0x21; 22], FdFlags::empty(), 0x50).unwrap();
        let slow_s = any_frame_time_s(&slow, 1e6, 5e6);
        assert!((slow_s - (bits.nominal + bits.data) / 1e6).abs() < 1e-15);
        assert!(any_frame_time_s(&reply, 1e6, 2e6) > brs_s);
        // Classic: 123 µs for 8 bytes with an 11-bit id; a 29-bit id adds 20 bits and 7
        // stuff bits at most, 2 more than half the worst case here.
        let classic = Frame::data(id, &[0; 8]).unwrap();
        assert_eq!(any_frame_time_s(&classic, 1e6, 5e6), frame_time_s(8, 1e6));
        let extended = Frame::data(CanId::extended(0x0180_6C01).unwrap(), &[0; 8]).unwrap();
        assert!((any_frame_time_s(&extended, 1e6, 5e6) - 145e-6).abs() < 1e-12);

        // On the bus: a host that sends back-to-back FD frames occupies the wire for exactly
        // their time at the configured data rate.
        for data_bitrate_bit_s in [5e6, 2e6] {
            let mut bus = VirtualBus::new(1);
            bus.configure(&BusConfig {
                data_bitrate_bit_s,
                ..BusConfig::default()
            })
            .unwrap();
            for _ in 0..10 {
                assert!(bus.send(reply));
            }
            let wire = bus.wire.as_ref().unwrap();
            let expected_s = 10.0 * any_frame_time_s(&reply, 1e6, data_bitrate_bit_s);
            assert!(
                (wire.free_at_s - expected_s).abs() < 1e-12,
                "{}",
                wire.free_at_s
            );
        }
    }

    #[test]
    fn a_flood_beyond_the_wire_is_dropped_and_counted_and_the_wire_stays_near_now() {
        let mut bus = VirtualBus::new(1);
        let protocol = DriveProtocol::Odrive(Profile::Fw06);
        bus.add_node(protocol, 0, PlantConfig::default(), NodeConfig::default())
            .unwrap();
        let flood = Frame::data(CanId::standard(0x7F0).unwrap(), &[0xA5; 8]).unwrap();
        // 100 frames per ms for 1 s: twelve times what the wire carries.
        let (offered, mut taken, mut longest_queue, mut longest_backlog_s) = (100_000, 0, 0, 0.0);
        for _ in 0..1000 {
            for _ in 0..100 {
                taken += usize::from(bus.send(flood));
            }
            bus.step(0.001);
            while bus.recv().is_some() {}
            longest_queue = longest_queue.max(bus.to_nodes.len() + bus.to_host.len());
            let wire = bus.wire.as_ref().unwrap();
            longest_backlog_s = f64::max(longest_backlog_s, wire.free_at_s - bus.now_s);
        }
        let drops = bus.dropped();
        assert_eq!(drops.host_frames as usize, offered - taken);
        // What one second of wire carries at best (frames of 0 bytes do not come into it),
        // and one queue's worth.
        let carried_at_most = (1.0 / frame_time_s(8, DEFAULT_BITRATE_BIT_S)) as usize;
        assert!(
            taken <= carried_at_most + WIRE_QUEUE_FRAMES,
            "{taken} taken"
        );
        assert!(taken > carried_at_most / 2, "{taken} taken");
        // Frames due by now wait for the next sub-step: a few beyond the two queues.
        assert!(
            longest_queue <= 2 * WIRE_QUEUE_FRAMES + 4,
            "{longest_queue} queued"
        );
        let backlog_limit_s = 2.0 * WIRE_QUEUE_FRAMES as f64 * worst_frame_time_s();
        assert!(
            longest_backlog_s <= backlog_limit_s,
            "{longest_backlog_s} s booked ahead"
        );

        // After the flood, a request goes out and is answered within the backlog it left.
        let asked_s = bus.now_s();
        assert!(bus.send(odrive::request_empty_data(Profile::Fw06, 0, CmdId::GetVersion).unwrap()));
        let answered_s = (0..100).find_map(|_| {
            bus.step(0.001);
            std::iter::from_fn(|| bus.recv()).find_map(|timed| {
                let decoded = odrive::decode(Profile::Fw06, &timed.frame).ok()?;
                matches!(decoded.body, Body::Message(Message::Version(_))).then_some(timed.t_s)
            })
        });
        let answered_s = answered_s.expect("the version request is answered within 0.1 s");
        assert!(
            answered_s - asked_s <= backlog_limit_s,
            "answered after {} s",
            answered_s - asked_s
        );
    }
}
