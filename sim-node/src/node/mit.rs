//! One emulated MIT-mode motor (Mini Cheetah protocol, as CubeMars AK and others speak it, or
//! Damiao's dialect), with the plant behind it. Sans-IO like
//! [`crate::node::odrive::OdriveNode`].
//!
//! - Enter (`…FC`) starts motor mode, exit (`…FD`) ends it (zero current), zero (`…FE`) makes
//!   the present position 0. Every valid frame addressed to the motor id gets one reply, in the
//!   configured layout (CubeMars 8 bytes by default), sent under `[node.mit] reply_id` (the
//!   master id 0 by default, or the motor's own id).
//! - Damiao (`--protocol damiao`): enter and exit are enable and disable, `…FB` clears an
//!   error; replies are Damiao's (id nibble and state, MOS and rotor temperature) under the
//!   master id. An error latches until cleared, and enable is refused while one is latched.
//!   The command timeout disables the motor with COMMUNICATION_LOST.
//! - Drive law, link side: `τ = kp·(p_des − q) + kd·(v_des − q̇) + t_ff`, clamped to ±t_max of
//!   the ranges, current `τ / (η·N·K_t)`. An MIT actuator reports its output shaft after its
//!   internal gear, so position, velocity and torque here are the plant's link-side q, q̇ and
//!   `η·N·K_t·i_q`. Positions beyond ±p_max saturate in the reply, as on the real motors.
//! - Without a command for `command_timeout_s` (0 = never) kp, kd and t_ff become zero.
//! - An injected drive error ends motor mode and is reported in the error byte (CubeMars codes:
//!   1 motor over-temperature, 2 over-current, 3 over-voltage, 4 under-voltage, 6 FET
//!   over-temperature) until the next enter. Commands outside motor mode are answered, not applied.
//! - A reboot ends motor mode and keeps the motor silent for `reboot_delay_s`.

use canjoint_protocol::Frame;
use canjoint_protocol::mit::{
    self, DamiaoReply, DamiaoState, MitCommand, MitFrame, MitRanges, MitReply, ReplyId,
    ReplyVariant,
};

use crate::faults::DriveErrorKind;
use crate::node_config::{NodeConfig, SimConfigError};
use crate::plant::{DrivenJoint, Sensors};

/// Longest plant step between two drive-law updates, s.
const CONTROL_STEP_S: f64 = 1.0 / 8000.0;

/// Why a MIT node cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum MitNodeError {
    /// The `[node.mit]` settings are unusable (unknown range preset or reply layout, or a
    /// torque range the protocol cannot pack).
    #[error(transparent)]
    Config(#[from] SimConfigError),
    /// The plant configuration is invalid.
    #[error(transparent)]
    Plant(#[from] crate::plant::ConfigError),
}

/// One emulated MIT motor with its plant.
#[derive(Debug)]
pub struct MitNode {
    motor_id: u8,
    plant: DrivenJoint,
    ranges: MitRanges,
    variant: ReplyVariant,
    reply_id: ReplyId,
    damiao: bool,
    link_nm_per_a: f64,
    command_timeout_s: f64,
    reboot_delay_s: f64,
    motor_mode: bool,
    command: MitCommand,
    last_command_s: f64,
    pos_offset_rad: f64,
    error: Option<DriveErrorKind>,
    communication_lost: bool,
    rebooting_until_s: Option<f64>,
    bad_frames: u64,
}

impl MitNode {
    /// A motor with CAN id `motor_id`, out of motor mode; `damiao` makes it speak Damiao's
    /// dialect.
    pub fn new(
        motor_id: u8,
        plant: DrivenJoint,
        config: &NodeConfig,
        damiao: bool,
    ) -> Result<Self, MitNodeError> {
        let reply_id = config.mit.reply_id;
        if damiao && reply_id == ReplyId::Motor {
            return Err(MitNodeError::Config(SimConfigError::Invalid {
                key: "node.mit.reply_id".into(),
                value: "motor".into(),
                reason: "a Damiao motor replies under its master id".into(),
            }));
        }
        let ranges = config.mit.ranges()?;
        let variant = config.mit.reply_variant()?;
        let link_nm_per_a = plant.params().torque_per_amp_nm_per_a;
        Ok(MitNode {
            motor_id,
            last_command_s: plant.time_s(),
            plant,
            ranges,
            variant,
            reply_id,
            damiao,
            link_nm_per_a,
            command_timeout_s: config.mit.command_timeout_s,
            reboot_delay_s: config.reboot_delay_s,
            motor_mode: false,
            command: MitCommand::ZERO,
            pos_offset_rad: 0.0,
            error: None,
            communication_lost: false,
            rebooting_until_s: None,
            bad_frames: 0,
        })
    }

    /// The motor (CAN) id.
    pub fn motor_id(&self) -> u8 {
        self.motor_id
    }

    /// The field ranges in use.
    pub fn ranges(&self) -> MitRanges {
        self.ranges
    }

    /// True in motor mode.
    pub fn motor_mode(&self) -> bool {
        self.motor_mode
    }

    /// Frames addressed to this motor that could not be decoded.
    pub fn bad_frames(&self) -> u64 {
        self.bad_frames
    }

    /// The plant.
    pub fn plant(&self) -> &DrivenJoint {
        &self.plant
    }

    /// The plant, to set payload or external torque.
    pub fn plant_mut(&mut self) -> &mut DrivenJoint {
        &mut self.plant
    }

    /// Handles one frame that arrived at `now_s`; the reply goes to `out`.
    pub fn handle_frame(&mut self, frame: &Frame, now_s: f64, out: &mut Vec<Frame>) {
        if frame.id().as_standard() != Some(u16::from(self.motor_id))
            || self.rebooting_until_s.is_some()
        {
            return;
        }
        match mit::decode_host_frame(frame, &self.ranges) {
            // A Damiao motor stays disabled while an error is latched.
            Ok(MitFrame::Enter) if self.damiao && self.latched() => {}
            Ok(MitFrame::Enter) => {
                self.motor_mode = true;
                self.error = None;
                self.last_command_s = now_s;
            }
            Ok(MitFrame::ClearError) if self.damiao => {
                self.error = None;
                self.communication_lost = false;
            }
            Ok(MitFrame::Exit) => {
                self.motor_mode = false;
                self.plant.set_current_command_a(0.0);
            }
            Ok(MitFrame::Zero) => self.pos_offset_rad = self.plant.sensors().link_pos_rad,
            Ok(MitFrame::Command(command)) => {
                self.command = command;
                self.last_command_s = now_s;
            }
            Ok(MitFrame::ClearError) => {
                self.count_bad(frame, "clear-error (…FB) is Damiao's, no MIT frame");
                return;
            }
            Err(err) => {
                self.count_bad(frame, &err.to_string());
                return;
            }
        }
        self.reply(out);
    }

    fn count_bad(&mut self, frame: &Frame, reason: &str) {
        self.bad_frames += 1;
        tracing::warn!(
            motor = self.motor_id,
            len = frame.dlc(),
            "bad MIT frame: {reason}"
        );
    }

    /// An error or a lost communication is latched.
    fn latched(&self) -> bool {
        self.error.is_some() || self.communication_lost
    }

    fn reply(&self, out: &mut Vec<Frame>) {
        let s: Sensors = self.plant.sensors();
        let pos_rad = (s.link_pos_rad - self.pos_offset_rad) as f32;
        let torque_nm = (self.link_nm_per_a * s.iq_measured_a) as f32;
        if let (true, ReplyId::Master(master_id)) = (self.damiao, self.reply_id) {
            let state = match (self.error, self.communication_lost, self.motor_mode) {
                (Some(kind), ..) => damiao_state(kind),
                (None, true, _) => DamiaoState::CommunicationLost,
                (None, false, true) => DamiaoState::Enabled,
                (None, false, false) => DamiaoState::Disabled,
            };
            let reply = DamiaoReply {
                motor_id: self.motor_id,
                state,
                pos_rad,
                vel_rad_s: s.link_vel_rad_s as f32,
                torque_nm,
                mos_temperature_c: s.fet_temperature_c as f32,
                rotor_temperature_c: s.motor_temperature_c as f32,
            };
            match mit::encode_damiao_reply(&reply, &self.ranges, master_id) {
                Ok(frame) => out.push(frame),
                Err(err) => tracing::warn!(motor = self.motor_id, "cannot encode reply: {err}"),
            }
            return;
        }
        let reply = MitReply {
            motor_id: self.motor_id,
            pos_rad,
            vel_rad_s: s.link_vel_rad_s as f32,
            torque_nm,
            temperature_c: Some(s.motor_temperature_c as f32),
            error: Some(self.error.map_or(0, cubemars_error_code)),
        };
        match mit::encode_reply(&reply, &self.ranges, self.variant, self.reply_id) {
            Ok(frame) => out.push(frame),
            Err(err) => tracing::warn!(motor = self.motor_id, "cannot encode MIT reply: {err}"),
        }
    }

    /// Advances the motor and its plant by `dt_s` (MIT motors send only replies).
    pub fn advance(&mut self, dt_s: f64) {
        let mut remaining_s = dt_s;
        while remaining_s > 1e-12 {
            let h_s = remaining_s.min(CONTROL_STEP_S);
            self.control();
            self.plant.step(h_s);
            remaining_s -= h_s;
            if self
                .rebooting_until_s
                .is_some_and(|until_s| self.plant.time_s() + 1e-9 >= until_s)
            {
                self.rebooting_until_s = None;
            }
        }
    }

    fn control(&mut self) {
        let now_s = self.plant.time_s();
        if self.command_timeout_s > 0.0 && now_s - self.last_command_s > self.command_timeout_s {
            self.command.kp = 0.0;
            self.command.kd = 0.0;
            self.command.torque_ff_nm = 0.0;
            if self.damiao && self.motor_mode {
                self.motor_mode = false;
                self.communication_lost = true;
            }
        }
        if !self.motor_mode || self.error.is_some() || self.rebooting_until_s.is_some() {
            self.plant.set_current_command_a(0.0);
            return;
        }
        let s = self.plant.sensors();
        let c = &self.command;
        let torque_nm = f64::from(c.kp)
            * (f64::from(c.pos_rad) - (s.link_pos_rad - self.pos_offset_rad))
            + f64::from(c.kd) * (f64::from(c.vel_rad_s) - s.link_vel_rad_s)
            + f64::from(c.torque_ff_nm);
        let t_max_nm = f64::from(self.ranges.t_max_nm);
        let torque_nm = if torque_nm.is_finite() {
            torque_nm.clamp(-t_max_nm, t_max_nm)
        } else {
            0.0
        };
        self.plant
            .set_current_command_a(torque_nm / self.link_nm_per_a);
    }

    /// Raises a drive error: motor mode ends until the next enter.
    pub fn raise_drive_error(&mut self, kind: DriveErrorKind) {
        self.error = Some(kind);
        self.motor_mode = false;
        self.plant.set_current_command_a(0.0);
    }

    /// Reboots: out of motor mode, gains zero, silent for the reboot delay.
    pub fn reboot(&mut self) {
        self.motor_mode = false;
        self.command = MitCommand::ZERO;
        self.error = None;
        self.plant.set_current_command_a(0.0);
        self.rebooting_until_s = Some(self.plant.time_s() + self.reboot_delay_s);
    }
}

/// The Damiao state of a drive error.
fn damiao_state(kind: DriveErrorKind) -> DamiaoState {
    match kind {
        DriveErrorKind::MotorOverTemp => DamiaoState::RotorOverTemperature,
        DriveErrorKind::FetOverTemp => DamiaoState::MosOverTemperature,
        DriveErrorKind::OverCurrent => DamiaoState::OverCurrent,
        DriveErrorKind::OverVoltage => DamiaoState::OverVoltage,
        DriveErrorKind::UnderVoltage => DamiaoState::UnderVoltage,
    }
}

/// The CubeMars error byte for a drive error.
fn cubemars_error_code(kind: DriveErrorKind) -> u8 {
    match kind {
        DriveErrorKind::MotorOverTemp => 1,
        DriveErrorKind::OverCurrent => 2,
        DriveErrorKind::OverVoltage => 3,
        DriveErrorKind::UnderVoltage => 4,
        DriveErrorKind::FetOverTemp => 6,
    }
}
