//! The exceptions: `CanjointError` and its four kinds, each with the `name` of what went wrong
//! (the Rust variant's name, e.g. `NodeSilent`) and its `reason` (the gateway's message).
//! Every error of the library maps to one of them; nothing crosses into Python as a panic.

use std::fmt::Debug;

use canjoint_gateway::bus::BusError as GatewayBusError;
use canjoint_gateway::config::ConfigError as GatewayConfigError;
use canjoint_gateway::rig::RigError;
use canjoint_gateway::session::Fault;
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;

create_exception!(
    _canjoint,
    CanjointError,
    PyException,
    "Every error of canjoint. `name` names what went wrong (e.g. `NodeSilent`), `reason` says it."
);
create_exception!(
    _canjoint,
    FaultError,
    CanjointError,
    "The run stopped on a fault (the joints are safely stopped), or a drive did not answer."
);
create_exception!(
    _canjoint,
    BusError,
    CanjointError,
    "The bus failed (the run ended in the safe stop as far as the bus still worked)."
);
create_exception!(
    _canjoint,
    ConfigError,
    CanjointError,
    "A setting or argument is invalid; nothing was sent to a drive for it."
);
create_exception!(
    _canjoint,
    RefusedError,
    CanjointError,
    "The supervisor refused a command; nothing moved for it."
);

/// Which exception class.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// [`FaultError`].
    Fault,
    /// [`BusError`].
    Bus,
    /// [`ConfigError`].
    Config,
    /// [`RefusedError`].
    Refused,
    /// [`CanjointError`] itself.
    Other,
}

/// An exception to raise, as plain data: made where the interpreter is not attached (a
/// command sent with the GIL released) and raised once it is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Raised {
    /// Its class.
    pub kind: Kind,
    /// What went wrong, by name.
    pub name: String,
    /// The gateway's message.
    pub reason: String,
}

/// An exception of `kind` with `name` and `reason`.
pub fn raise(kind: Kind, name: &str, reason: &str) -> Raised {
    Raised {
        kind,
        name: name.to_owned(),
        reason: reason.to_owned(),
    }
}

impl From<Raised> for PyErr {
    fn from(r: Raised) -> PyErr {
        let err = match r.kind {
            Kind::Fault => FaultError::new_err(r.reason.clone()),
            Kind::Bus => BusError::new_err(r.reason.clone()),
            Kind::Config => ConfigError::new_err(r.reason.clone()),
            Kind::Refused => RefusedError::new_err(r.reason.clone()),
            Kind::Other => CanjointError::new_err(r.reason.clone()),
        };
        Python::attach(|py| {
            let value = err.value(py);
            // Setting an attribute of a fresh exception instance fails only without memory.
            let _ = value.setattr("name", &r.name);
            let _ = value.setattr("reason", &r.reason);
        });
        err
    }
}

/// The name of an enum value's variant, from its derived `Debug` (`NodeSilent { .. }` →
/// `NodeSilent`).
pub fn variant_name(value: &impl Debug) -> String {
    format!("{value:?}")
        .chars()
        .take_while(|c| c.is_alphanumeric() || *c == '_')
        .collect()
}

/// The exception of a fault that stopped a run.
pub fn fault(fault: &Fault) -> Raised {
    let kind = match fault {
        Fault::Bus(e) => bus_kind(e),
        _ => Kind::Fault,
    };
    raise(kind, &variant_name(fault), &fault.to_string())
}

/// What was asked of a bus that cannot be is a bad argument; the rest is the bus failing.
fn bus_kind(e: &GatewayBusError) -> Kind {
    match e {
        GatewayBusError::BadSpec { .. }
        | GatewayBusError::UnknownSpec { .. }
        | GatewayBusError::NotWallClock
        | GatewayBusError::NoSim
        | GatewayBusError::Unencodable { .. }
        | GatewayBusError::NoRemoteFrames { .. }
        | GatewayBusError::Join(_)
        | GatewayBusError::NoRoute { .. }
        | GatewayBusError::Sim(_) => Kind::Config,
        _ => Kind::Bus,
    }
}

/// The exception of a run that could not be made.
pub fn rig(e: &RigError) -> Raised {
    let kind = match e {
        RigError::Bus(bus) => bus_kind(bus),
        RigError::Motion { .. } => Kind::Refused,
        RigError::DriveSilent { .. }
        | RigError::FirmwareUnknown { .. }
        | RigError::OtherMaster { .. }
        | RigError::MixedFirmware { .. } => Kind::Fault,
        RigError::Stopped { fault: f, .. } => return fault(f),
        _ => Kind::Config,
    };
    let name = match e {
        RigError::Bus(inner) => variant_name(inner),
        RigError::Config(inner) => variant_name(inner),
        RigError::Server(inner) => variant_name(inner),
        RigError::Motion { refusal, .. } => variant_name(refusal),
        other => variant_name(other),
    };
    raise(kind, &name, &e.to_string())
}

/// The exception of a configuration that cannot be read.
pub fn config(e: &GatewayConfigError) -> Raised {
    raise(Kind::Config, &variant_name(e), &e.to_string())
}

/// A bad argument of the Python API itself, named by `name`.
pub fn argument(name: &str, reason: impl Into<String>) -> Raised {
    raise(Kind::Config, name, &reason.into())
}

/// The server's refusal of command `cmd`.
pub fn refused(cmd: &str, reason: &str) -> Raised {
    raise(Kind::Refused, cmd, reason)
}

/// A command for a gateway that is closed.
pub fn closed() -> Raised {
    raise(Kind::Other, "Closed", "the gateway is closed")
}
