//! MIT-mode session (CubeMars AK, T-Motor, MyActuator, and Damiao in its own dialect).
//!
//! Start-up enters motor mode (and zeroes the position when asked). A MIT motor answers each
//! command with one state reply and streams nothing, so its feedback is always polled: each
//! cycle re-sends the previous command as the state request, then sends the new command
//! computed from that reply. Feedback-to-command latency stays short, at the cost of two
//! commands per cycle. Positions and torques are the motor's output side, i.e. the link.
//! The stop sends a zero command (kp = kd = t_ff = 0) and exits motor mode; the reply to the
//! exit frame confirms it.
//!
//! Replies are told from other hosts' commands by their CAN id ([`MitDialect`]): under the
//! master id, or (motors that reply under their own id) by their shape. A Damiao motor's
//! replies carry its state: an error state (over-current, over-temperature, communication
//! lost, …) or a motor found disabled is a fault, by name.
//!
//! A motor answers each frame once, so more replies than frames sent means someone else is
//! commanding it: another master on the bus, a fault. A reply value at the end of the
//! protocol's range is reported as [`JointFeedback::pinned`]: the motor is beyond what the
//! wire can carry, so the value is not a measurement.

use canjoint_protocol::mit::{self, DamiaoState, MitCommand, MitRanges, MitReply, ReplyId};
use canjoint_protocol::wire::WireFrame;
use canjoint_protocol::{DriveProtocol, Frame, ProtocolError, TimedFrame};

use super::plan::{Step, Wait};
use super::{
    DriveCommand, DriveReach, DriveSession, Fault, JointFeedback, WatchdogUnavailable,
    watchdog_unavailable,
};

/// Replies beyond the frames we sent before the motor counts as commanded by someone else.
const MAX_UNSOLICITED_REPLIES: i64 = 10;

/// Which MIT dialect a motor speaks, with the CAN id its replies come under.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MitDialect {
    /// The Mini Cheetah replies (6–8 bytes, byte 0 the motor id), under `reply_id`.
    Standard {
        /// Where the replies come from.
        reply_id: ReplyId,
    },
    /// Damiao's replies (id nibble and state, two temperatures), under the master id.
    Damiao {
        /// The motor's master id (its MST_ID register).
        master_id: u16,
    },
}

/// Settings of a MIT session.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MitSessionConfig {
    /// Motor id (the standard CAN id of its commands).
    pub motor_id: u8,
    /// Which of the server's buses the drive is on (its frames'
    /// [`TimedFrame::bus`](canjoint_protocol::TimedFrame::bus)): frames from other buses are
    /// not its, however alike they look.
    pub bus: u8,
    /// The motor's wire ranges.
    pub ranges: MitRanges,
    /// Position and velocity gains used for [`DriveCommand::Position`] (kp N·m/rad, kd N·m·s/rad).
    pub position_gains: (f32, f32),
    /// Send the zero-position frame after entering motor mode.
    pub zero_on_start: bool,
    /// Reply silence that counts as a lost motor, in s.
    pub reply_timeout_s: f64,
    /// The dialect and reply id.
    pub dialect: MitDialect,
}

/// Sans-IO MIT session state.
#[derive(Debug, Clone)]
pub struct MitSession {
    config: MitSessionConfig,
    last_command: MitCommand,
    last_reply_s: Option<f64>,
    /// Frames sent minus replies received.
    outstanding: i64,
    /// Whether the motor-mode exit has gone out (the stop has begun).
    exit_sent: bool,
    /// Frames sent and not answered yet: the motor answers each, in order, so a reply answers
    /// the oldest. (A reply that was lost keeps its frame counted: that run's stop then stays
    /// unconfirmed, the safe side; a reply late past the exit must not confirm it.)
    unanswered: u32,
    /// Replies the stop needs: the frames unanswered when the first motor-mode exit went
    /// out, plus every frame sent from it on.
    replies_needed: u32,
    replies_since_exit: u32,
}

impl MitSession {
    /// A session that has heard nothing yet; fails for an id that is not a standard CAN id.
    pub fn new(config: MitSessionConfig) -> Result<Self, ProtocolError> {
        mit::enter(config.motor_id)?;
        Ok(MitSession {
            config,
            last_command: MitCommand::ZERO,
            last_reply_s: None,
            outstanding: 0,
            exit_sent: false,
            unanswered: 0,
            replies_needed: 0,
            replies_since_exit: 0,
        })
    }

    /// The name of a reply value at the end of its wire range (within one code).
    fn pinned(&self, pos_rad: f32, vel_rad_s: f32) -> Option<&'static str> {
        let r = &self.config.ranges;
        let at_end = |value: f32, max: f32, bits: i32| {
            value.abs() >= max - 2.0 * max / ((1 << bits) - 1) as f32
        };
        if at_end(pos_rad, r.p_max_rad, 16) {
            Some("position")
        } else if at_end(vel_rad_s, r.v_max_rad_s, 12) {
            Some("velocity")
        } else {
            None
        }
    }

    fn encode(&self, command: &MitCommand) -> Result<Frame, ProtocolError> {
        mit::encode_command(self.config.motor_id, command, &self.config.ranges)
    }

    /// The reply's MIT fields, or the fault its Damiao state is.
    fn decode(&self, frame: &Frame) -> Result<Option<MitReply>, Fault> {
        let ranges = &self.config.ranges;
        let MitDialect::Damiao { .. } = self.config.dialect else {
            return Ok(mit::decode_reply(frame, ranges).ok());
        };
        let Ok(reply) = mit::decode_damiao_reply(frame, ranges) else {
            return Ok(None);
        };
        let stopping = self.exit_sent;
        match reply.state {
            DamiaoState::Enabled => Ok(Some(reply.as_mit())),
            // Disabled is what the stop asks for.
            DamiaoState::Disabled if stopping => Ok(Some(reply.as_mit())),
            state => Err(Fault::DriveError {
                node_id: self.config.motor_id,
                errors: state.to_string(),
                state: if state.is_error() {
                    "error"
                } else {
                    "not enabled"
                }
                .to_owned(),
            }),
        }
    }
}

impl DriveSession for MitSession {
    fn node_id(&self) -> u8 {
        self.config.motor_id
    }

    fn protocol(&self) -> DriveProtocol {
        match self.config.dialect {
            MitDialect::Standard { .. } => DriveProtocol::Mit,
            MitDialect::Damiao { .. } => DriveProtocol::Damiao,
        }
    }

    fn reach(&self) -> DriveReach {
        DriveReach::mit(&self.config.ranges)
    }

    fn startup_plan(&self) -> Vec<Step> {
        let id = self.config.motor_id;
        let checked = "the motor id was checked in new()";
        let mut plan = vec![Step {
            name: "enter motor mode",
            frames: vec![mit::enter(id).expect(checked)],
            wait: Wait::Alive { timeout_s: 0.5 },
        }];
        if self.config.zero_on_start {
            plan.push(Step {
                name: "zero position",
                frames: vec![mit::zero(id).expect(checked)],
                wait: Wait::Pause { duration_s: 0.01 },
            });
        }
        plan
    }

    fn reset(&mut self) {
        self.last_command = MitCommand::ZERO;
        self.last_reply_s = None;
        self.outstanding = 0;
        self.exit_sent = false;
        self.unanswered = 0;
        self.replies_needed = 0;
        self.replies_since_exit = 0;
    }

    fn on_frame(&mut self, frame: &TimedFrame) -> Result<Option<JointFeedback>, Fault> {
        if !self.accepts(frame) {
            return Ok(None);
        }
        let decoded = self.decode(&frame.frame);
        let reply = match decoded {
            Ok(Some(reply)) => reply,
            Ok(None) => return Ok(None),
            Err(fault) if self.exit_sent => {
                // The stop is under way: the reply still answers a frame.
                tracing::debug!(%fault, "during the stop");
                self.last_reply_s = Some(frame.t_s);
                self.outstanding -= 1;
                self.unanswered = self.unanswered.saturating_sub(1);
                self.replies_since_exit += 1;
                return Ok(None);
            }
            Err(fault) => return Err(fault),
        };
        self.last_reply_s = Some(frame.t_s);
        self.outstanding -= 1;
        self.unanswered = self.unanswered.saturating_sub(1);
        // Every reply read after the exit went out counts, whatever its stamp: the frames it
        // may answer were counted as unanswered then.
        if self.exit_sent {
            self.replies_since_exit += 1;
            return Ok(None);
        }
        if self.outstanding < -MAX_UNSOLICITED_REPLIES {
            return Err(Fault::SecondMaster {
                node_id: self.config.motor_id,
                message: format!(
                    "commands: the motor sent {} more replies than the frames we sent it",
                    -self.outstanding
                ),
            });
        }
        if let Some(code) = reply.error.filter(|&c| c != 0) {
            return Err(Fault::DriveError {
                node_id: self.config.motor_id,
                errors: format!("MIT error code {code}"),
                state: "motor mode".to_owned(),
            });
        }
        Ok(Some(JointFeedback {
            t_s: frame.t_s,
            rx_s: frame.rx_s,
            q_rad: f64::from(reply.pos_rad),
            qd_rad_s: f64::from(reply.vel_rad_s),
            iq_measured_a: None,
            tau_m_nm: f64::from(reply.torque_nm),
            vel_resolution_rad_s: 2.0 * f64::from(self.config.ranges.v_max_rad_s) / 4095.0,
            samples_since: 1,
            pinned: self.pinned(reply.pos_rad, reply.vel_rad_s),
        }))
    }

    fn check(&self, now_s: f64) -> Result<(), Fault> {
        let last_reply_s = self.last_reply_s.filter(|_| !self.exit_sent);
        Fault::reply_silence(
            self.config.motor_id,
            last_reply_s,
            now_s,
            self.config.reply_timeout_s,
        )
    }

    fn needs_polling(&self) -> bool {
        true
    }

    fn poll_frames(&mut self, out: &mut Vec<Frame>) {
        if let Ok(frame) = self.encode(&self.last_command) {
            out.push(frame);
        }
    }

    fn command_frame(&mut self, command: &DriveCommand) -> Result<Frame, Fault> {
        let (kp, kd) = self.config.position_gains;
        let next = match *command {
            DriveCommand::Torque { torque_nm } => MitCommand {
                torque_ff_nm: torque_nm as f32,
                ..MitCommand::ZERO
            },
            DriveCommand::Position {
                q_rad,
                qd_rad_s,
                torque_ff_nm,
                gains,
            } => {
                let (kp, kd) = gains.map_or((kp, kd), |g| {
                    (g.kp_nm_per_rad as f32, g.kd_nm_s_per_rad as f32)
                });
                MitCommand {
                    pos_rad: q_rad as f32,
                    vel_rad_s: qd_rad_s as f32,
                    kp,
                    kd,
                    torque_ff_nm: torque_ff_nm as f32,
                }
            }
        };
        let frame = self.encode(&next).map_err(|e| Fault::CommandRejected {
            reason: e.to_string(),
        })?;
        self.last_command = next;
        Ok(frame)
    }

    fn stop_frames(&self) -> Vec<Frame> {
        let id = self.config.motor_id;
        let checked = "the motor id was checked in new()";
        vec![
            self.encode(&MitCommand::ZERO).expect(checked),
            mit::exit(id).expect(checked),
        ]
    }

    fn sent(&mut self, frame: &Frame, _t_s: f64) {
        if frame.id().as_standard() != Some(u16::from(self.config.motor_id)) {
            return;
        }
        self.outstanding += 1;
        if self.exit_sent {
            self.replies_needed += 1;
        } else if mit::decode_host_frame(frame, &self.config.ranges) == Ok(mit::MitFrame::Exit) {
            self.exit_sent = true;
            self.replies_needed = self.unanswered + 1;
        }
        self.unanswered += 1;
    }

    /// The motor answers every frame, in order, the exits too: the stop is confirmed once the
    /// replies since the first exit cover every frame that was unanswered then and every frame
    /// sent since, the exits last. A motor that never got the exits cannot confirm them, even
    /// when replies lag behind the commands; a reply lost during the run or the stop leaves it
    /// unconfirmed (the safe side).
    fn stop_confirmed(&self) -> bool {
        self.exit_sent && self.replies_since_exit >= self.replies_needed
    }

    fn watchdog_frames(&self, _arm: bool) -> Result<Vec<Frame>, WatchdogUnavailable> {
        Err(
            watchdog_unavailable(self.protocol(), self.config.motor_id, false)
                .expect("MIT mode has no watchdog to arm"),
        )
    }

    fn is_ready(&self) -> bool {
        self.last_reply_s.is_some()
    }

    fn not_ready_reason(&self) -> String {
        "no reply to the enter-motor-mode frame".to_owned()
    }

    fn cycle_frames(&self) -> Vec<WireFrame> {
        // The poll (the last command again) and its reply, which is the cycle's sample, then
        // the new command and its reply (8 bytes at most): a MIT motor sends nothing unasked.
        vec![WireFrame::classic(8); 4]
    }

    fn accepts(&self, frame: &TimedFrame) -> bool {
        frame.bus == self.config.bus
            && match self.config.dialect {
                MitDialect::Standard { reply_id } => {
                    mit::is_reply_from(&frame.frame, self.config.motor_id, reply_id)
                }
                MitDialect::Damiao { master_id } => {
                    mit::is_damiao_reply_from(&frame.frame, self.config.motor_id, master_id)
                }
            }
    }
}
