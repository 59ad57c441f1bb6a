//! canjoint for Python: the joint server embedded in an extension module. A thin adapter over
//! `canjoint_gateway`: runs open through its composition root (`rig`), commands are the
//! server's `Command`s, states its `Snapshot`s, metrics its experiments' scoring, and every
//! error one of a small hierarchy of exceptions. The Python package (`python/canjoint`) adds
//! the close-at-exit guard, the type stubs and the docs.

mod collector;
mod errors;
mod gateway;
mod json;
mod motion;
mod open;
mod run;
mod state;
mod subscription;
mod wait;

use pyo3::prelude::*;

/// The extension module `canjoint._canjoint` (import `canjoint` instead).
#[pymodule]
fn _canjoint(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_class::<gateway::Gateway>()?;
    m.add_class::<motion::Motion>()?;
    m.add_class::<state::State>()?;
    m.add_class::<subscription::Subscription>()?;
    m.add("CanjointError", py.get_type::<errors::CanjointError>())?;
    m.add("FaultError", py.get_type::<errors::FaultError>())?;
    m.add("BusError", py.get_type::<errors::BusError>())?;
    m.add("ConfigError", py.get_type::<errors::ConfigError>())?;
    m.add("RefusedError", py.get_type::<errors::RefusedError>())?;
    Ok(())
}
