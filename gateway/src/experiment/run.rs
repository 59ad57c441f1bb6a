//! Running one trajectory on a rig: the control loop around a [`JointLoop`], recording each
//! cycle (with the simulated plant's ground truth where the bus has it).

use std::sync::atomic::AtomicBool;

use crate::bus::Bus;
use crate::control::{CycleCommand, LoopConfig, TimingReport, run_session};
use crate::session::{Fault, JointFeedback};

use super::joint_loop::JointLoop;
use super::progress::Progress;
use super::record::CycleRow;
use super::rig::Rig;

/// The outcome of one run.
#[derive(Debug)]
pub struct RunResult {
    /// One row per control cycle.
    pub rows: Vec<CycleRow>,
    /// Loop timing.
    pub timing: TimingReport,
    /// `None` when the trajectory completed.
    pub fault: Option<Fault>,
}

/// Run `joint` on `rig` until its trajectory ends or a fault stops it (always with the safe stop).
pub fn run_trajectory(
    rig: &mut Rig,
    mut joint: JointLoop,
    loop_config: &LoopConfig,
    interrupted: &AtomicBool,
    progress: &mut Progress,
) -> RunResult {
    let node_id = rig.session.node_id();
    let mut rows = Vec::with_capacity((joint.duration_s() * loop_config.rate_hz) as usize + 16);
    let mut cycle = |feedback: &JointFeedback, bus: &dyn Bus| {
        if joint.is_done(feedback.t_s) {
            return Ok(CycleCommand::Done);
        }
        let (command, mut row) = joint
            .cycle(feedback, bus.link_encoder(node_id))
            .map_err(|e| Fault::Control {
                reason: e.to_string(),
            })?;
        if let Some(truth) = bus.truth(node_id) {
            row.friction_true_nm = truth.tau_f_total_nm;
            row.qd_true_rad_s = truth.qd_rad_s;
        }
        progress.update(row.t_s);
        rows.push(row);
        Ok(CycleCommand::Drive(command))
    };
    let outcome = run_session(
        rig.bus.as_mut(),
        rig.session.as_mut(),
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
