//! The bench: how to open a bus and its drives from the command line's `--bus`,
//! `--protocol`, `--node` and `--config`, and how to run one trajectory on them as a client of
//! a joint server. Multi-run commands (`tune`, `compare`) open a fresh server per run: on the
//! embedded sim that is a fresh simulated joint.

use std::fs::File;
use std::path::{Path, PathBuf};

use canjoint_protocol::DriveProtocol;

use crate::Interrupt;
use crate::bus::{self, Bus, BusError, BusSpec};
use crate::config::{ConfigError, GatewayArm, GatewayConfig};
use crate::controller::Compensation;
use crate::impedance::Impedance;
use crate::probe::Probe;
use crate::record::{CycleRecord, CycleRow, Health, RecordWriter, RecordingBus, TimingRow};
use crate::server::rt::Realtime;
use crate::server::{
    Command, JointServer, ServerBuilder, ServerError, Subscription, Then, TimingReport,
    check_command,
};
use crate::session::{DriveSession, Fault};
use crate::trajectory::Trajectory;

use super::limits::MAX_EXPERIMENT_S;

/// Why a run could not be made.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RigError {
    /// The bus could not be opened.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// A setting is invalid (before any motion).
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The server refused its configuration (before any motion).
    #[error(transparent)]
    Server(#[from] ServerError),
    /// The motion was refused before it started.
    #[error("{0}")]
    Refused(String),
    /// A drive did not answer what was asked before the run (its firmware).
    #[error("{0}")]
    NoAnswer(String),
    /// One run of several stopped on a fault.
    #[error("run {run}: {fault}")]
    Stopped {
        /// The run's label.
        run: String,
        /// Why it stopped.
        fault: Fault,
    },
    /// A record file could not be created.
    #[error("{what}: {reason}")]
    Record {
        /// Which record, e.g. `--candump out.log`.
        what: String,
        /// Why.
        reason: String,
    },
}

/// Who closes the position loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoopOwner {
    /// The gateway: inverse dynamics with the chosen compensation, torque passthrough.
    Gateway(Compensation),
    /// The drive's own cascaded position controller with velocity and torque feed-forwards
    /// (what an ODrive user does instead); the observer still runs, for scoring.
    Drive,
}

impl LoopOwner {
    /// Whether the gateway closes the loop and compensates friction.
    pub fn compensates(&self) -> bool {
        matches!(self, LoopOwner::Gateway(c) if c.compensates())
    }
}

/// The embedded simulator's part of the bench (feature `sim`).
#[cfg(feature = "sim")]
#[derive(Debug, Clone, Default)]
pub struct SimOptions {
    /// Faults to inject (`--fault`).
    pub faults: Vec<canjoint_sim::faults::FaultSpec>,
    /// The plant's payload for this bench, kg (overrides `[sim.plant.joint]`).
    pub payload_kg: Option<f64>,
    /// The simulator's seed (overrides `[sim] seed`).
    pub seed: Option<u64>,
    /// Run the simulated joint in real time (as `serve` does) instead of virtual time.
    pub real_time: bool,
    /// Give the plant the departures a working joint shows from its identified friction
    /// (warm, worn, rippled: `PlantConfig::with_realistic_departures`).
    pub realistic: bool,
    /// External torque on the plant's link over time (added to `[sim.plant] disturbance`).
    pub disturbance: Vec<canjoint_sim::plant::Disturbance>,
    /// A factor on the motor's true torque constant, over the one its drive converts with
    /// (multiplies `[sim.plant.motor] kt_true_factor`).
    pub kt_true_factor: Option<f64>,
}

/// Everything needed to open a bus and its drives.
#[derive(Debug, Clone)]
pub struct Bench {
    /// `--bus`.
    pub bus: BusSpec,
    /// `--protocol`.
    pub protocol: DriveProtocol,
    /// `--node`: one or several joints on the bus.
    pub node_ids: Vec<u8>,
    /// The configuration file's contents (or the defaults).
    pub config: GatewayConfig,
    /// The embedded simulator's settings.
    #[cfg(feature = "sim")]
    pub sim: SimOptions,
    /// `--candump FILE`.
    pub candump: Option<PathBuf>,
    /// Multi-run commands write one candump file per run, the run's label added to the name.
    pub candump_per_run: bool,
    /// Set by Ctrl-C and every other terminating signal ([`crate::terminating_signals`]).
    pub interrupt: Interrupt,
    /// How the control thread is scheduled (`--rt`).
    pub realtime: Realtime,
}

/// A bus and, on the embedded sim, its probe.
pub type BusAndProbe = (Box<dyn Bus>, Option<Box<dyn Probe>>);

/// A bus with its drives' sessions, ready for a server.
pub struct Opened {
    /// The bus (with the candump recorder when asked).
    pub bus: Box<dyn Bus>,
    /// The simulator's probe, on `sim`.
    pub probe: Option<Box<dyn Probe>>,
    /// One session per node, in `--node` order.
    pub sessions: Vec<Box<dyn DriveSession>>,
    /// The candump record's health, when one is written.
    pub candump: Option<Health>,
}

impl Opened {
    /// Starts `builder`'s joint server on this bus and these sessions, with real-time
    /// scheduling as `realtime` asks, watching the candump record.
    pub fn start(
        self,
        builder: ServerBuilder,
        realtime: Realtime,
        interrupt: &Interrupt,
    ) -> Result<JointServer, ServerError> {
        let mut builder = builder.realtime(realtime);
        if let Some(health) = self.candump {
            builder = builder.watch(health);
        }
        builder.start(self.bus, self.probe, self.sessions, interrupt.clone())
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

/// `out.log` with label `sine-low` becomes `out-sine-low.log`; an empty label keeps the path.
pub fn labelled_path(path: &Path, label: &str) -> PathBuf {
    if label.is_empty() {
        return path.to_owned();
    }
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match path.extension() {
        Some(ext) => format!("{stem}-{label}.{}", ext.to_string_lossy()),
        None => format!("{stem}-{label}"),
    };
    path.with_file_name(name)
}

/// Creates an output file before any motion, with an error that names the option.
pub fn create_output(option: &str, path: &Path) -> Result<File, RigError> {
    File::create(path).map_err(|e| RigError::Record {
        what: format!("{option} {}", path.display()),
        reason: e.to_string(),
    })
}

impl Bench {
    /// Whether the bus is the embedded sim (ground truth available, payload settable).
    pub fn is_sim(&self) -> bool {
        match &self.config.arm {
            Some(arm) => arm.buses(&self.bus).iter().all(|(spec, _)| spec.is_sim()),
            None => self.bus.is_sim(),
        }
    }

    /// Whether the runs are on the embedded sim's realistic plant (see [`SimOptions`]).
    pub fn sim_is_realistic(&self) -> bool {
        #[cfg(feature = "sim")]
        {
            self.is_sim() && self.sim.realistic
        }
        #[cfg(not(feature = "sim"))]
        {
            false
        }
    }

    /// Where the joints are: `--bus`, or an arm's buses joined with ` + `.
    pub fn bus_names(&self) -> String {
        match &self.config.arm {
            Some(arm) => arm
                .buses(&self.bus)
                .iter()
                .map(|(spec, _)| spec.to_string())
                .collect::<Vec<_>>()
                .join(" + "),
            None => self.bus.to_string(),
        }
    }

    /// Each bus with its drives' protocol and nodes, e.g. `sim/can0 (odrive, nodes [1]) +
    /// sim/can1 (mit, nodes [2])`.
    pub fn drive_layout(&self) -> Result<String, RigError> {
        Ok(self
            .buses()?
            .iter()
            .map(|(spec, nodes, protocol)| format!("{spec} ({protocol}, nodes {nodes:?})"))
            .collect::<Vec<_>>()
            .join(" + "))
    }

    /// The node id of the first (or only) joint.
    pub fn first_node(&self) -> u8 {
        self.node_ids[0]
    }

    /// The buses, each with its nodes and the protocol they speak: `--bus` with every node
    /// on it, or an arm's buses.
    fn buses(&self) -> Result<Vec<(BusSpec, Vec<u8>, DriveProtocol)>, RigError> {
        match &self.config.arm {
            Some(arm) => arm
                .bus_protocols(&self.bus, self.protocol)
                .map_err(|e| RigError::Refused(format!("the arm: {e}"))),
            None => Ok(vec![(
                self.bus.clone(),
                self.node_ids.clone(),
                self.protocol,
            )]),
        }
    }

    /// Opens the bus (and, on the sim, a fresh simulated joint with `payload_kg` if given).
    pub fn open_bus(&self, payload_kg: Option<f64>) -> Result<BusAndProbe, RigError> {
        let buses = self.buses()?;
        if buses.iter().all(|(spec, ..)| spec.is_sim()) {
            return self.open_sim(payload_kg);
        }
        if let [(spec, ..)] = buses.as_slice() {
            return Ok((bus::open_wall_clock(spec, &self.interrupt)?, None));
        }
        if buses.iter().any(|(spec, ..)| spec.is_sim()) {
            return Err(RigError::Bus(BusError::Invalid(
                "the embedded sim (`sim`, `sim/CHANNEL`) cannot share an arm with other buses: put every joint on it, or none".into(),
            )));
        }
        let members = buses
            .into_iter()
            .map(|(spec, nodes, protocol)| {
                Ok(bus::Member {
                    bus: bus::open_wall_clock(&spec, &self.interrupt)?,
                    nodes,
                    protocol,
                })
            })
            .collect::<Result<Vec<_>, BusError>>()?;
        Ok((Box::new(bus::MultiBus::new(members)?), None))
    }

    #[cfg(feature = "sim")]
    fn open_sim(&self, payload_kg: Option<f64>) -> Result<BusAndProbe, RigError> {
        use crate::bus::sim::{Pace, SimBus, SimSection};
        let mut section = match &self.config.sim {
            Some(table) => SimSection::from_table(table).map_err(|reason| {
                RigError::Config(ConfigError::Invalid {
                    path: "configuration".into(),
                    key: "sim".into(),
                    value: String::new(),
                    reason: reason.to_string(),
                })
            })?,
            None => SimSection::default(),
        };
        if let Some(kg) = payload_kg.or(self.sim.payload_kg) {
            section.plant.joint.payload_kg = kg;
        }
        if let Some(seed) = self.sim.seed {
            section.seed = seed;
        }
        if self.sim.realistic {
            section.plant = section.plant.with_realistic_departures();
        }
        if let Some(factor) = self.sim.kt_true_factor {
            section.plant.motor.kt_true_factor *= factor;
        }
        section
            .plant
            .disturbance
            .extend(self.sim.disturbance.iter().copied());
        let pace = if self.sim.real_time {
            Pace::RealTime
        } else {
            Pace::Fast
        };
        let bitrate_bit_s = self.config.control.bitrate_bit_s;
        let (bus, probe) = match &self.config.arm {
            None => SimBus::new(
                &section,
                self.protocol,
                &self.node_ids,
                &self.sim.faults,
                pace,
                bitrate_bit_s,
            )?,
            Some(arm) => SimBus::with_arm(
                &section,
                self.sim_arm(arm, payload_kg.or(self.sim.payload_kg))?,
                &self.sim.faults,
                pace,
                bitrate_bit_s,
            )?,
        };
        Ok((Box::new(bus), Some(Box::new(probe))))
    }

    /// The embedded sim's arm: the configured model with `payload_kg` more at the end
    /// effector than the model assumes, each joint with the default friction and sensors.
    #[cfg(feature = "sim")]
    fn sim_arm(
        &self,
        arm: &crate::config::ArmSection,
        payload_kg: Option<f64>,
    ) -> Result<crate::bus::sim::SimArm, RigError> {
        use canjoint_sim::plant::ArmJointConfig;
        let mut truth = arm.clone();
        truth.payload_kg += payload_kg.unwrap_or(0.0);
        let model = truth
            .model()
            .map_err(|e| RigError::Refused(format!("the arm: {e}")))?;
        let buses = self.buses()?;
        let joints = arm
            .joints
            .iter()
            .map(|j| {
                let drive = self.config.drive_of(j.node);
                let joint = ArmJointConfig {
                    gear_ratio: drive.units.gear_ratio,
                    kt_nm_per_a: drive.units.kt_nm_per_a,
                    efficiency: drive.units.efficiency,
                    current_max_a: drive.current_limit_a,
                    direction: j.direction,
                    zero_offset_rad: j.zero_offset_rad,
                    ..ArmJointConfig::default()
                };
                crate::bus::sim::SimArmJoint {
                    node: j.node,
                    protocol: self.config.protocol_of(self.protocol, j.node),
                    bus: buses
                        .iter()
                        .position(|(_, nodes, _)| nodes.contains(&j.node))
                        .unwrap_or(0),
                    mit_preset: j.mit_preset.clone(),
                    drive: joint,
                }
            })
            .collect();
        Ok(crate::bus::sim::SimArm {
            model,
            joints,
            start_rad: arm
                .sim_start_rad
                .clone()
                .unwrap_or_else(|| vec![0.0; arm.joints.len()]),
            buses: buses.iter().map(|(spec, ..)| spec.to_string()).collect(),
        })
    }

    #[cfg(not(feature = "sim"))]
    fn open_sim(&self, _payload_kg: Option<f64>) -> Result<BusAndProbe, RigError> {
        Err(RigError::Bus(BusError::Invalid(
            "--bus sim: this gateway was built without the embedded simulated joint (the `sim` feature)".into(),
        )))
    }

    /// Opens the bus and builds the sessions; `label` names this run's candump file when
    /// there is one per run.
    pub fn open(
        &self,
        drive_closes_loop: bool,
        label: &str,
        payload_kg: Option<f64>,
    ) -> Result<Opened, RigError> {
        let (mut bus, probe) = self.open_bus(payload_kg)?;
        let mut candump = None;
        if let Some(path) = &self.candump {
            let path = labelled_path(path, if self.candump_per_run { label } else { "" });
            let what = format!("--candump {}", path.display());
            let file = create_output("--candump", &path)?;
            let interfaces: Vec<String> = self
                .buses()?
                .iter()
                .map(|(spec, ..)| spec.interface_name().to_owned())
                .collect();
            let recording =
                RecordingBus::new(bus, file, &interfaces, &what).map_err(|e| RigError::Record {
                    what: what.clone(),
                    reason: e.to_string(),
                })?;
            candump = Some(recording.health());
            bus = Box::new(recording);
        }
        let sessions = self.config.sessions(
            self.protocol,
            &self.node_ids,
            bus.as_ref(),
            drive_closes_loop,
        )?;
        Ok(Opened {
            bus,
            probe,
            sessions,
            candump,
        })
    }

    /// Checks `spec` as its run will, without opening a bus: a refusal before anything moves
    /// (for an experiment that does something else first, such as learning the friction).
    pub fn check(&self, spec: &RunSpec) -> Result<(), RigError> {
        self.plan(spec).map(|_| ())
    }

    /// The server configuration and the checked commands of `spec`'s run.
    fn plan(
        &self,
        spec: &RunSpec,
    ) -> Result<(crate::server::ServerConfig, Vec<Command>), RigError> {
        if !(spec.duration_s > 0.0 && spec.duration_s <= MAX_EXPERIMENT_S) {
            return Err(RigError::Refused(format!(
                "duration {} s: an experiment lasts at most {MAX_EXPERIMENT_S} s (run `gateway serve` for longer)",
                spec.duration_s
            )));
        }
        let drive_closes_loop = spec.owner == LoopOwner::Drive;
        let mut config = self.config.server(&self.node_ids, drive_closes_loop);
        for joint in &mut config.joints {
            joint.compensation = match spec.owner {
                LoopOwner::Gateway(c) => c,
                LoopOwner::Drive => Compensation::None,
            };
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
            return Err(RigError::Refused(format!(
                "{}: {} trajectories for {} joints",
                spec.label,
                spec.per_joint.len(),
                self.node_ids.len()
            )));
        };
        for joint in &config.joints {
            let command = commands
                .iter()
                .find(|c| c.joint().is_none_or(|n| n == joint.node_id))
                .expect("a command for every joint");
            check_command(
                joint,
                self.config.torque_limit_nm(self.protocol, joint.node_id)?,
                config.rate_hz,
                config.bandwidth_hz,
                command,
            )
            .map_err(|e| RigError::Refused(format!("{}: {e}", spec.label)))?;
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
        let drive_closes_loop = spec.owner == LoopOwner::Drive;
        let opened = self.open(drive_closes_loop, &spec.label, spec.payload_kg)?;
        // Queued before the first cycle: every joint's motion starts on the same cycle, with
        // the ids 1, 2, … in order.
        let motion_ids = 1..=commands.len() as u64;
        let mut builder = JointServer::builder(config);
        for command in commands {
            builder = builder.queue(command);
        }
        if let Some(writer) = csv {
            builder = builder.watch(writer.health());
        }
        let snapshots = builder.subscribe(Subscription::record());
        let candump = opened.candump.clone();
        let server = opened.start(builder, self.realtime, &self.interrupt)?;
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
