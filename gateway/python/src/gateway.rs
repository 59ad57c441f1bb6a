//! `canjoint.Gateway`, as Python sees it: opening a run through the composition root, the
//! server's commands, the state, subscriptions and the end in the safe stop. The run's life
//! behind these methods is in [`crate::run`].

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use canjoint_gateway::Interrupt;
use canjoint_gateway::controller::{Compensation, PositionLoop};
use canjoint_gateway::server::{Command, Point, Subscription as Wanted, Then};
use numpy::PyReadonlyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyAny, PyDict, PyTuple};

use crate::collector::Collector;
use crate::errors;
use crate::motion::{Motion, Scoring};
use crate::open::{ConfigSource, OpenArgs, Opened, open};
use crate::run::{Inner, Life};
use crate::state::State;
use crate::subscription::{Feed, Subscription};

/// A run of the joint server on a bus, with its drives, its supervisor and its safe stop.
///
/// `Gateway(bus="sim", protocol="odrive", nodes=None, config=None, arm=None, *,
/// compensation="observer", k_mu=None, rate_hz=None, faults=None, seed=None,
/// payload_kg=None, real_time=False, candump=None)` opens the run as every `gateway`
/// command does: the configuration read once (`config`: a TOML file or a dict of its tables;
/// `arm`: an arm file), every ODrive asked for its firmware, another master listened for.
/// Nothing else is sent until the first motion, which brings the drives up (so the first
/// motion of a run on the embedded sim in virtual time starts on its first cycle, exactly as
/// the CLI's experiments do).
///
/// Use it as a context manager, or call `close()`: both end in the safe stop (zero torque,
/// then the drives idle, confirmed by them). An exception in the `with` block stops the
/// joints too. Ctrl-C during any wait stops them safely, then raises `KeyboardInterrupt`.
///
/// Commands from any number of threads are serialised: each is sent and answered before the
/// next is sent. A motion replaces the one running on its joints.
#[pyclass(frozen, subclass, weakref, module = "canjoint", name = "Gateway")]
pub struct Gateway {
    pub(crate) inner: Mutex<Inner>,
    pub(crate) collector: Arc<Collector>,
    pub(crate) interrupt: Interrupt,
    pub(crate) bus: String,
    pub(crate) protocol: String,
    pub(crate) nodes: Vec<u8>,
    pub(crate) rate_hz: f64,
    pub(crate) default_k_mu_per_s: f64,
}

/// A joint id from Python: a node id 0..=255.
type Joint = Option<u8>;

#[pymethods]
impl Gateway {
    #[new]
    #[pyo3(signature = (bus="sim", protocol="odrive", nodes=None, config=None, arm=None, *, compensation="observer", k_mu=None, rate_hz=None, faults=None, seed=None, payload_kg=None, real_time=false, candump=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        bus: &str,
        protocol: &str,
        nodes: Option<Vec<u8>>,
        config: Option<&Bound<'_, PyAny>>,
        arm: Option<PathBuf>,
        compensation: &str,
        k_mu: Option<f64>,
        rate_hz: Option<f64>,
        faults: Option<Vec<String>>,
        seed: Option<u64>,
        payload_kg: Option<f64>,
        real_time: bool,
        candump: Option<PathBuf>,
    ) -> PyResult<Self> {
        let config = match config {
            None => ConfigSource::Defaults,
            Some(c) if c.is_instance_of::<PyDict>() => {
                ConfigSource::Text(crate::json::dict_to_toml(py, c)??)
            }
            Some(c) => ConfigSource::File(c.extract()?),
        };
        let args = OpenArgs {
            bus: bus.to_owned(),
            protocol: protocol.to_owned(),
            nodes: nodes.unwrap_or_default(),
            config,
            arm,
            compensation: compensation.to_owned(),
            k_mu_per_s: k_mu,
            rate_hz,
            faults: faults.unwrap_or_default(),
            seed,
            payload_kg,
            real_time,
            candump,
        };
        let Opened {
            bench,
            compensation,
            interrupt,
        } = py.detach(|| open(&args))?;
        let drive = bench.config.control.position_loop == PositionLoop::Drive;
        let mut config =
            canjoint_gateway::rig::server_config(&bench.config, &bench.node_ids, drive);
        for joint in &mut config.joints {
            joint.compensation = compensation;
        }
        Ok(Gateway {
            bus: bench.bus_names(),
            protocol: bench.protocol.to_string(),
            nodes: bench.node_ids.clone(),
            rate_hz: bench.config.control.rate_hz,
            default_k_mu_per_s: bench.config.control.k_mu_per_s,
            interrupt,
            collector: Arc::new(Collector::default()),
            inner: Mutex::new(Inner {
                life: Life::Pending {
                    bench: Box::new(bench),
                    config,
                    feeds: Vec::new(),
                },
                ending: None,
            }),
        })
    }

    /// Where the joints are (`sim`, `can0`, an arm's buses joined with ` + `).
    #[getter]
    fn bus(&self) -> &str {
        &self.bus
    }

    /// The drives' protocol, made certain (`odrive-0.6` once the firmware is known).
    #[getter]
    fn protocol(&self) -> &str {
        &self.protocol
    }

    /// The joints' node ids, in joint order.
    #[getter]
    fn nodes(&self) -> Vec<u32> {
        self.nodes.iter().map(|&n| u32::from(n)).collect()
    }

    /// The control loop's rate, Hz.
    #[getter]
    fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    /// Whether the server has not ended and the gateway is not closed.
    #[getter]
    fn running(&self, py: Python<'_>) -> bool {
        py.detach(|| {
            let mut inner = self.lock();
            self.reap(&mut inner);
            !matches!(inner.life, Life::Ended)
        })
    }

    /// The latest state (None before the first motion).
    #[getter]
    fn state(&self) -> Option<State> {
        self.collector.lock().latest.clone().map(State::new)
    }

    /// How the server ended (None while it runs): a dict with `fault` (its message, or None),
    /// `fault_name`, `stop_error`, `elapsed_s`, `timing` (the CLI's `--json` `timing`) and
    /// `record_error` (the candump record's).
    #[getter]
    fn outcome<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        let json = py.detach(|| {
            let mut inner = self.lock();
            self.reap(&mut inner);
            inner.ending.as_ref().map(|e| e.json.clone())
        });
        json.map(|j| crate::json::to_python(py, &j)).transpose()
    }

    /// Hold the present position with friction compensation (brings the drives up).
    #[pyo3(signature = (joint=None))]
    fn hold(slf: &Bound<'_, Self>, joint: Joint) -> PyResult<Option<Motion>> {
        Self::command(
            slf,
            Command::Hold { joint },
            Scoring::Tracking(0.0),
            f64::INFINITY,
        )
    }

    /// Command a link torque, N·m, sent as is (no friction compensation).
    #[pyo3(signature = (torque_nm, joint=None))]
    fn torque(slf: &Bound<'_, Self>, torque_nm: f64, joint: Joint) -> PyResult<Option<Motion>> {
        let command = Command::Torque { joint, torque_nm };
        Self::command(slf, command, Scoring::Tracking(0.0), f64::INFINITY)
    }

    /// Turn at a constant velocity, rad/s (a position ramp from the present reference).
    #[pyo3(signature = (vel_rad_s, joint=None))]
    fn velocity(slf: &Bound<'_, Self>, vel_rad_s: f64, joint: Joint) -> PyResult<Option<Motion>> {
        let command = Command::Velocity { joint, vel_rad_s };
        Self::command(slf, command, Scoring::Tracking(0.0), f64::INFINITY)
    }

    /// Hold this position, rad (within the following-error bound of the present one; use
    /// `ramp` to go further).
    #[pyo3(signature = (q_rad, joint=None))]
    fn position(slf: &Bound<'_, Self>, q_rad: f64, joint: Joint) -> PyResult<Option<Motion>> {
        let command = Command::Position { joint, q_rad };
        Self::command(slf, command, Scoring::Tracking(0.0), f64::INFINITY)
    }

    /// A velocity step from rest to `vel_rad_s` for `duration_s` (`ramp_s` > 0 ramps it),
    /// scored as `gateway step` scores it.
    #[pyo3(signature = (vel_rad_s, duration_s=3.0, ramp_s=0.0, joint=None))]
    fn step(
        slf: &Bound<'_, Self>,
        vel_rad_s: f64,
        duration_s: f64,
        ramp_s: f64,
        joint: Joint,
    ) -> PyResult<Option<Motion>> {
        let command = Command::Step {
            joint,
            vel_rad_s,
            ramp_s,
            duration_s,
            then: Then::Idle,
        };
        Self::command(slf, command, Scoring::Step(vel_rad_s), duration_s)
    }

    /// Move to `to_rad` in `duration_s`, with smooth start and stop.
    #[pyo3(signature = (to_rad, duration_s, joint=None))]
    fn ramp(
        slf: &Bound<'_, Self>,
        to_rad: f64,
        duration_s: f64,
        joint: Joint,
    ) -> PyResult<Option<Motion>> {
        let command = Command::Ramp {
            joint,
            to_rad,
            duration_s,
            then: Then::Idle,
        };
        Self::command(slf, command, Scoring::Tracking(0.0), duration_s)
    }

    /// The position sinusoid `q₀ + A·sin 2πft` for `duration_s`, scored as `gateway sine`
    /// scores it (its first second skipped).
    #[pyo3(signature = (amplitude_rad, frequency_hz, duration_s=6.0, joint=None))]
    fn sine(
        slf: &Bound<'_, Self>,
        amplitude_rad: f64,
        frequency_hz: f64,
        duration_s: f64,
        joint: Joint,
    ) -> PyResult<Option<Motion>> {
        let command = Command::Sine {
            joint,
            amplitude_rad,
            frequency_hz,
            duration_s,
            then: Then::Idle,
        };
        Self::command(slf, command, Scoring::sine(), duration_s)
    }

    /// Stream points: numpy arrays (or sequences) of times on the server's clock (the `t_s`
    /// of its states), positions, rad, and optionally velocities, rad/s. Points sent while a
    /// stream runs extend it (same motion id); at the last point the joint holds.
    #[pyo3(signature = (t_s, q_rad, qd_rad_s=None, joint=None))]
    fn points(
        slf: &Bound<'_, Self>,
        t_s: PyReadonlyArray1<'_, f64>,
        q_rad: PyReadonlyArray1<'_, f64>,
        qd_rad_s: Option<PyReadonlyArray1<'_, f64>>,
        joint: Joint,
    ) -> PyResult<Option<Motion>> {
        let t = t_s.as_array();
        let q = q_rad.as_array();
        let qd = qd_rad_s.as_ref().map(|a| a.as_array());
        if t.len() != q.len() || qd.as_ref().is_some_and(|v| v.len() != t.len()) {
            return Err(errors::argument(
                "points",
                format!(
                    "t_s, q_rad and qd_rad_s must have one length: {}, {}{}",
                    t.len(),
                    q.len(),
                    qd.as_ref()
                        .map_or(String::new(), |v| format!(", {}", v.len()))
                ),
            )
            .into());
        }
        let points: Vec<Point> = (0..t.len())
            .map(|i| Point {
                t_s: t[i],
                q_rad: q[i],
                qd_rad_s: qd.as_ref().map(|v| v[i]),
            })
            .collect();
        let command = Command::Points { joint, points };
        Self::command(slf, command, Scoring::Tracking(0.0), f64::INFINITY)
    }

    /// Hold a virtual spring–damper (N·m/rad, N·m·s/rad) around the present position for
    /// `duration_s`, with the friction compensation at the measured velocity.
    #[pyo3(signature = (stiffness_nm_per_rad, damping_nm_s_per_rad, duration_s, joint=None))]
    fn impedance(
        slf: &Bound<'_, Self>,
        stiffness_nm_per_rad: f64,
        damping_nm_s_per_rad: f64,
        duration_s: f64,
        joint: Joint,
    ) -> PyResult<Option<Motion>> {
        let command = Command::Impedance {
            joint,
            stiffness_nm_per_rad,
            damping_nm_s_per_rad,
            duration_s,
            then: Then::Idle,
        };
        Self::command(slf, command, Scoring::Tracking(0.0), duration_s)
    }

    /// Change the friction compensation (`none`, `observer`, `model`, `model+observer`)
    /// and/or the observer gain K_μ, 1/s, while running.
    #[pyo3(signature = (mode=None, k_mu=None, joint=None))]
    fn compensation(
        slf: &Bound<'_, Self>,
        mode: Option<&str>,
        k_mu: Option<f64>,
        joint: Joint,
    ) -> PyResult<()> {
        let mode = mode
            .map(|m| {
                m.parse::<Compensation>()
                    .map_err(|e| errors::argument("compensation", e.to_string()))
            })
            .transpose()?;
        let command = Command::Compensation {
            joint,
            mode,
            k_mu_per_s: k_mu,
        };
        Self::command(slf, command, Scoring::Tracking(0.0), f64::INFINITY).map(|_| ())
    }

    /// End the motion of `joint` (or every joint): it goes to the idle behaviour (hold).
    #[pyo3(signature = (joint=None))]
    fn stop(slf: &Bound<'_, Self>, joint: Joint) -> PyResult<()> {
        Self::command(
            slf,
            Command::Stop { joint },
            Scoring::Tracking(0.0),
            f64::INFINITY,
        )
        .map(|_| ())
    }

    /// A bounded subscription to the states at `rate_hz` (default: every cycle), with a queue
    /// of `queue` states. With `callback`, each state is given to it on a thread of its own;
    /// otherwise iterate over the subscription. Made before the first motion, it starts with
    /// the server's first state.
    #[pyo3(signature = (rate_hz=None, queue=1024, callback=None))]
    fn subscribe(
        slf: &Bound<'_, Self>,
        rate_hz: Option<f64>,
        queue: usize,
        callback: Option<Py<PyAny>>,
    ) -> PyResult<Subscription> {
        let this = slf.get();
        let rate = rate_hz.unwrap_or(this.rate_hz);
        if !(rate.is_finite() && rate > 0.0 && rate <= this.rate_hz) {
            return Err(errors::argument(
                "rate_hz",
                format!(
                    "rate_hz {rate}: must be in (0, {}] Hz, the loop's rate",
                    this.rate_hz
                ),
            )
            .into());
        }
        if queue == 0 {
            return Err(errors::argument("queue", "queue 0: must hold at least one state").into());
        }
        let every = ((this.rate_hz / rate).round() as u64).max(1);
        let feed = Arc::new(Feed::default());
        let opened = slf.py().detach(|| {
            let mut inner = this.lock();
            this.reap(&mut inner);
            match &mut inner.life {
                Life::Pending { feeds, .. } => {
                    feeds.push((feed.clone(), every, queue));
                    Ok(())
                }
                Life::Running { server, .. } => {
                    feed.open(server.subscribe(Wanted {
                        every,
                        queue,
                        lossless: false,
                    }));
                    Ok(())
                }
                Life::Ended => Err(this.gone(&mut inner)),
            }
        });
        opened?;
        let subscription = Subscription::new(feed, slf.clone().unbind(), every);
        if let Some(callback) = callback {
            subscription
                .call(callback)
                .map_err(|e| errors::raise(errors::Kind::Other, "Thread", &e.to_string()))?;
        }
        Ok(subscription)
    }

    /// Ends the run: the safe stop of every joint, confirmed by the drives, then the server
    /// ends. Returns `outcome` (None if nothing was ever commanded). Closing twice is harmless.
    fn close<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        py.detach(|| {
            let mut inner = self.lock();
            self.end(&mut inner, true);
        });
        self.outcome(py)
    }

    fn __enter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    /// Closes the run (the safe stop); without an exception in the block, a fault that
    /// stopped the server and was not raised yet is raised now.
    #[pyo3(signature = (*exc))]
    fn __exit__(&self, py: Python<'_>, exc: &Bound<'_, PyTuple>) -> PyResult<bool> {
        self.close(py)?;
        let clean = exc.iter().all(|e| e.is_none());
        if clean && let Some(fault) = self.take_fault(py) {
            return Err(fault.into());
        }
        Ok(false)
    }

    fn __repr__(&self) -> String {
        format!(
            "Gateway(bus={:?}, protocol={:?}, nodes={:?})",
            self.bus, self.protocol, self.nodes
        )
    }
}
