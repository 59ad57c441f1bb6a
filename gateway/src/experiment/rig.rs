//! A rig is a bus plus a drive session on it, opened from the command line's `--bus`,
//! `--protocol` and `--node`. Multi-run commands (`tune`, `compare`) open a fresh rig per run:
//! on the embedded sim that is a fresh simulated joint.

use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

use canjoint_protocol::mit::MitRanges;
use canjoint_protocol::odrive::Profile;
use canjoint_sim::faults::FaultSpec;

use crate::bus::{self, Bus, BusError, BusSpec, RecordingBus, SimDriver, SimSetup};
use crate::config::GatewayConfig;
use crate::controller::Gains;
use crate::session::{
    DriveSession, FeedbackMode, MitSession, MitSessionConfig, OdriveSession, OdriveSessionConfig,
};

/// `--protocol`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProtocolChoice {
    /// ODrive CANSimple, fw 0.6 (`odrive`) or fw 0.5 (`odrive-v3`).
    Odrive(Profile),
    /// MIT mode (`mit`).
    Mit,
}

impl FromStr for ProtocolChoice {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "mit" => Ok(ProtocolChoice::Mit),
            other => other
                .parse::<Profile>()
                .map(ProtocolChoice::Odrive)
                .map_err(|_| format!("--protocol `{s}`: expected odrive, odrive-v3 or mit")),
        }
    }
}

impl fmt::Display for ProtocolChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ProtocolChoice::Odrive(p) => write!(f, "{p}"),
            ProtocolChoice::Mit => f.write_str("mit"),
        }
    }
}

/// Why a rig could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    /// The bus could not be opened.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// A setting is invalid.
    #[error("{0}")]
    Invalid(String),
    /// The candump file could not be created.
    #[error("--candump {path}: {source}")]
    Candump {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

/// Everything needed to open a rig.
#[derive(Debug, Clone)]
pub struct RigOptions {
    /// `--bus`.
    pub bus: BusSpec,
    /// `--protocol`.
    pub protocol: ProtocolChoice,
    /// `--node`: one or several joints on the bus.
    pub node_ids: Vec<u8>,
    /// The configuration file's contents (or the defaults).
    pub config: GatewayConfig,
    /// Faults for the embedded sim (`--fault`).
    pub faults: Vec<FaultSpec>,
    /// `--candump FILE`.
    pub candump: Option<PathBuf>,
    /// Multi-run commands write one candump file per run, the run's label added to the name.
    pub candump_per_run: bool,
}

/// A bus and a session on it.
pub struct Rig {
    /// The bus (wrapped in the candump recorder when asked).
    pub bus: Box<dyn Bus>,
    /// One drive session per node, in `--node` order.
    pub sessions: Vec<Box<dyn DriveSession>>,
}

/// ODrive POSITION-mode gains equivalent to the gateway's PD at the same bandwidth, in the
/// drive's units: τ = vel_gain·(pos_gain·e + ė) + integrator, so pos_gain = K_P/K_D and
/// vel_gain = M̂·K_D reflected to the motor. vel_integrator_gain = 0.5·f_bw·vel_gain, the
/// ODrive tuning guide's starting point.
pub fn drive_position_gains(config: &GatewayConfig) -> (f32, f32, f32) {
    let gains = Gains::critically_damped(config.control.bandwidth_hz);
    let units = &config.drive.units;
    let inertia_kg_m2 = config.model.total_inertia_kg_m2();
    let pos_gain = gains.kp_per_s2 / gains.kd_per_s;
    // link N·m per link rad/s  →  motor N·m per motor turn/s
    let vel_gain = units.link_torque_to_motor_torque_nm(inertia_kg_m2 * gains.kd_per_s)
        / units.link_rad_s_to_motor_turns_per_s(1.0);
    let vel_integrator_gain = 0.5 * config.control.bandwidth_hz * vel_gain;
    (pos_gain as f32, vel_gain as f32, vel_integrator_gain as f32)
}

impl RigOptions {
    /// The embedded sim's setup for these options.
    pub fn sim_setup(&self) -> SimSetup {
        SimSetup {
            driver: match self.protocol {
                ProtocolChoice::Odrive(p) => SimDriver::Odrive(p),
                ProtocolChoice::Mit => SimDriver::Mit,
            },
            node_ids: self.node_ids.clone(),
            plant: self.config.sim.plant.clone(),
            node: self.config.sim.node.clone(),
            seed: self.config.sim.seed,
            faults: self.faults.clone(),
        }
    }

    /// Open just the bus (for `status` and `monitor`, which run no session).
    pub fn open_bus(&self) -> Result<Box<dyn Bus>, RigError> {
        if !self.faults.is_empty() && self.bus != BusSpec::Sim {
            return Err(RigError::Invalid(format!(
                "--fault works on the embedded sim only; for --bus {} give the faults to sim-node",
                self.bus
            )));
        }
        Ok(bus::open(&self.bus, || self.sim_setup())?)
    }

    /// The MIT ranges from `[mit]`.
    pub fn mit_ranges(&self) -> Result<MitRanges, RigError> {
        let mit = &self.config.mit;
        let preset = MitRanges::preset(&mit.preset)
            .map_err(|e| RigError::Invalid(format!("[mit] preset: {e}")))?;
        match mit.torque_limit_nm {
            None => Ok(preset),
            Some(t_nm) => preset
                .with_torque_max(t_nm as f32)
                .map_err(|e| RigError::Invalid(format!("[mit] torque_limit_nm = {t_nm}: {e}"))),
        }
    }

    /// Open the bus and build the session. `drive_closes_loop` selects the drive's own
    /// position controller (ODrive POSITION mode, MIT kp/kd) instead of torque passthrough.
    pub fn open(&self, drive_closes_loop: bool, label: &str) -> Result<Rig, RigError> {
        let mut bus = self.open_bus()?;
        if let Some(path) = &self.candump {
            let path = labelled_path(path, label);
            let interface = match &self.bus {
                BusSpec::Sim => "sim".to_owned(),
                BusSpec::SocketCan { interface } => interface.clone(),
                BusSpec::Socketcand { channel, .. } => channel.clone(),
            };
            bus = Box::new(
                RecordingBus::create(bus, &path, &interface).map_err(|source| {
                    RigError::Candump {
                        path: path.display().to_string(),
                        source,
                    }
                })?,
            );
        }
        let sessions = self
            .node_ids
            .iter()
            .map(|&node_id| self.session(node_id, bus.as_ref(), drive_closes_loop))
            .collect::<Result<_, _>>()?;
        Ok(Rig { bus, sessions })
    }

    fn session(
        &self,
        node_id: u8,
        bus: &dyn Bus,
        drive_closes_loop: bool,
    ) -> Result<Box<dyn DriveSession>, RigError> {
        let c = &self.config;
        Ok(match self.protocol {
            ProtocolChoice::Odrive(profile) => {
                let feedback = match (c.drive.poll_feedback, bus.carries_remote_frames(), profile) {
                    (false, _, _) => FeedbackMode::Cyclic,
                    (true, true, _) => FeedbackMode::PollRtr,
                    (true, false, Profile::OdriveV3) => FeedbackMode::PollEmptyData,
                    (true, false, Profile::Odrive) => {
                        return Err(RigError::Invalid(format!(
                            "[drive] poll_feedback: {} carries no remote frames and fw 0.6 answers only RTR requests; use the drive's cyclic messages",
                            bus.describe()
                        )));
                    }
                };
                let config = OdriveSessionConfig {
                    profile,
                    node_id,
                    units: c.drive.units,
                    current_limit_a: c.drive.current_limit_a,
                    vel_limit_rad_s: c.drive.vel_limit_rad_s,
                    heartbeat_timeout_s: c.drive.heartbeat_timeout_s,
                    feedback,
                    position_mode: drive_closes_loop,
                    position_gains: drive_closes_loop.then(|| drive_position_gains(c)),
                };
                Box::new(
                    OdriveSession::new(config)
                        .map_err(|e| RigError::Invalid(format!("--node: {e}")))?,
                )
            }
            ProtocolChoice::Mit => {
                let gains = Gains::critically_damped(c.control.bandwidth_hz);
                let inertia = c.model.total_inertia_kg_m2();
                let config = MitSessionConfig {
                    motor_id: node_id,
                    ranges: self.mit_ranges()?,
                    position_gains: (
                        (inertia * gains.kp_per_s2) as f32,
                        (inertia * gains.kd_per_s) as f32,
                    ),
                    zero_on_start: c.mit.zero_on_start,
                    reply_timeout_s: c.drive.heartbeat_timeout_s,
                };
                Box::new(
                    MitSession::new(config)
                        .map_err(|e| RigError::Invalid(format!("--node: {e}")))?,
                )
            }
        })
    }
}

/// `out.log` with label `sine-low` becomes `out-sine-low.log`; an empty label keeps the path.
fn labelled_path(path: &std::path::Path, label: &str) -> PathBuf {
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
