//! One emulated ODrive axis speaking CANSimple (fw 0.6 `odrive-0.6` or fw 0.5 `odrive-0.5`), with
//! the plant behind it. Sans-IO: frames in through [`OdriveNode::handle_frame`], time through
//! [`OdriveNode::advance`], frames out into the caller's vector.
//!
//! Behaviour, after the firmware:
//! - **States.** IDLE ⇄ CLOSED_LOOP_CONTROL on Set_Axis_State. A closed-loop request while an
//!   error is latched is refused (state stays IDLE, the heartbeat shows the error; fw 0.6
//!   procedure result DISARMED). A calibration state (full sequence, motor, encoder offset,
//!   index search, direction, hall, fw 0.6 anticogging) runs for its configured time in its
//!   phases (the `calibration` module), procedure result BUSY, then returns to IDLE with SUCCESS; with
//!   `calibration-fails` the motor calibration fails (fw 0.6 CALIBRATION_ERROR and procedure
//!   result PHASE_RESISTANCE_OUT_OF_RANGE; fw 0.5 MOTOR_FAILED, motor error
//!   PHASE_RESISTANCE_OUT_OF_RANGE). Any other state requested during a calibration cancels it
//!   (IDLE, fw 0.6 procedure result CANCELLED). Other states (homing, lock-in spin) complete at once. In IDLE and during
//!   calibration the current is zero and the plant coasts.
//! - **Errors** latch and disarm (IDLE): Estop (ESTOP_REQUESTED), watchdog, overspeed
//!   (|vel| > `vel_limit_tolerance`·vel_limit: VELOCITY_LIMIT_VIOLATION, fw 0.5
//!   CONTROLLER_FAILED) and injected drive errors. Clear_Errors clears all of them, Estop
//!   included, in both profiles.
//! - **Reboot** (fw 0.6 actions reboot, save and erase; fw 0.5 always): current off at once,
//!   the axis is silent for `reboot_delay_s`, then comes back IDLE, errors cleared, gains,
//!   limits and endpoint values from the configuration, with a heartbeat at once. Save
//!   (the action, or the `save_configuration` endpoint) keeps every writable endpoint's value
//!   for later boots, then restarts; erase forgets what was saved. DFU does nothing.
//! - **Controller** (the crate-internal `controller` module), at the firmware's 8 kHz on the
//!   drive's estimates (encoder position, PLL velocity): TORQUE (passthrough, torque-mode
//!   velocity limit), VELOCITY and POSITION (P → PI cascade with feed-forwards; Set_Input_Pos's
//!   Vel_FF and Torque_FF, ×0.001 on the wire, are the velocity and torque feed-forwards).
//!   Its setpoints come from the input stage (`input` module): PASSTHROUGH, POS_FILTER (the
//!   firmware's critically damped filter at `input_filter_bandwidth`, with velocity and torque
//!   feed-forward from the filtered trajectory), VEL_RAMP and INACTIVE; any other input mode
//!   disarms the axis in closed loop (fw 0.6 BAD_CONFIG, fw 0.5 CONTROLLER_FAILED with
//!   INVALID_INPUT_MODE). On arming, and on switching control mode, the position input and the
//!   setpoints take the current position (no jump). Set_Pos_Gain and Set_Vel_Gains change the
//!   gains at once; Set_Traj_Inertia sets the input stage's inertia. Set_Limits sets the
//!   velocity limit (clamps the velocity setpoint, drives the torque-mode limit and the
//!   overspeed error) and the current limit (clamps the torque to `current_limit·K_t`).
//! - **Endpoints** (fw 0.6, [`sdo`]): the sim's own endpoint table, read and written over SDO;
//!   `axis0.config.encoder_bandwidth` (rad/s) retunes the velocity estimate the controller acts
//!   on while it runs.
//! - **Watchdog**: armed by `watchdog_timeout_s > 0` in the configuration or, fw 0.6, over SDO
//!   (`axis0.config.watchdog_timeout`, `axis0.config.enable_watchdog`); in closed
//!   loop, any frame addressed to the axis feeds it; expiry latches WATCHDOG_TIMER_EXPIRED and
//!   disarms.
//! - **Requests**: every Get_* remote frame (fw 0.5 also an empty data frame) of this node is
//!   answered; frames of other nodes are ignored; undecodable frames of this node are counted
//!   ([`OdriveNode::bad_frames`]) and logged, never a panic.
//!
//! Units: the drive speaks the motor shaft in turns and turn/s, torque in motor-side N·m
//! (`K_t·i_q`); the plant's SI radians are converted here and only here.

mod calibration;
pub(crate) mod controller;
mod cyclic;
mod errors;
mod input;
pub mod sdo;

use std::f64::consts::TAU;

use canjoint_protocol::odrive::{
    self, AxisState, Body, CmdId, ControlMode, Heartbeat, InputMode, Message, ProcedureResult,
    Profile, RebootAction, Version,
};
use canjoint_protocol::{Frame, ProtocolError};

use super::loop_clock::LoopClock;
use crate::faults::DriveErrorKind;
use crate::node_config::NodeConfig;
use crate::plant::{ConfigError, DrivenJoint, Sensors};
use calibration::{Calibration, Progress};
use controller::{Controller, Tuning};
use cyclic::Cyclic;
pub use errors::{AxisFault, FaultSet};
use input::{InputStage, Targets};
use sdo::{SdoOutcome, WatchdogSettings};

/// The firmware version the axis reports in `Get_Version` (and its endpoint file names).
pub const FIRMWARE_VERSION: [u8; 3] = [0, 6, 10];
/// The hardware version it reports.
pub const HARDWARE_VERSION: [u8; 3] = [4, 4, 58];

/// The controller's rate, Hz (the firmware's control loop runs at 8 kHz).
pub const CONTROL_RATE_HZ: f64 = 8000.0;
/// The serial number the axis reports (fw 0.6 Address).
const SERIAL_NUMBER: u64 = 0x0000_3A5C_0DE0_0001;

fn turn_from_rad(rad: f64) -> f64 {
    rad / TAU
}

/// One emulated ODrive axis with its plant.
#[derive(Debug)]
pub struct OdriveNode {
    node_id: u8,
    profile: Profile,
    config: NodeConfig,
    plant: DrivenJoint,
    kt_nm_per_a: f64,
    encoder_cpr: f64,
    state: AxisState,
    procedure_result: ProcedureResult,
    errors: FaultSet,
    disarm_reason: FaultSet,
    control_mode: ControlMode,
    input_mode: InputMode,
    inputs: Targets,
    input_stage: InputStage,
    tuning: Tuning,
    controller: Controller,
    loop_clock: LoopClock,
    torque_target_nm: f64,
    pos_offset_turn: f64,
    last_feed_s: f64,
    watchdog: WatchdogSettings,
    held: std::collections::BTreeMap<u16, u32>,
    saved: Option<std::collections::BTreeMap<u16, u32>>,
    rebooting_until_s: Option<f64>,
    calibration: Option<Calibration>,
    calibration_fails: bool,
    cyclic: Cyclic,
    heartbeat_enabled: bool,
    bad_frames: u64,
    due: Vec<CmdId>,
}

impl OdriveNode {
    /// An axis with node id `node_id` (0..=0x3F) in IDLE, POSITION/PASSTHROUGH like the
    /// firmware, driving `plant`.
    pub fn new(
        node_id: u8,
        profile: Profile,
        plant: DrivenJoint,
        config: NodeConfig,
    ) -> Result<Self, ConfigError> {
        if node_id > odrive::UNADDRESSED_NODE {
            return Err(ConfigError::Invalid {
                key: "node id".into(),
                value: node_id.to_string(),
                reason: "an ODrive node id is 0..=63".into(),
            });
        }
        let drive = plant.params();
        let kt_nm_per_a = drive.kt_nm_per_a;
        let encoder_cpr = 2f64.powi(drive.encoder_bits as i32);
        let start_s = plant.time_s();
        let current_max_a = drive.current_max_a;
        Ok(OdriveNode {
            node_id,
            profile,
            kt_nm_per_a,
            encoder_cpr,
            state: AxisState::Idle,
            procedure_result: ProcedureResult::Success,
            errors: FaultSet::default(),
            disarm_reason: FaultSet::default(),
            control_mode: ControlMode::PositionControl,
            input_mode: InputMode::Passthrough,
            inputs: Targets::default(),
            input_stage: InputStage::default(),
            tuning: Tuning::from_config(&config.controller, current_max_a),
            controller: Controller::new(&config.controller),
            loop_clock: LoopClock::new(CONTROL_RATE_HZ),
            torque_target_nm: 0.0,
            pos_offset_turn: 0.0,
            last_feed_s: start_s,
            watchdog: watchdog_from(&config),
            held: sdo::held_defaults(),
            saved: None,
            rebooting_until_s: None,
            calibration: None,
            calibration_fails: false,
            cyclic: Cyclic::new(&config.cyclic.periods(profile), start_s),
            heartbeat_enabled: true,
            bad_frames: 0,
            due: Vec::new(),
            plant,
            config,
        })
    }

    /// The node id.
    pub fn node_id(&self) -> u8 {
        self.node_id
    }

    /// The protocol profile.
    pub fn profile(&self) -> Profile {
        self.profile
    }

    /// The current axis state.
    pub fn state(&self) -> AxisState {
        self.state
    }

    /// The latched errors.
    pub fn errors(&self) -> FaultSet {
        self.errors
    }

    /// Frames addressed to this node that could not be decoded or used.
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

    /// Node time (the plant's), s.
    pub fn time_s(&self) -> f64 {
        self.plant.time_s()
    }

    /// Handles one frame from the bus that arrived at `now_s`; replies go to `out`.
    pub fn handle_frame(&mut self, frame: &Frame, now_s: f64, out: &mut Vec<Frame>) {
        if self.rebooting_until_s.is_some() {
            return;
        }
        let decoded = match odrive::decode(self.profile, frame) {
            Ok(decoded) => decoded,
            Err(err) => {
                if addressed_node(frame) == Some(self.node_id) {
                    self.last_feed_s = now_s;
                    let other = match self.profile {
                        Profile::Fw06 => Profile::Fw05,
                        Profile::Fw05 => Profile::Fw06,
                    };
                    if matches!(err, ProtocolError::UnknownCommand { .. })
                        && odrive::decode(other, frame).is_ok()
                    {
                        // The other firmware's message, which this one passes over: a host
                        // telling the firmware (fw 0.6's Get_Version, sent to fw 0.5).
                        tracing::debug!(node = self.node_id, id = frame.id().raw(), "{err}");
                    } else {
                        self.count_bad(frame, &err.to_string());
                    }
                }
                return;
            }
        };
        if decoded.node_id != self.node_id {
            return;
        }
        self.last_feed_s = now_s;
        match decoded.body {
            Body::Request => self.answer(decoded.cmd, out),
            Body::Message(message) => self.command(message, frame, out),
        }
    }

    fn count_bad(&mut self, frame: &Frame, reason: &str) {
        self.bad_frames += 1;
        tracing::warn!(
            node = self.node_id,
            id = frame.id().raw(),
            len = frame.dlc(),
            "bad frame: {reason}"
        );
    }

    fn command(&mut self, message: Message, frame: &Frame, out: &mut Vec<Frame>) {
        match message {
            Message::SetAxisState(requested) => self.request_state(requested),
            Message::Estop => self.disarm(AxisFault::Estop),
            Message::ClearErrors { .. } => {
                self.errors = FaultSet::default();
                self.disarm_reason = FaultSet::default();
                self.procedure_result = ProcedureResult::Success;
            }
            Message::Reboot(action) => match action {
                RebootAction::Reboot => self.reboot(),
                RebootAction::SaveConfiguration => self.save_configuration(),
                RebootAction::EraseConfiguration => {
                    self.saved = None;
                    self.reboot()
                }
                other => tracing::info!(
                    node = self.node_id,
                    ?other,
                    "reboot action has no effect in the sim"
                ),
            },
            Message::SetControllerMode {
                control_mode,
                input_mode,
            } => self.set_mode(control_mode, input_mode, frame),
            Message::SetInputPos {
                pos_turn,
                vel_ff_turn_s,
                torque_ff_nm,
            } => {
                self.inputs = Targets {
                    pos_turn: f64::from(pos_turn),
                    vel_turn_s: f64::from(vel_ff_turn_s),
                    torque_nm: f64::from(torque_ff_nm),
                };
            }
            Message::SetInputVel {
                vel_turn_s,
                torque_ff_nm,
            } => {
                self.inputs.vel_turn_s = f64::from(vel_turn_s);
                self.inputs.torque_nm = f64::from(torque_ff_nm);
            }
            Message::SetInputTorque { torque_nm } => self.inputs.torque_nm = f64::from(torque_nm),
            Message::SetLimits {
                vel_limit_turn_s,
                current_limit_a,
            } => {
                if vel_limit_turn_s > 0.0 && current_limit_a > 0.0 {
                    self.tuning.vel_limit_turn_s = f64::from(vel_limit_turn_s);
                    self.tuning.current_limit_a = f64::from(current_limit_a);
                } else {
                    self.count_bad(frame, "Set_Limits needs positive limits");
                }
            }
            Message::SetPosGain {
                pos_gain_turn_s_per_turn,
            } => {
                self.tuning.pos_gain_turn_s_per_turn = f64::from(pos_gain_turn_s_per_turn);
            }
            Message::SetVelGains {
                vel_gain_nm_s_per_turn,
                vel_integrator_gain_nm_per_turn,
            } => {
                self.tuning.vel_gain_nm_s_per_turn = f64::from(vel_gain_nm_s_per_turn);
                self.tuning.vel_integrator_gain_nm_per_turn =
                    f64::from(vel_integrator_gain_nm_per_turn);
            }
            Message::SetAbsolutePosition { pos_turn } => {
                self.set_position_turn(f64::from(pos_turn))
            }
            Message::SetLinearCount(count) => {
                self.set_position_turn(f64::from(count) / self.encoder_cpr)
            }
            Message::RxSdo {
                opcode,
                endpoint_id,
                value,
            } => match self.endpoints().access(opcode, endpoint_id, value) {
                SdoOutcome::Reply(value) => self.send(&Message::TxSdo { endpoint_id, value }, out),
                SdoOutcome::Fed => {}
                SdoOutcome::Save => self.save_configuration(),
                SdoOutcome::Unknown => self.count_bad(frame, "no such endpoint"),
            },
            Message::GetAdcVoltage { .. } => {
                self.send(&Message::AdcVoltage { voltage_v: 0.0 }, out)
            }
            Message::SetTrajInertia {
                inertia_nm_per_turn_s2,
            } => {
                let inertia = f64::from(inertia_nm_per_turn_s2);
                if inertia.is_finite() && inertia >= 0.0 {
                    self.tuning.inertia_nm_per_turn_s2 = inertia;
                } else {
                    self.count_bad(frame, "Set_Traj_Inertia needs a finite inertia ≥ 0");
                }
            }
            Message::SetTrajVelLimit { .. }
            | Message::SetTrajAccelLimits { .. }
            | Message::StartAnticogging
            | Message::Address { .. }
            | Message::SetAxisNodeId(_) => {
                tracing::debug!(
                    node = self.node_id,
                    ?message,
                    "accepted; no effect in the sim"
                );
            }
            Message::EnterDfuMode => tracing::warn!(
                node = self.node_id,
                "Enter_DFU_Mode: the sim has no bootloader to restart into; ignored"
            ),
            other => tracing::debug!(
                node = self.node_id,
                ?other,
                "drive-to-host message from the bus ignored"
            ),
        }
    }

    fn set_mode(&mut self, control_mode: ControlMode, input_mode: InputMode, frame: &Frame) {
        if !matches!(
            control_mode,
            ControlMode::TorqueControl
                | ControlMode::VelocityControl
                | ControlMode::PositionControl
        ) {
            self.count_bad(
                frame,
                "only TORQUE, VELOCITY and POSITION control are emulated",
            );
            return;
        }
        let changed = control_mode != self.control_mode;
        self.control_mode = control_mode;
        self.input_mode = input_mode;
        if changed {
            self.start_from_here();
        }
    }

    fn request_state(&mut self, requested: AxisState) {
        let now_s = self.plant.time_s();
        if let Some(calibration) = Calibration::start(
            requested,
            self.profile,
            &self.config,
            self.calibration_fails,
            now_s,
        ) {
            if !self.errors.is_empty() {
                self.procedure_result = ProcedureResult::Disarmed;
                tracing::info!(
                    node = self.node_id,
                    "calibration refused: errors are latched"
                );
                return;
            }
            self.plant.set_current_command_a(0.0);
            self.procedure_result = ProcedureResult::Busy;
            self.calibration = Some(calibration);
            self.update_calibration(now_s);
            return;
        }
        if self.calibration.take().is_some() {
            self.procedure_result = ProcedureResult::Cancelled;
            self.state = AxisState::Idle;
            tracing::info!(node = self.node_id, ?requested, "calibration cancelled");
            return;
        }
        match requested {
            AxisState::ClosedLoopControl if !self.errors.is_empty() => {
                self.procedure_result = ProcedureResult::Disarmed;
                tracing::info!(
                    node = self.node_id,
                    "closed loop refused: errors are latched"
                );
            }
            AxisState::ClosedLoopControl => {
                self.state = AxisState::ClosedLoopControl;
                self.procedure_result = ProcedureResult::Success;
                self.last_feed_s = self.plant.time_s();
                self.start_from_here();
            }
            _ => {
                self.state = AxisState::Idle;
                self.procedure_result = ProcedureResult::Success;
                self.plant.set_current_command_a(0.0);
            }
        }
    }

    /// Clears the velocity integrator and starts the setpoints from rest at the present
    /// position (the position input too, in POSITION mode): arming or changing the control
    /// mode makes no jump.
    fn start_from_here(&mut self) {
        self.controller.reset();
        let pos_turn = self.pos_turn(&self.plant.sensors());
        self.input_stage.reset(pos_turn);
        if self.control_mode == ControlMode::PositionControl {
            self.inputs.pos_turn = pos_turn;
        }
    }

    fn disarm(&mut self, fault: AxisFault) {
        self.errors.insert(fault);
        self.disarm_reason.insert(fault);
        self.state = AxisState::Idle;
        self.plant.set_current_command_a(0.0);
        tracing::info!(node = self.node_id, ?fault, "axis disarmed");
    }

    /// Makes every later motor calibration fail (`--fault calibration-fails`).
    pub fn fail_calibrations(&mut self) {
        self.calibration_fails = true;
    }

    /// Moves a calibration under way on to its state at `now_s`.
    fn update_calibration(&mut self, now_s: f64) {
        let Some(calibration) = &self.calibration else {
            return;
        };
        match calibration.progress(now_s) {
            Progress::Running(phase) => self.state = phase,
            Progress::Succeeded => {
                self.calibration = None;
                self.state = AxisState::Idle;
                self.procedure_result = ProcedureResult::Success;
            }
            Progress::Failed => {
                self.calibration = None;
                self.disarm(AxisFault::Calibration);
                self.procedure_result = ProcedureResult::PhaseResistanceOutOfRange;
            }
        }
    }

    /// Latches an injected drive error (and disarms).
    pub fn raise_drive_error(&mut self, kind: DriveErrorKind) {
        self.disarm(AxisFault::Drive(kind));
    }

    /// Stops (or resumes) the cyclic heartbeat.
    pub fn set_heartbeat_enabled(&mut self, enabled: bool) {
        self.heartbeat_enabled = enabled;
        self.cyclic.set_heartbeat_enabled(enabled);
    }

    /// The endpoints over the axis' state.
    fn endpoints(&mut self) -> sdo::Endpoints<'_> {
        sdo::Endpoints {
            tuning: &mut self.tuning,
            watchdog: &mut self.watchdog,
            held: &mut self.held,
            axis_state: self.state.raw() as u8,
            bus_voltage_v: self.plant.sensors().bus_voltage_v,
            kt_nm_per_a: self.kt_nm_per_a,
            plant: &mut self.plant,
        }
    }

    /// Saves every writable endpoint's value for the next boots, then restarts, as fw 0.6's
    /// `save_configuration` does.
    fn save_configuration(&mut self) {
        self.saved = Some(self.endpoints().snapshot());
        tracing::info!(node = self.node_id, "configuration saved");
        self.reboot();
    }

    /// Reboots: current off now, silent for `reboot_delay_s`, then back in IDLE with defaults.
    pub fn reboot(&mut self) {
        let now_s = self.plant.time_s();
        self.plant.set_current_command_a(0.0);
        self.state = AxisState::Idle;
        self.calibration = None;
        self.rebooting_until_s = Some(now_s + self.config.reboot_delay_s);
        tracing::info!(node = self.node_id, "rebooting");
    }

    fn finish_reboot(&mut self, now_s: f64) {
        self.rebooting_until_s = None;
        self.errors = FaultSet::default();
        self.disarm_reason = FaultSet::default();
        self.procedure_result = ProcedureResult::Success;
        self.control_mode = ControlMode::PositionControl;
        self.input_mode = InputMode::Passthrough;
        self.inputs = Targets::default();
        self.input_stage = InputStage::default();
        self.tuning =
            Tuning::from_config(&self.config.controller, self.plant.params().current_max_a);
        self.controller = Controller::new(&self.config.controller);
        self.watchdog = watchdog_from(&self.config);
        self.held = sdo::held_defaults();
        let configured_hz = self.plant.params().velocity_bandwidth_hz;
        self.plant.set_velocity_bandwidth_hz(configured_hz);
        if let Some(saved) = self.saved.take() {
            self.endpoints().apply(&saved);
            self.saved = Some(saved);
        }
        self.torque_target_nm = 0.0;
        self.cyclic = Cyclic::new(&self.config.cyclic.periods(self.profile), now_s);
        self.cyclic.set_heartbeat_enabled(self.heartbeat_enabled);
        self.last_feed_s = now_s;
    }

    fn set_position_turn(&mut self, pos_turn: f64) {
        let raw_turn = turn_from_rad(self.plant.sensors().motor_pos_rad);
        let old_offset = self.pos_offset_turn;
        self.pos_offset_turn = pos_turn - raw_turn;
        self.inputs.pos_turn += self.pos_offset_turn - old_offset;
    }

    fn pos_turn(&self, sensors: &Sensors) -> f64 {
        turn_from_rad(sensors.motor_pos_rad) + self.pos_offset_turn
    }

    /// Advances the axis and its plant by `dt_s`: the controller at each of its 8 kHz instants
    /// in it, the plant stepped up to each; cyclic messages that fall due go to `out`.
    pub fn advance(&mut self, dt_s: f64, out: &mut Vec<Frame>) {
        let mut remaining_s = dt_s;
        while remaining_s > 1e-12 {
            if self.loop_clock.take_due() {
                self.control(self.loop_clock.period_s());
            }
            let h_s = remaining_s.min(self.loop_clock.next_s());
            self.plant.step(h_s);
            self.loop_clock.advance(h_s);
            remaining_s -= h_s;
            self.poll(out);
        }
    }

    /// The controller's period, s.
    pub fn loop_period_s(&self) -> f64 {
        self.loop_clock.period_s()
    }

    fn control(&mut self, dt_s: f64) {
        if self.state != AxisState::ClosedLoopControl || self.rebooting_until_s.is_some() {
            self.torque_target_nm = 0.0;
            self.plant.set_current_command_a(0.0);
            return;
        }
        let Some(setpoints) =
            self.input_stage
                .update(self.input_mode, &self.inputs, &self.tuning, dt_s)
        else {
            tracing::warn!(
                node = self.node_id,
                input_mode = ?self.input_mode,
                "input mode not emulated (PASSTHROUGH, POS_FILTER, VEL_RAMP and INACTIVE are)"
            );
            self.disarm(AxisFault::InvalidInputMode);
            return;
        };
        let sensors = self.plant.sensors();
        let output = self.controller.update(
            self.control_mode,
            &setpoints,
            &self.tuning,
            self.kt_nm_per_a,
            self.pos_turn(&sensors),
            turn_from_rad(sensors.motor_vel_rad_s),
            dt_s,
        );
        if output.overspeed {
            self.disarm(AxisFault::Overspeed);
            return;
        }
        self.torque_target_nm = output.torque_nm;
        self.plant
            .set_current_command_a(output.torque_nm / self.kt_nm_per_a);
    }

    fn poll(&mut self, out: &mut Vec<Frame>) {
        let now_s = self.plant.time_s();
        if let Some(until_s) = self.rebooting_until_s {
            if now_s + 1e-9 < until_s {
                return;
            }
            self.finish_reboot(now_s);
        }
        self.update_calibration(now_s);
        if self.watchdog.enabled
            && self.state == AxisState::ClosedLoopControl
            && now_s - self.last_feed_s > f64::from(self.watchdog.timeout_s)
        {
            self.disarm(AxisFault::Watchdog);
        }
        let mut due = std::mem::take(&mut self.due);
        due.clear();
        self.cyclic.due(now_s, &mut due);
        if !due.is_empty() {
            let sensors = self.plant.sensors();
            for cmd in &due {
                if let Some(message) = self.message_for(*cmd, &sensors) {
                    self.send(&message, out);
                }
            }
        }
        self.due = due;
    }

    fn answer(&mut self, cmd: CmdId, out: &mut Vec<Frame>) {
        let sensors = self.plant.sensors();
        match self.message_for(cmd, &sensors) {
            Some(message) => self.send(&message, out),
            None => tracing::debug!(
                node = self.node_id,
                ?cmd,
                "request for a message the axis does not send"
            ),
        }
    }

    fn send(&mut self, message: &Message, out: &mut Vec<Frame>) {
        match odrive::encode(self.profile, self.node_id, message) {
            Ok(frame) => out.push(frame),
            Err(err) => tracing::warn!(node = self.node_id, ?message, "cannot encode: {err}"),
        }
    }

    /// The message the axis sends under `cmd` (a Get_* reply or a cyclic message).
    fn message_for(&self, cmd: CmdId, s: &Sensors) -> Option<Message> {
        let v06 = self.profile == Profile::Fw06;
        let pos_turn = self.pos_turn(s);
        let vel_turn_s = turn_from_rad(s.motor_vel_rad_s);
        let f32_of = |x: f64| x as f32;
        Some(match cmd {
            CmdId::Heartbeat => Message::Heartbeat(self.heartbeat()),
            CmdId::GetVersion => {
                Message::Version(Version::released(FIRMWARE_VERSION, HARDWARE_VERSION))
            }
            CmdId::GetError if v06 => Message::Error {
                active_errors: self.errors.v06(),
                disarm_reason: self.disarm_reason.v06(),
            },
            CmdId::GetError => Message::MotorError(self.errors.v05_motor_error()),
            CmdId::Address if v06 => Message::Address {
                node_id: self.node_id,
                serial_number: SERIAL_NUMBER,
            },
            CmdId::RxSdo if !v06 => Message::EncoderError(0),
            CmdId::TxSdo if !v06 => Message::SensorlessError(0),
            CmdId::GetEncoderEstimates => Message::EncoderEstimates {
                pos_turn: f32_of(pos_turn),
                vel_turn_s: f32_of(vel_turn_s),
            },
            CmdId::GetEncoderCount => {
                let shadow = (pos_turn * self.encoder_cpr)
                    .round()
                    .clamp(i32::MIN.into(), i32::MAX.into()) as i32;
                Message::EncoderCount {
                    shadow,
                    in_cpr: shadow.rem_euclid(self.encoder_cpr as i32),
                }
            }
            CmdId::GetIq => Message::Iq {
                setpoint_a: f32_of(s.iq_setpoint_a),
                measured_a: f32_of(s.iq_measured_a),
            },
            CmdId::GetTemperature if v06 => Message::Temperature {
                fet_c: f32_of(s.fet_temperature_c),
                motor_c: f32_of(s.motor_temperature_c),
            },
            CmdId::GetTemperature => Message::SensorlessEstimates {
                pos_turn: f32_of(pos_turn),
                vel_turn_s: f32_of(vel_turn_s),
            },
            CmdId::GetBusVoltageCurrent => Message::BusVoltageCurrent {
                voltage_v: f32_of(s.bus_voltage_v),
                current_a: f32_of(s.bus_current_a),
            },
            CmdId::GetTorques if v06 => Message::Torques {
                target_nm: f32_of(self.torque_target_nm),
                estimate_nm: f32_of(self.kt_nm_per_a * s.iq_measured_a),
            },
            CmdId::GetPowers if v06 => Message::Powers {
                electrical_w: f32_of(s.bus_voltage_v * s.bus_current_a),
                mechanical_w: f32_of(self.kt_nm_per_a * s.iq_measured_a * s.motor_vel_rad_s),
            },
            CmdId::GetPowers => Message::ControllerError(self.errors.v05_controller_error()),
            _ => return None,
        })
    }

    fn heartbeat(&self) -> Heartbeat {
        let mut heartbeat = Heartbeat::new(self.state);
        heartbeat.axis_error = self.errors.axis_error(self.profile);
        heartbeat.trajectory_done = true;
        match self.profile {
            Profile::Fw06 => heartbeat.procedure_result = self.procedure_result,
            Profile::Fw05 => {
                heartbeat.motor_error_flag = self.errors.v05_motor_error() != 0;
                heartbeat.controller_error_flag = self.errors.v05_controller_error() != 0;
            }
        }
        heartbeat
    }
}

/// The watchdog as the configuration sets it up at boot.
fn watchdog_from(config: &NodeConfig) -> WatchdogSettings {
    WatchdogSettings {
        timeout_s: config.watchdog_timeout_s as f32,
        enabled: config.watchdog_timeout_s > 0.0,
    }
}

/// The node id a standard CANSimple id addresses.
fn addressed_node(frame: &Frame) -> Option<u8> {
    frame.id().as_standard().map(|raw| (raw >> 5) as u8)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::node_config::ControllerConfig;
    use crate::plant::PlantConfig;

    #[test]
    fn the_cascade_acts_on_the_pll_velocity_not_the_true_one() {
        // A slow estimate (5 Hz) lags far behind a pushed joint.
        let mut plant = PlantConfig::default();
        plant.sensors.velocity_filter_bandwidth_hz = 5.0;
        let config = NodeConfig {
            controller: ControllerConfig {
                vel_integrator_gain_nm_per_turn: 0.0,
                ..ControllerConfig::default()
            },
            ..NodeConfig::default()
        };
        let plant = DrivenJoint::single(plant, 1).unwrap();
        let mut axis = OdriveNode::new(1, Profile::Fw06, plant, config).unwrap();
        let mut out = Vec::new();
        for message in [
            Message::SetControllerMode {
                control_mode: ControlMode::VelocityControl,
                input_mode: InputMode::Passthrough,
            },
            Message::SetAxisState(AxisState::ClosedLoopControl),
        ] {
            let frame = odrive::encode(Profile::Fw06, 1, &message).unwrap();
            axis.handle_frame(&frame, 0.0, &mut out);
        }
        axis.plant_mut()
            .single_mut()
            .unwrap()
            .set_external_torque_nm(40.0);
        let mut apart = 0.0f64;
        for _ in 0..40 {
            // Up to a controller instant, then the update there.
            axis.advance(0.005, &mut out);
            let sensors = axis.plant().sensors();
            let true_motor_turn_s = turn_from_rad(50.0 * axis.plant().truth().theta_dot_rad_s);
            axis.advance(1e-9, &mut out);
            let pll_turn_s = turn_from_rad(sensors.motor_vel_rad_s);
            let vel_gain = 1.0 / 6.0;
            let from_pll = (-vel_gain * pll_turn_s).clamp(-2.0, 2.0);
            assert!(
                (axis.torque_target_nm - from_pll).abs() < 1e-9,
                "{} vs {from_pll}",
                axis.torque_target_nm
            );
            apart = apart.max((from_pll - (-vel_gain * true_motor_turn_s).clamp(-2.0, 2.0)).abs());
        }
        assert!(
            apart > 0.1,
            "the estimate never lagged: {apart} N·m apart at most"
        );
    }
}
