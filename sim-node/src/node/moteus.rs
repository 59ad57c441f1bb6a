//! One emulated mjbots moteus with the plant behind it: its register protocol over CAN FD
//! ([`canjoint_protocol::moteus::node`]). Sans-IO like [`crate::node::mit::MitNode`].
//!
//! - **Addressing.** A frame is for the drive if its destination (id bits 0–6) is the drive's
//!   id (1–126) or 0x7F (broadcast), and its prefix (bits 16–28) is `[node.moteus] can_prefix`.
//!   With the reply bit (0x8000) set the drive answers under `own << 8 | source`, with the
//!   request's BRS flag, padded with 0x50; each read is answered at the type it asked for, an
//!   integer scaled the firmware's way (in f32). A write to a register the drive lacks or
//!   does not let the host write is answered with a write error (codes 1 and 2).
//! - **Units.** The drive reports its output shaft, as a moteus configured with its gearbox's
//!   `motor_position.rotor_to_output_ratio` does: position and velocity are the plant's link
//!   angle and velocity in rev and rev/s, torque the link torque `η·N·K_t·i_q` in N·m, the
//!   q current the motor's. Position 0 is the plant's 0.
//! - **Modes.** Writing the mode resets every command register to its default (position 0,
//!   velocity 0, feedforward 0, kp and kd scale 1, maximum torque and watchdog unset).
//!   0 stopped (no current; also clears a fault and the timeout latch), 9 current (the
//!   commanded q current, 0x01C, within the current limit; the d current is not emulated),
//!   10 position, 12 zero velocity (kd damping alone), 15 brake (the windings shorted: the
//!   back-EMF current `(2/3)·K_t·ω/R` through `phase_resistance_ohm`, opposing the motion).
//!   Other modes are refused with a write error on register 0.
//! - **Position loop**, at `control_rate_hz` (30 kHz by default): the control position
//!   follows the commanded velocity from the commanded position (NaN: from where it is, so the
//!   drive holds), and `τ = kp·kp_scale·(p_ctrl − p) + kd·kd_scale·(v_cmd − v) + τ_ff`, limited
//!   to the command's maximum torque and `max_torque_nm`, becomes `i_q = τ/(η·N·K_t)`. kp and
//!   kd are `servo.pid_position`'s (4 N·m/rev and 0.05 N·m/(rev/s) by default); the firmware's
//!   integral term, whose limit is 0 by default, and its trajectory limiter are not emulated
//!   (velocity and acceleration limits are stored and read back, and do not act).
//! - **Watchdog.** Each command in position mode arms it with its timeout (register 0x027;
//!   unset or 0: `default_timeout_s`, 0.1 s; NaN: none). When it runs out the drive enters
//!   mode 11 (timeout) and stays there, whatever it is sent, until a stop; meanwhile it damps
//!   toward zero velocity with kd, within `timeout_max_torque_nm` (`timeout_mode =
//!   "zero-velocity"`, the firmware's default), or applies no torque (`"stop"`).
//! - **Faults.** An injected drive error puts the drive in mode 1 (fault) with no current and
//!   the fault register set (33 motor driver fault for an over-current, 34 over voltage,
//!   38 over temperature, 40 under voltage) until a stop.
//! - A reboot stops the drive and keeps it silent for `reboot_delay_s`.

use std::f64::consts::TAU;

use canjoint_protocol::Frame;
use canjoint_protocol::moteus::node::{
    ERROR_NOT_WRITEABLE, ERROR_UNKNOWN_REGISTER, ReadRequest, ReplyBuilder, Request,
    decode_request, reply_value,
};
use canjoint_protocol::moteus::{BROADCAST, Mode, Quantity, Raw, Register};

use super::loop_clock::{ClockedDrive, LoopClock};
use crate::faults::DriveErrorKind;
use crate::node_config::{MoteusConfig, MoteusTimeoutMode, NodeConfig, SimConfigError};
use crate::plant::DrivenJoint;

/// Why a moteus node cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum MoteusNodeError {
    /// The id is outside 1–126.
    #[error("a moteus id is 1 to 126 (0x7F is broadcast), not {0}")]
    Id(u8),
    /// The `[node.moteus]` settings are unusable.
    #[error(transparent)]
    Config(#[from] SimConfigError),
}

/// The command registers, as the last mode write reset them and later writes set them.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Command {
    q_current_a: f64,
    d_current_a: f64,
    position_rev: f64,
    velocity_rev_s: f64,
    feedforward_nm: f64,
    kp_scale: f64,
    kd_scale: f64,
    max_torque_nm: f64,
    timeout_s: f64,
    velocity_limit_rev_s: f64,
    accel_limit_rev_s2: f64,
}

impl Default for Command {
    fn default() -> Self {
        Command {
            q_current_a: 0.0,
            d_current_a: 0.0,
            position_rev: 0.0,
            velocity_rev_s: 0.0,
            feedforward_nm: 0.0,
            kp_scale: 1.0,
            kd_scale: 1.0,
            max_torque_nm: f64::NAN,
            timeout_s: 0.0,
            velocity_limit_rev_s: f64::NAN,
            accel_limit_rev_s2: f64::NAN,
        }
    }
}

impl Command {
    /// The command register `register`, if it is one.
    fn slot(&mut self, register: u32) -> Option<&mut f64> {
        Some(match register {
            0x01C => &mut self.q_current_a,
            0x01D => &mut self.d_current_a,
            0x020 => &mut self.position_rev,
            0x021 => &mut self.velocity_rev_s,
            0x022 => &mut self.feedforward_nm,
            0x023 => &mut self.kp_scale,
            0x024 => &mut self.kd_scale,
            0x025 => &mut self.max_torque_nm,
            0x027 => &mut self.timeout_s,
            0x028 => &mut self.velocity_limit_rev_s,
            0x029 => &mut self.accel_limit_rev_s2,
            _ => return None,
        })
    }
}

/// The quantity of a register the drive knows, `None` for the others.
fn quantity(register: u32) -> Option<Quantity> {
    Some(match register {
        0x000 | 0x00F => Quantity::Integer,
        0x001 | 0x020 => Quantity::Position,
        0x002 | 0x021 | 0x028 => Quantity::Velocity,
        0x003 | 0x022 | 0x025 => Quantity::Torque,
        0x004 | 0x005 | 0x01C | 0x01D => Quantity::Current,
        0x00D => Quantity::Voltage,
        0x00E => Quantity::Temperature,
        0x023 | 0x024 => Quantity::Scale,
        0x027 => Quantity::Time,
        0x029 => Quantity::Accel,
        _ => return None,
    })
}

/// One emulated moteus with its plant.
#[derive(Debug)]
pub struct MoteusNode {
    id: u8,
    plant: DrivenJoint,
    config: MoteusConfig,
    reboot_delay_s: f64,
    link_nm_per_a: f64,
    motor_nm_per_a: f64,
    current_max_a: f64,
    mode: Mode,
    command: Command,
    /// The position loop's control position, rev (`None` until position mode starts).
    control_rev: Option<f64>,
    /// When the watchdog runs out, plant time s (`None`: not armed).
    watchdog_deadline_s: Option<f64>,
    fault_code: u8,
    loop_clock: LoopClock,
    rebooting_until_s: Option<f64>,
    bad_frames: u64,
}

impl MoteusNode {
    /// A stopped drive with id `id` (1–126).
    pub fn new(id: u8, plant: DrivenJoint, config: &NodeConfig) -> Result<Self, MoteusNodeError> {
        if !(1..BROADCAST).contains(&id) {
            return Err(MoteusNodeError::Id(id));
        }
        config.validate()?;
        let params = plant.params();
        Ok(MoteusNode {
            id,
            plant,
            config: config.moteus.clone(),
            reboot_delay_s: config.reboot_delay_s,
            link_nm_per_a: params.torque_per_amp_nm_per_a,
            motor_nm_per_a: params.kt_nm_per_a,
            current_max_a: params.current_max_a,
            mode: Mode::Stopped,
            command: Command::default(),
            control_rev: None,
            watchdog_deadline_s: None,
            fault_code: 0,
            loop_clock: LoopClock::new(config.moteus.control_rate_hz),
            rebooting_until_s: None,
            bad_frames: 0,
        })
    }

    /// The drive's id.
    pub fn id(&self) -> u8 {
        self.id
    }

    /// The mode now.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Frames addressed to the drive that it could not read.
    pub fn bad_frames(&self) -> u64 {
        self.bad_frames
    }

    /// The plant.
    pub fn plant(&self) -> &DrivenJoint {
        &self.plant
    }

    /// The plant, mutable.
    pub fn plant_mut(&mut self) -> &mut DrivenJoint {
        &mut self.plant
    }

    /// The position loop's period, s.
    pub fn loop_period_s(&self) -> f64 {
        self.loop_clock.period_s()
    }

    fn addressed(&self, frame: &Frame) -> bool {
        let raw = frame.id().raw();
        let destination = (raw & 0x7F) as u8;
        (destination == self.id || destination == BROADCAST)
            && (raw >> 16) as u16 == self.config.can_prefix
    }

    /// Handles a frame that arrived at `now_s`; a reply goes to `out`.
    pub fn handle_frame(&mut self, frame: &Frame, now_s: f64, out: &mut Vec<Frame>) {
        if !self.addressed(frame) || self.rebooting_until_s.is_some() {
            return;
        }
        let request = match decode_request(frame) {
            Ok(request) => request,
            Err(err) => {
                self.bad_frames += 1;
                tracing::warn!(
                    drive = self.id,
                    len = frame.dlc(),
                    "bad moteus frame: {err}"
                );
                return;
            }
        };
        let mut reply = ReplyBuilder::new();
        let mut wrote = false;
        for &(register, raw) in &request.writes {
            let code = self.write(register, raw);
            wrote |= code.is_none();
            if let Some(code) = code {
                self.push(reply.error(false, register, code));
            }
        }
        if wrote {
            self.commit(now_s);
        }
        if !request.id.reply_requested {
            return;
        }
        for read in &request.reads {
            self.answer(read, &mut reply);
        }
        match reply.frame(self.id, &request) {
            Ok(frame) => out.push(frame),
            Err(err) => self.reply_failed(&request, &err),
        }
    }

    fn push(&self, result: Result<(), canjoint_protocol::ProtocolError>) {
        if let Err(err) = result {
            tracing::warn!(drive = self.id, "moteus reply cut short: {err}");
        }
    }

    fn reply_failed(&self, request: &Request, err: &canjoint_protocol::ProtocolError) {
        tracing::warn!(
            drive = self.id,
            host = request.id.source,
            "cannot build the moteus reply: {err}"
        );
    }

    /// Applies one write; `Some(code)` if it is refused.
    fn write(&mut self, register: u32, raw: Raw) -> Option<u32> {
        if register == Register::Mode.number() {
            let code = Quantity::Integer.decode(raw);
            let mode = Mode::from_code(code.clamp(0.0, 255.0) as u8);
            return self.set_mode(mode);
        }
        let Some(slot) = self.command.slot(register) else {
            return Some(if quantity(register).is_some() {
                ERROR_NOT_WRITEABLE
            } else {
                ERROR_UNKNOWN_REGISTER
            });
        };
        *slot = quantity(register).map_or(f64::NAN, |q| q.decode(raw));
        None
    }

    /// A mode write: resets the command registers; a latched fault or timeout yields to a
    /// stop only.
    fn set_mode(&mut self, mode: Mode) -> Option<u32> {
        if !matches!(
            mode,
            Mode::Stopped | Mode::Current | Mode::Position | Mode::ZeroVelocity | Mode::Brake
        ) {
            return Some(ERROR_NOT_WRITEABLE);
        }
        self.command = Command::default();
        match (self.mode, mode) {
            (_, Mode::Stopped) => {
                self.mode = Mode::Stopped;
                self.fault_code = 0;
            }
            (Mode::Fault | Mode::Timeout, _) => {}
            (previous, next) => {
                if previous != Mode::Position {
                    self.control_rev = None;
                }
                self.mode = next;
            }
        }
        None
    }

    /// The end of a frame that wrote registers: the command takes effect, and in position mode
    /// arms the watchdog.
    fn commit(&mut self, now_s: f64) {
        if self.mode != Mode::Position {
            self.watchdog_deadline_s = None;
            return;
        }
        let p = self.command.position_rev;
        self.control_rev = Some(if p.is_finite() {
            p
        } else {
            self.control_rev.unwrap_or_else(|| self.position_rev())
        });
        let timeout_s = match self.command.timeout_s {
            t if t.is_nan() => None,
            t if t <= 0.0 => Some(self.config.default_timeout_s),
            t => Some(t),
        };
        self.watchdog_deadline_s = timeout_s.map(|t| now_s + t);
    }

    fn position_rev(&self) -> f64 {
        self.plant.sensors().link_pos_rad / TAU
    }

    /// The value of a readable register in its unit, `None` if the drive lacks it.
    fn read(&mut self, register: u32) -> Option<f64> {
        let s = self.plant.sensors();
        Some(match register {
            0x000 => f64::from(self.mode.code()),
            0x001 => s.link_pos_rad / TAU,
            0x002 => s.link_vel_rad_s / TAU,
            0x003 => self.link_nm_per_a * s.iq_measured_a,
            0x004 => s.iq_measured_a,
            0x005 => 0.0,
            0x00D => s.bus_voltage_v,
            0x00E => s.fet_temperature_c,
            0x00F => f64::from(self.fault_code),
            other => *self.command.slot(other)?,
        })
    }

    /// The answer to one read: reply subframes for the runs of registers the drive has, a read
    /// error for each it lacks.
    fn answer(&mut self, read: &ReadRequest, reply: &mut ReplyBuilder) {
        let mut run: Vec<Raw> = Vec::new();
        let mut run_start = read.start;
        let registers: Vec<u32> = read.registers().collect();
        for &register in &registers {
            match (self.read(register), quantity(register)) {
                (Some(value), Some(q)) => {
                    if run.is_empty() {
                        run_start = register;
                    }
                    run.push(reply_value(q, value as f32, read.resolution));
                }
                _ => {
                    self.flush(read, run_start, &mut run, reply, false);
                    self.push(reply.error(true, register, ERROR_UNKNOWN_REGISTER));
                }
            }
        }
        let whole = run.len() == registers.len();
        self.flush(read, run_start, &mut run, reply, whole);
    }

    /// Writes a run of values; `whole` when it answers the whole read (in the read's form).
    fn flush(
        &self,
        read: &ReadRequest,
        start: u32,
        run: &mut Vec<Raw>,
        reply: &mut ReplyBuilder,
        whole: bool,
    ) {
        if run.is_empty() {
            return;
        }
        let count = run.len() as u32;
        let part = ReadRequest {
            start,
            count,
            count_in_opcode: if whole {
                read.count_in_opcode
            } else {
                count <= 3
            },
            ..*read
        };
        self.push(reply.registers(&part, run));
        run.clear();
    }

    /// Advances the drive and its plant by `dt_s`: the loop at each of its instants in it.
    pub fn advance(&mut self, dt_s: f64) {
        self.run_loop_for(dt_s);
    }

    /// The torque limit of the present command, N·m.
    fn torque_limit_nm(&self) -> f64 {
        let configured = self
            .config
            .max_torque_nm
            .unwrap_or(self.link_nm_per_a * self.current_max_a);
        let commanded = self.command.max_torque_nm;
        if commanded.is_nan() {
            configured
        } else {
            commanded.abs().min(configured)
        }
    }

    /// One cycle of the loop.
    fn control_law(&mut self) {
        let now_s = self.plant.time_s();
        if self.mode == Mode::Position
            && self
                .watchdog_deadline_s
                .is_some_and(|deadline_s| now_s > deadline_s)
        {
            tracing::warn!(drive = self.id, t_s = now_s, "moteus watchdog expired");
            self.mode = Mode::Timeout;
            self.watchdog_deadline_s = None;
        }
        let s = self.plant.sensors();
        let (p_rev, v_rev_s) = (s.link_pos_rad / TAU, s.link_vel_rad_s / TAU);
        let kd = self.config.kd_nm_s_per_rev;
        let damping_nm = -kd * v_rev_s;
        let torque_nm = match self.mode {
            Mode::Position => {
                let c = self.command;
                let control_rev = self.control_rev.unwrap_or(p_rev);
                self.control_rev = Some(control_rev + c.velocity_rev_s * self.loop_period_s());
                let torque_nm = self.config.kp_nm_per_rev * c.kp_scale * (control_rev - p_rev)
                    + kd * c.kd_scale * (c.velocity_rev_s - v_rev_s)
                    + c.feedforward_nm;
                let limit_nm = self.torque_limit_nm();
                torque_nm.clamp(-limit_nm, limit_nm)
            }
            Mode::ZeroVelocity => {
                let limit_nm = self.torque_limit_nm();
                damping_nm.clamp(-limit_nm, limit_nm)
            }
            Mode::Timeout => match self.config.timeout_mode {
                MoteusTimeoutMode::ZeroVelocity => {
                    let limit_nm = self.config.timeout_max_torque_nm;
                    damping_nm.clamp(-limit_nm, limit_nm)
                }
                MoteusTimeoutMode::Stop => 0.0,
            },
            Mode::Current => {
                self.set_current(self.command.q_current_a);
                return;
            }
            Mode::Brake => {
                let back_emf_a = 2.0 / 3.0 * self.motor_nm_per_a * s.motor_vel_rad_s
                    / self.config.phase_resistance_ohm;
                self.set_current(-back_emf_a);
                return;
            }
            _ => 0.0,
        };
        self.set_current(torque_nm / self.link_nm_per_a);
    }

    fn set_current(&mut self, current_a: f64) {
        let current_a = if current_a.is_finite() && self.rebooting_until_s.is_none() {
            current_a.clamp(-self.current_max_a, self.current_max_a)
        } else {
            0.0
        };
        self.plant.set_current_command_a(current_a);
    }

    /// Raises a drive error: mode 1 (fault) with its code, no current, until a stop.
    pub fn raise_drive_error(&mut self, kind: DriveErrorKind) {
        self.mode = Mode::Fault;
        self.fault_code = fault_code(kind);
        self.watchdog_deadline_s = None;
        self.plant.set_current_command_a(0.0);
    }

    /// Reboots: stopped, commands reset, silent for the reboot delay.
    pub fn reboot(&mut self) {
        self.mode = Mode::Stopped;
        self.command = Command::default();
        self.control_rev = None;
        self.watchdog_deadline_s = None;
        self.fault_code = 0;
        self.plant.set_current_command_a(0.0);
        self.rebooting_until_s = Some(self.plant.time_s() + self.reboot_delay_s);
    }
}

/// The moteus fault code of a drive error.
fn fault_code(kind: DriveErrorKind) -> u8 {
    match kind {
        DriveErrorKind::OverCurrent => 33,
        DriveErrorKind::OverVoltage => 34,
        DriveErrorKind::MotorOverTemp | DriveErrorKind::FetOverTemp => 38,
        DriveErrorKind::UnderVoltage => 40,
    }
}

impl ClockedDrive for MoteusNode {
    fn clock_and_plant(&mut self) -> (&mut LoopClock, &mut DrivenJoint) {
        (&mut self.loop_clock, &mut self.plant)
    }

    fn rebooting_until_s(&mut self) -> &mut Option<f64> {
        &mut self.rebooting_until_s
    }

    fn control(&mut self) {
        self.control_law();
    }
}
