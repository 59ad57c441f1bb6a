//! `canjoint.Gateway`: a run opened through the composition root, its joint server started
//! with the first motion, commands serialised through one lock, and every way out ending in
//! the server's safe stop.

use std::path::PathBuf;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use canjoint_gateway::Interrupt;
use canjoint_gateway::controller::{Compensation, PositionLoop};
use canjoint_gateway::record::Health;
use canjoint_gateway::rig::Bench;
use canjoint_gateway::server::{
    Client, Command, JointServer, Outcome, Phase, Point, Reply, ServerConfig,
    Subscription as Wanted, Then, check_command,
};
use numpy::PyReadonlyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyAny, PyDict, PyTuple};

use crate::collector::Collector;
use crate::errors::{self, Raised};
use crate::motion::{Motion, MotionSpec, Scoring};
use crate::open::{ConfigSource, OpenArgs, Opened, open};
use crate::state::State;
use crate::subscription::{Feed, Subscription};

/// How long a motion that needs the joints' position waits for the first state, s.
const FIRST_STATE_TIMEOUT: Duration = Duration::from_secs(10);

/// Where the run is in its life.
enum Life {
    /// Opened, drives asked; nothing commanded yet. The server starts with the first motion.
    Pending {
        bench: Box<Bench>,
        config: ServerConfig,
        feeds: Vec<(Arc<Feed>, u64, usize)>,
    },
    /// The server runs.
    Running {
        server: JointServer,
        client: Client,
        candump: Option<Health>,
    },
    /// Closed, or the server has ended.
    Ended,
}

/// How the server ended, kept for `outcome` and for the waits that find it ended.
struct Ending {
    /// The fault that stopped it, to raise.
    fault: Option<Raised>,
    /// Whether that fault has been raised in Python already.
    raised: bool,
    /// The outcome as the `outcome` dict shows it.
    json: serde_json::Value,
}

struct Inner {
    life: Life,
    ending: Option<Ending>,
}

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
    inner: Mutex<Inner>,
    collector: Arc<Collector>,
    interrupt: Interrupt,
    bus: String,
    protocol: String,
    nodes: Vec<u8>,
    rate_hz: f64,
    default_k_mu_per_s: f64,
}

impl Gateway {
    fn lock(&self) -> MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Ctrl-C during a wait: the server's stop request, as a signal would raise it; waits for
    /// the safe stop.
    pub fn stop_on_signal(&self, py: Python<'_>) {
        py.detach(|| {
            self.interrupt.raise(libc::SIGINT);
            let mut inner = self.lock();
            self.end(&mut inner, false);
        });
    }

    /// The fault that ended the server, once, if it has not been raised yet.
    pub fn take_fault(&self, py: Python<'_>) -> Option<Raised> {
        py.detach(|| {
            let mut inner = self.lock();
            self.reap(&mut inner);
            let ending = inner.ending.as_mut()?;
            if ending.raised {
                return None;
            }
            ending.raised = true;
            ending.fault.clone()
        })
    }

    /// If the server has ended by itself, takes its outcome.
    fn reap(&self, inner: &mut Inner) {
        if matches!(inner.life, Life::Running { .. }) && self.collector.lock().ended {
            self.end(inner, false);
        }
    }

    /// Ends the server (`shutdown`: asks it to; otherwise waits for it to end), keeping its
    /// outcome.
    fn end(&self, inner: &mut Inner, shutdown: bool) {
        match std::mem::replace(&mut inner.life, Life::Ended) {
            Life::Running {
                server, candump, ..
            } => {
                let outcome = if shutdown {
                    server.shutdown()
                } else {
                    server.join()
                };
                inner.ending = Some(ending(&outcome, candump.as_ref()));
            }
            Life::Pending { feeds, .. } => {
                for (feed, ..) in feeds {
                    feed.end();
                }
            }
            Life::Ended => {}
        }
    }

    /// Sends `command` (starting the server with it if it is the first), returning the id of
    /// the motion it started. `duration_s`: the motion's length (its rows are those before).
    fn send(&self, command: Command, duration_s: f64) -> Result<Option<u64>, Raised> {
        let mut inner = self.lock();
        self.reap(&mut inner);
        if matches!(inner.life, Life::Running { .. }) && needs_position(&command) {
            self.first_state(&mut inner)?;
        }
        match &mut inner.life {
            Life::Running { client, .. } => {
                let client = client.clone();
                self.collector.expect(duration_s);
                let reply = client.send(command.clone());
                let id = match reply {
                    Ok(Reply::Ok { motion, .. }) => motion,
                    _ => None,
                };
                self.collector.register(id);
                match reply {
                    Ok(Reply::Ok { motion, .. }) => Ok(motion),
                    Ok(Reply::Error { cmd, error, .. }) => Err(errors::refused(cmd, &error)),
                    Err(_) => {
                        self.end(&mut inner, false);
                        Err(self.gone(&mut inner))
                    }
                }
            }
            Life::Pending { .. } => self.start(&mut inner, command, duration_s),
            Life::Ended => Err(self.gone(&mut inner)),
        }
    }

    /// The error of a command for a server that has ended: its fault (once), else "closed".
    fn gone(&self, inner: &mut Inner) -> Raised {
        match inner.ending.as_mut() {
            Some(e) if !e.raised && e.fault.is_some() => {
                e.raised = true;
                e.fault.clone().unwrap_or_else(errors::closed)
            }
            _ => errors::closed(),
        }
    }

    /// The first command: the server starts with it queued for its first cycle (checked first,
    /// as the CLI checks an experiment), or, for a motion from the joints' position, in its
    /// idle behaviour (holding), with the command sent once the joints report.
    fn start(
        &self,
        inner: &mut Inner,
        command: Command,
        duration_s: f64,
    ) -> Result<Option<u64>, Raised> {
        let Life::Pending { bench, config, .. } = &mut inner.life else {
            return Err(errors::closed());
        };
        let targets: Vec<usize> = match command.joint() {
            None => (0..config.joints.len()).collect(),
            Some(node) => match bench.node_ids.iter().position(|&n| n == node) {
                Some(j) => vec![j],
                None => {
                    return Err(errors::refused(
                        command.name(),
                        &format!(
                            "no joint with node id {node} (the joints are {:?})",
                            bench.node_ids
                        ),
                    ));
                }
            },
        };
        let needs_position = needs_position(&command);
        match &command {
            Command::Stop { .. } => return Ok(None),
            Command::Compensation {
                mode, k_mu_per_s, ..
            } => {
                for &j in &targets {
                    let mut joint = config.joints[j];
                    if let Some(mode) = mode {
                        joint.compensation = *mode;
                    }
                    if let Some(k_mu) = k_mu_per_s {
                        joint.k_mu_per_s = *k_mu;
                    }
                    self.check(bench, config, &joint, &command)?;
                    self.check(bench, config, &joint, &Command::Hold { joint: None })?;
                    config.joints[j] = joint;
                }
                return Ok(None);
            }
            _ if !needs_position => {
                for &j in &targets {
                    self.check(bench, config, &config.joints[j], &command)?;
                }
            }
            _ => {}
        }
        let Life::Pending {
            bench,
            config,
            feeds,
        } = std::mem::replace(&mut inner.life, Life::Ended)
        else {
            return Err(errors::closed());
        };
        let mut builder = JointServer::builder(config).realtime(bench.options.realtime);
        if !needs_position {
            builder = builder.queue(command.clone());
        }
        for (feed, every, queue) in &feeds {
            feed.open(builder.subscribe(Wanted {
                every: *every,
                queue: *queue,
                lossless: false,
            }));
        }
        let records = builder.subscribe(Wanted::record());
        if !needs_position {
            self.collector.expect(duration_s);
        }
        let started = bench
            .serve_recorded(builder)
            .map_err(|e| errors::rig(&e))
            .and_then(|(server, candump)| {
                self.collector
                    .start(records)
                    .map_err(|e| errors::raise(errors::Kind::Other, "Thread", &e.to_string()))?;
                Ok((server, candump))
            });
        let (server, candump) = match started {
            Ok(s) => s,
            Err(e) => {
                for (feed, ..) in feeds {
                    feed.end();
                }
                return Err(e);
            }
        };
        let client = server.client();
        inner.life = Life::Running {
            server,
            client,
            candump,
        };
        if !needs_position {
            // The queued command is the server's first: motion 1.
            self.collector.register(Some(1));
            return Ok(Some(1));
        }
        self.collector.register(None);
        self.first_state(inner)?;
        drop(bench);
        let Life::Running { client, .. } = &inner.life else {
            return Err(errors::closed());
        };
        let client = client.clone();
        self.collector.expect(duration_s);
        let reply = client.send(command);
        let id = match &reply {
            Ok(Reply::Ok { motion, .. }) => *motion,
            _ => None,
        };
        self.collector.register(id);
        match reply {
            Ok(Reply::Ok { motion, .. }) => Ok(motion),
            Ok(Reply::Error { cmd, error, .. }) => Err(errors::refused(cmd, &error)),
            Err(_) => {
                self.end(inner, false);
                Err(self.gone(inner))
            }
        }
    }

    /// Waits until the joints have reported in a cycle (a motion from the present position
    /// needs it), or the server has ended.
    fn first_state(&self, inner: &mut Inner) -> Result<(), Raised> {
        let deadline = Instant::now() + FIRST_STATE_TIMEOUT;
        loop {
            let reported = self.collector.wait_for(crate::wait::SLICE, |k| {
                if k.ended {
                    return Some(false);
                }
                let s = k.latest.as_ref()?;
                // Drives kept idle until a motion (`[server] idle = "idle"`) report no cycle.
                let idle = s.phase == Phase::Idle;
                (idle || (s.seq > 0 && s.joints.len() == self.nodes.len())).then_some(true)
            });
            match reported {
                Some(true) => return Ok(()),
                Some(false) => {
                    self.end(inner, false);
                    return Err(self.gone(inner));
                }
                None if Instant::now() >= deadline => {
                    self.end(inner, true);
                    return Err(errors::raise(
                        errors::Kind::Fault,
                        "NoFirstState",
                        "the joints did not report within 10 s of the bring-up",
                    ));
                }
                None => {}
            }
        }
    }

    /// Checks `command` for `joint` as the server will, before any bus is opened.
    fn check(
        &self,
        bench: &Bench,
        config: &ServerConfig,
        joint: &canjoint_gateway::server::JointConfig,
        command: &Command,
    ) -> Result<(), Raised> {
        let reach = bench
            .config
            .drive_reach(bench.protocol, joint.node_id)
            .map_err(|e| errors::config(&e))?;
        check_command(joint, reach, config.rate_hz, config.bandwidth_hz, command).map_err(|why| {
            errors::raise(
                errors::Kind::Refused,
                &errors::variant_name(&why),
                &format!("node {}: {why}", joint.node_id),
            )
        })
    }

    /// Sends `command` from Python; a motion gets a handle scored with `scoring`.
    fn command(
        slf: &Bound<'_, Self>,
        command: Command,
        scoring: Scoring,
        duration_s: f64,
    ) -> PyResult<Option<Motion>> {
        let this = slf.get();
        let py = slf.py();
        let name = command.name();
        let nodes = match command.joint() {
            Some(node) => vec![node],
            None => this.nodes.clone(),
        };
        let k_mu_per_s = this.k_mu_now(nodes[0]);
        let id = py.detach(|| this.send(command, duration_s))?;
        Ok(id.map(|id| {
            Motion::new(
                MotionSpec {
                    id,
                    command: name,
                    scoring,
                    nodes,
                    k_mu_per_s,
                },
                this.collector.clone(),
                slf.clone().unbind(),
            )
        }))
    }

    /// The observer gain of `node` now: its latest state's, else the configured one.
    fn k_mu_now(&self, node: u8) -> f64 {
        let known = self.collector.lock();
        known
            .latest
            .as_ref()
            .and_then(|s| s.joints.iter().find(|j| j.node == node))
            .map_or(self.default_k_mu_per_s, |j| j.k_mu_per_s)
    }
}

/// Whether `command` starts from the joints' present position, which the server knows once
/// they have reported in a cycle (a hold before then would hold position 0).
fn needs_position(command: &Command) -> bool {
    matches!(
        command,
        Command::Hold { .. }
            | Command::Position { .. }
            | Command::Ramp { .. }
            | Command::Points { .. }
    )
}

/// The outcome's record: its fault to raise and the dict `outcome` shows.
fn ending(outcome: &Outcome, candump: Option<&Health>) -> Ending {
    let record_error = candump
        .and_then(|h| h.verdict().err())
        .map(|e| e.to_string());
    Ending {
        fault: outcome.fault.as_ref().map(errors::fault),
        raised: false,
        json: serde_json::json!({
            "fault": outcome.fault.as_ref().map(|f| f.to_string()),
            "fault_name": outcome.fault.as_ref().map(errors::variant_name),
            "stop_error": outcome.stop_error.as_ref().map(|f| f.to_string()),
            "elapsed_s": outcome.elapsed_s,
            "timing": outcome.timing,
            "record_error": record_error,
        }),
    }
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
