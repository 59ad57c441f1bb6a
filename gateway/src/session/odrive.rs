//! ODrive CANSimple session (fw 0.6 `odrive` and fw 0.5 `odrive-v3`).
//!
//! Start-up, as real ODrives need it: wait for the heartbeat, clear errors, set the controller
//! mode (TORQUE or POSITION, PASSTHROUGH), apply the limits, request CLOSED_LOOP_CONTROL and
//! confirm it through the heartbeat. Limits go in before closed loop so the axis is never
//! enabled unlimited. Feedback is Get_Encoder_Estimates plus Get_Iq of the same cycle: the
//! cycle's feedback is complete when both arrived since the last one. Any frame we send
//! feeds the drive's watchdog.

use canjoint_protocol::odrive::{
    self, AxisState, Body, CmdId, ControlMode, Heartbeat, InputMode, Message, Profile,
    axis_error_names,
};
use canjoint_protocol::{Frame, ProtocolError};

use super::sequence::{Step, Wait};
use super::{DriveCommand, DriveSession, Fault, JointFeedback};
use crate::bus::TimedFrame;
use crate::units::DriveUnits;

/// How the session gets its feedback.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FeedbackMode {
    /// The drive streams encoder estimates and Iq cyclically (the default).
    #[default]
    Cyclic,
    /// Request them with remote frames each cycle.
    PollRtr,
    /// Request them with zero-length data frames each cycle (fw 0.5 over socketcand).
    PollEmptyData,
}

/// Settings of an ODrive session.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdriveSessionConfig {
    /// fw 0.6 or fw 0.5.
    pub profile: Profile,
    /// CANSimple node id (0–0x3F).
    pub node_id: u8,
    /// Gear ratio, torque constant, efficiency.
    pub units: DriveUnits,
    /// Current limit sent with Set_Limits, in A.
    pub current_limit_a: f64,
    /// Velocity limit sent with Set_Limits, link side in rad/s.
    pub vel_limit_rad_s: f64,
    /// Heartbeat silence that counts as a lost node, in s.
    pub heartbeat_timeout_s: f64,
    /// Where feedback comes from.
    pub feedback: FeedbackMode,
    /// POSITION mode (the drive's own cascaded controller) instead of TORQUE passthrough.
    pub position_mode: bool,
    /// Drive gains for POSITION mode, in the drive's units: pos_gain [(turn/s)/turn],
    /// vel_gain [N·m/(turn/s)], vel_integrator_gain [N·m/turn].
    pub position_gains: Option<(f32, f32, f32)>,
}

/// Sans-IO ODrive session state.
#[derive(Debug, Clone)]
pub struct OdriveSession {
    config: OdriveSessionConfig,
    heartbeat: Option<(f64, Heartbeat)>,
    encoder: Option<(f64, f32, f32)>,
    iq_measured: Option<(f64, f32)>,
    last_feedback_s: f64,
    running: bool,
}

impl OdriveSession {
    /// A session that has heard nothing yet; fails for a node id outside 0–0x3F.
    pub fn new(config: OdriveSessionConfig) -> Result<Self, ProtocolError> {
        odrive::frame_id(config.node_id, CmdId::Heartbeat)?;
        Ok(OdriveSession {
            config,
            heartbeat: None,
            encoder: None,
            iq_measured: None,
            last_feedback_s: f64::NEG_INFINITY,
            running: false,
        })
    }

    /// The latest heartbeat and its receive time.
    pub fn heartbeat(&self) -> Option<(f64, Heartbeat)> {
        self.heartbeat
    }

    fn encode(&self, msg: &Message) -> Frame {
        odrive::encode(self.config.profile, self.config.node_id, msg)
            .expect("start-up and stop messages exist in both profiles and the node id was checked in new()")
    }

    fn error_names(&self, raw: u32) -> String {
        let names = axis_error_names(self.config.profile, raw);
        if names.is_empty() {
            format!("0x{raw:08X}")
        } else {
            names.join(", ")
        }
    }

    fn on_heartbeat(&mut self, t_s: f64, hb: Heartbeat) -> Result<(), Fault> {
        self.heartbeat = Some((t_s, hb));
        let node_id = self.config.node_id;
        if hb.axis_error != 0 {
            return Err(Fault::DriveError {
                node_id,
                errors: self.error_names(hb.axis_error),
                state: hb.axis_state.to_string(),
            });
        }
        if hb.axis_state == AxisState::ClosedLoopControl {
            self.running = true;
        } else if self.running {
            return Err(Fault::LeftClosedLoop {
                node_id,
                state: hb.axis_state.to_string(),
            });
        }
        Ok(())
    }

    fn complete_feedback(&mut self) -> Option<JointFeedback> {
        let (t_enc, pos_turn, vel_turn_s) = self.encoder?;
        let (t_iq, iq_a) = self.iq_measured?;
        if t_enc <= self.last_feedback_s || t_iq <= self.last_feedback_s {
            return None;
        }
        let t_s = t_enc.max(t_iq);
        self.last_feedback_s = t_s;
        let units = &self.config.units;
        let iq_a = f64::from(iq_a);
        Some(JointFeedback {
            t_s,
            q_rad: units.motor_turns_to_link_rad(f64::from(pos_turn)),
            qd_rad_s: units.motor_turns_per_s_to_link_rad_s(f64::from(vel_turn_s)),
            iq_measured_a: Some(iq_a),
            tau_m_nm: units.link_torque_from_current_nm(iq_a),
        })
    }
}

impl DriveSession for OdriveSession {
    fn node_id(&self) -> u8 {
        self.config.node_id
    }

    fn startup_plan(&self) -> Vec<Step> {
        let c = &self.config;
        let control_mode = if c.position_mode {
            ControlMode::PositionControl
        } else {
            ControlMode::TorqueControl
        };
        let mut mode_frames = vec![self.encode(&Message::SetControllerMode {
            control_mode,
            input_mode: InputMode::Passthrough,
        })];
        if let Some((pos_gain, vel_gain, vel_integrator_gain)) = c.position_gains {
            mode_frames.push(self.encode(&Message::SetPosGain {
                pos_gain_turn_s_per_turn: pos_gain,
            }));
            mode_frames.push(self.encode(&Message::SetVelGains {
                vel_gain_nm_s_per_turn: vel_gain,
                vel_integrator_gain_nm_per_turn: vel_integrator_gain,
            }));
        }
        vec![
            Step {
                name: "wait for the heartbeat",
                frames: vec![],
                wait: Wait::Alive { timeout_s: 1.0 },
            },
            Step {
                name: "clear errors",
                frames: vec![self.encode(&Message::ClearErrors { identify: false })],
                wait: Wait::Pause { duration_s: 0.05 },
            },
            Step {
                name: "set controller mode",
                frames: mode_frames,
                wait: Wait::Nothing,
            },
            Step {
                name: "apply limits",
                frames: vec![self.encode(&Message::SetLimits {
                    vel_limit_turn_s: c.units.link_rad_s_to_motor_turns_per_s(c.vel_limit_rad_s)
                        as f32,
                    current_limit_a: c.current_limit_a as f32,
                })],
                wait: Wait::Nothing,
            },
            Step {
                name: "request CLOSED_LOOP_CONTROL",
                frames: vec![self.encode(&Message::SetAxisState(AxisState::ClosedLoopControl))],
                wait: Wait::Ready { timeout_s: 1.0 },
            },
        ]
    }

    fn on_frame(&mut self, frame: &TimedFrame) -> Result<Option<JointFeedback>, Fault> {
        let Ok(decoded) = odrive::decode(self.config.profile, &frame.frame) else {
            return Ok(None); // not CANSimple, or not for us: other traffic on a shared bus
        };
        if decoded.node_id != self.config.node_id {
            return Ok(None);
        }
        match decoded.body {
            Body::Message(Message::Heartbeat(hb)) => {
                self.on_heartbeat(frame.t_s, hb).map(|()| None)
            }
            Body::Message(Message::EncoderEstimates {
                pos_turn,
                vel_turn_s,
            }) => {
                self.encoder = Some((frame.t_s, pos_turn, vel_turn_s));
                Ok(self.complete_feedback())
            }
            Body::Message(Message::Iq { measured_a, .. }) => {
                self.iq_measured = Some((frame.t_s, measured_a));
                Ok(self.complete_feedback())
            }
            _ => Ok(None),
        }
    }

    fn check(&self, now_s: f64) -> Result<(), Fault> {
        let last_s = self.heartbeat.map_or(f64::NEG_INFINITY, |(t, _)| t);
        let silent_s = now_s - last_s;
        if self.running && silent_s > self.config.heartbeat_timeout_s {
            return Err(Fault::NodeSilent {
                node_id: self.config.node_id,
                what: "heartbeat",
                silent_for_ms: silent_s * 1e3,
                limit_ms: self.config.heartbeat_timeout_s * 1e3,
            });
        }
        Ok(())
    }

    fn needs_polling(&self) -> bool {
        self.config.feedback != FeedbackMode::Cyclic
    }

    fn poll_frames(&self, out: &mut Vec<Frame>) {
        let (profile, node) = (self.config.profile, self.config.node_id);
        for cmd in [CmdId::GetEncoderEstimates, CmdId::GetIq] {
            let frame = match self.config.feedback {
                FeedbackMode::Cyclic => return,
                FeedbackMode::PollRtr => odrive::request(profile, node, cmd),
                FeedbackMode::PollEmptyData => odrive::request_empty_data(node, cmd),
            };
            out.push(frame.expect("encoder and Iq are requestable in both profiles"));
        }
    }

    fn command_frame(&mut self, command: &DriveCommand) -> Result<Frame, Fault> {
        let units = &self.config.units;
        let msg = match *command {
            DriveCommand::Torque { torque_nm } => Message::SetInputTorque {
                torque_nm: units.link_torque_to_motor_torque_nm(torque_nm) as f32,
            },
            DriveCommand::Position {
                q_rad,
                qd_rad_s,
                torque_ff_nm,
            } => Message::SetInputPos {
                pos_turn: units.link_rad_to_motor_turns(q_rad) as f32,
                vel_ff_turn_s: units.link_rad_s_to_motor_turns_per_s(qd_rad_s) as f32,
                torque_ff_nm: units.link_torque_to_motor_torque_nm(torque_ff_nm) as f32,
            },
        };
        odrive::encode(self.config.profile, self.config.node_id, &msg).map_err(|e| {
            Fault::CommandRejected {
                reason: e.to_string(),
            }
        })
    }

    fn stop_frames(&self) -> Vec<Frame> {
        vec![
            self.encode(&Message::SetInputTorque { torque_nm: 0.0 }),
            self.encode(&Message::SetAxisState(AxisState::Idle)),
        ]
    }

    fn is_ready(&self) -> bool {
        self.heartbeat.is_some_and(|(_, hb)| {
            hb.axis_state == AxisState::ClosedLoopControl && hb.axis_error == 0
        })
    }

    fn not_ready_reason(&self) -> String {
        match self.heartbeat {
            None => "no heartbeat received".to_owned(),
            Some((_, hb)) if hb.axis_error != 0 => format!(
                "the axis stays in {} with errors {}",
                hb.axis_state,
                self.error_names(hb.axis_error)
            ),
            Some((_, hb)) => format!(
                "the heartbeat still shows {} instead of CLOSED_LOOP_CONTROL",
                hb.axis_state
            ),
        }
    }

    fn accepts(&self, frame: &Frame) -> bool {
        odrive::decode(self.config.profile, frame).is_ok_and(|d| d.node_id == self.config.node_id)
    }
}
