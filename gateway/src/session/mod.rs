//! Drive sessions: bring a motor driver up, turn its frames into joint feedback, turn
//! torque commands into its frames, supervise it, and stop it safely.
//!
//! The protocol state machines ([`OdriveSession`], [`MitSession`]) are sans-IO: they consume
//! received frames and produce frames to send. Only [`startup`] and [`safe_stop`] touch a
//! [`Bus`](crate::bus::Bus), through the same trait on every transport.

mod command;
mod fault;
mod mit;
mod odrive;
mod sequence;
mod status;

pub use command::DriveCommand;
pub use fault::Fault;
pub use mit::{MitSession, MitSessionConfig};
pub use odrive::{FeedbackMode, OdriveSession, OdriveSessionConfig};
pub use sequence::{Step, Wait, safe_stop, startup};
pub use status::{OdriveStatus, StatusReport, mit_status, mit_status_frames};

use canjoint_protocol::Frame;

use crate::bus::TimedFrame;

/// One cycle's joint feedback, link side.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct JointFeedback {
    /// Receive time of the frame that completed this feedback, bus clock.
    pub t_s: f64,
    /// Joint position in rad.
    pub q_rad: f64,
    /// Joint velocity in rad/s (the drive's estimate, reflected to the link).
    pub qd_rad_s: f64,
    /// Measured q-axis current in A, where the protocol reports it.
    pub iq_measured_a: Option<f64>,
    /// Motor torque at the link in N·m: η·N·K_t·i_q from the measured current (or the
    /// drive's own torque report where it has no current, as in MIT mode).
    pub tau_m_nm: f64,
}

/// What a protocol session does, independent of the transport.
pub trait DriveSession: Send {
    /// The node (ODrive) or motor (MIT) id.
    fn node_id(&self) -> u8;

    /// Frames that bring the drive up, in order, with what to wait for after each batch.
    fn startup_plan(&self) -> Vec<Step>;

    /// Take one received frame. Returns fresh feedback when a cycle's feedback is complete.
    fn on_frame(&mut self, frame: &TimedFrame) -> Result<Option<JointFeedback>, Fault>;

    /// Checks that depend only on time: heartbeat and feedback timeouts.
    fn check(&self, now_s: f64) -> Result<(), Fault>;

    /// Whether feedback must be requested each cycle (it is not streamed).
    fn needs_polling(&self) -> bool;

    /// Frames that request this cycle's feedback when the drive does not stream it.
    fn poll_frames(&self, out: &mut Vec<Frame>);

    /// The frame that carries `command` this cycle.
    fn command_frame(&mut self, command: &DriveCommand) -> Result<Frame, Fault>;

    /// Frames that end in zero torque and an idle drive, in order.
    fn stop_frames(&self) -> Vec<Frame>;

    /// Whether the drive is confirmed ready for torque commands.
    fn is_ready(&self) -> bool;

    /// Why the drive is not ready yet, for the start-up error message.
    fn not_ready_reason(&self) -> String;

    /// Whether `frame` comes from this session's node.
    fn accepts(&self, frame: &Frame) -> bool;
}
