//! Exit codes: 0 success, 1 bad input (or an output that could not be written), 2 a run that
//! stopped on a fault or a drive that did not answer, 3 a bus error, 130 a signal.

use canjoint_gateway::bus::BusError;
use canjoint_gateway::experiment::IdentifyError;
use canjoint_gateway::rig::RigError;
use canjoint_gateway::session::Fault;

/// A failure with its own exit code, made from a fault.
#[derive(Debug)]
pub struct ExitError {
    /// Process exit code.
    pub code: u8,
    /// One-line reason.
    pub message: String,
}

impl std::fmt::Display for ExitError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for ExitError {}

/// The exit code of a fault that stopped a run.
pub fn fault_code(fault: &Fault) -> u8 {
    match fault {
        Fault::Interrupted { .. } => 130,
        Fault::Bus(BusError::Interrupted { .. }) => 130,
        Fault::Bus(_) => 3,
        // The run stopped safely, but its record is incomplete: an output that could not be
        // written, like the CSV found unwritable before the start.
        Fault::RecordFailed { .. } => 1,
        _ => 2,
    }
}

/// The command's error for a run's fault.
pub fn from_fault(fault: &Fault) -> anyhow::Error {
    ExitError {
        code: fault_code(fault),
        message: fault.to_string(),
    }
    .into()
}

fn bus_code(e: &BusError) -> u8 {
    match e {
        BusError::Interrupted { .. } => 130,
        // What was asked of the bus cannot be: bad input, not a bus failure.
        BusError::BadSpec { .. }
        | BusError::UnknownSpec { .. }
        | BusError::NotWallClock
        | BusError::NoSim
        | BusError::Unencodable { .. }
        | BusError::NoRemoteFrames { .. }
        | BusError::Join(_)
        | BusError::NoRoute { .. } => 1,
        #[cfg(feature = "sim")]
        BusError::Sim(_) => 1,
        _ => 3,
    }
}

/// An error and its causes on one line, each cause once: a cause whose text its error's
/// message already shows is not repeated.
pub fn one_line(error: &anyhow::Error) -> String {
    let mut line = error.to_string();
    for cause in error.chain().skip(1) {
        let text = cause.to_string();
        if !line.contains(&text) {
            line.push_str(": ");
            line.push_str(&text);
        }
    }
    line
}

/// The exit code of any error a command returns.
pub fn code_of(error: &anyhow::Error) -> u8 {
    for cause in error.chain() {
        if let Some(exit) = cause.downcast_ref::<ExitError>() {
            return exit.code;
        }
        if let Some(fault) = cause.downcast_ref::<Fault>() {
            return fault_code(fault);
        }
        if let Some(bus) = cause.downcast_ref::<BusError>() {
            return bus_code(bus);
        }
        if let Some(rig) = cause.downcast_ref::<RigError>() {
            return match rig {
                RigError::Bus(bus) => bus_code(bus),
                RigError::Stopped { fault, .. } => fault_code(fault),
                rig if rig.is_no_answer() => 2,
                _ => 1,
            };
        }
        if let Some(IdentifyError::Stopped(fault)) = cause.downcast_ref::<IdentifyError>() {
            return fault_code(fault);
        }
    }
    1
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_cause_its_message_shows_is_not_repeated() {
        let shown = anyhow::Error::new(std::io::Error::other("No such file"))
            .context("--zenoh-config x: No such file");
        assert_eq!(super::one_line(&shown), "--zenoh-config x: No such file");
        let hidden =
            anyhow::Error::new(std::io::Error::other("No such file")).context("--zenoh-config x");
        assert_eq!(super::one_line(&hidden), "--zenoh-config x: No such file");
    }
}
