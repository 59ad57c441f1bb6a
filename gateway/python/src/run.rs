//! The life of a `Gateway`'s run: opened (the drives asked), the server started with the
//! first motion, commands sent one at a time under the gateway's lock, and the server's end
//! (shut down, or ended by a fault) with its outcome kept for Python.

use std::sync::{Arc, MutexGuard};
use std::time::{Duration, Instant};

use canjoint_gateway::record::Health;
use canjoint_gateway::rig::Bench;
use canjoint_gateway::server::{
    Client, Command, JointServer, Outcome, Phase, Reply, ServerConfig, Subscription as Wanted,
    check_command,
};
use pyo3::prelude::*;

use crate::errors::{self, Raised};
use crate::gateway::Gateway;
use crate::motion::{Motion, MotionSpec, Scoring};
use crate::subscription::Feed;

/// How long a motion that needs the joints' position waits for the first state, s.
const FIRST_STATE_TIMEOUT: Duration = Duration::from_secs(10);

/// Where the run is in its life.
pub(crate) enum Life {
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
pub(crate) struct Ending {
    /// The fault that stopped it, to raise.
    pub(crate) fault: Option<Raised>,
    /// Whether that fault has been raised in Python already.
    pub(crate) raised: bool,
    /// The outcome as the `outcome` dict shows it.
    pub(crate) json: serde_json::Value,
}

pub(crate) struct Inner {
    pub(crate) life: Life,
    pub(crate) ending: Option<Ending>,
}

impl Gateway {
    pub(crate) fn lock(&self) -> MutexGuard<'_, Inner> {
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
    pub(crate) fn reap(&self, inner: &mut Inner) {
        if matches!(inner.life, Life::Running { .. }) && self.collector.lock().ended {
            self.end(inner, false);
        }
    }

    /// Ends the server (`shutdown`: asks it to; otherwise waits for it to end), keeping its
    /// outcome.
    pub(crate) fn end(&self, inner: &mut Inner, shutdown: bool) {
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
    pub(crate) fn gone(&self, inner: &mut Inner) -> Raised {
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
    pub(crate) fn command(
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
