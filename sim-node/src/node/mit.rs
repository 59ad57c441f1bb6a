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
//! - Drive law, link side, as the Katz motor-control firmware (which CubeMars and T-Motor MIT
//!   mode derive from) runs it with its current loop at [`PD_RATE_HZ`] = 40 kHz: every cycle
//!   the torque feed-forward is filtered, `t_ff_f ← 0.9·t_ff_f + 0.1·t_ff` (a step reaches 63 %
//!   after 9.5 cycles, 237 µs), then `τ = kp·(p_des − q) + kd·(v_des − q̇) + t_ff_f` and the
//!   current `i_q = clamp(τ / (η·N·K_t), ±I_max)`. kp, kd and the setpoints are the 12- and
//!   16-bit fields' values as the frame carries them. Damiao documents no rate: the same law at
//!   the same rate is assumed. Each evaluation finds the plant stepped up to it: a MIT node's
//!   plant integrates at 40 kHz at least (`[plant.integration] rate_hz`). An MIT actuator
//!   reports its output shaft after its internal gear, so position, velocity and torque here are
//!   the plant's link-side q, q̇ and `η·N·K_t·i_q`. Positions beyond ±p_max saturate in the
//!   reply, as on the real motors.
//! - Without a command for `command_timeout_s` (0 = never) kp, kd, t_ff, p_des and v_des
//!   become zero, as the firmware's timeout does.
//! - An injected drive error ends motor mode and is reported in the error byte (CubeMars codes:
//!   1 motor over-temperature, 2 over-current, 3 over-voltage, 4 under-voltage, 6 FET
//!   over-temperature) until the next enter. Commands outside motor mode are answered, not applied.
//! - A reboot ends motor mode and keeps the motor silent for `reboot_delay_s`.

use canjoint_protocol::Frame;
use canjoint_protocol::mit::{
    self, DamiaoReply, DamiaoState, MitCommand, MitFrame, MitRanges, MitReply, ReplyId,
    ReplyVariant,
};

use super::loop_clock::{ClockedDrive, LoopClock};
use crate::faults::DriveErrorKind;
use crate::node_config::{NodeConfig, SimConfigError};
use crate::plant::{DrivenJoint, Sensors};

/// The rate of the drive law (and of the firmware's current loop), Hz.
pub const PD_RATE_HZ: f64 = 40_000.0;

/// Weight of the new torque feed-forward in the firmware's filter, per cycle.
const TORQUE_FF_FILTER_GAIN: f64 = 0.1;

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
    current_max_a: f64,
    command_timeout_s: f64,
    reboot_delay_s: f64,
    motor_mode: bool,
    command: MitCommand,
    /// The torque feed-forward after the firmware's filter, N·m.
    torque_ff_filtered_nm: f64,
    loop_clock: LoopClock,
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
        let params = plant.params();
        Ok(MitNode {
            motor_id,
            last_command_s: plant.time_s(),
            plant,
            ranges,
            variant,
            reply_id,
            damiao,
            link_nm_per_a: params.torque_per_amp_nm_per_a,
            current_max_a: params.current_max_a,
            command_timeout_s: config.mit.command_timeout_s,
            reboot_delay_s: config.reboot_delay_s,
            motor_mode: false,
            command: MitCommand::ZERO,
            torque_ff_filtered_nm: 0.0,
            loop_clock: LoopClock::new(PD_RATE_HZ),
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
                self.torque_ff_filtered_nm = 0.0;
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

    /// Advances the motor and its plant by `dt_s` (MIT motors send only replies): the drive
    /// law at each of its instants in it, the plant stepped up to each.
    pub fn advance(&mut self, dt_s: f64) {
        self.run_loop_for(dt_s);
    }

    /// The drive law's period, s.
    pub fn loop_period_s(&self) -> f64 {
        self.loop_clock.period_s()
    }

    /// One cycle of the drive law.
    fn control_law(&mut self) {
        let now_s = self.plant.time_s();
        if self.command_timeout_s > 0.0 && now_s - self.last_command_s > self.command_timeout_s {
            self.command = MitCommand::ZERO;
            if self.damiao && self.motor_mode {
                self.motor_mode = false;
                self.communication_lost = true;
            }
        }
        if !self.motor_mode || self.error.is_some() || self.rebooting_until_s.is_some() {
            self.torque_ff_filtered_nm = 0.0;
            self.plant.set_current_command_a(0.0);
            return;
        }
        let c = &self.command;
        self.torque_ff_filtered_nm +=
            TORQUE_FF_FILTER_GAIN * (f64::from(c.torque_ff_nm) - self.torque_ff_filtered_nm);
        let s = self.plant.sensors();
        let torque_nm = f64::from(c.kp)
            * (f64::from(c.pos_rad) - (s.link_pos_rad - self.pos_offset_rad))
            + f64::from(c.kd) * (f64::from(c.vel_rad_s) - s.link_vel_rad_s)
            + self.torque_ff_filtered_nm;
        let current_a = torque_nm / self.link_nm_per_a;
        let current_a = if current_a.is_finite() {
            current_a.clamp(-self.current_max_a, self.current_max_a)
        } else {
            self.torque_ff_filtered_nm = 0.0;
            0.0
        };
        self.plant.set_current_command_a(current_a);
    }

    /// Raises a drive error: motor mode ends until the next enter.
    pub fn raise_drive_error(&mut self, kind: DriveErrorKind) {
        self.error = Some(kind);
        self.motor_mode = false;
        self.torque_ff_filtered_nm = 0.0;
        self.plant.set_current_command_a(0.0);
    }

    /// Reboots: out of motor mode, gains zero, silent for the reboot delay.
    pub fn reboot(&mut self) {
        self.motor_mode = false;
        self.command = MitCommand::ZERO;
        self.torque_ff_filtered_nm = 0.0;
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

impl ClockedDrive for MitNode {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::node::integration_for;
    use crate::plant::PlantConfig;
    use canjoint_protocol::DriveProtocol;

    const MOTOR: u8 = 1;

    /// A motor in motor mode on the default plant, at rest at 0.
    fn motor() -> MitNode {
        let mut plant = PlantConfig::default();
        plant.integration = integration_for(&plant.integration, DriveProtocol::Mit).unwrap();
        let plant = DrivenJoint::single(plant, 3).unwrap();
        let mut node = MitNode::new(MOTOR, plant, &NodeConfig::default(), false).unwrap();
        let mut replies = Vec::new();
        node.handle_frame(&mit::enter(MOTOR).unwrap(), 0.0, &mut replies);
        assert!(node.motor_mode());
        node
    }

    fn command(node: &mut MitNode, c: MitCommand) -> MitCommand {
        let frame = mit::encode_command(MOTOR, &c, &node.ranges()).unwrap();
        node.handle_frame(&frame, node.plant().time_s(), &mut Vec::new());
        node.command
    }

    /// The link torque the drive law asks for now, N·m.
    fn commanded_nm(node: &MitNode) -> f64 {
        node.plant().sensors().iq_setpoint_a * node.link_nm_per_a
    }

    #[test]
    fn the_plant_of_a_mit_motor_integrates_at_the_pd_rate_and_the_pd_runs_at_it() {
        let node = motor();
        let DrivenJoint::Single(plant) = node.plant() else {
            panic!("a single joint")
        };
        assert_eq!(plant.config().integration.rate_hz(), PD_RATE_HZ);
        assert!((node.loop_period_s() - 25e-6).abs() < 1e-15);
    }

    #[test]
    fn a_torque_step_passes_the_firmware_filter_63_percent_after_9_5_cycles() {
        let mut node = motor();
        let sent = command(
            &mut node,
            MitCommand {
                torque_ff_nm: 10.0,
                ..MitCommand::ZERO
            },
        );
        let t_ff_nm = f64::from(sent.torque_ff_nm);
        let period_s = 1.0 / PD_RATE_HZ;
        let mut fractions = Vec::new();
        for k in 1..=40 {
            node.advance(period_s);
            let fraction = commanded_nm(&node) / t_ff_nm;
            // Exactly the first-order filter of the firmware, cycle by cycle.
            assert!(
                (fraction - (1.0 - 0.9f64.powi(k))).abs() < 1e-9,
                "{k}: {fraction}"
            );
            fractions.push(fraction);
        }
        let target = 1.0 - (-1.0f64).exp();
        let k = fractions.iter().position(|f| *f >= target).unwrap();
        // fractions[i] is the fraction after i + 1 cycles.
        let cycles = k as f64 + (target - fractions[k - 1]) / (fractions[k] - fractions[k - 1]);
        assert!((cycles - 9.5).abs() < 0.1, "{cycles} cycles");
        let t_s = cycles * period_s;
        assert!((t_s - 237e-6).abs() < 3e-6, "{t_s} s");
    }

    #[test]
    fn kp_off_the_12_bit_grid_acts_as_its_quantised_value() {
        let mut node = motor();
        let asked = MitCommand {
            pos_rad: 0.5,
            kp: 100.3,
            ..MitCommand::ZERO
        };
        let held = command(&mut node, asked);
        let step = node.ranges().kp_max / 4095.0;
        assert!(
            (held.kp - 100.3).abs() > 1e-3
                && (held.kp / step - (held.kp / step).round()).abs() < 1e-3,
            "{} is not on the grid of {step}",
            held.kp
        );
        node.advance(1.0 / PD_RATE_HZ);
        // At rest at 0: kd·(0 − 0) adds nothing, the first cycle of the filter a tenth of the
        // feed-forward (0 on the 12-bit grid is ±24 mN·m away from zero).
        let expected_nm = f64::from(held.kp) * f64::from(held.pos_rad)
            + TORQUE_FF_FILTER_GAIN * f64::from(held.torque_ff_nm);
        let commanded = commanded_nm(&node);
        assert!(
            (commanded - expected_nm).abs() < 1e-9,
            "{commanded} vs {expected_nm}"
        );
        assert!((commanded - 100.3 * f64::from(held.pos_rad)).abs() > 1e-3);
    }

    #[test]
    fn the_command_timeout_zeroes_gains_torque_and_setpoints() {
        let mut node = motor();
        command(
            &mut node,
            MitCommand {
                pos_rad: 0.3,
                vel_rad_s: 1.0,
                kp: 50.0,
                kd: 2.0,
                torque_ff_nm: 5.0,
            },
        );
        node.advance(0.4);
        assert!(commanded_nm(&node).abs() > 1.0);
        node.advance(0.2);
        assert_eq!(node.command, MitCommand::ZERO);
        // The filtered feed-forward decays with the firmware's filter: gone within 1 ms.
        assert!(commanded_nm(&node).abs() < 1e-6, "{}", commanded_nm(&node));
    }
}
