//! The joint server: one long-running control core that owns a bus, the drive sessions of
//! every joint on it and the deadline loop, on its own thread. Every client uses it: the CLI's
//! experiments, `gateway serve` and any program that embeds it.
//!
//! - Clients send [`Command`]s through a bounded channel ([`Client`]) and get a [`Reply`].
//! - Any number of subscribers get [`Snapshot`]s; the loop never waits on one (on a virtual
//!   clock a lossless subscriber may make it pause, which costs no bus time).
//! - The supervisor ([`supervisor`]) checks every sample and every motion.
//! - Every way out — shutdown, fault, signal, panic in a cycle, the handle dropped — ends in
//!   the safe stop of every drive, confirmed by the drives.
//!
//! A front end opens its server through [`crate::rig`], which detects the drives' firmware
//! first; below, the server on its own, on a bus and sessions made by hand.
//!
//! ```
//! # #[cfg(feature = "sim")] {
//! use canjoint_gateway::bus::sim::{Pace, SimBus, SimSection};
//! use canjoint_gateway::server::{Command, JointServer, ServerConfig, Subscription, Then};
//! use canjoint_gateway::{Interrupt, config::GatewayConfig};
//! use canjoint_protocol::DriveProtocol;
//!
//! let config = GatewayConfig::default();
//! let (bus, probe) =
//!     SimBus::new(&SimSection::default(), DriveProtocol::default(), &[0], &[], Pace::Fast, 1e6).unwrap();
//! let sessions =
//!     canjoint_gateway::rig::sessions(&config, DriveProtocol::default(), &[0], &bus, false).unwrap();
//! let server_config = canjoint_gateway::rig::server_config(&config, &[0], false);
//! let step = Command::Step { joint: None, vel_rad_s: 0.1, ramp_s: 0.0, duration_s: 0.5, then: Then::Shutdown };
//! let mut builder = JointServer::builder(server_config).queue(step);
//! let states = builder.subscribe(Subscription::record());
//! let server = builder
//!     .start(Box::new(bus), Some(Box::new(probe)), sessions, Interrupt::new())
//!     .unwrap();
//! let outcome = server.join();
//! assert!(outcome.fault.is_none(), "{:?}", outcome.fault);
//! let last = states.try_iter().filter(|s| !s.joints.is_empty()).last().unwrap();
//! assert!((last.joints[0].qd_rad_s - 0.1).abs() < 0.02);
//! # }
//! ```

mod arm;
mod bringup;
mod bus_load;
mod collision;
mod command;
mod joint;
mod law;
mod motion;
mod mounting;
mod pacing;
mod publisher;
mod refused;
mod requests;
pub mod rt;
mod run;
mod samples;
mod saturation;
mod sent_torques;
mod snapshot;
pub mod supervisor;
mod timing;
mod traffic;
mod velocity_limit;

pub use arm::SharedArm;
pub use bus_load::{BusLoad, BusLoadRefused, plan as plan_bus_loads};
pub use command::{Command, IdleBehaviour, Point, Reply, Then, UnknownIdleBehaviour};
pub use joint::{JointConfig, JointError, JointState, MotionState, ReferenceState};
pub use motion::MAX_STREAM_POINTS;
pub use mounting::{Mounting, MountingError};
pub use pacing::{PHASE_GAIN, PacingConfig};
pub use rt::Realtime;
pub use saturation::SaturationWatch;
pub use snapshot::{CycleTiming, Phase, Snapshot, Subscription};
pub use supervisor::{Limits, MotionRefused, RateTooLow};
pub use timing::{Distribution, Percentiles, TimingRecorder, TimingReport};
pub use velocity_limit::VelocityLimit;

use canjoint_protocol::Shortest;
use std::ops::RangeInclusive;
use std::sync::Arc;
use std::sync::mpsc::{self, Receiver, SyncSender, TrySendError};
use std::thread::JoinHandle;

use crate::Interrupt;
use crate::bus::Bus;
use crate::probe::Probe;
use crate::record::Health;
use crate::session::{DriveReach, DriveSession, Fault};

/// Checks `command` for a joint with `joint`'s settings, a drive that can be asked for
/// `reach` and a loop at `rate_hz` with `bandwidth_hz`, as the server will when it gets it,
/// but before any bus is opened: a motion beyond the limits is refused before anything moves.
/// Checks that need the joint's position (position limits, setpoints) wait for the server.
pub fn check_command(
    joint: &JointConfig,
    reach: DriveReach,
    rate_hz: f64,
    bandwidth_hz: f64,
    command: &Command,
) -> Result<(), MotionRefused> {
    let controller =
        joint::JointController::new(*joint, reach, rate_hz, bandwidth_hz, IdleBehaviour::Hold)?;
    controller.motion_for(command).map(|_| ())
}

/// Requests queued between clients and the loop.
pub const COMMAND_QUEUE_LEN: usize = 64;

/// Everything the server needs besides its bus and sessions.
#[derive(Debug, Clone, PartialEq)]
pub struct ServerConfig {
    /// Loop rate, Hz.
    pub rate_hz: f64,
    /// Control bandwidth, Hz (the supervisor's delay budget).
    pub bandwidth_hz: f64,
    /// What joints do when no motion is asked of them.
    pub idle: IdleBehaviour,
    /// The schedule's thresholds.
    pub pacing: PacingConfig,
    /// The bus bitrate, bit/s (load figures, flood limit); a CAN FD bus's nominal rate.
    pub bitrate_bit_s: f64,
    /// A CAN FD bus's data-phase bitrate, bit/s (frames with BRS).
    pub data_bitrate_bit_s: f64,
    /// How long the drives have to confirm the safe stop, s.
    pub stop_timeout_s: f64,
    /// One entry per joint, in the order of the sessions.
    pub joints: Vec<JointConfig>,
    /// The joints' coupled rigid-body model, in their order; `None`: each joint's own `model`,
    /// side by side (joints that do not act on each other).
    pub arm: Option<SharedArm>,
}

impl ServerConfig {
    /// The loop rates the server runs at, Hz.
    pub const RATE_RANGE_HZ: RangeInclusive<f64> = 1.0..=20_000.0;
    /// The times the drives may be given to confirm the safe stop, s (the stop is resent
    /// halfway through).
    pub const STOP_TIMEOUT_RANGE_S: RangeInclusive<f64> = 0.05..=60.0;

    /// Checks the values that need no bus or sessions: the rate, the bandwidth and the rule
    /// between them ([`supervisor::check_rate`]), and the stop timeout.
    pub fn check(&self) -> Result<(), ServerError> {
        if !Self::RATE_RANGE_HZ.contains(&self.rate_hz) {
            return Err(ServerError::RateOutOfRange {
                rate_hz: self.rate_hz,
            });
        }
        if !(self.bandwidth_hz.is_finite() && self.bandwidth_hz > 0.0) {
            return Err(ServerError::BandwidthNotPositive {
                bandwidth_hz: self.bandwidth_hz,
            });
        }
        supervisor::check_rate(self.rate_hz, self.bandwidth_hz)?;
        if !Self::STOP_TIMEOUT_RANGE_S.contains(&self.stop_timeout_s) {
            return Err(ServerError::StopTimeoutOutOfRange {
                stop_timeout_s: self.stop_timeout_s,
            });
        }
        Ok(())
    }
}

/// Why a server cannot start; the message names the value.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ServerError {
    /// The loop rate is outside [`ServerConfig::RATE_RANGE_HZ`].
    #[error(
        "rate {shown_rate_hz} Hz: must be in [{}, {}] Hz",
        ServerConfig::RATE_RANGE_HZ.start(),
        ServerConfig::RATE_RANGE_HZ.end(), shown_rate_hz = Shortest(*.rate_hz))]
    RateOutOfRange {
        /// The rate given, Hz.
        rate_hz: f64,
    },
    /// The control bandwidth is not a number > 0.
    #[error("bandwidth {shown_bandwidth_hz} Hz: must be a number > 0", shown_bandwidth_hz = Shortest(*.bandwidth_hz))]
    BandwidthNotPositive {
        /// The bandwidth given, Hz.
        bandwidth_hz: f64,
    },
    /// The rate is too low for the bandwidth.
    #[error(transparent)]
    RateTooLow(#[from] RateTooLow),
    /// The stop timeout is outside [`ServerConfig::STOP_TIMEOUT_RANGE_S`].
    #[error(
        "stop timeout {shown_stop_timeout_s} s: must be in [{}, {}] s",
        ServerConfig::STOP_TIMEOUT_RANGE_S.start(),
        ServerConfig::STOP_TIMEOUT_RANGE_S.end(), shown_stop_timeout_s = Shortest(*.stop_timeout_s))]
    StopTimeoutOutOfRange {
        /// The timeout given, s.
        stop_timeout_s: f64,
    },
    /// Not one session per joint.
    #[error("{sessions} sessions for {joints} joints: give one session per joint")]
    SessionCount {
        /// The sessions given.
        sessions: usize,
        /// The joints configured.
        joints: usize,
    },
    /// A session for another node than its joint's.
    #[error("session {index} is for node {session_node} but joint {index} is node {joint_node}")]
    SessionNode {
        /// The session's and joint's index.
        index: usize,
        /// The session's node.
        session_node: u8,
        /// The joint's node.
        joint_node: u8,
    },
    /// Two joints with the same node.
    #[error("node {node_id} is configured twice: one drive can have one master only")]
    NodeTwice {
        /// The node.
        node_id: u8,
    },
    /// A bus cannot carry its joints' cycle.
    #[error(transparent)]
    BusLoad(#[from] BusLoadRefused),
    /// The arm model has another number of joints than the server.
    #[error(
        "the arm model has {model_joints} joints and the server {joints}: give one joint per model joint"
    )]
    ArmJoints {
        /// The model's joints.
        model_joints: usize,
        /// The server's joints.
        joints: usize,
    },
    /// A joint's controller or observer settings are invalid.
    #[error("node {node_id}: {source}")]
    Joint {
        /// The joint.
        node_id: u8,
        /// What is wrong.
        #[source]
        source: JointError,
    },
    /// The control thread could not be started.
    #[error("cannot start the control thread: {0}")]
    Thread(std::io::Error),
}

/// How a server's life ended.
#[derive(Debug)]
pub struct Outcome {
    /// `None` when it was shut down as asked, otherwise the fault that stopped it.
    pub fault: Option<Fault>,
    /// A problem with the safe stop itself (not confirmed, the bus gone), when there was
    /// also a fault before it.
    pub stop_error: Option<Fault>,
    /// Loop timing.
    pub timing: TimingReport,
    /// Bus time from the first cycle to the end, s.
    pub elapsed_s: f64,
}

pub(crate) enum Request {
    Command(Command, Option<SyncSender<Reply>>),
    Subscribe(publisher::Subscriber),
}

/// Builds a [`JointServer`]: commands queued here take effect at the first cycle, before any
/// client could send one (what a virtual-time experiment needs to be deterministic).
pub struct ServerBuilder {
    config: ServerConfig,
    queued: Vec<Request>,
    records: Vec<Health>,
    realtime: Realtime,
}

impl ServerBuilder {
    /// Whether the drives close the position loop (the sessions must set them up for it).
    pub fn drive_closes_loop(&self) -> bool {
        self.config.joints.iter().any(|j| j.drive_closes_loop)
    }

    /// Queues a command for the first cycle.
    pub fn queue(mut self, command: Command) -> Self {
        self.queued.push(Request::Command(command, None));
        self
    }

    /// Subscribes to snapshots from the first cycle on (see [`JointServer::subscribe`]).
    pub fn subscribe(&mut self, subscription: Subscription) -> Receiver<Arc<Snapshot>> {
        let (subscriber, rx) = publisher::Subscriber::new(subscription);
        self.queued.push(Request::Subscribe(subscriber));
        rx
    }

    /// Watches a record's health: a write failure stops the run.
    pub fn watch(mut self, health: Health) -> Self {
        self.records.push(health);
        self
    }

    /// How the control thread is scheduled (default: [`Realtime::Auto`]).
    pub fn realtime(mut self, realtime: Realtime) -> Self {
        self.realtime = realtime;
        self
    }

    /// Starts the control thread on `bus` with `sessions` (one per joint, in the order of
    /// the configuration's joints) and an optional probe.
    pub fn start(
        self,
        bus: Box<dyn Bus>,
        probe: Option<Box<dyn Probe>>,
        sessions: Vec<Box<dyn DriveSession>>,
        interrupt: Interrupt,
    ) -> Result<JointServer, ServerError> {
        let io = run::LoopIo {
            bus,
            probe,
            sessions,
            records: self.records,
            interrupt,
        };
        let loop_state = run::Loop::new(self.config, io)?;
        let bus_loads = loop_state.bus_loads().to_vec();
        let (tx, rx) = mpsc::sync_channel(COMMAND_QUEUE_LEN.max(self.queued.len()));
        for request in self.queued {
            tx.send(request).expect("the receiver is alive");
        }
        let realtime = self.realtime;
        let thread = std::thread::Builder::new()
            .name("canjoint-control".into())
            .spawn(move || loop_state.run(rx, realtime))
            .map_err(ServerError::Thread)?;
        Ok(JointServer {
            requests: tx,
            thread: Some(thread),
            bus_loads,
        })
    }
}

/// A running joint server. Dropping it shuts the server down (the safe stop) and waits.
#[derive(Debug)]
pub struct JointServer {
    requests: SyncSender<Request>,
    thread: Option<JoinHandle<Outcome>>,
    bus_loads: Vec<BusLoad>,
}

/// A client's handle: sends commands to a server. Cloneable; any number may exist.
#[derive(Debug, Clone)]
pub struct Client {
    requests: SyncSender<Request>,
}

/// The server has ended and takes no more requests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("the joint server has stopped")]
pub struct ServerGone;

impl JointServer {
    /// A builder for a server with `config`.
    pub fn builder(config: ServerConfig) -> ServerBuilder {
        ServerBuilder {
            config,
            queued: Vec::new(),
            records: Vec::new(),
            realtime: Realtime::default(),
        }
    }

    /// Each bus with its drives and the load the loop plans for it (checked at start).
    pub fn bus_loads(&self) -> &[BusLoad] {
        &self.bus_loads
    }

    /// A client of this server.
    pub fn client(&self) -> Client {
        Client {
            requests: self.requests.clone(),
        }
    }

    /// Subscribes to snapshots. The receiver sees every phase change and, per the
    /// subscription, every n-th cycle; it ends when the server ends.
    pub fn subscribe(&self, subscription: Subscription) -> Receiver<Arc<Snapshot>> {
        let (subscriber, rx) = publisher::Subscriber::new(subscription);
        let _ = self.requests.send(Request::Subscribe(subscriber));
        rx
    }

    /// Waits for the server to end (after a shutdown command, a `then: shutdown` motion or a
    /// fault) and returns how it ended.
    pub fn join(mut self) -> Outcome {
        self.wait()
    }

    /// Asks the server to shut down and waits for it.
    pub fn shutdown(mut self) -> Outcome {
        let _ = self
            .requests
            .send(Request::Command(Command::Shutdown, None));
        self.wait()
    }

    fn wait(&mut self) -> Outcome {
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(outcome)) => outcome,
            _ => Outcome {
                fault: Some(Fault::Panic {
                    message: "the control thread ended without its outcome".into(),
                }),
                stop_error: None,
                timing: TimingReport::default(),
                elapsed_s: 0.0,
            },
        }
    }
}

impl Drop for JointServer {
    fn drop(&mut self) {
        if self.thread.is_some() {
            let _ = self
                .requests
                .send(Request::Command(Command::Shutdown, None));
            let _ = self.wait();
        }
    }
}

impl Client {
    /// Sends `command` and waits for the server's reply.
    pub fn send(&self, command: Command) -> Result<Reply, ServerGone> {
        let (tx, rx) = mpsc::sync_channel(1);
        self.requests
            .send(Request::Command(command, Some(tx)))
            .map_err(|_| ServerGone)?;
        rx.recv().map_err(|_| ServerGone)
    }

    /// Queues `command` without waiting; `Ok(false)` if the queue is full.
    pub fn try_submit(&self, command: Command) -> Result<bool, ServerGone> {
        match self.requests.try_send(Request::Command(command, None)) {
            Ok(()) => Ok(true),
            Err(TrySendError::Full(_)) => Ok(false),
            Err(TrySendError::Disconnected(_)) => Err(ServerGone),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(rate_hz: f64, bandwidth_hz: f64, stop_timeout_s: f64) -> ServerConfig {
        ServerConfig {
            rate_hz,
            bandwidth_hz,
            idle: IdleBehaviour::Hold,
            pacing: PacingConfig::default(),
            bitrate_bit_s: 1e6,
            data_bitrate_bit_s: 5e6,
            stop_timeout_s,
            joints: Vec::new(),
            arm: None,
        }
    }

    #[test]
    fn the_rate_bandwidth_and_stop_timeout_are_checked_naming_their_range() {
        config(1000.0, 10.0, 0.5).check().unwrap();
        let e = config(30_000.0, 10.0, 0.5).check().unwrap_err();
        assert!(matches!(e, ServerError::RateOutOfRange { .. }), "{e}");
        assert_eq!(e.to_string(), "rate 30000 Hz: must be in [1, 20000] Hz");
        // An absurd value reads in its shortest form, not as 300 digits.
        let e = config(1e300, 10.0, 0.5).check().unwrap_err();
        assert_eq!(e.to_string(), "rate 1e300 Hz: must be in [1, 20000] Hz");
        let e = config(1000.0, f64::NAN, 0.5).check().unwrap_err();
        assert!(matches!(e, ServerError::BandwidthNotPositive { .. }), "{e}");
        let e = config(100.0, 10.0, 0.5).check().unwrap_err();
        assert!(matches!(e, ServerError::RateTooLow(_)), "{e}");
        let e = config(1000.0, 10.0, 0.01).check().unwrap_err();
        assert_eq!(
            e.to_string(),
            "stop timeout 0.01 s: must be in [0.05, 60] s"
        );
    }
}
