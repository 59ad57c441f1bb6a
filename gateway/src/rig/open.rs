//! Opening a bench: its bus (the embedded sim, SocketCAN, socketcand, or one per arm bus),
//! the candump recorder, the drive sessions, and the joint server on them.

use std::fs::File;
use std::path::{Path, PathBuf};

use crate::bus::{self, BusAndProbe, BusError, JoinProblem};
#[cfg(feature = "sim")]
use crate::config::ConfigError;
use crate::record::{Health, RecordingBus};
use crate::server::{JointServer, ServerBuilder};
use crate::session::DriveSession;

use super::{Bench, RigError};

/// A bus with its drives' sessions, ready for a server.
struct Opened {
    bus: Box<dyn bus::Bus>,
    probe: Option<Box<dyn crate::probe::Probe>>,
    sessions: Vec<Box<dyn DriveSession>>,
    candump: Option<Health>,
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
    File::create(path).map_err(|error| RigError::Record {
        what: format!("{option} {}", path.display()),
        error,
    })
}

impl Bench {
    /// Opens the bus (and, on the sim, a fresh simulated joint with `payload_kg` if given).
    pub fn open_bus(&self, payload_kg: Option<f64>) -> Result<BusAndProbe, RigError> {
        let buses = self.buses()?;
        if buses.iter().all(|(spec, ..)| spec.is_sim()) {
            return self.open_sim(payload_kg);
        }
        if let [(spec, ..)] = buses.as_slice() {
            return Ok((bus::open_wall_clock(spec, &self.options.interrupt)?, None));
        }
        if buses.iter().any(|(spec, ..)| spec.is_sim()) {
            return Err(RigError::Bus(BusError::Join(JoinProblem::SimAndOthers)));
        }
        let members = buses
            .into_iter()
            .map(|(spec, nodes, protocol)| {
                Ok(bus::Member {
                    bus: bus::open_wall_clock(&spec, &self.options.interrupt)?,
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
            Some(table) => SimSection::from_table(table).map_err(|e| {
                RigError::Config(ConfigError::Invalid {
                    path: "configuration".into(),
                    key: "sim".into(),
                    value: String::new(),
                    reason: e.to_string(),
                })
            })?,
            None => SimSection::default(),
        };
        if let Some(kg) = payload_kg.or(self.options.sim.payload_kg) {
            section.plant.joint.payload_kg = kg;
        }
        if let Some(seed) = self.options.sim.seed {
            section.seed = seed;
        }
        if self.options.sim.realistic {
            section.plant = section.plant.with_realistic_departures();
        }
        if let Some(factor) = self.options.sim.kt_true_factor {
            section.plant.motor.kt_true_factor *= factor;
        }
        section
            .plant
            .disturbance
            .extend(self.options.sim.disturbance.iter().copied());
        let pace = if self.options.sim.real_time {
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
                &self.options.sim.faults,
                pace,
                bitrate_bit_s,
            )?,
            Some(arm) => SimBus::with_arm(
                &section,
                self.sim_arm(arm, payload_kg.or(self.options.sim.payload_kg))?,
                &self.options.sim.faults,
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
        let model = truth.model().map_err(RigError::ArmModel)?;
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
        Err(RigError::Bus(BusError::NoSim))
    }

    /// The joint server's builder for this bench, with the compensation and K_μ of
    /// `[control]`; `drive_closes_loop` leaves the position loop to the drives' own
    /// controllers (the observer still runs).
    pub fn server_builder(&self, drive_closes_loop: bool) -> ServerBuilder {
        JointServer::builder(super::server_config(
            &self.config,
            &self.node_ids,
            drive_closes_loop,
        ))
        .realtime(self.options.realtime)
    }

    /// One drive session per joint on `bus` (see [`super::sessions`]).
    pub fn sessions(
        &self,
        bus: &dyn bus::Bus,
        drive_closes_loop: bool,
    ) -> Result<Vec<Box<dyn DriveSession>>, RigError> {
        Ok(super::sessions(
            &self.config,
            self.protocol,
            &self.node_ids,
            bus,
            drive_closes_loop,
        )?)
    }

    /// Opens the bus and the drives' sessions and starts `builder`'s joint server on them
    /// (the builder from [`Bench::server_builder`]: the sessions set the drives up for the
    /// position loop it was made for). From its first frame the server brings the drives up
    /// itself, and every way it ends is its safe stop.
    pub fn serve(&self, builder: ServerBuilder) -> Result<JointServer, RigError> {
        Ok(self.serve_recorded(builder)?.0)
    }

    /// [`Bench::serve`], with the candump record's health when one is written: its verdict,
    /// once the server has ended, says whether every frame reached the file.
    pub fn serve_recorded(
        &self,
        builder: ServerBuilder,
    ) -> Result<(JointServer, Option<Health>), RigError> {
        self.start(builder, "", None)
    }

    /// [`Bench::serve`] for one run of several: `label` names the run's candump file when
    /// there is one per run, `payload_kg` replaces the embedded sim's payload. With the
    /// server comes the candump record's health, when one is written.
    pub(crate) fn start(
        &self,
        builder: ServerBuilder,
        label: &str,
        payload_kg: Option<f64>,
    ) -> Result<(JointServer, Option<Health>), RigError> {
        let opened = self.open(builder.drive_closes_loop(), label, payload_kg)?;
        let builder = match &opened.candump {
            Some(health) => builder.watch(health.clone()),
            None => builder,
        };
        let server = builder.start(
            opened.bus,
            opened.probe,
            opened.sessions,
            self.options.interrupt.clone(),
        )?;
        Ok((server, opened.candump))
    }

    /// Opens the bus (with the candump recorder when asked) and builds the sessions.
    fn open(
        &self,
        drive_closes_loop: bool,
        label: &str,
        payload_kg: Option<f64>,
    ) -> Result<Opened, RigError> {
        let (mut bus, probe) = self.open_bus(payload_kg)?;
        let mut candump = None;
        if let Some(path) = &self.options.candump {
            let path = labelled_path(
                path,
                if self.options.candump_per_run {
                    label
                } else {
                    ""
                },
            );
            let what = format!("--candump {}", path.display());
            let file = create_output("--candump", &path)?;
            let interfaces: Vec<String> = self
                .buses()?
                .iter()
                .map(|(spec, ..)| spec.interface_name().to_owned())
                .collect();
            let recording = RecordingBus::new(bus, file, &interfaces, &what).map_err(|error| {
                RigError::Record {
                    what: what.clone(),
                    error,
                }
            })?;
            candump = Some(recording.health());
            bus = Box::new(recording);
        }
        let sessions = self.sessions(bus.as_ref(), drive_closes_loop)?;
        Ok(Opened {
            bus,
            probe,
            sessions,
            candump,
        })
    }
}
