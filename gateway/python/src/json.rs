//! Values crossing as JSON: what the gateway serialises (metrics, joint states) becomes Python
//! dicts and lists with the same keys as the CLI's `--json`; a configuration dict becomes TOML.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyAny;
use serde::Serialize;

use crate::errors::{self, Raised};

/// `value` as Python objects, through its JSON (NaN and infinities become None, as in the
/// CLI's output).
pub fn to_python<'py>(py: Python<'py>, value: &impl Serialize) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(value).map_err(|e| PyValueError::new_err(e.to_string()))?;
    py.import("json")?.call_method1("loads", (text,))
}

/// A configuration given as a dict (the TOML file's tables as nested dicts), as TOML text.
pub fn dict_to_toml(py: Python<'_>, dict: &Bound<'_, PyAny>) -> PyResult<Result<String, Raised>> {
    let text: String = py
        .import("json")?
        .call_method1("dumps", (dict,))?
        .extract()?;
    let value: serde_json::Value = match serde_json::from_str(&text) {
        Ok(v) => v,
        Err(e) => return Ok(Err(errors::argument("config", e.to_string()))),
    };
    Ok(
        toml::to_string(&value)
            .map_err(|e| errors::argument("config", format!("config dict: {e}"))),
    )
}
