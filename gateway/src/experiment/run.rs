//! Running one trajectory on a rig: the control loop around a [`JointLoop`], recording each
//! cycle (with the simulated plant's ground truth where the bus has it).

use std::sync::atomic::AtomicBool;

use crate::bus::Bus;
use crate::control::{CycleStatus, LoopConfig, TimingReport, run_session};
use crate::session::{DriveCommand, Fault, JointFeedback};

use super::joint_loop::JointLoop;
use super::progress::Progress;
use super::record::CycleRow;
use super::rig::Rig;

/// The outcome of one run.
#[derive(Debug)]
pub struct RunResult {
    /// One row per control cycle and joint.
    pub rows: Vec<CycleRow>,
    /// Loop timing.
    pub timing: TimingReport,
    /// `None` when the trajectory completed.
    pub fault: Option<Fault>,
}

/// Run one joint loop per session of `rig` (same order) until the trajectories end or a fault
/// stops them (always with the safe stop). Rows of all joints, each with its node id.
pub fn run_trajectory(
    rig: &mut Rig,
    mut joints: Vec<JointLoop>,
    loop_config: &LoopConfig,
    interrupted: &AtomicBool,
    progress: &mut Progress,
) -> RunResult {
    let nodes: Vec<u8> = rig.sessions.iter().map(|s| s.node_id()).collect();
    let duration_s = joints.iter().map(JointLoop::duration_s).fold(0.0, f64::max);
    let mut rows =
        Vec::with_capacity(nodes.len() * ((duration_s * loop_config.rate_hz) as usize + 16));
    let mut cycle = |feedback: &[JointFeedback], bus: &dyn Bus, commands: &mut [DriveCommand]| {
        if joints
            .iter()
            .zip(feedback)
            .all(|(joint, f)| joint.is_done(f.t_s))
        {
            return Ok(CycleStatus::Done);
        }
        for (((joint, f), command), &node) in joints
            .iter_mut()
            .zip(feedback)
            .zip(commands.iter_mut())
            .zip(&nodes)
        {
            let (next, mut row) =
                joint
                    .cycle(f, bus.link_encoder(node))
                    .map_err(|e| Fault::Control {
                        reason: format!("node {node}: {e}"),
                    })?;
            row.node = node;
            if let Some(truth) = bus.truth(node) {
                row.friction_true_nm = truth.tau_f_total_nm;
                row.qd_true_rad_s = truth.qd_rad_s;
            }
            progress.update(row.t_s);
            rows.push(row);
            *command = next;
        }
        Ok(CycleStatus::Continue)
    };
    let outcome = run_session(
        rig.bus.as_mut(),
        &mut rig.sessions,
        loop_config,
        interrupted,
        &mut cycle,
    );
    progress.finish(match &outcome.fault {
        None => "done",
        Some(_) => "stopped",
    });
    RunResult {
        rows,
        timing: outcome.timing,
        fault: outcome.fault,
    }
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
