//! A motion's handle: its id, and `wait()` for its end and its metrics, scored as the CLI
//! scores its experiments ([`canjoint_gateway::experiment`]), so the keys and the numbers are
//! those of `gateway step --json` and `gateway sine --json`.

use std::sync::{Arc, OnceLock};

use canjoint_gateway::experiment::{SINE_SKIP_S, step_metrics, tracking_metrics};
use canjoint_gateway::record::CycleRow;
use pyo3::exceptions::PyTimeoutError;
use pyo3::prelude::*;
use pyo3::types::PyAny;

use crate::collector::Collector;
use crate::gateway::Gateway;

/// How a motion is scored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Scoring {
    /// A velocity step to this velocity, rad/s (`gateway step`).
    Step(f64),
    /// Reference tracking after this many seconds (`gateway sine` skips its first second).
    Tracking(f64),
}

impl Scoring {
    /// The scoring of a sinusoid, as `gateway sine` scores it.
    pub fn sine() -> Self {
        Scoring::Tracking(SINE_SKIP_S)
    }
}

/// A motion the gateway started: `wait()` for its end and its metrics.
///
/// The motion ends by itself (a step, ramp, sine or impedance at its duration), when another
/// command replaces it on its joints, at `stop()`, or with the server. `wait()` then returns
/// the metrics of its first joint as a dict with the keys of the CLI's `--json` `metrics`
/// (None when the motion had no cycle to score, e.g. a torque with no reference); `joints`
/// has every joint's, as the CLI's `joints`. If the server stopped on a fault during the
/// motion, `wait()` raises it.
#[pyclass(frozen, module = "canjoint", name = "Motion")]
pub struct Motion {
    id: u64,
    command: &'static str,
    scoring: Scoring,
    nodes: Vec<u8>,
    k_mu_per_s: f64,
    collector: Arc<Collector>,
    gateway: Py<Gateway>,
    metrics: OnceLock<Vec<(u8, serde_json::Value)>>,
}

/// Everything a handle needs to know of its motion.
pub struct MotionSpec {
    /// The server's motion id.
    pub id: u64,
    /// The command's name.
    pub command: &'static str,
    /// How it is scored.
    pub scoring: Scoring,
    /// The joints it moves, by node.
    pub nodes: Vec<u8>,
    /// The observer gain of the run when it started, 1/s (the friction score's skip).
    pub k_mu_per_s: f64,
}

impl Motion {
    /// The handle of `spec`, whose rows `collector` keeps.
    pub fn new(spec: MotionSpec, collector: Arc<Collector>, gateway: Py<Gateway>) -> Self {
        Motion {
            id: spec.id,
            command: spec.command,
            scoring: spec.scoring,
            nodes: spec.nodes,
            k_mu_per_s: spec.k_mu_per_s,
            collector,
            gateway,
            metrics: OnceLock::new(),
        }
    }

    /// Each joint's metrics, as JSON, from the motion's rows.
    fn score(&self, rows: &[CycleRow]) -> Vec<(u8, serde_json::Value)> {
        self.nodes
            .iter()
            .map(|&node| {
                let own: Vec<CycleRow> = rows.iter().filter(|r| r.node == node).copied().collect();
                let value = match self.scoring {
                    Scoring::Step(vel) => {
                        serde_json::to_value(step_metrics(&own, vel, self.k_mu_per_s))
                    }
                    Scoring::Tracking(skip_s) => {
                        serde_json::to_value(tracking_metrics(&own, skip_s, self.k_mu_per_s))
                    }
                };
                (node, value.unwrap_or(serde_json::Value::Null))
            })
            .collect()
    }
}

/// What a wait found.
enum Ended {
    /// The rows of a motion that ended while the server ran on.
    Rows(Vec<CycleRow>),
    /// The server ended during the motion.
    WithServer(Vec<CycleRow>),
}

#[pymethods]
impl Motion {
    /// The server's motion id (the `motion_id` of the joints' states while it runs).
    #[getter]
    fn id(&self) -> u64 {
        self.id
    }

    /// The command that started it (`step`, `sine`, …).
    #[getter]
    fn command(&self) -> &'static str {
        self.command
    }

    /// Whether the motion has ended.
    fn done(&self) -> bool {
        self.collector
            .lock()
            .tracks
            .get(&self.id)
            .is_none_or(|t| t.ended)
    }

    /// Waits for the motion's end and returns its metrics (see the class's doc). `timeout`:
    /// at most this many seconds (wall clock), then `TimeoutError`; None waits as long as it
    /// takes. Ctrl-C during the wait stops the joints (the safe stop), then raises
    /// `KeyboardInterrupt`.
    #[pyo3(signature = (timeout=None))]
    fn wait<'py>(&self, py: Python<'py>, timeout: Option<f64>) -> PyResult<Bound<'py, PyAny>> {
        if self.metrics.get().is_none() {
            let id = self.id;
            let ended = crate::wait::until(
                py,
                timeout,
                |py| self.gateway.get().stop_on_signal(py),
                |slice| {
                    self.collector
                        .wait_for(slice, |known| match known.tracks.get(&id) {
                            None => Some(Ended::Rows(Vec::new())),
                            Some(t) if t.ended_with_server => {
                                Some(Ended::WithServer(t.rows.clone()))
                            }
                            Some(t) if t.ended => Some(Ended::Rows(t.rows.clone())),
                            Some(_) => None,
                        })
                },
            )?;
            let rows = match ended {
                None => {
                    return Err(PyTimeoutError::new_err(format!(
                        "motion {} ({}) still running after {} s",
                        self.id,
                        self.command,
                        timeout.unwrap_or_default()
                    )));
                }
                Some(Ended::Rows(rows)) => rows,
                Some(Ended::WithServer(rows)) => {
                    if let Some(fault) = self.gateway.get().take_fault(py) {
                        return Err(fault.into());
                    }
                    rows
                }
            };
            let scored = py.detach(|| self.score(&rows));
            let _ = self.metrics.set(scored);
        }
        let first = self
            .metrics
            .get()
            .and_then(|m| m.first())
            .map_or(&serde_json::Value::Null, |(_, v)| v);
        crate::json::to_python(py, first)
    }

    /// Every joint's metrics once `wait()` has returned: a list of `{"node": …, "metrics":
    /// …}`, as the CLI's `joints`; None before.
    #[getter]
    fn joints<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        let Some(metrics) = self.metrics.get() else {
            return Ok(None);
        };
        let list: Vec<serde_json::Value> = metrics
            .iter()
            .map(|(node, m)| serde_json::json!({ "node": node, "metrics": m }))
            .collect();
        crate::json::to_python(py, &list).map(Some)
    }

    fn __repr__(&self) -> String {
        format!("Motion(id={}, command={:?})", self.id, self.command)
    }
}

impl Drop for Motion {
    fn drop(&mut self) {
        self.collector.forget(self.id);
    }
}
