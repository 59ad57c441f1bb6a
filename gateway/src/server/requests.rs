//! What clients' commands do to the loop: each command is checked by the joints it is for and
//! starts their motions under one id; a shutdown, a refused command queued at start-up (with
//! nobody to tell) and a motion for drives that are idle are remembered for the loop to act
//! on. Sans-IO: commands in, replies out.

use super::command::{Command, Reply, Then};
use super::joint::JointController;
use super::motion::Ended;

/// The loop's side of the clients' commands.
#[derive(Debug, Clone)]
pub(crate) struct RequestHandler {
    next_motion_id: u64,
    shutdown: bool,
    refused: Option<String>,
    wake_up: bool,
}

impl RequestHandler {
    pub(crate) fn new() -> Self {
        RequestHandler {
            next_motion_id: 1,
            shutdown: false,
            refused: None,
            wake_up: false,
        }
    }

    /// Whether the server is to shut down.
    pub(crate) fn shutting_down(&self) -> bool {
        self.shutdown
    }

    /// The server is to shut down (nobody can ask for anything any more, or a motion ends
    /// with a shutdown).
    pub(crate) fn shut_down(&mut self) {
        self.shutdown = true;
    }

    /// Why a queued command was refused, once (the run ends with it).
    pub(crate) fn take_refusal(&mut self) -> Option<String> {
        self.refused.take()
    }

    /// Whether a motion asks for the idle drives to come up.
    pub(crate) fn wants_wake_up(&self) -> bool {
        self.wake_up
    }

    /// The drives are up.
    pub(crate) fn woke_up(&mut self) {
        self.wake_up = false;
    }

    /// The reply to a command queued at start-up, with nobody to tell: a refusal ends the run.
    pub(crate) fn unanswered(&mut self, reply: &Reply) {
        if let Reply::Error { cmd, error, .. } = reply {
            self.refused
                .get_or_insert(format!("the queued `{cmd}` was refused: {error}"));
        }
    }

    /// Handles `command` for `joints` (their nodes `node_ids`); `idle`: the drives are idle, and
    /// a motion brings them up.
    pub(crate) fn handle(
        &mut self,
        command: Command,
        joints: &mut [JointController],
        node_ids: &[u8],
        idle: bool,
    ) -> Reply {
        let name = command.name();
        let targets: Vec<usize> = match command.joint() {
            None => (0..joints.len()).collect(),
            Some(node) => match node_ids.iter().position(|&n| n == node) {
                Some(j) => vec![j],
                None => {
                    return Reply::error(
                        name,
                        format!("no joint with node id {node} (the joints are {node_ids:?})"),
                    );
                }
            },
        };
        let refused = |j: usize, why: &dyn std::fmt::Display| {
            Reply::error(name, format!("node {}: {why}", node_ids[j]))
        };
        match &command {
            Command::Shutdown => {
                self.shutdown = true;
                return Reply::ok(name, None);
            }
            Command::Stop { .. } => {
                for &j in &targets {
                    joints[j].enter_idle();
                }
                return Reply::ok(name, None);
            }
            _ => {}
        }
        let mut motions = Vec::with_capacity(targets.len());
        for &j in &targets {
            match joints[j].motion_for(&command) {
                Ok(motion) => motions.push(motion),
                Err(why) => return refused(j, &why),
            }
        }
        if let Command::Compensation {
            mode, k_mu_per_s, ..
        } = command
        {
            for &j in &targets {
                if let Err(why) = joints[j].set_compensation(mode, k_mu_per_s) {
                    return refused(j, &why);
                }
            }
            return Reply::ok(name, None);
        }
        let id = self.next_motion_id;
        self.next_motion_id += 1;
        let mut reply_id = id;
        for (&j, motion) in targets.iter().zip(motions) {
            if let Some(motion) = motion {
                match joints[j].start(motion, id) {
                    Ok(started) => reply_id = started,
                    Err(why) => return refused(j, &why),
                }
            }
        }
        if idle {
            self.wake_up = true;
        }
        Reply::ok(name, Some(reply_id))
    }

    /// A motion has ended by itself: what follows it (a shutdown, or the idle behaviour of
    /// every joint it moves).
    pub(crate) fn ended(&mut self, end: Ended, joints: &mut [JointController]) {
        match end.then {
            Then::Shutdown => self.shutdown = true,
            _ => {
                for joint in joints.iter_mut().filter(|j| j.motion_id() == end.id) {
                    joint.enter_idle();
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::{Compensation, Gains};
    use crate::server::command::IdleBehaviour;
    use crate::server::joint::JointConfig;
    use crate::server::{Limits, Mounting};
    use crate::session::DriveReach;

    fn joints(nodes: &[u8]) -> Vec<JointController> {
        nodes
            .iter()
            .map(|&node_id| {
                let config = JointConfig {
                    node_id,
                    model: crate::model::bench_joint(),
                    gains: Gains::critically_damped(10.0),
                    compensation: Compensation::None,
                    k_mu_per_s: 100.0,
                    reversal_k_mu_per_s: None,
                    reversal_window_s: 0.05,
                    friction_model: None,
                    dual_encoder: false,
                    drive_closes_loop: false,
                    setpoint_lead_s: 0.0,
                    limits: Limits::default(),
                    mounting: Mounting::default(),
                    collision: Default::default(),
                };
                JointController::new(
                    config,
                    DriveReach::odrive(10.0),
                    1000.0,
                    10.0,
                    IdleBehaviour::Hold,
                )
                .unwrap()
            })
            .collect()
    }

    fn torque(joint: Option<u8>, torque_nm: f64) -> Command {
        Command::Torque { joint, torque_nm }
    }

    #[test]
    fn motions_get_one_id_each_and_wake_idle_drives() {
        let mut joints = joints(&[1, 2]);
        let mut h = RequestHandler::new();
        let reply = h.handle(torque(None, 1.0), &mut joints, &[1, 2], false);
        assert_eq!(reply, Reply::ok("torque", Some(1)));
        assert!(joints.iter().all(|j| j.motion_id() == 1));
        assert!(!h.wants_wake_up());
        let reply = h.handle(torque(Some(2), 0.5), &mut joints, &[1, 2], true);
        assert_eq!(reply, Reply::ok("torque", Some(2)));
        assert_eq!((joints[0].motion_id(), joints[1].motion_id()), (1, 2));
        assert!(h.wants_wake_up());
        h.woke_up();
        assert!(!h.wants_wake_up());
        // A motion that ends by itself returns the joints it moves to their idle behaviour.
        h.ended(
            Ended {
                id: 1,
                then: Then::Idle,
            },
            &mut joints,
        );
        assert!(joints[0].is_idle() && !joints[1].is_idle());
        assert!(!h.shutting_down());
        h.ended(
            Ended {
                id: 2,
                then: Then::Shutdown,
            },
            &mut joints,
        );
        assert!(h.shutting_down());
    }

    #[test]
    fn a_refusal_names_the_node_and_a_queued_one_ends_the_run() {
        let mut joints = joints(&[1, 2]);
        let mut h = RequestHandler::new();
        let reply = h.handle(torque(Some(7), 1.0), &mut joints, &[1, 2], false);
        assert_eq!(
            reply,
            Reply::error("torque", "no joint with node id 7 (the joints are [1, 2])")
        );
        let reply = h.handle(torque(None, 100.0), &mut joints, &[1, 2], false);
        let Reply::Error { error, .. } = &reply else {
            panic!("{reply:?}")
        };
        assert!(
            error.starts_with("node 1: torque 100 N·m: must be within ±10 N·m"),
            "{error}"
        );
        assert!(joints.iter().all(JointController::is_idle));
        assert_eq!(h.take_refusal(), None);
        h.unanswered(&Reply::ok("hold", None));
        assert_eq!(h.take_refusal(), None);
        h.unanswered(&reply);
        let refusal = h.take_refusal().unwrap();
        assert!(
            refusal.starts_with("the queued `torque` was refused: node 1: torque 100"),
            "{refusal}"
        );
        assert_eq!(h.take_refusal(), None);
    }

    #[test]
    fn shutdown_and_stop_start_no_motion() {
        let mut joints = joints(&[3]);
        let mut h = RequestHandler::new();
        h.handle(torque(None, 1.0), &mut joints, &[3], false);
        let reply = h.handle(Command::Stop { joint: None }, &mut joints, &[3], false);
        assert_eq!(reply, Reply::ok("stop", None));
        assert!(joints[0].is_idle());
        assert!(!h.shutting_down());
        let reply = h.handle(Command::Shutdown, &mut joints, &[3], false);
        assert_eq!(reply, Reply::ok("shutdown", None));
        assert!(h.shutting_down());
    }
}
