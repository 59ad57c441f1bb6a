//! One joint's per-cycle computation: the supervisor's checks, the motion's reference, the
//! total-momentum observer, the friction compensation and the inverse-dynamics law. Sans-IO:
//! it takes a sample and its measured time step and returns the command and the joint's
//! state for the snapshot.

use serde::{Deserialize, Serialize};

use crate::collision::{CollisionConfig, CollisionEvent, Reaction};
use crate::controller::{Compensation, ControllerError, Gains};
use crate::friction_model::CoulombViscous;
use crate::model::SingleJoint;
use crate::observer::ObserverError;
use crate::probe::ProbeSample;
use crate::session::{DriveCommand, DriveReach, Fault, JointFeedback, PdGains};
use crate::trajectory::Trajectory;

use super::arm::{ArmInput, JointTerms};
use super::collision::{CollisionOut, JointCollision, float_friction_nm};
use super::command::IdleBehaviour;
use super::law::{Acceleration, JointLaw, LawTorque};
use super::motion::{Active, Demand, Ended, Motion};
use super::saturation::SaturationWatch;
use super::sent_torques::SentTorques;
use super::supervisor::{Freshness, Limits, MotionRefused, SampleStep, Supervisor};
use super::velocity_limit::VelocityLimit;

mod checks;

/// Reference speeds below this count as rest for K_μ scheduling, rad/s.
const VEL_ZERO_RAD_S: f64 = 1e-9;

/// Samples further apart than this are not differenced: the observer and the following
/// checks start again (the drives were idle, or the loop stalled), s.
const MAX_SAMPLE_GAP_S: f64 = 0.1;
/// The commands a measured torque is held against: a sample may reflect any of the last four
/// sent before it was taken (the drive's current loop lags), and any sent within the
/// feedback-age limit before it (a command can reach the drive that late).
const TRACKED_COMMANDS: usize = 4;

/// The settings of one joint of the server.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JointConfig {
    /// The joint's node (ODrive) or motor (MIT) id.
    pub node_id: u8,
    /// The controller's and observer's rigid-body model.
    pub model: SingleJoint,
    /// PD(+I) gains.
    pub gains: Gains,
    /// Friction compensation.
    pub compensation: Compensation,
    /// Observer gain K_μ, 1/s: the base of the scheduling (the gain in use is the observer's).
    pub k_mu_per_s: f64,
    /// K_μ scheduling: this larger gain within `reversal_window_s` of a reversal or start of
    /// a trajectory's reference velocity, where friction jumps and a low-pass estimate lags.
    pub reversal_k_mu_per_s: Option<f64>,
    /// Half width of the scheduling window, s.
    pub reversal_window_s: f64,
    /// Coulomb + viscous parameters (needed for `model` compensation).
    pub friction_model: Option<CoulombViscous>,
    /// Use a link encoder (from the probe), where there is one, for the dual-encoder momentum.
    pub dual_encoder: bool,
    /// The drive's own position controller closes the loop (ODrive POSITION mode, MIT kp/kd)
    /// instead of the gateway's torque law; the observer still runs.
    pub drive_closes_loop: bool,
    /// How far ahead of the sample's time the setpoints sent to a drive that closes the loop
    /// are taken, s: the drive applies each one later (the adapter's way there) and holds it
    /// for a period.
    #[serde(default)]
    pub setpoint_lead_s: f64,
    /// The supervisor's bounds.
    pub limits: Limits,
    /// How the drive sits on the joint (direction, zero offset).
    #[serde(default)]
    pub mounting: super::Mounting,
    /// The collision detector, its threshold resolved (none: the detector is off).
    #[serde(default)]
    pub collision: CollisionConfig,
}

/// Why a joint cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum JointError {
    /// Invalid observer settings.
    #[error(transparent)]
    Observer(#[from] ObserverError),
    /// Invalid controller settings.
    #[error(transparent)]
    Controller(#[from] ControllerError),
}

/// A reference position, velocity and acceleration, for snapshots.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReferenceState {
    /// Position, rad.
    pub q_rad: f64,
    /// Velocity, rad/s.
    pub qd_rad_s: f64,
    /// Acceleration, rad/s².
    pub qdd_rad_s2: f64,
}

/// What a joint is doing, for snapshots.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MotionState {
    /// The motion's id (the command's reply carries it).
    pub id: u64,
    /// `hold`, `zero-torque`, `torque`, `velocity`, `position`, `run`, `ramp`, `points`.
    pub kind: &'static str,
    /// Seconds since the motion's first cycle.
    pub elapsed_s: f64,
    /// The reference position at the motion's start, rad.
    pub origin_rad: f64,
}

/// One joint's state in a cycle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct JointState {
    /// Node (motor) id.
    pub node: u8,
    /// Whether this cycle brought a new sample of this joint.
    pub fresh: bool,
    /// The sample's bus time, s.
    pub t_s: f64,
    /// Position, rad.
    pub q_rad: f64,
    /// Velocity (the drive's estimate), rad/s.
    pub qd_rad_s: f64,
    /// Measured q-axis current, A, where the protocol reports it.
    pub iq_measured_a: Option<f64>,
    /// Motor torque at the link, N·m.
    pub tau_m_nm: f64,
    /// The reference, for motions that track one.
    pub reference: Option<ReferenceState>,
    /// The torque the law asked for, before the clamp, N·m.
    pub tau_cmd_nm: f64,
    /// The torque sent, after the clamp, N·m: the torque feed-forward while the drive closes the
    /// loop.
    pub torque_out_nm: f64,
    /// Whether the torque was clamped.
    pub saturated: bool,
    /// The observer's friction estimate, N·m.
    pub friction_est_nm: f64,
    /// The friction compensation in the command, N·m.
    pub friction_comp_nm: f64,
    /// The Coulomb + viscous model's friction at the measured velocity, N·m, where a model
    /// is configured.
    pub friction_model_nm: Option<f64>,
    /// The compensation mode.
    pub compensation: Compensation,
    /// The observer gain in use, 1/s.
    pub k_mu_per_s: f64,
    /// The motion.
    pub motion: MotionState,
    /// The probe's independent measurements (the simulator's truth), where there is one.
    pub probe: ProbeSample,
    /// The external torque on the link the friction model leaves in the observer's estimate,
    /// N·m, positive along `q`, where a friction model is configured.
    pub external_torque_nm: Option<f64>,
    /// `|external_torque_nm|` beyond what the models allow for at this sample, N·m, where the
    /// sample is watched: the joint tracks a motion, past the grace after a jump of its
    /// reference (a collision: beyond the threshold for the minimum duration).
    pub collision_excess_nm: Option<f64>,
    /// The joint's last collision (it stays until the next one).
    pub collision: Option<CollisionEvent>,
}

impl JointState {
    /// Whether this cycle's sample raised the joint's last collision.
    pub fn collision_raised(&self) -> bool {
        self.collision.is_some_and(|c| c.t_s == self.t_s)
    }
}

/// A cycle's result for one joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct CycleOut {
    pub command: DriveCommand,
    pub state: JointState,
    pub ended: Option<Ended>,
}

/// One joint of the server, in scalars (an arm is one per joint and the coupling in its model).
#[derive(Debug, Clone)]
pub(crate) struct JointController {
    config: JointConfig,
    law: JointLaw,
    supervisor: Supervisor,
    active: Active,
    idle: IdleBehaviour,
    last_ref: Option<ReferenceState>,
    /// The last sample taken into a cycle (the one copy of it: the time step to the next one,
    /// [`SampleStep`], is computed from it).
    last_sample: Option<JointFeedback>,
    /// The recent torque commands at the limit (an unstable loop is a fault).
    saturation: SaturationWatch,
    /// The torque bound near the velocity limit.
    velocity_limit: VelocityLimit,
    /// The torques sent, with when (torque control only).
    sent_torques: SentTorques<TRACKED_COMMANDS>,
    /// The time step of a first sample, s: the loop's period.
    nominal_dt_s: f64,
    /// What the drive can be asked for.
    reach: DriveReach,
    /// The external torque estimate and the collision detector.
    collision: JointCollision,
}

impl JointController {
    /// A joint with `config` whose drive can be asked for `reach`, in a loop at `rate_hz`
    /// with control bandwidth `bandwidth_hz`; it starts in the idle behaviour.
    pub(crate) fn new(
        config: JointConfig,
        reach: DriveReach,
        rate_hz: f64,
        bandwidth_hz: f64,
        idle: IdleBehaviour,
    ) -> Result<Self, JointError> {
        let torque_limit_nm = reach.torque_limit_nm;
        let supervisor = Supervisor::new(
            config.node_id,
            config.limits,
            rate_hz,
            bandwidth_hz,
            torque_limit_nm,
            &config.model,
        );
        Ok(JointController {
            law: JointLaw::new(&config, torque_limit_nm)?,
            reach,
            collision: JointCollision::new(&config),
            sent_torques: SentTorques::new(supervisor.max_feedback_age_s()),
            supervisor,
            active: Active::new(idle_motion(idle), 0),
            idle,
            last_ref: None,
            last_sample: None,
            nominal_dt_s: 1.0 / rate_hz,
            saturation: SaturationWatch::new(rate_hz),
            velocity_limit: VelocityLimit::new(
                config.limits.velocity_rad_s,
                config.model.total_inertia_kg_m2(),
                rate_hz,
                reach.torque_lag_s,
            ),
            config,
        })
    }

    /// Whether the joint is in its idle behaviour (no motion of its own).
    pub(crate) fn is_idle(&self) -> bool {
        self.active.id == 0
    }

    /// Whether the motion ends with a shutdown by sample time `t_s` (then the cycle at its
    /// end commands nothing new: the safe stop follows at once).
    pub(crate) fn shuts_down_by(&self, t_s: f64) -> bool {
        self.active.ended_by(t_s) == Some(super::command::Then::Shutdown)
    }

    /// The id of the motion in progress (0: the idle behaviour).
    pub(crate) fn motion_id(&self) -> u64 {
        self.active.id
    }

    /// Back to the idle behaviour (after `stop`, or when a motion ends).
    pub(crate) fn enter_idle(&mut self) {
        self.active = Active::new(idle_motion(self.idle), 0);
    }

    /// Forget the samples (after the drives were idle): the next cycle starts afresh.
    pub(crate) fn restart(&mut self) {
        self.law.restart();
        self.collision.restart();
        self.supervisor.restart();
        self.last_sample = None;
        self.last_ref = None;
        self.sent_torques.clear();
        self.saturation.clear();
        self.enter_idle();
    }

    fn present_rad(&self) -> Option<f64> {
        self.last_ref
            .map(|r| r.q_rad)
            .or(self.last_sample.map(|s| s.q_rad))
    }

    /// Starts `motion` (from [`motion_for`](Self::motion_for)) at the next cycle; streamed
    /// points extend a stream already running.
    pub(crate) fn start(&mut self, motion: Motion, id: u64) -> Result<u64, MotionRefused> {
        if let (Motion::Stream(points), Motion::Stream(_)) = (&motion, &self.active.motion) {
            let points: Vec<_> = points.iter().copied().collect();
            self.active.extend(&points)?;
            return Ok(self.active.id);
        }
        self.active = Active::new(motion, id);
        Ok(id)
    }

    /// Applies a live compensation change (checked by [`motion_for`](Self::motion_for)).
    pub(crate) fn set_compensation(
        &mut self,
        mode: Option<Compensation>,
        k_mu_per_s: Option<f64>,
    ) -> Result<(), MotionRefused> {
        if let Some(mode) = mode {
            self.law
                .set_compensation(
                    mode,
                    self.config.friction_model,
                    self.last_sample.map_or(0.0, |s| s.qd_rad_s),
                )
                .map_err(JointError::from)?;
            self.config.compensation = mode;
        }
        if let Some(k) = k_mu_per_s {
            self.law.set_k_mu(k).map_err(JointError::from)?;
            self.config.k_mu_per_s = k;
        }
        Ok(())
    }

    /// The scheduled gain for a trajectory at `t_rel_s`: the reversal gain if the reference
    /// velocity has a different sign (or is zero on one side) `reversal_window_s` before and
    /// after, the base gain otherwise.
    fn scheduled_k_mu(&self, trajectory: &Trajectory, t_rel_s: f64) -> f64 {
        let Some(k_reversal) = self.config.reversal_k_mu_per_s else {
            return self.config.k_mu_per_s;
        };
        let w = self.config.reversal_window_s;
        let sign = |t: f64| {
            let v = ReferenceState::from(trajectory.reference(t)).qd_rad_s;
            if v > VEL_ZERO_RAD_S {
                1
            } else if v < -VEL_ZERO_RAD_S {
                -1
            } else {
                0
            }
        };
        if sign(t_rel_s - w) != sign(t_rel_s + w) {
            k_reversal
        } else {
            self.config.k_mu_per_s
        }
    }

    /// The joint's part of this cycle's model evaluation when it has no new sample: its last
    /// sample, at rest in the command (the drive holds the last one).
    pub(crate) fn present_input(&self) -> ArmInput {
        let (q_rad, qd_rad_s) = self
            .last_sample
            .map_or((0.0, 0.0), |s| (s.q_rad, s.qd_rad_s));
        ArmInput {
            q_rad,
            qd_rad_s,
            q_observed_rad: q_rad,
            qd_observed_rad_s: qd_rad_s,
            theta_dot_rad_s: None,
            accel_rad_s2: 0.0,
        }
    }

    /// The step from the last sample taken into a cycle to `fb`, unless there is none or it
    /// is too long to difference across.
    fn step(&self, fb: &JointFeedback) -> Option<SampleStep> {
        self.last_sample
            .map(|prev| SampleStep::new(prev, fb))
            .filter(|step| step.dt_s <= MAX_SAMPLE_GAP_S)
    }

    /// The first half of a cycle with a new sample `fb`, used at `now_s`: the supervisor's
    /// checks, the motion's reference and the commanded acceleration. `None`: the sample is
    /// too old to act on. [`finish`](Self::finish) completes it with the model's terms.
    pub(crate) fn prepare(
        &mut self,
        fb: &JointFeedback,
        probe: ProbeSample,
        now_s: f64,
    ) -> Result<Option<Prepared>, Fault> {
        if self.supervisor.check_age(fb, now_s)? == Freshness::Stale {
            return Ok(None);
        }
        let step = self.step(fb);
        if step.is_none() && self.last_sample.is_some() {
            // A gap: the observer and the following checks start again.
            self.law.restart();
            self.collision.restart();
            self.supervisor.restart();
            self.last_sample = None;
        }
        let friction_est_nm = self.law.estimate_nm();
        let commanded_nm = step.map_or(0.0, |step| {
            self.sent_torques.peak_between_nm(step.prev.t_s, fb.t_s)
        });
        self.supervisor
            .check_sample(fb, step.as_ref(), friction_est_nm, commanded_nm)?;
        if let Some(commands) = self.sent_torques.in_effect(fb.t_s) {
            self.supervisor
                .check_torque_tracking(fb.tau_m_nm, &commands)?;
        }
        let dt_s = step
            .map_or(self.nominal_dt_s, |step| step.dt_s)
            .max(f64::MIN_POSITIVE);
        let from_rad = self.present_rad().unwrap_or(fb.q_rad);
        let first_cycle = self.active.start.is_none();
        let (demand, ended) = self.active.demand(fb.t_s, from_rad);
        let elapsed_s = self.active.elapsed_s(fb.t_s);

        let k_mu_per_s = match &self.active.motion {
            Motion::Run { trajectory, .. } => self.scheduled_k_mu(trajectory, elapsed_s),
            _ => self.config.k_mu_per_s,
        };
        if k_mu_per_s != self.law.k_mu_per_s() {
            self.law.set_k_mu(k_mu_per_s).map_err(|e| Fault::Control {
                reason: e.to_string(),
            })?;
        }
        let (observed_rad, observed_rad_s, theta_dot_rad_s) =
            match probe.link_encoder.filter(|_| self.config.dual_encoder) {
                Some((q_link_rad, qd_link_rad_s)) => (q_link_rad, qd_link_rad_s, Some(fb.qd_rad_s)),
                None => (fb.q_rad, fb.qd_rad_s, None),
            };
        let mut setpoint = None;
        let (control, accel_rad_s2) = match demand {
            // A spring–damper asks for no acceleration: the model adds gravity and Coriolis.
            Demand::Torque(_) | Demand::Impedance { .. } | Demand::Float => (None, 0.0),
            Demand::Track(reference) => {
                let jump = self.last_ref.map_or(reference.qd_rad_s.abs(), |r| {
                    (reference.qd_rad_s - r.qd_rad_s).abs()
                });
                if first_cycle || jump > 0.5 * self.config.limits.following_error_rad_s.min(1.0) {
                    self.supervisor.reference_jumped(fb.t_s);
                }
                self.supervisor
                    .check_following(fb, reference.q_rad, reference.qd_rad_s)?;
                if self.config.drive_closes_loop {
                    // The drive's own loop gives the feedback; the model gives the feed-forward,
                    // for the setpoint the drive will be holding.
                    let ahead = self
                        .active
                        .reference_ahead(fb.t_s + self.config.setpoint_lead_s)
                        .unwrap_or(reference);
                    setpoint = Some(ahead);
                    (None, ahead.qdd_rad_s2)
                } else {
                    let control = self
                        .law
                        .demand(&reference, fb.q_rad, fb.qd_rad_s, dt_s)
                        .map_err(|e| self.control_error(e))?;
                    (Some(control), control.rad_s2())
                }
            }
        };
        Ok(Some(Prepared {
            now_s,
            fb: *fb,
            probe,
            dt_s,
            demand,
            ended,
            elapsed_s,
            control,
            setpoint,
            input: ArmInput {
                q_rad: fb.q_rad,
                qd_rad_s: fb.qd_rad_s,
                q_observed_rad: observed_rad,
                qd_observed_rad_s: observed_rad_s,
                theta_dot_rad_s,
                accel_rad_s2,
            },
        }))
    }

    fn control_error(&self, e: ControllerError) -> Fault {
        Fault::Control {
            reason: format!("node {}: {e}", self.config.node_id),
        }
    }

    /// The collision sensing of the cycle `p`, after the observer's step to `estimate_nm`
    /// (the total friction `friction_nm`), and the reaction to a collision it raises: a
    /// `stop` is the fault, a `float` ends the motion from the next cycle on.
    fn sense_collision(
        &mut self,
        p: &Prepared,
        estimate_nm: f64,
        friction_nm: f64,
    ) -> Result<CollisionOut, Fault> {
        let watched = matches!(p.demand, Demand::Track(_)) && !self.supervisor.in_grace(p.fb.t_s);
        let sensed = self.collision.step(
            p.fb.t_s,
            p.dt_s,
            self.law.k_mu_per_s(),
            p.fb.qd_rad_s,
            estimate_nm,
            friction_nm - estimate_nm,
            watched,
        );
        if let Some(event) = sensed.raised {
            match event.reaction {
                Reaction::Stop => return Err(Fault::Collision(event)),
                Reaction::Float => self.active.float(),
                Reaction::Report => {}
            }
            tracing::warn!("{event} ([collision] reaction `{}`)", event.reaction);
        }
        Ok(sensed)
    }

    /// A floating joint's command: the model torque `model_torque_nm` (gravity and Coriolis,
    /// no acceleration) and the friction model at the measured `qd_rad_s`, clamped.
    fn float_command(
        &mut self,
        model_torque_nm: f64,
        q_rad: f64,
        qd_rad_s: f64,
    ) -> Result<(DriveCommand, Option<ReferenceState>, LawTorque, f64), Fault> {
        // The hold after it starts where the contact left the joint.
        self.last_ref = None;
        let compensation_nm = float_friction_nm(
            self.config.compensation,
            self.config.friction_model,
            qd_rad_s,
        );
        let out = self
            .law
            .clamp(model_torque_nm + compensation_nm)
            .map_err(|e| self.control_error(e))?;
        let command = if self.config.drive_closes_loop {
            // The drive's loop with its gains zero: only the feed-forward acts.
            DriveCommand::Position {
                q_rad,
                qd_rad_s: 0.0,
                torque_ff_nm: out.torque_nm,
                gains: Some(PdGains::ZERO),
            }
        } else {
            DriveCommand::Torque {
                torque_nm: out.torque_nm,
            }
        };
        Ok((command, None, out, compensation_nm))
    }

    /// The second half of the cycle: the observer steps with the joint's momentum and model
    /// torque, and the command adds the friction term to the model torque.
    pub(crate) fn finish(&mut self, p: Prepared, terms: &JointTerms) -> Result<CycleOut, Fault> {
        let fb = p.fb;
        let estimate_nm = self.law.observe(
            terms.momentum_nm_s,
            terms.model_torque_nm,
            fb.tau_m_nm,
            fb.qd_rad_s,
            p.dt_s,
        );
        let friction_nm = self.law.total_friction_nm(estimate_nm, fb.qd_rad_s);
        let sensed = self.sense_collision(&p, estimate_nm, friction_nm)?;
        let unclamped = |torque_nm| LawTorque {
            tau_cmd_nm: torque_nm,
            torque_nm,
            saturated: false,
        };
        let (command, reference, law, comp_nm) = match p.demand {
            Demand::Torque(torque_nm) => {
                self.last_ref = None;
                (
                    DriveCommand::Torque { torque_nm },
                    None,
                    unclamped(torque_nm),
                    0.0,
                )
            }
            Demand::Impedance { rest_rad, law } => {
                // The hold after it starts where the push left the joint.
                self.last_ref = None;
                let compensation_nm = match (self.config.compensation, self.config.friction_model) {
                    (Compensation::Model, Some(model)) => model.torque_nm(fb.qd_rad_s),
                    _ => 0.0,
                };
                let feed_forward_nm = terms.command_torque_nm + compensation_nm;
                let command = if self.config.drive_closes_loop {
                    // The drive's PD is the spring–damper; the feed-forward stays the gateway's.
                    let out = self
                        .law
                        .clamp(feed_forward_nm)
                        .map_err(|e| self.control_error(e))?;
                    (
                        DriveCommand::Position {
                            q_rad: rest_rad,
                            qd_rad_s: 0.0,
                            torque_ff_nm: out.torque_nm,
                            gains: Some(PdGains {
                                kp_nm_per_rad: law.stiffness_nm_per_rad,
                                kd_nm_s_per_rad: law.damping_nm_s_per_rad,
                            }),
                        },
                        out,
                    )
                } else {
                    let out = self
                        .law
                        .clamp(feed_forward_nm + law.torque_nm(rest_rad, fb.q_rad, fb.qd_rad_s))
                        .map_err(|e| self.control_error(e))?;
                    (
                        DriveCommand::Torque {
                            torque_nm: out.torque_nm,
                        },
                        out,
                    )
                };
                (
                    command.0,
                    Some(ReferenceState::hold(rest_rad)),
                    command.1,
                    compensation_nm,
                )
            }
            Demand::Float => self.float_command(terms.command_torque_nm, fb.q_rad, fb.qd_rad_s)?,
            Demand::Track(reference) => {
                self.last_ref = Some(reference);
                let setpoint = p.setpoint.unwrap_or(reference);
                let compensation_nm = self.law.friction_compensation_nm(estimate_nm, &setpoint);
                match p.control {
                    None => {
                        // The drive's loop gives the feedback; the feed-forward is the model
                        // torque and the friction compensation, within the torque limit.
                        let feed_forward = self
                            .law
                            .clamp(terms.command_torque_nm + compensation_nm)
                            .map_err(|e| self.control_error(e))?;
                        (
                            DriveCommand::Position {
                                q_rad: setpoint.q_rad,
                                qd_rad_s: setpoint.qd_rad_s,
                                torque_ff_nm: feed_forward.torque_nm,
                                gains: None,
                            },
                            Some(reference),
                            feed_forward,
                            compensation_nm,
                        )
                    }
                    Some(control) => {
                        let out = self
                            .law
                            .apply(&control, terms.command_torque_nm, compensation_nm)
                            .map_err(|e| self.control_error(e))?;
                        (
                            DriveCommand::Torque {
                                torque_nm: out.torque_nm,
                            },
                            Some(reference),
                            out,
                            compensation_nm,
                        )
                    }
                }
            }
        };
        // Near the velocity limit, no torque that would carry the joint past it.
        let (command, torque_out_nm) = match command {
            DriveCommand::Torque { torque_nm } => {
                let last_nm = self.sent_torques.last_nm().unwrap_or(0.0);
                let bounded = self.velocity_limit.bound_nm(
                    torque_nm,
                    fb.qd_rad_s,
                    fb.vel_resolution_rad_s,
                    friction_nm,
                    last_nm,
                );
                (DriveCommand::Torque { torque_nm: bounded }, bounded)
            }
            position => (position, law.torque_nm),
        };
        if let DriveCommand::Position {
            q_rad, qd_rad_s, ..
        } = command
        {
            self.supervisor.check_setpoint(q_rad, qd_rad_s)?;
        }
        if !command.is_finite() {
            return Err(Fault::NonFinite {
                what: "drive command",
                value: f64::NAN,
            });
        }
        self.saturation
            .check(self.config.node_id, torque_out_nm, law.saturated)?;
        self.last_sample = Some(fb);
        match command {
            DriveCommand::Torque { torque_nm } => self.sent_torques.push(p.now_s, torque_nm),
            DriveCommand::Position { .. } => self.sent_torques.clear(),
        }
        let state = JointState {
            node: self.config.node_id,
            fresh: true,
            t_s: fb.t_s,
            q_rad: fb.q_rad,
            qd_rad_s: fb.qd_rad_s,
            iq_measured_a: fb.iq_measured_a,
            tau_m_nm: fb.tau_m_nm,
            reference,
            tau_cmd_nm: law.tau_cmd_nm,
            torque_out_nm,
            saturated: law.saturated,
            friction_est_nm: friction_nm,
            friction_comp_nm: comp_nm,
            friction_model_nm: self.config.friction_model.map(|m| m.torque_nm(fb.qd_rad_s)),
            compensation: self.config.compensation,
            k_mu_per_s: self.law.k_mu_per_s(),
            motion: MotionState {
                id: self.active.id,
                kind: self.active.motion.kind(),
                elapsed_s: p.elapsed_s,
                origin_rad: self.active.origin_rad(),
            },
            probe: p.probe,
            external_torque_nm: sensed.external_torque_nm,
            collision_excess_nm: sensed.excess_nm,
            collision: self.collision.last(),
        };
        Ok(CycleOut {
            command,
            state,
            ended: p.ended,
        })
    }
}

/// A joint's cycle between [`JointController::prepare`] and [`JointController::finish`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct Prepared {
    /// The cycle's bus time: the command computed from it is sent then.
    now_s: f64,
    fb: JointFeedback,
    probe: ProbeSample,
    dt_s: f64,
    demand: Demand,
    ended: Option<Ended>,
    elapsed_s: f64,
    /// The gateway's own law's acceleration (`None`: a torque motion, or the drive closes the loop).
    control: Option<Acceleration>,
    /// The reference the drive is sent, where it closes the loop (ahead of the sample's).
    setpoint: Option<ReferenceState>,
    /// What the joint brings to the model evaluation.
    pub input: ArmInput,
}

impl Prepared {
    /// The sample's bus time, s.
    pub(crate) fn input_t_s(&self) -> f64 {
        self.fb.t_s
    }

    /// When the sample was received, s.
    pub(crate) fn input_rx_s(&self) -> f64 {
        self.fb.rx_s
    }
}

fn idle_motion(idle: IdleBehaviour) -> Motion {
    match idle {
        IdleBehaviour::ZeroTorque => Motion::ZeroTorque,
        _ => Motion::Hold,
    }
}
