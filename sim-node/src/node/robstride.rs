//! One emulated RobStride motor (RS00–RS06, EL05) or Xiaomi CyberGear with the plant behind
//! it: the private protocol, classic CAN with 29-bit ids
//! ([`canjoint_protocol::robstride::node`]). Sans-IO like [`crate::node::mit::MitNode`].
//!
//! - **Frames.** A frame is for the motor if its id is extended and its bits 0–7 are the
//!   motor's id. Get-id (type 0) is answered with the motor id and a 64-bit UID (the bytes
//!   `52 53 <id> 00 00 00 00 01`); enable (3), stop (4; data byte 0 = 1 also clears the
//!   faults), set zero (6), operation control (1), parameter writes (18) and save (22,
//!   RobStride only) with feedback (type 2); parameter reads (17) with their value, or status
//!   1 for a parameter the model lacks. Replies go to the host id the frame names (operation
//!   control names none: the last host seen, `[node.robstride] host_id` at first). Other
//!   types (set CAN id, baud rate, active report, protocol; a CyberGear's type 22, its baud
//!   rate) are counted as frames the motor cannot use, and not answered.
//! - **Units.** Like an MIT actuator the motor reports its output shaft after its internal
//!   gear: position, velocity and torque are the plant's link-side q (from the zero set with
//!   type 6), q̇ and `η·N·K_t·i_q`, in rad, rad/s and N·m, scaled to the model's ranges
//!   (`[node] model`, default `rs-03`; the CyberGear's own). The temperature is the motor's.
//! - **Modes.** Reset (disabled, no current) until enabled, then run. `run_mode` 0 (operation
//!   control, the power-on mode): `τ = kp·(p − q) + kd·(v − q̇) + τ_ff`, within
//!   `limit_torque`, becomes `i_q = τ/(η·N·K_t)`; `run_mode` 3 (current): `i_q = iq_ref`
//!   within `limit_cur`. Both at [`LOOP_RATE_HZ`] (the manuals give no rate). The position
//!   and velocity modes (1, 2, 5) are not emulated: writing them is ignored, with a warning,
//!   and `run_mode` reads back unchanged.
//! - **Parameters.** Every parameter of the manuals' type-17/18 list that the model has can
//!   be read; `mechPos`, `iqf`, `mechVel` and `VBUS` are measured; the others hold what was
//!   written. Those that act are `run_mode`, `iq_ref`, `limit_torque`, `limit_cur` and
//!   `canTimeout`; the rest (gains and references of the modes not emulated) are stored only.
//!   Save keeps the present values over a reboot; without it a reboot restores the saved ones.
//! - **CAN timeout.** With `canTimeout` (0x7028, 50 µs per step; a CyberGear's `CAN_TIMEOUT`
//!   from `[node.robstride] can_timeout_s`) above 0, a running motor that receives no frame
//!   for that long enters reset mode (disabled): the next feedback shows it.
//! - **Faults.** An injected drive error puts the motor in reset mode with its feedback fault
//!   bit set (under-voltage, over-current, over-temperature; an over-voltage has no feedback
//!   bit) and sends one fault report (type 21) with its fault word; enable is refused until a
//!   stop with fault clearing.
//! - A reboot resets the motor and keeps it silent for `reboot_delay_s`.

use std::collections::BTreeMap;

use canjoint_protocol::Frame;
use canjoint_protocol::mit::MitRanges;
use canjoint_protocol::robstride::node::{
    HostFrame, Request, decode_request, encode_fault_report, encode_feedback, encode_get_id_reply,
    encode_read_reply, write_value,
};
use canjoint_protocol::robstride::{
    CAN_TIMEOUT_STEP_S, Control, FaultReport, Feedback, FeedbackFaults, Model, MotorMode, PARAMS,
    Param, ParamValue, ReportFaults, RunMode,
};

use super::loop_clock::{ClockedDrive, LoopClock};
use crate::faults::DriveErrorKind;
use crate::node_config::{NodeConfig, SimConfigError};
use crate::plant::DrivenJoint;

/// The rate of the motor's control law, Hz (the manuals do not give one; the plant's default
/// integration rate).
pub const LOOP_RATE_HZ: f64 = 20_000.0;

const RUN_MODE: u16 = 0x7005;
const IQ_REF: u16 = 0x7006;
const LIMIT_TORQUE: u16 = 0x700B;
const LIMIT_SPD: u16 = 0x7017;
const LIMIT_CUR: u16 = 0x7018;
const MECH_POS: u16 = 0x7019;
const IQF: u16 = 0x701A;
const MECH_VEL: u16 = 0x701B;
const VBUS: u16 = 0x701C;
const CAN_TIMEOUT: u16 = 0x7028;

/// Why a RobStride / CyberGear node cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum RobstrideNodeError {
    /// The id is outside 1–127.
    #[error("a RobStride / CyberGear motor id is 1 to 127, not {0}")]
    Id(u8),
    /// The settings are unusable (`[node] model`, `[node.robstride]`).
    #[error(transparent)]
    Config(#[from] SimConfigError),
}

/// One emulated RobStride or CyberGear motor with its plant.
#[derive(Debug)]
pub struct RobstrideNode {
    motor_id: u8,
    model: Model,
    ranges: MitRanges,
    plant: DrivenJoint,
    link_nm_per_a: f64,
    current_max_a: f64,
    reboot_delay_s: f64,
    host_id: u8,
    mode: MotorMode,
    control: Control,
    /// The parameters the host writes, by index: RAM now, and as last saved.
    params: BTreeMap<u16, ParamValue>,
    saved: BTreeMap<u16, ParamValue>,
    /// A CyberGear's CAN timeout (not a parameter there), s.
    cybergear_timeout_s: f64,
    pos_offset_rad: f64,
    error: Option<DriveErrorKind>,
    report_due: bool,
    last_frame_s: f64,
    loop_clock: LoopClock,
    rebooting_until_s: Option<f64>,
    bad_frames: u64,
}

const ZERO_CONTROL: Control = Control {
    pos_rad: 0.0,
    vel_rad_s: 0.0,
    kp: 0.0,
    kd: 0.0,
    torque_ff_nm: 0.0,
};

impl RobstrideNode {
    /// A motor in reset mode with id `motor_id` (1–127): a CyberGear if `cybergear`, else the
    /// RobStride `[node] model`.
    pub fn new(
        motor_id: u8,
        plant: DrivenJoint,
        config: &NodeConfig,
        cybergear: bool,
    ) -> Result<Self, RobstrideNodeError> {
        if !(1..=0x7F).contains(&motor_id) {
            return Err(RobstrideNodeError::Id(motor_id));
        }
        config.validate()?;
        let model = if cybergear {
            Model::CyberGear
        } else {
            config.robstride_model()?
        };
        let ranges = model.ranges();
        let p = plant.params();
        let timeout_steps = (config.robstride.can_timeout_s / CAN_TIMEOUT_STEP_S).round() as u32;
        let params: BTreeMap<u16, ParamValue> = PARAMS
            .iter()
            .filter(|param| param.writable && (param.cybergear || !model.is_cybergear()))
            .map(|param| {
                let value = match param.index {
                    LIMIT_TORQUE => ParamValue::F32(ranges.t_max_nm),
                    LIMIT_CUR => ParamValue::F32(p.current_max_a as f32),
                    LIMIT_SPD => ParamValue::F32(ranges.v_max_rad_s),
                    CAN_TIMEOUT => ParamValue::U32(timeout_steps),
                    _ => zero_of(param),
                };
                (param.index, value)
            })
            .collect();
        Ok(RobstrideNode {
            motor_id,
            model,
            ranges,
            last_frame_s: plant.time_s(),
            link_nm_per_a: p.torque_per_amp_nm_per_a,
            current_max_a: p.current_max_a,
            plant,
            reboot_delay_s: config.reboot_delay_s,
            host_id: config.robstride.host_id,
            mode: MotorMode::Reset,
            control: ZERO_CONTROL,
            saved: params.clone(),
            params,
            cybergear_timeout_s: config.robstride.can_timeout_s,
            pos_offset_rad: 0.0,
            error: None,
            report_due: false,
            loop_clock: LoopClock::new(LOOP_RATE_HZ),
            rebooting_until_s: None,
            bad_frames: 0,
        })
    }

    /// The motor id.
    pub fn motor_id(&self) -> u8 {
        self.motor_id
    }

    /// The model.
    pub fn model(&self) -> Model {
        self.model
    }

    /// Reset or run.
    pub fn mode(&self) -> MotorMode {
        self.mode
    }

    /// Frames addressed to the motor that it could not use.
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

    /// The control law's period, s.
    pub fn loop_period_s(&self) -> f64 {
        self.loop_clock.period_s()
    }

    fn f32_param(&self, index: u16) -> f64 {
        match self.params.get(&index) {
            Some(ParamValue::F32(v)) => f64::from(*v),
            _ => 0.0,
        }
    }

    fn run_mode(&self) -> u8 {
        match self.params.get(&RUN_MODE) {
            Some(ParamValue::U8(v)) => *v,
            _ => 0,
        }
    }

    /// The CAN timeout in force, s (0: off).
    fn can_timeout_s(&self) -> f64 {
        if self.model.is_cybergear() {
            return self.cybergear_timeout_s;
        }
        match self.params.get(&CAN_TIMEOUT) {
            Some(ParamValue::U32(steps)) => f64::from(*steps) * CAN_TIMEOUT_STEP_S,
            _ => 0.0,
        }
    }

    /// Handles a frame that arrived at `now_s`; replies go to `out`.
    pub fn handle_frame(&mut self, frame: &Frame, now_s: f64, out: &mut Vec<Frame>) {
        let id = frame.id();
        if !id.is_extended() || id.raw() as u8 != self.motor_id || self.rebooting_until_s.is_some()
        {
            return;
        }
        let HostFrame {
            host_id, request, ..
        } = match decode_request(frame, &self.ranges) {
            Ok(decoded) => decoded,
            Err(err) => return self.count_bad(&err.to_string()),
        };
        self.last_frame_s = now_s;
        if let Some(host_id) = host_id {
            self.host_id = host_id;
        }
        match request {
            Request::GetId => {
                let uid = [0x52, 0x53, self.motor_id, 0, 0, 0, 0, 1];
                self.send(out, encode_get_id_reply(self.motor_id, uid));
                return;
            }
            Request::ReadParam { index } => {
                let value = self.read_param(index);
                self.send(
                    out,
                    encode_read_reply(self.motor_id, self.host_id, index, value),
                );
                return;
            }
            Request::Control(control) => self.control = control,
            Request::Enable if self.error.is_some() => {
                tracing::warn!(motor = self.motor_id, "enable refused: a fault is latched");
            }
            Request::Enable => self.mode = MotorMode::Run,
            Request::Stop { clear_faults } => {
                self.mode = MotorMode::Reset;
                if clear_faults {
                    self.error = None;
                }
            }
            Request::SetZero => self.pos_offset_rad += self.position_rad(),
            Request::WriteParam { index, value } => self.write_param(index, value),
            Request::Save if !self.model.is_cybergear() => self.saved = self.params.clone(),
            Request::Save | Request::Other { .. } => {
                return self.count_bad("a frame type the emulated motor does not take");
            }
        }
        let feedback = self.feedback();
        self.send(out, encode_feedback(&feedback, &self.ranges));
    }

    fn count_bad(&mut self, reason: &str) {
        self.bad_frames += 1;
        tracing::warn!(motor = self.motor_id, "unusable RobStride frame: {reason}");
    }

    fn send(&self, out: &mut Vec<Frame>, frame: Result<Frame, canjoint_protocol::ProtocolError>) {
        match frame {
            Ok(frame) => out.push(frame),
            Err(err) => tracing::warn!(motor = self.motor_id, "cannot encode a reply: {err}"),
        }
    }

    /// The parameter at `index` on this model, if it has it.
    fn param(&self, index: u16) -> Option<Param> {
        Param::at(index).filter(|p| p.cybergear || !self.model.is_cybergear())
    }

    fn read_param(&self, index: u16) -> Option<ParamValue> {
        self.param(index)?;
        let s = self.plant.sensors();
        let measured = match index {
            MECH_POS => self.position_rad(),
            IQF => s.iq_measured_a,
            MECH_VEL => s.link_vel_rad_s,
            VBUS => s.bus_voltage_v,
            _ => return self.params.get(&index).copied(),
        };
        Some(ParamValue::F32(measured as f32))
    }

    fn write_param(&mut self, index: u16, bytes: [u8; 4]) {
        let Some(param) = self.param(index).filter(|p| p.writable) else {
            tracing::warn!(
                motor = self.motor_id,
                index,
                "write to a parameter the motor lacks or measures: ignored"
            );
            return;
        };
        let value = write_value(param.kind, bytes);
        if index == RUN_MODE
            && !matches!(value, ParamValue::U8(m) if m == RunMode::Operation as u8 || m == RunMode::Current as u8)
        {
            tracing::warn!(
                motor = self.motor_id,
                ?value,
                "run_mode: only operation control (0) and current (3) are emulated: ignored"
            );
            return;
        }
        self.params.insert(index, value);
    }

    fn position_rad(&self) -> f64 {
        self.plant.sensors().link_pos_rad - self.pos_offset_rad
    }

    fn feedback(&self) -> Feedback {
        let s = self.plant.sensors();
        Feedback {
            motor_id: self.motor_id,
            host_id: self.host_id,
            faults: self.error.map_or(FeedbackFaults::empty(), feedback_bits),
            mode: self.mode,
            pos_rad: self.position_rad() as f32,
            vel_rad_s: s.link_vel_rad_s as f32,
            torque_nm: (self.link_nm_per_a * s.iq_measured_a) as f32,
            temperature_c: s.motor_temperature_c as f32,
        }
    }

    /// Advances the motor and its plant by `dt_s`: the control law at each of its instants;
    /// a fault report raised since goes to `out`.
    pub fn advance(&mut self, dt_s: f64, out: &mut Vec<Frame>) {
        if std::mem::take(&mut self.report_due) {
            if let Some(kind) = self.error {
                let report = FaultReport {
                    motor_id: self.motor_id,
                    host_id: self.host_id,
                    faults: report_bits(kind),
                    warnings: 0,
                };
                self.send(out, encode_fault_report(&report));
            }
        }
        self.run_loop_for(dt_s);
    }

    fn control_law(&mut self) {
        let now_s = self.plant.time_s();
        let timeout_s = self.can_timeout_s();
        if self.mode == MotorMode::Run && timeout_s > 0.0 && now_s - self.last_frame_s > timeout_s {
            tracing::warn!(
                motor = self.motor_id,
                t_s = now_s,
                "CAN timeout: reset mode"
            );
            self.mode = MotorMode::Reset;
        }
        if self.mode != MotorMode::Run || self.error.is_some() || self.rebooting_until_s.is_some() {
            self.plant.set_current_command_a(0.0);
            return;
        }
        let current_a = if self.run_mode() == RunMode::Current as u8 {
            let limit_a = self.f32_param(LIMIT_CUR).abs();
            self.f32_param(IQ_REF).clamp(-limit_a, limit_a)
        } else {
            let s = self.plant.sensors();
            let c = &self.control;
            let torque_nm = f64::from(c.kp) * (f64::from(c.pos_rad) - self.position_rad())
                + f64::from(c.kd) * (f64::from(c.vel_rad_s) - s.link_vel_rad_s)
                + f64::from(c.torque_ff_nm);
            let limit_nm = self.f32_param(LIMIT_TORQUE).abs();
            torque_nm.clamp(-limit_nm, limit_nm) / self.link_nm_per_a
        };
        let current_a = if current_a.is_finite() {
            current_a.clamp(-self.current_max_a, self.current_max_a)
        } else {
            0.0
        };
        self.plant.set_current_command_a(current_a);
    }

    /// Raises a drive error: reset mode, a fault report at the next step, enable refused until
    /// a stop clears it.
    pub fn raise_drive_error(&mut self, kind: DriveErrorKind) {
        self.error = Some(kind);
        self.mode = MotorMode::Reset;
        self.report_due = true;
        self.plant.set_current_command_a(0.0);
    }

    /// Reboots: reset mode, the saved parameters back, silent for the reboot delay.
    pub fn reboot(&mut self) {
        self.mode = MotorMode::Reset;
        self.control = ZERO_CONTROL;
        self.params = self.saved.clone();
        self.error = None;
        self.plant.set_current_command_a(0.0);
        self.rebooting_until_s = Some(self.plant.time_s() + self.reboot_delay_s);
    }
}

/// A parameter's zero.
fn zero_of(param: &Param) -> ParamValue {
    use canjoint_protocol::robstride::ParamType;
    match param.kind {
        ParamType::U8 => ParamValue::U8(0),
        ParamType::I16 => ParamValue::I16(0),
        ParamType::U16 => ParamValue::U16(0),
        ParamType::U32 => ParamValue::U32(0),
        ParamType::F32 => ParamValue::F32(0.0),
    }
}

/// The feedback frame's fault bits of a drive error.
fn feedback_bits(kind: DriveErrorKind) -> FeedbackFaults {
    match kind {
        DriveErrorKind::UnderVoltage => FeedbackFaults::UNDER_VOLTAGE,
        DriveErrorKind::OverCurrent => FeedbackFaults::OVER_CURRENT,
        DriveErrorKind::MotorOverTemp | DriveErrorKind::FetOverTemp => {
            FeedbackFaults::OVER_TEMPERATURE
        }
        DriveErrorKind::OverVoltage => FeedbackFaults::empty(),
    }
}

/// The fault report's word of a drive error.
fn report_bits(kind: DriveErrorKind) -> ReportFaults {
    match kind {
        DriveErrorKind::UnderVoltage => ReportFaults::UNDER_VOLTAGE,
        DriveErrorKind::OverVoltage => ReportFaults::OVER_VOLTAGE,
        DriveErrorKind::OverCurrent => ReportFaults::PHASE_A_OVER_CURRENT,
        DriveErrorKind::MotorOverTemp | DriveErrorKind::FetOverTemp => {
            ReportFaults::OVER_TEMPERATURE
        }
    }
}

impl ClockedDrive for RobstrideNode {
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
