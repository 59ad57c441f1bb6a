//! mjbots moteus session, over CAN FD.
//!
//! - **Start-up** writes mode 0 (stopped), which clears a fault and the watchdog's timeout
//!   latch, and waits for a reply that shows the drive stopped without a fault.
//! - **Feedback** is polled: each cycle a query (mode, position, velocity, torque, q current,
//!   voltage, temperature, fault at [`MoteusSessionConfig::query`]'s resolutions) is answered
//!   with one reply. Commands ask for no reply, so every reply is a sample.
//! - **Torque** (the gateway's own loop) goes through position mode with no position (NaN),
//!   kp and kd scales 0, and the torque as the feed-forward: the drive's watchdog runs only in
//!   position mode, and current mode would leave it unarmed. The torque the gateway measures
//!   is the drive's torque register, which the drive computes from its q current with its own
//!   torque constant and gear ratio.
//! - **The drive's own loop** gets the position, velocity and τ_ff, and the gateway's PD as
//!   kp_scale and kd_scale of the drive's configured `servo.pid_position` gains
//!   ([`MoteusSessionConfig::drive_gains`]).
//! - **Watchdog**: every command carries [`MoteusSessionConfig::watchdog_timeout_s`]. Without a
//!   command for that long the drive enters its timeout mode, which latches until a stop; the
//!   gateway reads that as a fault.
//! - **Stop**: mode 0 (no torque), confirmed by a reply that shows the drive stopped.
//!
//! Positions and torques are the drive's output shaft (its configured gear ratio): the link.
//! 1 rev = 2π rad.

use std::f64::consts::TAU;

use canjoint_protocol::moteus::{
    self, Addressing, Mode, MoteusId, MoteusReply, PositionCommand, PositionResolution,
    QueryResolution,
};
use canjoint_protocol::wire::WireFrame;
use canjoint_protocol::{DriveProtocol, Frame, ProtocolError, TimedFrame};

use super::plan::{Step, Wait};
use super::{
    DriveCommand, DriveReach, DriveSession, Fault, JointFeedback, PdGains, WatchdogUnavailable,
};

/// Settings of a moteus session.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoteusSessionConfig {
    /// The drive's id (1–126; 127 is the broadcast id) and the host's source id, CAN prefix
    /// and bit-rate switch.
    pub addressing: Addressing,
    /// Which of the server's buses the drive is on.
    pub bus: u8,
    /// What each poll asks for, at which resolution.
    pub query: QueryResolution,
    /// The resolutions of the position commands' fields.
    pub position: PositionResolution,
    /// The watchdog timeout every command carries, s.
    pub watchdog_timeout_s: f32,
    /// The largest torque a command allows, N·m at the output.
    pub torque_limit_nm: f32,
    /// The drive's configured `servo.pid_position.kp` (N·m/rev) and `kd` (N·m·s/rev): the
    /// scales a command carries are of these.
    pub drive_gains: (f64, f64),
    /// The PD of the drive's own position loop for tracking motions (link N·m/rad,
    /// N·m·s/rad); `None`: torque commands only.
    pub position_gains: Option<PdGains>,
    /// Reply silence that counts as a lost drive, s.
    pub reply_timeout_s: f64,
}

/// Sans-IO moteus session state.
#[derive(Debug, Clone)]
pub struct MoteusSession {
    config: MoteusSessionConfig,
    last_reply_s: Option<f64>,
    /// The latest reply showed the drive stopped without a fault (what the start-up waits for).
    stopped: bool,
    /// Why the latest reply does not show that.
    not_stopped: Option<String>,
    /// A command went out, and a reply since showed position mode.
    running: bool,
    /// The stop went out (bus time).
    stop_sent_s: Option<f64>,
    stop_confirmed: bool,
}

impl MoteusSession {
    /// A session that has heard nothing yet; fails for an id the protocol cannot address.
    pub fn new(config: MoteusSessionConfig) -> Result<Self, ProtocolError> {
        let id = config.addressing.destination;
        if !(1..moteus::BROADCAST).contains(&id) {
            return Err(ProtocolError::ValueOutOfBounds {
                field: "moteus id",
                value: f64::from(id),
                min: 1.0,
                max: f64::from(moteus::BROADCAST - 1),
            });
        }
        let session = MoteusSession {
            config,
            last_reply_s: None,
            stopped: false,
            not_stopped: None,
            running: false,
            stop_sent_s: None,
            stop_confirmed: false,
        };
        session.startup_stop_frame()?;
        session.stop_frame()?;
        session.query_frame()?;
        session.encode(&PositionCommand::torque(0.0, None))?;
        Ok(session)
    }

    fn id(&self) -> u8 {
        self.config.addressing.destination
    }

    /// The start-up's stop, which asks for a reply.
    fn startup_stop_frame(&self) -> Result<Frame, ProtocolError> {
        moteus::encode_stop(&self.config.addressing, Some(&self.config.query))
    }

    /// The safe stop's mode 0, which asks for none: the query after it confirms it.
    fn stop_frame(&self) -> Result<Frame, ProtocolError> {
        moteus::encode_stop(&self.config.addressing, None)
    }

    fn query_frame(&self) -> Result<Frame, ProtocolError> {
        moteus::encode_query(&self.config.addressing, &self.config.query)
    }

    /// A command without a query (the poll asks), with the watchdog and the torque limit.
    fn encode(&self, command: &PositionCommand) -> Result<Frame, ProtocolError> {
        let command = PositionCommand {
            maximum_torque_nm: Some(self.config.torque_limit_nm),
            watchdog_timeout_s: Some(self.config.watchdog_timeout_s),
            ..*command
        };
        moteus::encode_position(
            &self.config.addressing,
            &command,
            &self.config.position,
            None,
        )
    }

    /// The id the drive's replies to us come under.
    fn reply_id(&self) -> Result<u32, ProtocolError> {
        let a = &self.config.addressing;
        MoteusId {
            source: a.destination,
            destination: a.source,
            reply_requested: false,
            prefix: a.prefix,
        }
        .raw()
    }

    /// kp and kd scales of the drive's configured gains that make the link-side `gains`.
    fn scales(&self, gains: &PdGains) -> (f32, f32) {
        let (kp_nm_per_rev, kd_nm_s_per_rev) = self.config.drive_gains;
        let scale = |wanted_per_rev: f64, configured: f64| {
            if configured > 0.0 {
                (wanted_per_rev / configured) as f32
            } else {
                0.0
            }
        };
        (
            scale(gains.kp_nm_per_rad * TAU, kp_nm_per_rev),
            scale(gains.kd_nm_s_per_rad * TAU, kd_nm_s_per_rev),
        )
    }

    fn drive_error(&self, errors: String, mode: Mode) -> Fault {
        Fault::DriveError {
            node_id: self.id(),
            errors,
            state: mode.name().to_owned(),
        }
    }

    /// What a reply's mode and fault say about the drive.
    fn check_reply(&mut self, reply: &MoteusReply) -> Result<(), Fault> {
        let mode = reply.mode.unwrap_or(Mode::Other(u8::MAX));
        let fault = reply.fault.filter(|f| f.is_fault());
        self.stopped = mode == Mode::Stopped && fault.is_none();
        self.not_stopped = (!self.stopped).then(|| match fault {
            Some(f) => format!("the drive reports {} ({})", f.name(), f.code()),
            None => format!("the drive stays in mode {} ({})", mode.name(), mode.code()),
        });
        if self.stop_sent_s.is_some() {
            self.stop_confirmed |= mode == Mode::Stopped;
            return Ok(());
        }
        match (mode, fault) {
            (Mode::Fault, _) | (_, Some(_)) => Err(self.drive_error(
                fault.map_or("fault".to_owned(), |f| format!("{} ({})", f.name(), f.code())),
                mode,
            )),
            (Mode::Timeout, _) => Err(self.drive_error(
                format!(
                    "its watchdog expired: no command within {} s; the timeout latches until a stop",
                    self.config.watchdog_timeout_s
                ),
                mode,
            )),
            (Mode::Position, _) => {
                self.running = true;
                Ok(())
            }
            (other, _) if self.running => Err(Fault::LeftClosedLoop {
                node_id: self.id(),
                state: other.name().to_owned(),
            }),
            _ => Ok(()),
        }
    }
}

impl DriveSession for MoteusSession {
    fn node_id(&self) -> u8 {
        self.id()
    }

    fn protocol(&self) -> DriveProtocol {
        DriveProtocol::Moteus
    }

    fn reach(&self) -> DriveReach {
        DriveReach {
            torque_limit_nm: f64::from(self.config.torque_limit_nm),
            // The scales are floats of the drive's configured gains.
            max_gains: PdGains {
                kp_nm_per_rad: f64::INFINITY,
                kd_nm_s_per_rad: f64::INFINITY,
            },
            stiffness_needs_damping: false,
            torque_lag_s: 0.0,
        }
    }

    fn startup_plan(&self) -> Vec<Step> {
        vec![Step {
            name: "stop (clears a fault and the watchdog's timeout)",
            frames: vec![self.startup_stop_frame().expect("checked in new()")],
            wait: Wait::Ready { timeout_s: 0.5 },
        }]
    }

    fn reset(&mut self) {
        self.stopped = false;
        self.not_stopped = None;
        self.running = false;
        self.stop_sent_s = None;
        self.stop_confirmed = false;
    }

    fn on_frame(&mut self, frame: &TimedFrame) -> Result<Option<JointFeedback>, Fault> {
        if !self.accepts(frame) {
            return Ok(None);
        }
        let Ok(reply) = moteus::decode_reply(frame.frame.payload()) else {
            return Ok(None);
        };
        self.last_reply_s = Some(frame.t_s);
        self.check_reply(&reply)?;
        let (Some(pos_rev), Some(vel_rev_s), Some(torque_nm)) =
            (reply.position_rev, reply.velocity_rev_s, reply.torque_nm)
        else {
            return Ok(None);
        };
        Ok(Some(JointFeedback {
            t_s: frame.t_s,
            rx_s: frame.rx_s,
            q_rad: f64::from(pos_rev) * TAU,
            qd_rad_s: f64::from(vel_rev_s) * TAU,
            iq_measured_a: reply.q_current_a.map(f64::from),
            tau_m_nm: f64::from(torque_nm),
            vel_resolution_rad_s: self
                .config
                .query
                .velocity
                .map_or(0.0, |r| moteus::Quantity::Velocity.step(r) * TAU),
            samples_since: 1,
            pinned: None,
        }))
    }

    fn check(&self, now_s: f64) -> Result<(), Fault> {
        let last_reply_s = self.last_reply_s.filter(|_| self.stop_sent_s.is_none());
        Fault::reply_silence(self.id(), last_reply_s, now_s, self.config.reply_timeout_s)
    }

    fn needs_polling(&self) -> bool {
        true
    }

    fn poll_frames(&mut self, out: &mut Vec<Frame>) {
        out.extend(self.query_frame().ok());
    }

    fn command_frame(&mut self, command: &DriveCommand) -> Result<Frame, Fault> {
        let command = match *command {
            DriveCommand::Torque { torque_nm } => PositionCommand::torque(torque_nm as f32, None),
            DriveCommand::Position {
                q_rad,
                qd_rad_s,
                torque_ff_nm,
                gains,
            } => {
                let (kp_scale, kd_scale) = gains
                    .or(self.config.position_gains)
                    .map_or((0.0, 0.0), |g| self.scales(&g));
                PositionCommand {
                    position_rev: (q_rad / TAU) as f32,
                    velocity_rev_s: (qd_rad_s / TAU) as f32,
                    feedforward_torque_nm: torque_ff_nm as f32,
                    kp_scale,
                    kd_scale,
                    maximum_torque_nm: None,
                    watchdog_timeout_s: None,
                }
            }
        };
        self.encode(&command).map_err(|e| Fault::CommandRejected {
            reason: e.to_string(),
        })
    }

    fn stop_frames(&self) -> Vec<Frame> {
        let checked = "checked in new()";
        vec![
            self.stop_frame().expect(checked),
            self.query_frame().expect(checked),
        ]
    }

    fn sent(&mut self, frame: &Frame, t_s: f64) {
        if self.stop_frame().is_ok_and(|stop| stop == *frame) {
            self.stop_sent_s.get_or_insert(t_s);
        }
    }

    fn stop_confirmed(&self) -> bool {
        self.stop_confirmed
    }

    /// Armed by every command (its watchdog timeout field); the stop's mode 0 ends it.
    fn watchdog_frames(&self, _arm: bool) -> Result<Vec<Frame>, WatchdogUnavailable> {
        Ok(Vec::new())
    }

    fn is_ready(&self) -> bool {
        self.stopped
    }

    fn not_ready_reason(&self) -> String {
        self.not_stopped
            .clone()
            .unwrap_or_else(|| "no reply to the stop".to_owned())
    }

    fn accepts(&self, frame: &TimedFrame) -> bool {
        frame.bus == self.config.bus && self.reply_id().is_ok_and(|id| frame.frame.id().raw() == id)
    }

    fn cycle_frames(&self) -> Vec<WireFrame> {
        let sample = self.encode(&PositionCommand::torque(0.0, None));
        let query = self.query_frame();
        let mut frames: Vec<WireFrame> = [query, sample]
            .iter()
            .flatten()
            .map(WireFrame::of)
            .collect();
        // The reply: the query's registers, at most a full frame.
        frames.push(WireFrame {
            len: reply_len(&self.config.query),
            extended: self.reply_id().is_ok_and(|id| id > 0x7FF),
            fd_brs: Some(self.config.addressing.brs),
        });
        frames
    }
}

/// The length of the reply to `query`, padded to an FD length: a reply subframe (opcode and
/// start register, and a count above three) per run of registers of one resolution, then the
/// values.
fn reply_len(query: &QueryResolution) -> u8 {
    let groups = [
        &[
            query.mode,
            query.position,
            query.velocity,
            query.torque,
            query.q_current,
            query.d_current,
        ][..],
        &[query.voltage, query.temperature, query.fault][..],
    ];
    let mut len = 0;
    for group in groups {
        let mut run: Option<(moteus::Resolution, usize)> = None;
        for slot in group.iter().copied().chain([None]) {
            match (run, slot) {
                (Some((r, n)), Some(s)) if r == s => run = Some((r, n + 1)),
                (previous, next) => {
                    if let Some((r, n)) = previous {
                        len += 2 + usize::from(n > 3) + n * r.size();
                    }
                    run = next.map(|r| (r, 1));
                }
            }
        }
    }
    canjoint_protocol::fd::fd_len_for(len).unwrap_or(64)
}
