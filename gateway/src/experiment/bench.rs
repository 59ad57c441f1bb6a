//! The bench: opens a fresh rig per run and runs one trajectory on it.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use crate::bus::BusSpec;
use crate::control::LoopConfig;
use crate::controller::Gains;
use crate::trajectory::Trajectory;

use super::joint_loop::{JointLoop, JointLoopConfig, LoopOwner};
use super::progress::Progress;
use super::rig::{RigError, RigOptions};
use super::run::{RunResult, run_trajectory};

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
    pub payload_kg: f64,
    /// What to follow.
    pub trajectory: Trajectory,
    /// How long, s.
    pub duration_s: f64,
}

/// Opens rigs and runs trajectories on them.
#[derive(Debug, Clone)]
pub struct Bench {
    /// How to open a rig.
    pub options: RigOptions,
    /// Set by Ctrl-C / SIGTERM.
    pub interrupted: Arc<AtomicBool>,
    /// Print progress on stderr.
    pub show_progress: bool,
}

impl Bench {
    /// Whether the rig is the embedded sim (ground truth available, payload settable).
    pub fn is_sim(&self) -> bool {
        self.options.bus == BusSpec::Sim
    }

    /// The node id of the first (or only) joint.
    pub fn first_node(&self) -> u8 {
        self.options.node_ids[0]
    }

    /// Open a fresh rig and run `spec` on it, on every joint of `--node`.
    pub fn run(&self, spec: &RunSpec) -> Result<RunResult, RigError> {
        let mut options = self.options.clone();
        options.config.sim.plant.joint.payload_kg = spec.payload_kg;
        let config = &options.config;
        let rig_label = if self.multi_file_label() {
            spec.label.as_str()
        } else {
            ""
        };
        let mut rig = options.open(spec.owner == LoopOwner::Drive, rig_label)?;
        let joint_config = JointLoopConfig {
            owner: spec.owner,
            model: config.model,
            units: config.drive.units,
            gains: Gains {
                ki_per_s3: config.control.ki_per_s3,
                ..Gains::critically_damped(config.control.bandwidth_hz)
            },
            current_limit_a: config.drive.current_limit_a,
            k_mu_per_s: spec.k_mu_per_s,
            reversal_k_mu_per_s: spec.reversal_k_mu_per_s,
            reversal_window_s: config.control.reversal_window_s,
            dual_encoder: config.control.dual_encoder,
            period_s: 1.0 / config.control.rate_hz,
            friction_model: config.friction_model,
        };
        let joints = rig
            .sessions
            .iter()
            .map(|_| JointLoop::new(joint_config, spec.trajectory.clone(), spec.duration_s))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| RigError::Invalid(e.to_string()))?;
        let loop_config = LoopConfig {
            rate_hz: config.control.rate_hz,
            max_missed_cycles: config.control.max_missed_cycles,
            bitrate_bit_s: config.control.bitrate_bit_s,
        };
        let mut progress = Progress::new(spec.label.clone(), spec.duration_s, self.show_progress);
        Ok(run_trajectory(
            &mut rig,
            joints,
            &loop_config,
            &self.interrupted,
            &mut progress,
        ))
    }

    fn multi_file_label(&self) -> bool {
        self.options.candump_per_run
    }
}
