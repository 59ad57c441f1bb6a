//! ODrive CANSimple session (fw 0.6 `odrive-0.6` and fw 0.5 `odrive-0.5`).
//!
//! Start-up, as real ODrives need it: wait for the heartbeat, clear errors, set the controller
//! mode (TORQUE or POSITION, PASSTHROUGH), apply the limits, on fw 0.6 with an endpoint file
//! read the drive's torque constant back and refuse one that disagrees with the gateway's
//! ([`KT_AGREEMENT`]) and, for the drive's own position loop, read its gains (written back
//! after the stop, once it is idle) before setting the loop's own, request
//! CLOSED_LOOP_CONTROL and confirm it through a heartbeat
//! received after the request ([`STATE_CONFIRM_MARGIN_S`]), then arm the watchdog where it
//! can be armed. Limits go in before closed loop so the axis is never
//! enabled unlimited. Feedback is Get_Encoder_Estimates plus Get_Iq: the sample is complete
//! when both arrived since the last one, and its time is the encoder frame's. Any frame we send feeds the
//! drive's watchdog.
//!
//! A command message for our node that we did not send (Set_Input_Torque, Set_Axis_State,
//! Clear_Errors, …) comes from another master on the bus and is a fault: on SocketCAN and
//! socketcand our own frames are not echoed back to us, every other sender's are.

mod backup;
mod endpoints;
mod units;
mod value;

use canjoint_protocol::odrive::{
    self, AxisState, Body, CmdId, ControlMode, Heartbeat, InputMode, Message, Profile,
    axis_error_names,
};
use canjoint_protocol::wire::WireFrame;
use canjoint_protocol::{DriveProtocol, Frame, ProtocolError, TimedFrame};

pub use backup::{BackupFileError, ConfigBackup, Mismatch, PlannedWrite};
pub use endpoints::{Endpoint, EndpointError, Endpoints, GainEndpoints, WatchdogEndpoints};

use endpoints::TORQUE_CONSTANT;
pub use units::{DriveUnits, UnitsError};
pub use value::{ValueError, ValueType};

use super::plan::{Step, Wait};
use super::{
    DriveCommand, DriveReach, DriveSession, Fault, JointFeedback, PdGains, STATE_CONFIRM_MARGIN_S,
    WatchdogUnavailable, watchdog_unavailable,
};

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

/// The gateway's PD in link units, for the drive's own POSITION controller (the `drive`
/// mode of `compare`): the session turns it into ODrive gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionGains {
    /// Position gain K_P, 1/s².
    pub kp_per_s2: f64,
    /// Velocity gain K_D, 1/s.
    pub kd_per_s: f64,
    /// The model's total inertia, kg·m².
    pub inertia_kg_m2: f64,
    /// The loop bandwidth, Hz (sets the integrator gain).
    pub bandwidth_hz: f64,
}

/// Settings of an ODrive session.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdriveSessionConfig {
    /// fw 0.6 or fw 0.5.
    pub profile: Profile,
    /// CANSimple node id (0–0x3F).
    pub node_id: u8,
    /// Which of the server's buses the drive is on (its frames'
    /// [`TimedFrame::bus`](canjoint_protocol::TimedFrame::bus)): frames from other buses are
    /// not its, however alike they look.
    pub bus: u8,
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
    /// The drive's own POSITION controller with these gains instead of TORQUE passthrough.
    pub position_gains: Option<PositionGains>,
    /// The fw 0.6 watchdog's endpoints and timeout (s), to arm it for the run.
    pub watchdog: Option<(WatchdogEndpoints, f64)>,
    /// The endpoint of the drive's own torque constant (fw 0.6): read at start-up, which
    /// fails unless it agrees with `units.kt_nm_per_a` within [`KT_AGREEMENT`].
    pub kt_endpoint_id: Option<u16>,
    /// Encoder and Iq frames further apart than this (s) are of different drive cycles and
    /// do not make a sample together (three quarters of the loop period is a good value).
    pub pair_window_s: f64,
    /// The velocity estimate's bandwidth to write at bring-up (fw 0.6): its endpoint and the
    /// value, rad/s.
    pub encoder_bandwidth: Option<(u16, f32)>,
    /// The endpoints of the drive's own cascade gains (fw 0.6): with `position_gains`, the
    /// bring-up reads them before it sets its own, and the stop writes them back once the
    /// drive is idle. Without them the stop leaves the gains at zero, which the drive keeps
    /// until it reboots with its saved configuration.
    pub gain_endpoints: Option<GainEndpoints>,
}

/// How far apart the drive's torque constant and the gateway's may be, as a fraction. The
/// drive turns a torque command into current with its own, and the gateway turns the measured
/// current back into torque with its own: if they differ, the torque the gateway measures is
/// off the torque it commanded by as much, and every estimate made from it is.
pub const KT_AGREEMENT: f64 = 0.01;

/// Why the drive's torque constant `drive_kt` (as its endpoint holds it) and the gateway's
/// `gateway_kt_nm_per_a` cannot work together, or `None` when they agree within
/// [`KT_AGREEMENT`].
pub fn kt_disagreement(drive_kt: f32, gateway_kt_nm_per_a: f64) -> Option<String> {
    let drive_kt_nm_per_a = f64::from(drive_kt);
    if !(drive_kt_nm_per_a.is_finite() && drive_kt_nm_per_a > 0.0) {
        return Some(format!(
            "the drive reports {TORQUE_CONSTANT} = {drive_kt}, which is no torque constant: \
             set it (odrivetool: 8.27 / the motor's K_v) and save the configuration"
        ));
    }
    let apart = (gateway_kt_nm_per_a / drive_kt_nm_per_a - 1.0).abs();
    (apart > KT_AGREEMENT).then(|| {
        format!(
            "the drive converts torque with {TORQUE_CONSTANT} = {drive_kt} N·m/A, the gateway \
             with K_t = {gateway_kt_nm_per_a} N·m/A ([drive] kt_nm_per_a, or the joint's own; {:.1} % \
             from the drive's, more than {:.0} %): the torque it measures would be off the torque \
             it commands by as much; set both to one value (the motor's measured K_t if you have it)",
            100.0 * apart,
            100.0 * KT_AGREEMENT
        )
    })
}

/// The start-up step that checks the drive's torque constant.
const KT_STEP: &str = "check the drive's torque constant";
/// The start-up step that reads the drive's own gains, to restore them after the stop.
const GAINS_STEP: &str = "read the drive's gains";
/// The start-up step that does both.
const KT_AND_GAINS_STEP: &str = "check the drive's torque constant and read its gains";

/// Sans-IO ODrive session state.
#[derive(Debug, Clone)]
pub struct OdriveSession {
    config: OdriveSessionConfig,
    heartbeat: Option<(f64, Heartbeat)>,
    encoder: Option<(f64, f32, f32)>,
    /// Encoder estimates received since the last sample returned.
    estimates_since: u32,
    iq_measured: Option<(f64, f32)>,
    last_feedback_s: f64,
    /// Receive time of the first closed-loop request; a heartbeat confirms it only after it.
    closed_loop_requested_s: Option<f64>,
    running: bool,
    stop_sent_s: Option<f64>,
    idle_confirmed: bool,
    /// The drive's torque constant was read back and agrees with ours.
    kt_checked: bool,
    /// The gains of the last command that carried its own (`None`: the bring-up gains).
    sent_gains: Option<PdGains>,
    /// The drive's own cascade gains as read at start-up (pos_gain, vel_gain,
    /// vel_integrator_gain), each `None` until its answer arrived.
    own_gains: [Option<f32>; 3],
}

impl OdriveSession {
    /// A session that has heard nothing yet; fails for a node id outside 0–0x3F or invalid
    /// units.
    pub fn new(config: OdriveSessionConfig) -> Result<Self, ProtocolError> {
        odrive::frame_id(config.node_id, CmdId::Heartbeat)?;
        Ok(OdriveSession {
            config,
            heartbeat: None,
            encoder: None,
            estimates_since: 0,
            iq_measured: None,
            last_feedback_s: f64::NEG_INFINITY,
            closed_loop_requested_s: None,
            running: false,
            stop_sent_s: None,
            idle_confirmed: false,
            kt_checked: false,
            sent_gains: None,
            own_gains: [None; 3],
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

    /// A heartbeat newer than `request_s` by the confirmation margin.
    fn confirms(request_s: Option<f64>, heard_s: f64) -> bool {
        request_s.is_some_and(|r| heard_s >= r + STATE_CONFIRM_MARGIN_S)
    }

    fn on_heartbeat(&mut self, t_s: f64, hb: Heartbeat) -> Result<(), Fault> {
        self.heartbeat = Some((t_s, hb));
        if hb.axis_state == AxisState::Idle && Self::confirms(self.stop_sent_s, t_s) {
            self.idle_confirmed = true;
        }
        let node_id = self.config.node_id;
        if hb.axis_error != 0 {
            return Err(Fault::DriveError {
                node_id,
                errors: self.error_names(hb.axis_error),
                state: hb.axis_state.to_string(),
            });
        }
        if self.stop_sent_s.is_some() {
            return Ok(());
        }
        if hb.axis_state == AxisState::ClosedLoopControl
            && Self::confirms(self.closed_loop_requested_s, t_s)
        {
            self.running = true;
        } else if self.running && hb.axis_state != AxisState::ClosedLoopControl {
            return Err(Fault::LeftClosedLoop {
                node_id,
                state: hb.axis_state.to_string(),
            });
        }
        Ok(())
    }

    fn complete_feedback(&mut self, frame: &TimedFrame) -> Option<JointFeedback> {
        let (t_enc, pos_turn, vel_turn_s) = self.encoder?;
        let (t_iq, iq_a) = self.iq_measured?;
        if t_enc <= self.last_feedback_s || t_iq <= self.last_feedback_s {
            return None;
        }
        // Both of one drive cycle: after a lost frame the other one waits for its partner of
        // the next cycle rather than pairing with a frame a period older (which would also
        // keep every later sample a period out of step).
        if (t_enc - t_iq).abs() > self.config.pair_window_s {
            return None;
        }
        // The sample's time is the encoder's: position and velocity define the momentum whose
        // change the observer differences.
        let t_s = t_enc;
        self.last_feedback_s = t_enc.max(t_iq);
        let units = &self.config.units;
        let iq_a = f64::from(iq_a);
        Some(JointFeedback {
            t_s,
            rx_s: frame.rx_s,
            q_rad: units.motor_turns_to_link_rad(f64::from(pos_turn)),
            qd_rad_s: units.motor_turns_per_s_to_link_rad_s(f64::from(vel_turn_s)),
            iq_measured_a: Some(iq_a),
            tau_m_nm: units.link_torque_from_current_nm(iq_a),
            vel_resolution_rad_s: 0.0,
            samples_since: std::mem::take(&mut self.estimates_since),
            pinned: None,
        })
    }

    /// ODrive POSITION-mode gains equivalent to the gateway's PD at the same bandwidth, in
    /// the drive's units: τ = vel_gain·(pos_gain·e + ė) + integrator, so pos_gain = K_P/K_D
    /// and vel_gain = M̂·K_D reflected to the motor; vel_integrator_gain = 0.5·f_bw·vel_gain,
    /// the ODrive tuning guide's starting point.
    fn drive_gains(&self, gains: &PositionGains) -> (f32, f32, f32) {
        let (pos_gain, vel_gain) = self.cascade_gains(&PdGains {
            kp_nm_per_rad: gains.inertia_kg_m2 * gains.kp_per_s2,
            kd_nm_s_per_rad: gains.inertia_kg_m2 * gains.kd_per_s,
        });
        let vel_integrator_gain = (0.5 * gains.bandwidth_hz * f64::from(vel_gain)) as f32;
        (pos_gain, vel_gain, vel_integrator_gain)
    }

    /// The cascade's position and velocity gains that make the link-side `gains`: the
    /// velocity gain is the damping, and the position gain times it the stiffness.
    fn cascade_gains(&self, gains: &PdGains) -> (f32, f32) {
        let units = &self.config.units;
        // No damping, no stiffness (the impedance checks refuse a spring without a damper).
        let pos_gain = if gains.kd_nm_s_per_rad > 0.0 {
            gains.kp_nm_per_rad / gains.kd_nm_s_per_rad
        } else {
            0.0
        };
        // link N·m per link rad/s  →  motor N·m per motor turn/s
        let vel_gain = units.link_torque_to_motor_torque_nm(gains.kd_nm_s_per_rad)
            / units.link_rad_s_to_motor_turns_per_s(1.0);
        (pos_gain as f32, vel_gain as f32)
    }

    fn gain_messages(&self, pos_gain: f32, vel_gain: f32, vel_integrator_gain: f32) -> [Frame; 2] {
        [
            self.encode(&Message::SetPosGain {
                pos_gain_turn_s_per_turn: pos_gain,
            }),
            self.encode(&Message::SetVelGains {
                vel_gain_nm_s_per_turn: vel_gain,
                vel_integrator_gain_nm_per_turn: vel_integrator_gain,
            }),
        ]
    }

    /// The drive's answer to the torque constant's read: agreeing, or the start-up's fault.
    fn check_kt(&mut self, raw: u32) -> Result<(), Fault> {
        match kt_disagreement(f32::from_bits(raw), self.config.units.kt_nm_per_a) {
            None => {
                self.kt_checked = true;
                Ok(())
            }
            Some(reason) => Err(Fault::StartupFailed {
                node_id: self.config.node_id,
                step: KT_STEP,
                reason,
            }),
        }
    }

    /// The gain endpoints this run reads and restores: only the drive's position loop
    /// changes the gains.
    fn restored_gains(&self) -> Option<GainEndpoints> {
        self.config
            .gain_endpoints
            .filter(|_| self.config.position_gains.is_some())
    }

    fn sdo_read(&self, endpoint_id: u16) -> Frame {
        self.encode(&Message::RxSdo {
            opcode: 0,
            endpoint_id,
            value: 0,
        })
    }

    fn sdo_write(&self, endpoint_id: u16, value: u32) -> Frame {
        self.encode(&Message::RxSdo {
            opcode: 1,
            endpoint_id,
            value,
        })
    }
}

impl DriveSession for OdriveSession {
    fn node_id(&self) -> u8 {
        self.config.node_id
    }

    fn protocol(&self) -> DriveProtocol {
        DriveProtocol::Odrive(self.config.profile)
    }

    fn reach(&self) -> DriveReach {
        DriveReach::odrive(
            self.config
                .units
                .link_torque_from_current_nm(self.config.current_limit_a),
        )
    }

    fn startup_plan(&self) -> Vec<Step> {
        let c = &self.config;
        let control_mode = if c.position_gains.is_some() {
            ControlMode::PositionControl
        } else {
            ControlMode::TorqueControl
        };
        let mut plan = vec![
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
                frames: vec![self.encode(&Message::SetControllerMode {
                    control_mode,
                    input_mode: InputMode::Passthrough,
                })],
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
        ];
        if let Some((endpoint_id, bandwidth_rad_s)) = self.config.encoder_bandwidth {
            plan.push(Step {
                name: "write the velocity-estimate bandwidth",
                frames: vec![self.sdo_write(endpoint_id, bandwidth_rad_s.to_bits())],
                wait: Wait::Nothing,
            });
        }
        // Read-backs, before the bring-up writes any gain of its own.
        let gain_ids = self.restored_gains().map(|g| g.ids());
        let name = match (self.config.kt_endpoint_id, gain_ids) {
            (Some(_), Some(_)) => Some(KT_AND_GAINS_STEP),
            (Some(_), None) => Some(KT_STEP),
            (None, Some(_)) => Some(GAINS_STEP),
            (None, None) => None,
        };
        if let Some(name) = name {
            let ids = self.config.kt_endpoint_id.into_iter();
            plan.push(Step {
                name,
                frames: ids
                    .chain(gain_ids.into_iter().flatten())
                    .map(|id| self.sdo_read(id))
                    .collect(),
                wait: Wait::Checked { timeout_s: 0.5 },
            });
        }
        if let Some(gains) = &c.position_gains {
            let (pos_gain, vel_gain, vel_integrator_gain) = self.drive_gains(gains);
            plan.push(Step {
                name: "set the position gains",
                frames: self
                    .gain_messages(pos_gain, vel_gain, vel_integrator_gain)
                    .to_vec(),
                wait: Wait::Nothing,
            });
        }
        plan.push(Step {
            name: "request CLOSED_LOOP_CONTROL",
            frames: vec![self.encode(&Message::SetAxisState(AxisState::ClosedLoopControl))],
            wait: Wait::Ready { timeout_s: 1.0 },
        });
        // Armed once in closed loop, where the torque stream that follows at once feeds it. The
        // drive checks its watchdog in IDLE too: armed before the request, it expired (in the
        // emulated drive) while the start-up waited for the heartbeat confirming closed loop.
        if let Ok(frames) = self.watchdog_frames(true) {
            plan.push(Step {
                name: "arm the watchdog",
                frames,
                wait: Wait::Nothing,
            });
        }
        plan
    }

    fn reset(&mut self) {
        self.closed_loop_requested_s = None;
        self.running = false;
        self.stop_sent_s = None;
        self.idle_confirmed = false;
        self.kt_checked = false;
        self.sent_gains = None;
        self.own_gains = [None; 3];
    }

    fn on_frame(&mut self, frame: &TimedFrame) -> Result<Option<JointFeedback>, Fault> {
        if frame.bus != self.config.bus {
            return Ok(None);
        }
        let Ok(decoded) = odrive::decode(self.config.profile, &frame.frame) else {
            return Ok(None); // not CANSimple, or not for us: other traffic on a shared bus
        };
        if decoded.node_id != self.config.node_id {
            return Ok(None);
        }
        let Body::Message(message) = decoded.body else {
            return Ok(None); // someone asks the drive for a value: a monitor, not a master
        };
        if decoded.cmd.sent_by_host(self.config.profile) {
            return Err(Fault::SecondMaster {
                node_id: self.config.node_id,
                message: decoded.cmd.name(self.config.profile).to_owned(),
            });
        }
        match message {
            Message::Heartbeat(hb) => self.on_heartbeat(frame.t_s, hb).map(|()| None),
            Message::EncoderEstimates {
                pos_turn,
                vel_turn_s,
            } => {
                self.encoder = Some((frame.t_s, pos_turn, vel_turn_s));
                self.estimates_since += 1;
                Ok(self.complete_feedback(frame))
            }
            Message::Iq { measured_a, .. } => {
                self.iq_measured = Some((frame.t_s, measured_a));
                Ok(self.complete_feedback(frame))
            }
            Message::TxSdo { endpoint_id, value }
                if Some(endpoint_id) == self.config.kt_endpoint_id && !self.kt_checked =>
            {
                self.check_kt(value).map(|()| None)
            }
            Message::TxSdo { endpoint_id, value } => {
                if let Some(ids) = self.restored_gains() {
                    for (id, own) in ids.ids().into_iter().zip(&mut self.own_gains) {
                        if id == endpoint_id && own.is_none() {
                            *own = Some(f32::from_bits(value));
                        }
                    }
                }
                Ok(None)
            }
            _ => Ok(None),
        }
    }

    fn check(&self, now_s: f64) -> Result<(), Fault> {
        let last_s = self.heartbeat.map_or(f64::NEG_INFINITY, |(t, _)| t);
        let silent_s = now_s - last_s;
        if self.running && self.stop_sent_s.is_none() && silent_s > self.config.heartbeat_timeout_s
        {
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

    fn poll_frames(&mut self, out: &mut Vec<Frame>) {
        let (profile, node) = (self.config.profile, self.config.node_id);
        for cmd in [CmdId::GetEncoderEstimates, CmdId::GetIq] {
            let frame = match self.config.feedback {
                FeedbackMode::Cyclic => return,
                FeedbackMode::PollRtr => odrive::request(profile, node, cmd),
                FeedbackMode::PollEmptyData => odrive::request_empty_data(profile, node, cmd),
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
                ..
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

    fn gain_frames(&mut self, command: &DriveCommand, out: &mut Vec<Frame>) {
        let DriveCommand::Position { gains, .. } = *command else {
            return;
        };
        if gains == self.sent_gains {
            return;
        }
        let frames = match (gains, &self.config.position_gains) {
            // A spring–damper of its own: no integrator, which would pull the joint back to
            // the rest position against any steady push.
            (Some(g), _) => {
                let (pos_gain, vel_gain) = self.cascade_gains(&g);
                self.gain_messages(pos_gain, vel_gain, 0.0)
            }
            (None, Some(bring_up)) => {
                let (pos_gain, vel_gain, vel_integrator_gain) = self.drive_gains(bring_up);
                self.gain_messages(pos_gain, vel_gain, vel_integrator_gain)
            }
            (None, None) => return,
        };
        out.extend(frames);
        self.sent_gains = gains;
    }

    fn stop_frames(&self) -> Vec<Frame> {
        let mut frames = vec![self.encode(&Message::SetInputTorque { torque_nm: 0.0 })];
        if self.config.position_gains.is_some() {
            // In POSITION_CONTROL a zero input torque is only a zero feed-forward: with its
            // gains zero too, the axis makes no torque even if the IDLE request is lost.
            frames.extend(self.gain_messages(0.0, 0.0, 0.0));
        }
        frames.push(self.encode(&Message::SetAxisState(AxisState::Idle)));
        frames
    }

    fn after_stop_frames(&self) -> Vec<Frame> {
        match self.own_gains {
            [Some(pos_gain), Some(vel_gain), Some(vel_integrator_gain)] => self
                .gain_messages(pos_gain, vel_gain, vel_integrator_gain)
                .to_vec(),
            _ => Vec::new(),
        }
    }

    fn sent(&mut self, frame: &Frame, t_s: f64) {
        if let Ok(odrive::Decoded {
            body: Body::Message(Message::SetAxisState(state)),
            ..
        }) = odrive::decode(self.config.profile, frame)
        {
            match state {
                AxisState::ClosedLoopControl => {
                    self.closed_loop_requested_s.get_or_insert(t_s);
                }
                AxisState::Idle => {
                    self.stop_sent_s.get_or_insert(t_s);
                }
                _ => {}
            }
        }
    }

    fn stop_confirmed(&self) -> bool {
        self.idle_confirmed
    }

    fn watchdog_frames(&self, arm: bool) -> Result<Vec<Frame>, WatchdogUnavailable> {
        match (self.config.profile, self.config.watchdog) {
            (Profile::Fw06, Some((ids, timeout_s))) => Ok(if arm {
                vec![
                    self.sdo_write(ids.timeout_id, (timeout_s as f32).to_bits()),
                    self.sdo_write(ids.enable_id, 1),
                ]
            } else {
                vec![self.sdo_write(ids.enable_id, 0)]
            }),
            _ => Err(
                watchdog_unavailable(self.protocol(), self.config.node_id, false)
                    .expect("only fw 0.6 with its endpoints arms the watchdog"),
            ),
        }
    }

    fn startup_checked(&self) -> bool {
        let gains_read =
            self.restored_gains().is_none() || self.own_gains.iter().all(Option::is_some);
        (self.kt_checked || self.config.kt_endpoint_id.is_none()) && gains_read
    }

    fn is_ready(&self) -> bool {
        self.running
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

    fn cycle_frames(&self) -> Vec<WireFrame> {
        // The command, encoder estimates and Iq; polled, the two requests (no data).
        let lengths: &[u8] = match self.config.feedback {
            FeedbackMode::Cyclic => &[8, 8, 8],
            FeedbackMode::PollRtr | FeedbackMode::PollEmptyData => &[8, 0, 8, 0, 8],
        };
        lengths.iter().map(|&len| WireFrame::classic(len)).collect()
    }

    fn accepts(&self, frame: &TimedFrame) -> bool {
        frame.bus == self.config.bus
            && odrive::decode(self.config.profile, &frame.frame)
                .is_ok_and(|d| d.node_id == self.config.node_id)
    }
}
