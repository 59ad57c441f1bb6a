//! One run on a bench, as a client of a fresh joint server: its checks before anything
//! moves, and a row per control cycle and joint. Multi-run experiments (`tune`, `compare`)
//! make one per run: on the embedded sim that is a fresh simulated joint.

use crate::controller::{Compensation, PositionLoop};
use crate::impedance::Impedance;
use crate::record::{CycleRecord, CycleRow, RecordWriter, TimingRow};
use crate::rig::{Bench, RigError};
use crate::server::{
    Command, JointServer, ServerConfig, Subscription, Then, TimingReport, check_command,
};
use crate::session::Fault;
use crate::trajectory::Trajectory;

use super::limits::MAX_EXPERIMENT_S;

/// Who closes the position loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoopOwner {
    /// The gateway: inverse dynamics with the chosen compensation, torque passthrough.
    Gateway(Compensation),
    /// The drive's own position controller (ODrive's cascade, a MIT motor's PD) tracks the
    /// reference; the gateway sends it the velocity and the torque feed-forward: the model
    /// torque plus the chosen compensation.
    Drive(Compensation),
}

impl LoopOwner {
    /// `compensation` in `position_loop`.
    pub fn new(position_loop: PositionLoop, compensation: Compensation) -> Self {
        match position_loop {
            PositionLoop::Gateway => LoopOwner::Gateway(compensation),
            PositionLoop::Drive => LoopOwner::Drive(compensation),
        }
    }

    /// The friction compensation.
    pub fn compensation(&self) -> Compensation {
        match *self {
            LoopOwner::Gateway(c) | LoopOwner::Drive(c) => c,
        }
    }

    /// Whether the drive closes the position loop.
    pub fn is_drive(&self) -> bool {
        matches!(self, LoopOwner::Drive(_))
    }

    /// Whether the run compensates friction.
    pub fn compensates(&self) -> bool {
        self.compensation().compensates()
    }
}

/// One run to do.
#[derive(Debug, Clone)]
pub struct RunSpec {
    /// Short name for progress lines and file suffixes, e.g. `sine-low-observer`.
    pub label: String,
    /// Who closes the loop, with which compensation.
    pub owner: LoopOwner,
    /// Observer gain, 1/s.
    pub k_mu_per_s: f64,
    /// Scheduled observer gain near reference reversals, 1/s (None: plain observer).
    pub reversal_k_mu_per_s: Option<f64>,
    /// Payload of the embedded sim's plant, kg (ignored on a real joint).
    pub payload_kg: Option<f64>,
    /// What every joint follows.
    pub trajectory: Trajectory,
    /// What each joint follows instead, in node order (a joint-space trajectory of an arm);
    /// empty: `trajectory` for every joint.
    pub per_joint: Vec<Trajectory>,
    /// Instead of a trajectory, every joint holds this spring–damper around its start.
    pub impedance: Option<Impedance>,
    /// How long, s.
    pub duration_s: f64,
}

/// The outcome of one run.
#[derive(Debug)]
pub struct RunResult {
    /// One row per control cycle and joint of the trajectory.
    pub rows: Vec<CycleRow>,
    /// Each joint's position at the trajectory's start (the rows' zero), rad, by node.
    pub origins_rad: Vec<(u8, f64)>,
    /// Loop timing.
    pub timing: TimingReport,
    /// `None` when the trajectory completed and the drives confirmed the stop.
    pub fault: Option<Fault>,
    /// A record that is incomplete (a write error, rows dropped).
    pub record_error: Option<String>,
}

impl RunResult {
    /// The rows of one node.
    pub fn rows_of(&self, node: u8) -> Vec<CycleRow> {
        self.rows
            .iter()
            .filter(|r| r.node == node)
            .copied()
            .collect()
    }
}

impl Bench {
    /// Checks `spec` as its run will, without opening a bus: a refusal before anything moves
    /// (for an experiment that does something else first, such as learning the friction).
    pub fn check(&self, spec: &RunSpec) -> Result<(), RigError> {
        self.plan(spec).map(|_| ())
    }

    /// The server configuration and the checked commands of `spec`'s run.
    fn plan(&self, spec: &RunSpec) -> Result<(ServerConfig, Vec<Command>), RigError> {
        if !(spec.duration_s > 0.0 && spec.duration_s <= MAX_EXPERIMENT_S) {
            return Err(RigError::Duration {
                duration_s: spec.duration_s,
            });
        }
        let mut config =
            crate::rig::server_config(&self.config, &self.node_ids, spec.owner.is_drive());
        for joint in &mut config.joints {
            joint.compensation = spec.owner.compensation();
            joint.k_mu_per_s = spec.k_mu_per_s;
            joint.reversal_k_mu_per_s = spec.reversal_k_mu_per_s;
        }
        let run = |joint, trajectory: &Trajectory| Command::Run {
            joint,
            trajectory: trajectory.clone(),
            duration_s: spec.duration_s,
            then: Then::Shutdown,
        };
        let commands: Vec<Command> = if let Some(law) = spec.impedance {
            vec![Command::Impedance {
                joint: None,
                stiffness_nm_per_rad: law.stiffness_nm_per_rad,
                damping_nm_s_per_rad: law.damping_nm_s_per_rad,
                duration_s: spec.duration_s,
                then: Then::Shutdown,
            }]
        } else if spec.per_joint.is_empty() {
            vec![run(None, &spec.trajectory)]
        } else if spec.per_joint.len() == self.node_ids.len() {
            self.node_ids
                .iter()
                .zip(&spec.per_joint)
                .map(|(&node, trajectory)| run(Some(node), trajectory))
                .collect()
        } else {
            return Err(RigError::TrajectoryCount {
                label: spec.label.clone(),
                trajectories: spec.per_joint.len(),
                joints: self.node_ids.len(),
            });
        };
        for joint in &config.joints {
            let command = commands
                .iter()
                .find(|c| c.joint().is_none_or(|n| n == joint.node_id))
                .expect("a command for every joint");
            check_command(
                joint,
                self.config.drive_reach(self.protocol, joint.node_id)?,
                config.rate_hz,
                config.bandwidth_hz,
                command,
            )
            .map_err(|refusal| RigError::Motion {
                label: spec.label.clone(),
                refusal,
            })?;
        }
        Ok((config, commands))
    }

    /// Runs `spec` on a fresh server, one joint per `--node`, and collects a row per cycle
    /// and joint. Rows also go to `csv` as they come; `progress` hears the elapsed time.
    pub fn run(
        &self,
        spec: &RunSpec,
        csv: Option<&RecordWriter<CycleRecord>>,
        progress: &mut dyn FnMut(f64),
    ) -> Result<RunResult, RigError> {
        let (config, commands) = self.plan(spec)?;
        // Queued before the first cycle: every joint's motion starts on the same cycle, with
        // the ids 1, 2, … in order.
        let motion_ids = 1..=commands.len() as u64;
        let mut builder = JointServer::builder(config).realtime(self.options.realtime);
        for command in commands {
            builder = builder.queue(command);
        }
        if let Some(writer) = csv {
            builder = builder.watch(writer.health());
        }
        let snapshots = builder.subscribe(Subscription::record());
        let (server, candump) = self.start(builder, &spec.label, spec.payload_kg)?;
        let mut rows = Vec::new();
        let mut origins_rad: Vec<(u8, f64)> = Vec::new();
        for snapshot in snapshots.iter() {
            let mut cycle_t_s = None;
            // The trajectory's cycles: its last cycle, at its end, already holds.
            for joint in snapshot.joints.iter().filter(|j| {
                j.fresh && motion_ids.contains(&j.motion.id) && j.motion.elapsed_s < spec.duration_s
            }) {
                let row = CycleRow::from_state(joint);
                if !origins_rad.iter().any(|(n, _)| *n == joint.node) {
                    origins_rad.push((joint.node, joint.motion.origin_rad));
                }
                if let Some(writer) = csv {
                    writer.push(CycleRecord::Joint(row));
                }
                cycle_t_s.get_or_insert(row.t_s);
                rows.push(row);
            }
            if let Some(t_s) = cycle_t_s {
                if let Some(writer) = csv {
                    writer.push(CycleRecord::Timing(TimingRow {
                        t_s,
                        timing: snapshot.timing,
                    }));
                }
                progress(t_s);
            }
        }
        let outcome = server.join();
        let record_error = candump
            .as_ref()
            .and_then(|h| h.verdict().err())
            .map(|e| e.to_string());
        Ok(RunResult {
            rows,
            origins_rad,
            timing: outcome.timing,
            fault: outcome.fault,
            record_error,
        })
    }
}
