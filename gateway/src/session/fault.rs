//! Why a run stopped. Every fault ends in zero torque and an idle drive.

use crate::bus::BusError;

/// A condition that ends a run with a safe stop.
#[derive(Debug, thiserror::Error)]
pub enum Fault {
    /// Nothing (or no feedback) heard from the node for too long.
    #[error("node {node_id} silent: no {what} for {silent_for_ms:.0} ms (limit {limit_ms:.0} ms)")]
    NodeSilent {
        node_id: u8,
        what: &'static str,
        silent_for_ms: f64,
        limit_ms: f64,
    },
    /// Too many cycles missed their deadline recently: the loop cannot keep up.
    #[error("control loop overrun: {missed} of the last {window} cycles missed their deadline")]
    LoopOverrun { missed: u32, window: u32 },
    /// The drive reports an error.
    #[error("node {node_id} reports drive errors: {errors} (axis state {state})")]
    DriveError {
        node_id: u8,
        errors: String,
        state: String,
    },
    /// The drive left closed-loop control on its own.
    #[error("node {node_id} left closed-loop control: axis state is now {state}")]
    LeftClosedLoop { node_id: u8, state: String },
    /// The bus failed.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// A feedback value or a computed command is not a finite number.
    #[error("{what} is not finite ({value})")]
    NonFinite { what: &'static str, value: f64 },
    /// A measured value is outside its configured limit.
    #[error("{what} = {value:.3} exceeds the limit {limit:.3}")]
    Limit {
        what: &'static str,
        value: f64,
        limit: f64,
    },
    /// The start-up sequence did not complete.
    #[error("node {node_id} start-up failed at `{step}`: {reason}")]
    StartupFailed {
        node_id: u8,
        step: &'static str,
        reason: String,
    },
    /// The protocol cannot carry a command (e.g. a feed-forward outside its wire range).
    #[error("command rejected by the protocol codec: {reason}")]
    CommandRejected { reason: String },
    /// The controller refused the cycle's inputs (e.g. a non-finite measurement).
    #[error("controller: {reason}")]
    Control { reason: String },
    /// Stopped by Ctrl-C or SIGTERM.
    #[error("interrupted (Ctrl-C / SIGTERM)")]
    Interrupted,
}

impl Fault {
    /// Process exit code for this fault: 130 for an interrupt, 3 for bus problems, 2 otherwise.
    pub fn exit_code(&self) -> i32 {
        match self {
            Fault::Interrupted => 130,
            Fault::Bus(_) => 3,
            _ => 2,
        }
    }
}
