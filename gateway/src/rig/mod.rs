//! The composition root: from a resolved configuration and a bus spec to a running joint
//! server. Every front end opens its runs here — the command line, an embedding program,
//! the network server's tests — so each gets the same start: the bus opened (the embedded
//! sim, SocketCAN, socketcand, or one per bus of an arm), every ODrive's firmware asked
//! before anything else is sent, another master listened for, the drive sessions and the
//! server built from the one configuration, the bus budget checked, and the server's safe
//! stop from its first frame.
//!
//! [`Setup`] is the request (bus, protocol as named, nodes, configuration);
//! [`Setup::prepare`] makes it a [`Bench`], the only way to get one; [`Bench::server_builder`]
//! and [`Bench::serve`] start a server on it.
//!
//! ```
//! use canjoint_gateway::Interrupt;
//! use canjoint_gateway::config::GatewayConfig;
//! use canjoint_gateway::rig::{Sends, Setup};
//! use canjoint_gateway::server::{Command, Subscription, Then};
//!
//! let setup = Setup::new(
//!     "sim".parse().unwrap(),
//!     "odrive".parse().unwrap(),
//!     vec![0],
//!     GatewayConfig::default(),
//!     Interrupt::new(),
//! );
//! // Asks the drive for its firmware (the embedded sim's is fw 0.6) before anything else.
//! let bench = setup.prepare(Sends::Commands).unwrap();
//! assert_eq!(bench.detected()[0].protocol, "odrive-0.6");
//!
//! let mut builder = bench.server_builder(false).queue(Command::Step {
//!     joint: None,
//!     vel_rad_s: 0.5,
//!     ramp_s: 0.0,
//!     duration_s: 0.2,
//!     then: Then::Shutdown,
//! });
//! let snapshots = builder.subscribe(Subscription::record());
//! let server = bench.serve(builder).unwrap();
//! let last = snapshots.iter().last().unwrap();
//! let outcome = server.join();
//! assert!(outcome.fault.is_none(), "{:?}", outcome.fault);
//! assert!((last.joints[0].qd_rad_s - 0.5).abs() < 0.1);
//! ```

mod bench;
mod factory;
mod firmware;
mod masters;
mod open;
mod setup;

use canjoint_protocol::ProtocolError;
use canjoint_protocol::odrive::Profile;

use crate::bus::BusError;
use crate::config::ConfigError;
use crate::observer::ObserverError;
use crate::server::{MotionRefused, ServerError};
use crate::session::{EndpointError, Fault};

#[cfg(feature = "sim")]
pub use bench::SimOptions;
pub use bench::{Bench, RunOptions};
pub use factory::{server_config, sessions};
pub use firmware::DETECT_TIMEOUT_S;
pub use masters::Sends;
pub use open::{create_output, labelled_path};
pub use setup::Setup;

/// Why a run could not be made, or stopped; every variant before any motion unless it says
/// otherwise.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RigError {
    /// The bus could not be opened.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// A setting is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The server refused its configuration.
    #[error(transparent)]
    Server(#[from] ServerError),
    /// A frame could not be encoded.
    #[error(transparent)]
    Protocol(#[from] ProtocolError),
    /// The observer's settings are invalid.
    #[error(transparent)]
    Observer(#[from] ObserverError),
    /// The endpoint file does not fit the firmware found.
    #[error("[drive] endpoints_file: {0}")]
    Endpoints(EndpointError),
    /// A node id is named twice.
    #[error("--node {}: node {node} is named twice; one drive can have one master only", join(.nodes))]
    NodeTwice {
        /// The nodes as named.
        nodes: Vec<u8>,
        /// The one named twice.
        node: u8,
    },
    /// An arm's run names other nodes than the arm's joints.
    #[error("--node {}: the arm's joints are nodes {} (in this order); leave --node out", join(.nodes), join(.arm_nodes))]
    NotTheArmsNodes {
        /// The nodes as named.
        nodes: Vec<u8>,
        /// The arm's.
        arm_nodes: Vec<u8>,
    },
    /// An ODrive node id above the CANSimple range.
    #[error("--node {node}: an ODrive node id is 0..={max}", max = canjoint_protocol::odrive::UNADDRESSED_NODE)]
    NodeOutOfRange {
        /// The id.
        node: u8,
    },
    /// The arm's model cannot be built.
    #[error("the arm: {0}")]
    ArmModel(canjoint_dynamics::ArmSourceError),
    /// The arm's joints mix protocols on one bus.
    #[error("the arm: {0}")]
    ArmBuses(crate::config::arm::MixedProtocols),
    /// A drive answered nothing to the firmware detection.
    #[error(
        "node {node} silent on {bus}: no Get_Version reply and no heartbeat within {DETECT_TIMEOUT_S} s (is it powered, and on this bus as node {node}?)"
    )]
    DriveSilent {
        /// The node.
        node: u8,
        /// Its bus.
        bus: String,
    },
    /// A drive's heartbeats did not tell its firmware.
    #[error("node {node} on {bus}: firmware unknown: no Get_Version reply, and {heartbeats} of the {silent} heartbeats that tell fw 0.5 within {DETECT_TIMEOUT_S} s; a fw 0.5 drive with a slow heartbeat needs --protocol odrive-0.5", silent = crate::session::SILENT_HEARTBEATS)]
    FirmwareUnknown {
        /// The node.
        node: u8,
        /// Its bus.
        bus: String,
        /// The heartbeats heard.
        heartbeats: u32,
    },
    /// The firmware named is not the one the drive runs.
    #[error("--protocol {named}: node {node} on {bus} runs fw {firmware} ({}), which {named} would misread; use --protocol {found}, or odrive to detect it", firmware::evidence(*.runs))]
    FirmwareContradicted {
        /// The profile named.
        named: Profile,
        /// The node.
        node: u8,
        /// Its bus.
        bus: String,
        /// The firmware it runs.
        firmware: String,
        /// The profile of that firmware.
        runs: Profile,
        /// The protocol that speaks it.
        found: &'static str,
    },
    /// Two drives on one bus run different firmware.
    #[error(
        "nodes {node} ({protocol}) and {other} ({other_protocol}) are both on {bus}: the drives on one bus must speak one protocol"
    )]
    MixedFirmware {
        /// One node.
        node: u8,
        /// Its protocol.
        protocol: &'static str,
        /// Another.
        other: u8,
        /// Its protocol.
        other_protocol: &'static str,
        /// The bus.
        bus: String,
    },
    /// Another host commands one of the drives.
    #[error(
        "another master is on {bus}: {evidence}; no command was sent (stop the other host first)"
    )]
    OtherMaster {
        /// The bus.
        bus: String,
        /// What was heard.
        evidence: String,
    },
    /// Two Damiao motors whose replies could not be told apart.
    #[error(
        "Damiao motors {a} and {b}: a Damiao reply carries only the low four bits of the motor's id, so their replies could not be told apart; give them ids that differ in those bits"
    )]
    DamiaoAlias {
        /// One motor id.
        a: u8,
        /// The other.
        b: u8,
    },
    /// An experiment longer than one may be.
    #[error("duration {} s: an experiment lasts at most {} s (run `gateway serve` for longer)", canjoint_protocol::Shortest(*.duration_s), canjoint_protocol::Shortest(crate::experiment::MAX_EXPERIMENT_S))]
    Duration {
        /// The duration asked for, s.
        duration_s: f64,
    },
    /// A joint-space run with a trajectory count unlike the joints'.
    #[error("{label}: {trajectories} trajectories for {joints} joints")]
    TrajectoryCount {
        /// The run.
        label: String,
        /// Trajectories given.
        trajectories: usize,
        /// Joints.
        joints: usize,
    },
    /// The supervisor refuses a run's motion.
    #[error("{label}: {refusal}")]
    Motion {
        /// The run.
        label: String,
        /// Why.
        refusal: MotionRefused,
    },
    /// An arm experiment without an arm.
    #[error("an arm experiment needs an arm: give --arm FILE")]
    NeedsArm,
    /// An arm motion with too few or too many amplitudes or frequencies.
    #[error("the arm has {joints} joints: give as many amplitudes and frequencies")]
    ArmMotionLength {
        /// The arm's joints.
        joints: usize,
    },
    /// A model mismatch that only the embedded sim can make.
    #[error("{mismatch}: only the embedded sim's motor can be given another K_t")]
    MismatchNeedsSim {
        /// The mismatch.
        mismatch: String,
    },
    /// Model-mismatch runs on a bench whose start-up reads the drive's K_t back.
    #[error(
        "compare --mismatch on {bus}: with [drive] endpoints_file a fw 0.6 start-up reads the drive's K_t back and refuses the gateway K_t errors these runs make; run it with a configuration without the endpoint file (which also leaves the drive's watchdog unarmed)"
    )]
    MismatchWithEndpoints {
        /// The bus.
        bus: String,
    },
    /// One run of several stopped on a fault (during motion).
    #[error("run {run}: {fault}")]
    Stopped {
        /// The run's label.
        run: String,
        /// Why it stopped.
        fault: Fault,
    },
    /// A record file could not be created.
    #[error("{what}: {error}")]
    Record {
        /// Which record, e.g. `--candump out.log`.
        what: String,
        /// Why (shown in the message, so not the source).
        error: std::io::Error,
    },
}

impl RigError {
    /// Whether a drive did not answer what it was asked before the run (it may be off, or
    /// on another bus), as opposed to a refusal of what was asked.
    pub fn is_no_answer(&self) -> bool {
        matches!(
            self,
            RigError::DriveSilent { .. } | RigError::FirmwareUnknown { .. }
        )
    }
}

/// `1,2,3`.
fn join(nodes: &[u8]) -> String {
    nodes
        .iter()
        .map(u8::to_string)
        .collect::<Vec<_>>()
        .join(",")
}
