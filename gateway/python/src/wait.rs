//! Waiting from Python: in slices with the interpreter detached (other Python threads run),
//! looking at Python's signals between slices, so Ctrl-C is honoured within a slice.

use std::time::{Duration, Instant};

use pyo3::prelude::*;

/// One slice of a wait.
pub const SLICE: Duration = Duration::from_millis(50);

/// Waits until `poll` (which may block up to the slice it is given) returns a value, or
/// `timeout_s` has passed (`Ok(None)`). A signal that raises in Python (Ctrl-C:
/// `KeyboardInterrupt`) first calls `on_signal`, then is raised.
pub fn until<T: Send>(
    py: Python<'_>,
    timeout_s: Option<f64>,
    on_signal: impl FnOnce(Python<'_>),
    mut poll: impl FnMut(Duration) -> Option<T> + Send,
) -> PyResult<Option<T>> {
    let deadline = match timeout_s {
        Some(s) if !(s.is_finite() && s >= 0.0) => {
            return Err(crate::errors::argument(
                "timeout",
                format!("timeout {s}: must be a time in s >= 0, or None"),
            )
            .into());
        }
        Some(s) => Some(Instant::now() + Duration::from_secs_f64(s)),
        None => None,
    };
    loop {
        let slice = deadline.map_or(SLICE, |d| {
            SLICE.min(d.saturating_duration_since(Instant::now()))
        });
        if let Some(value) = py.detach(|| poll(slice)) {
            return Ok(Some(value));
        }
        if let Err(e) = py.check_signals() {
            on_signal(py);
            return Err(e);
        }
        if deadline.is_some_and(|d| Instant::now() >= d) {
            return Ok(None);
        }
    }
}
