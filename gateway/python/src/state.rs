//! A snapshot of the server as a Python object: the cycle's scalars as attributes, each
//! joint's values as numpy arrays in joint order (one element per joint; an arm's joints in
//! the arm's order). The snapshot is shared, not copied: an array is made when it is read.

use std::sync::Arc;

use canjoint_gateway::server::{JointState, Phase, Snapshot};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyAny;

/// The server's state after one control cycle (or a change of phase).
///
/// Scalars: `seq` (cycle number), `t_s` (bus time, s), `phase` (`starting`, `running`,
/// `idle`, `stopped`), `fault` (why the server stopped, once it has), `missed` (snapshots
/// this subscriber lost before this one). Per joint, numpy arrays: `nodes`, `q_rad`,
/// `qd_rad_s`, `tau_m_nm`, `torque_out_nm`, `friction_est_nm`, `friction_comp_nm`,
/// `q_ref_rad` and `qd_ref_rad_s` (NaN without a reference), `k_mu_per_s`, `motion_id`,
/// `motion_elapsed_s`, `friction_true_nm` (the sim's truth, NaN elsewhere); `fresh` says
/// which joints this cycle brought a new sample of. `joints` gives every field as dicts.
#[pyclass(frozen, module = "canjoint", name = "State")]
pub struct State {
    snapshot: Arc<Snapshot>,
}

impl State {
    /// The Python view of `snapshot`.
    pub fn new(snapshot: Arc<Snapshot>) -> Self {
        State { snapshot }
    }

    fn column<'py>(
        &self,
        py: Python<'py>,
        f: impl Fn(&JointState) -> f64,
    ) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.snapshot.joints.iter().map(f).collect())
    }
}

#[pymethods]
impl State {
    /// Cycle number (0 before the first cycle).
    #[getter]
    fn seq(&self) -> u64 {
        self.snapshot.seq
    }

    /// The cycle's time (its latest sample), bus clock, s.
    #[getter]
    fn t_s(&self) -> f64 {
        self.snapshot.t_s
    }

    /// `starting`, `running`, `idle` or `stopped`.
    #[getter]
    fn phase(&self) -> &'static str {
        match self.snapshot.phase {
            Phase::Starting => "starting",
            Phase::Running => "running",
            Phase::Idle => "idle",
            Phase::Stopped => "stopped",
            _ => "unknown",
        }
    }

    /// Why the server stopped, once it has (else None).
    #[getter]
    fn fault(&self) -> Option<String> {
        self.snapshot.fault.clone()
    }

    /// Snapshots this subscriber lost (its queue was full) just before this one.
    #[getter]
    fn missed(&self) -> u64 {
        self.snapshot.missed
    }

    /// The joints' node ids.
    #[getter]
    fn nodes<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u8>> {
        PyArray1::from_vec(py, self.snapshot.joints.iter().map(|j| j.node).collect())
    }

    /// Whether this cycle brought a new sample of each joint.
    #[getter]
    fn fresh<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        PyArray1::from_vec(py, self.snapshot.joints.iter().map(|j| j.fresh).collect())
    }

    /// Position, rad.
    #[getter]
    fn q_rad<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.column(py, |j| j.q_rad)
    }

    /// Velocity (the drive's estimate), rad/s.
    #[getter]
    fn qd_rad_s<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.column(py, |j| j.qd_rad_s)
    }

    /// Motor torque at the link, N·m.
    #[getter]
    fn tau_m_nm<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.column(py, |j| j.tau_m_nm)
    }

    /// The torque sent (after the clamp), N·m.
    #[getter]
    fn torque_out_nm<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.column(py, |j| j.torque_out_nm)
    }

    /// The observer's friction estimate, N·m.
    #[getter]
    fn friction_est_nm<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.column(py, |j| j.friction_est_nm)
    }

    /// The friction compensation in the command, N·m.
    #[getter]
    fn friction_comp_nm<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.column(py, |j| j.friction_comp_nm)
    }

    /// The simulated plant's true friction, N·m (NaN off the embedded sim).
    #[getter]
    fn friction_true_nm<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.column(py, |j| j.probe.friction_nm.unwrap_or(f64::NAN))
    }

    /// The reference position, rad (NaN for motions without one).
    #[getter]
    fn q_ref_rad<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.column(py, |j| j.reference.map_or(f64::NAN, |r| r.q_rad))
    }

    /// The reference velocity, rad/s (NaN for motions without one).
    #[getter]
    fn qd_ref_rad_s<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.column(py, |j| j.reference.map_or(f64::NAN, |r| r.qd_rad_s))
    }

    /// The observer gain in use, 1/s.
    #[getter]
    fn k_mu_per_s<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.column(py, |j| j.k_mu_per_s)
    }

    /// Each joint's motion id (0: the idle behaviour).
    #[getter]
    fn motion_id<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u64>> {
        PyArray1::from_vec(
            py,
            self.snapshot.joints.iter().map(|j| j.motion.id).collect(),
        )
    }

    /// Seconds since each joint's motion started.
    #[getter]
    fn motion_elapsed_s<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.column(py, |j| j.motion.elapsed_s)
    }

    /// Each joint's compensation mode (`none`, `observer`, `model`, `model+observer`).
    #[getter]
    fn compensation(&self) -> Vec<&'static str> {
        self.snapshot
            .joints
            .iter()
            .map(|j| j.compensation.as_str())
            .collect()
    }

    /// Every field of every joint, as the server's JSON has them: a list of dicts.
    #[getter]
    fn joints<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        crate::json::to_python(py, &self.snapshot.joints)
    }

    fn __repr__(&self) -> String {
        let s = &self.snapshot;
        let q: Vec<String> = s.joints.iter().map(|j| format!("{:.4}", j.q_rad)).collect();
        format!(
            "State(seq={}, t_s={:.4}, phase={}, q_rad=[{}])",
            s.seq,
            s.t_s,
            self.phase(),
            q.join(", ")
        )
    }
}
