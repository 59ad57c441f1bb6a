//! Drive sessions: the protocol state machine of one motor driver. A session turns the
//! drive's frames into joint feedback, commands into the drive's frames, plans its bring-up
//! and its stop, and notices what the drive reports (errors, leaving closed loop, silence,
//! another master on the bus). Beside the sessions, the exchanges of the maintenance
//! commands: one look at a drive ([`OdriveStatus`]), clearing its errors
//! ([`ErrorClearing`]), rebooting it ([`DriveReboot`]), calibrating it
//! ([`DriveCalibration`]), finding out its firmware ([`FirmwareDetection`]) and reading or
//! writing its settings ([`SdoExchange`], [`ConfigBackup`]).
//!
//! Sessions are sans-IO: frames and times in, frames out. The joint server
//! ([`crate::server`]) moves the frames over a [`Bus`](crate::bus::Bus). Every quantity a
//! session hands out is link side in SI units (rad, rad/s, N·m); a drive's own units
//! (ODrive: turns, motor-side N·m, current) stay inside its session.
//!
//! ```
//! use canjoint_gateway::session::{
//!     DriveCommand, DriveSession, MitDialect, MitSession, MitSessionConfig,
//! };
//! use canjoint_protocol::mit::{MitRanges, ReplyId};
//!
//! let mut session = MitSession::new(MitSessionConfig {
//!     motor_id: 1,
//!     bus: 0,
//!     ranges: MitRanges::preset("ak80-6-v2").unwrap(),
//!     position_gains: (0.0, 0.0),
//!     zero_on_start: false,
//!     reply_timeout_s: 0.35,
//!     dialect: MitDialect::Standard { reply_id: ReplyId::Master(0) },
//! })
//! .unwrap();
//! let frame = session.command_frame(&DriveCommand::Torque { torque_nm: 1.5 }).unwrap();
//! assert_eq!((frame.id().raw(), frame.dlc()), (1, 8));
//! ```

mod calibrate;
mod clear;
mod command;
mod detect;
mod fault;
mod mit;
mod moteus;
mod odrive;
mod other_master;
mod plan;
mod reboot;
mod sdo;
mod status;

pub use calibrate::{
    CalibrationPhase, CalibrationReport, DriveCalibration, NotACalibration, calibration_states,
};
pub use clear::{ClearReport, DamiaoClearing, ErrorClearing};
pub use command::{DriveCommand, DriveReach, PdGains};
pub use detect::{
    DetectedDrive, FirmwareDetection, SILENT_HEARTBEATS, SILENT_MIN_S, heartbeat_node,
};
pub use fault::{Excess, Fault};
pub use mit::{MitDialect, MitSession, MitSessionConfig};
pub use moteus::{MoteusSession, MoteusSessionConfig};
pub use odrive::{
    BackupFileError, ConfigBackup, DriveUnits, Endpoint, EndpointError, Endpoints, FeedbackMode,
    GainEndpoints, KT_AGREEMENT, Mismatch, OdriveSession, OdriveSessionConfig, PlannedWrite,
    PositionGains, UnitsError, ValueError, ValueType, kt_disagreement,
};
pub use other_master::{LISTEN_S as OTHER_MASTER_LISTEN_S, OtherMaster, Watched};
pub use plan::{Step, Wait};
pub use reboot::{DriveReboot, GAP_PERIODS, IGNORED_PERIODS, RebootReport};
pub use sdo::{ANSWER_TIMEOUT_S, READ_TRIES, SdoAccess, SdoAnswer, SdoExchange, WRITE_CONFIRM_S};
pub use status::{OdriveStatus, StatusReport, mit_status, mit_status_frames};

use canjoint_protocol::{DriveProtocol, Frame, TimedFrame};

/// A state change (closed loop, idle) counts as confirmed only from a heartbeat received at
/// least this long after the request, s: a heartbeat already on its way when the request
/// went out shows the old state. 10 ms covers the wire and a round trip over a LAN.
pub const STATE_CONFIRM_MARGIN_S: f64 = 0.01;

/// One sample of a joint's feedback, link side.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct JointFeedback {
    /// When the frame that completed this feedback was on the bus (the transport's
    /// timestamp where it has one), bus clock, s.
    pub t_s: f64,
    /// When this process received that frame, bus clock, s.
    pub rx_s: f64,
    /// Joint position in rad.
    pub q_rad: f64,
    /// Joint velocity in rad/s (the drive's estimate, reflected to the link).
    pub qd_rad_s: f64,
    /// Measured q-axis current in A, where the protocol reports it.
    pub iq_measured_a: Option<f64>,
    /// Motor torque at the link in N·m: from the measured current (ODrive: `η·N·K_t·i_q`) or
    /// the drive's own torque report (MIT).
    pub tau_m_nm: f64,
    /// The protocol's velocity resolution, rad/s (0 where it carries a float).
    pub vel_resolution_rad_s: f64,
    /// How many samples the drive sent since the joint's previous checked sample, this one
    /// included (ODrive: encoder estimates): more than 1 when frames were lost or the loop
    /// took only the newest of a burst (frames held up on the way, then delivered together).
    pub samples_since: u32,
    /// A value stuck at the end of the protocol's wire range (MIT), by name: the drive is
    /// beyond what the protocol can report, so the sample is not a measurement.
    pub pinned: Option<&'static str>,
}

/// Why the drive's own watchdog cannot be armed from here, with how to arm it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct WatchdogUnavailable(pub String);

/// Why a drive's own watchdog will not be armed over CAN, with how to arm it; `None` where it
/// will be (ODrive fw 0.6 with its endpoint file).
pub fn watchdog_unavailable(
    protocol: DriveProtocol,
    node_id: u8,
    has_endpoint_file: bool,
) -> Option<WatchdogUnavailable> {
    use canjoint_protocol::odrive::Profile;
    let text = match protocol {
        DriveProtocol::Odrive(Profile::Fw06) if has_endpoint_file => return None,
        DriveProtocol::Odrive(Profile::Fw06) => format!(
            "node {node_id}: the drive's watchdog is not armed, so a gateway killed with SIGKILL leaves the axis in closed loop; \
             name the firmware's flat_endpoints.json in `[drive] endpoints_file` to arm it over CAN for each run"
        ),
        DriveProtocol::Odrive(_) => format!(
            "node {node_id}: fw 0.5 has no SDO over CAN, so the gateway cannot arm the watchdog; a gateway killed with SIGKILL \
             leaves the axis in closed loop unless it is enabled in the drive: in odrivetool set \
             axis0.config.watchdog_timeout (e.g. 0.1) and axis0.config.enable_watchdog = True, then save_configuration()"
        ),
        _ => format!(
            "motor {node_id}: MIT mode cannot arm the motor's command timeout; it is a firmware setting \
             (CubeMars: CAN timeout in the setup menu or the vendor tool; Damiao: the TIMEOUT register), \
             and a gateway killed with SIGKILL leaves the last command applied unless it is set"
        ),
    };
    Some(WatchdogUnavailable(text))
}

/// What a protocol session does, independent of the transport.
pub trait DriveSession: Send {
    /// The node (ODrive) or motor (MIT) id.
    fn node_id(&self) -> u8;

    /// The protocol this session speaks.
    fn protocol(&self) -> DriveProtocol;

    /// What this drive can be asked for: its torque limit (the controller's clamp), and the
    /// gains its commands may carry.
    fn reach(&self) -> DriveReach;

    /// Frames that bring the drive up, in order, with what to wait for after each batch.
    fn startup_plan(&self) -> Vec<Step>;

    /// Forgets what the last bring-up and stop established (before bringing the drive up
    /// again), keeping what the drive last reported.
    fn reset(&mut self);

    /// Take one received frame. Returns fresh feedback when a sample is complete.
    fn on_frame(&mut self, frame: &TimedFrame) -> Result<Option<JointFeedback>, Fault>;

    /// Checks that depend only on time: heartbeat and reply timeouts.
    fn check(&self, now_s: f64) -> Result<(), Fault>;

    /// Whether feedback must be requested each cycle (it is not streamed).
    fn needs_polling(&self) -> bool;

    /// Frames that request this cycle's feedback when the drive does not stream it.
    fn poll_frames(&mut self, out: &mut Vec<Frame>);

    /// Frames that must precede `command`'s frame this cycle: a drive that takes its gains in
    /// messages of their own (ODrive) gets them when a command's gains change.
    fn gain_frames(&mut self, _command: &DriveCommand, _out: &mut Vec<Frame>) {}

    /// The frame that carries `command` this cycle.
    fn command_frame(&mut self, command: &DriveCommand) -> Result<Frame, Fault>;

    /// Frames that end in zero torque and an idle drive, in order.
    fn stop_frames(&self) -> Vec<Frame>;

    /// Frames sent once the drive has confirmed the stop: what the bring-up changed and an
    /// idle drive may have back (ODrive: its own gains, as read at start-up).
    fn after_stop_frames(&self) -> Vec<Frame> {
        Vec::new()
    }

    /// `frame`, one of this session's frames, went out at `t_s` (bus clock). Sessions learn
    /// from it when a request was made (a state change is confirmed only by what the drive
    /// says after it) and how many commands await a reply.
    fn sent(&mut self, frame: &Frame, t_s: f64);

    /// Whether the drive has confirmed the stop (ODrive: a heartbeat in IDLE received after
    /// the request; MIT: the reply to the motor-mode exit).
    fn stop_confirmed(&self) -> bool;

    /// Frames that arm (`true`) or disarm the drive's own watchdog, or why that is not possible.
    fn watchdog_frames(&self, arm: bool) -> Result<Vec<Frame>, WatchdogUnavailable>;

    /// Whether the drive is confirmed ready for torque commands.
    fn is_ready(&self) -> bool;

    /// Whether the start-up's [`Wait::Checked`] step has its answer, and it passed (sessions
    /// without such a step: always).
    fn startup_checked(&self) -> bool {
        true
    }

    /// Why the drive is not ready yet, for the start-up error message.
    fn not_ready_reason(&self) -> String;

    /// Whether `frame` comes from this session's node (on its bus).
    fn accepts(&self, frame: &TimedFrame) -> bool;

    /// The frames one control cycle puts on the bus for this drive, both directions (for the
    /// bus-load check at start-up).
    fn cycle_frames(&self) -> Vec<canjoint_protocol::wire::WireFrame>;
}
