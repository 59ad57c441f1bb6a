//! `calibrate`: runs an ODrive calibration procedure (by default FULL_CALIBRATION_SEQUENCE)
//! and follows it to its end. Sans-IO: the request out, received frames in, each new phase
//! as it starts, a report at the end.
//!
//! The drive reports each phase as its axis state in the heartbeat (the full sequence is
//! MOTOR_CALIBRATION, then ENCODER_OFFSET_CALIBRATION) and is back in IDLE when it is done.
//! Heartbeats carry no sequence number, so an IDLE heartbeat counts only once a calibration
//! phase has been seen, or from the second heartbeat after the request (the first may have
//! left the drive before the request reached it): a drive that stays IDLE did not start.
//! fw 0.6 names the outcome in the heartbeat's procedure result; fw 0.5 has none, and a
//! failed motor calibration shows as MOTOR_FAILED, whose motor error word is then asked for
//! (`Get_Motor_Error`).
//!
//! ```
//! use canjoint_gateway::session::DriveCalibration;
//! use canjoint_protocol::odrive::{self, AxisState, Heartbeat, Message, Profile};
//!
//! let heartbeat = |state| {
//!     let hb = Message::Heartbeat(Heartbeat::new(state));
//!     odrive::encode(Profile::Fw06, 1, &hb).unwrap()
//! };
//! let full = AxisState::FullCalibrationSequence;
//! let mut calibration = DriveCalibration::new(Profile::Fw06, 1, full).unwrap();
//! let request = calibration.request(0.0).unwrap();
//! assert_eq!((request.id().raw(), request.payload()[0]), (1 << 5 | 0x07, 3));
//! assert_eq!(
//!     calibration.on_frame(&heartbeat(AxisState::MotorCalibration), 0.1),
//!     Some(AxisState::MotorCalibration)
//! );
//! calibration.on_frame(&heartbeat(AxisState::EncoderOffsetCalibration), 1.1);
//! calibration.on_frame(&heartbeat(AxisState::Idle), 3.1);
//! let report = calibration.outcome().unwrap();
//! assert!(report.succeeded);
//! assert_eq!(report.phases.len(), 2);
//! ```

use canjoint_protocol::odrive::{
    self, AxisErrorV05, AxisState, Body, CmdId, Heartbeat, Message, ProcedureResult, Profile,
    axis_error_names, motor_error_names_v05,
};
use canjoint_protocol::{Frame, ProtocolError};
use serde::Serialize;

/// Heartbeats after the request before an IDLE one says the drive did not start.
const HEARTBEATS_BEFORE_IDLE_COUNTS: u32 = 2;
/// Heartbeats after the end that the fw 0.5 motor error word may take to come.
const HEARTBEATS_FOR_MOTOR_ERROR: u32 = 2;

/// The axis states that are calibration procedures in `profile`.
pub fn calibration_states(profile: Profile) -> Vec<AxisState> {
    let mut states = vec![
        AxisState::FullCalibrationSequence,
        AxisState::MotorCalibration,
        AxisState::EncoderOffsetCalibration,
        AxisState::EncoderIndexSearch,
        AxisState::EncoderDirFind,
        AxisState::EncoderHallPolarityCalibration,
        AxisState::EncoderHallPhaseCalibration,
    ];
    if profile == Profile::Fw06 {
        states.push(AxisState::AnticoggingCalibration);
    }
    states
}

/// A state asked for as a calibration that is none.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{state} is no calibration procedure of {profile} (one of: {allowed})")]
pub struct NotACalibration {
    state: AxisState,
    profile: Profile,
    allowed: String,
}

/// One phase of a procedure, as the drive reported it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CalibrationPhase {
    /// Its axis state.
    pub state: String,
    /// When it was first reported, s after the request.
    pub from_s: f64,
}

/// How a calibration ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CalibrationReport {
    /// Node id.
    pub node: u8,
    /// The requested procedure.
    pub procedure: String,
    /// The procedure ran and ended without an error.
    pub succeeded: bool,
    /// From the request to the first heartbeat at its end, s.
    pub duration_s: f64,
    /// The phases the drive went through.
    pub phases: Vec<CalibrationPhase>,
    /// fw 0.6: the procedure result at the end.
    pub procedure_result: Option<String>,
    /// Active axis errors at the end.
    pub errors: Vec<String>,
    /// fw 0.5: the motor error word's names, where the axis reported MOTOR_FAILED.
    pub motor_errors: Vec<String>,
    /// The axis state at the end.
    pub axis_state: String,
    /// Why it did not succeed.
    pub reason: Option<String>,
}

/// One drive's calibration, from the request to its end.
#[derive(Debug, Clone)]
pub struct DriveCalibration {
    profile: Profile,
    node_id: u8,
    procedure: AxisState,
    requested_at_s: Option<f64>,
    heartbeats: u32,
    phases: Vec<(AxisState, f64)>,
    end: Option<(Heartbeat, f64)>,
    heartbeats_after_end: u32,
    motor_error_asked: bool,
    motor_error: Option<u64>,
}

impl DriveCalibration {
    /// A calibration of `node_id` with `procedure`, which must be one of
    /// [`calibration_states`].
    pub fn new(
        profile: Profile,
        node_id: u8,
        procedure: AxisState,
    ) -> Result<Self, NotACalibration> {
        let allowed = calibration_states(profile);
        if !allowed.contains(&procedure) {
            return Err(NotACalibration {
                state: procedure,
                profile,
                allowed: allowed
                    .iter()
                    .map(ToString::to_string)
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        }
        Ok(DriveCalibration {
            profile,
            node_id,
            procedure,
            requested_at_s: None,
            heartbeats: 0,
            phases: Vec::new(),
            end: None,
            heartbeats_after_end: 0,
            motor_error_asked: false,
            motor_error: None,
        })
    }

    /// The `Set_Axis_State` request to send at `now_s` (bus time); heartbeats from here on count.
    pub fn request(&mut self, now_s: f64) -> Result<Frame, ProtocolError> {
        self.requested_at_s = Some(now_s);
        self.set_state(self.procedure)
    }

    /// The request that ends the procedure (IDLE): for Ctrl-C and time-outs.
    pub fn abort_frame(&self) -> Result<Frame, ProtocolError> {
        self.set_state(AxisState::Idle)
    }

    fn set_state(&self, state: AxisState) -> Result<Frame, ProtocolError> {
        odrive::encode(self.profile, self.node_id, &Message::SetAxisState(state))
    }

    /// Takes one frame received at `t_s`; returns the phase it shows the drive entering.
    pub fn on_frame(&mut self, frame: &Frame, t_s: f64) -> Option<AxisState> {
        let requested_at_s = self.requested_at_s?;
        let decoded = odrive::decode(self.profile, frame).ok()?;
        if decoded.node_id != self.node_id {
            return None;
        }
        let Body::Message(message) = decoded.body else {
            return None;
        };
        let hb = match message {
            Message::MotorError(raw) => {
                self.motor_error = Some(raw);
                return None;
            }
            Message::Heartbeat(hb) => hb,
            _ => return None,
        };
        self.heartbeats += 1;
        if self.end.is_some() {
            self.heartbeats_after_end += 1;
            return None;
        }
        let state = hb.axis_state;
        if calibration_states(self.profile).contains(&state) {
            if self.phases.last().is_some_and(|(s, _)| *s == state) {
                return None;
            }
            self.phases.push((state, t_s - requested_at_s));
            return Some(state);
        }
        if !self.phases.is_empty() || self.heartbeats >= HEARTBEATS_BEFORE_IDLE_COUNTS {
            self.end = Some((hb, t_s - requested_at_s));
        }
        None
    }

    /// The next frame to send, if one is due: fw 0.5's `Get_Motor_Error` request once the
    /// procedure ended with MOTOR_FAILED.
    pub fn follow_up(&mut self, bus_carries_rtr: bool) -> Option<Result<Frame, ProtocolError>> {
        if !self.needs_motor_error() || self.motor_error_asked {
            return None;
        }
        self.motor_error_asked = true;
        let (profile, node) = (self.profile, self.node_id);
        Some(if bus_carries_rtr {
            odrive::request(profile, node, CmdId::GetError)
        } else {
            odrive::request_empty_data(profile, node, CmdId::GetError)
        })
    }

    /// Whether the end is fw 0.5's MOTOR_FAILED, whose motor error word names the cause.
    fn needs_motor_error(&self) -> bool {
        let Some((hb, _)) = &self.end else {
            return false;
        };
        self.profile == Profile::Fw05
            && (hb.motor_error_flag
                || AxisErrorV05::from_bits_retain(hb.axis_error)
                    .contains(AxisErrorV05::MOTOR_FAILED))
    }

    /// The phase the drive is in, if it reported one.
    pub fn phase(&self) -> Option<AxisState> {
        self.phases.last().map(|(s, _)| *s)
    }

    /// The outcome, once the drive is back (and fw 0.5's motor error word came, or had its
    /// time).
    pub fn outcome(&self) -> Option<CalibrationReport> {
        let (hb, end_s) = self.end.as_ref()?;
        let waiting_for_motor_error = self.needs_motor_error()
            && self.motor_error.is_none()
            && (!self.motor_error_asked || self.heartbeats_after_end < HEARTBEATS_FOR_MOTOR_ERROR);
        if waiting_for_motor_error {
            return None;
        }
        let errors: Vec<String> = axis_error_names(self.profile, hb.axis_error)
            .into_iter()
            .map(str::to_owned)
            .collect();
        let motor_errors = self
            .motor_error
            .map(motor_error_names_v05)
            .unwrap_or_default();
        let procedure_result =
            (self.profile == Profile::Fw06).then(|| hb.procedure_result.to_string());
        let result_ok =
            self.profile == Profile::Fw05 || hb.procedure_result == ProcedureResult::Success;
        let reason = if self.phases.is_empty() {
            Some(format!(
                "the drive did not start {}: it stayed {}{}",
                self.procedure,
                hb.axis_state,
                self.findings(&procedure_result, &errors, &motor_errors)
            ))
        } else if hb.axis_state != AxisState::Idle {
            Some(format!(
                "the drive went to {} instead of IDLE",
                hb.axis_state
            ))
        } else if !result_ok || !errors.is_empty() {
            Some(format!(
                "it failed in {}{}",
                self.phases.last().map_or(self.procedure, |(s, _)| *s),
                self.findings(&procedure_result, &errors, &motor_errors)
            ))
        } else {
            None
        };
        Some(CalibrationReport {
            node: self.node_id,
            procedure: self.procedure.to_string(),
            succeeded: reason.is_none(),
            duration_s: *end_s,
            phases: self
                .phases
                .iter()
                .map(|(state, from_s)| CalibrationPhase {
                    state: state.to_string(),
                    from_s: *from_s,
                })
                .collect(),
            procedure_result,
            errors,
            motor_errors,
            axis_state: hb.axis_state.to_string(),
            reason,
        })
    }

    fn findings(
        &self,
        procedure_result: &Option<String>,
        errors: &[String],
        motor_errors: &[String],
    ) -> String {
        let mut text = String::new();
        if let Some(result) = procedure_result {
            text += &format!(", procedure result {result}");
        }
        if !errors.is_empty() {
            text += &format!(", errors {}", errors.join(", "));
        }
        if !motor_errors.is_empty() {
            text += &format!(" (motor error {})", motor_errors.join(", "));
        }
        text
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn heartbeat(profile: Profile, hb: Heartbeat) -> Frame {
        odrive::encode(profile, 4, &Message::Heartbeat(hb)).unwrap()
    }

    fn in_state(state: AxisState) -> Heartbeat {
        Heartbeat::new(state)
    }

    #[test]
    fn only_calibration_states_are_calibrations() {
        assert!(DriveCalibration::new(Profile::Fw06, 4, AxisState::ClosedLoopControl).is_err());
        let err = DriveCalibration::new(Profile::Fw05, 4, AxisState::AnticoggingCalibration)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("ANTICOGGING_CALIBRATION") && err.contains("MOTOR_CALIBRATION"),
            "{err}"
        );
        assert!(DriveCalibration::new(Profile::Fw06, 4, AxisState::AnticoggingCalibration).is_ok());
    }

    #[test]
    fn an_idle_heartbeat_right_after_the_request_does_not_end_it() {
        let mut c = DriveCalibration::new(Profile::Fw06, 4, AxisState::MotorCalibration).unwrap();
        c.request(1.0).unwrap();
        c.on_frame(&heartbeat(Profile::Fw06, in_state(AxisState::Idle)), 1.05);
        assert!(
            c.outcome().is_none(),
            "that heartbeat may predate the request"
        );
        c.on_frame(
            &heartbeat(Profile::Fw06, in_state(AxisState::MotorCalibration)),
            1.15,
        );
        assert_eq!(c.phase(), Some(AxisState::MotorCalibration));
        c.on_frame(&heartbeat(Profile::Fw06, in_state(AxisState::Idle)), 2.25);
        let report = c.outcome().unwrap();
        assert!(report.succeeded, "{report:?}");
        assert!((report.duration_s - 1.25).abs() < 1e-9);
        assert!((report.phases[0].from_s - 0.15).abs() < 1e-9);
    }

    #[test]
    fn a_drive_that_stays_idle_did_not_start() {
        let mut c =
            DriveCalibration::new(Profile::Fw06, 4, AxisState::FullCalibrationSequence).unwrap();
        c.request(0.0).unwrap();
        let refused = Heartbeat {
            procedure_result: ProcedureResult::Disarmed,
            ..in_state(AxisState::Idle)
        };
        for t_s in [0.1, 0.2] {
            c.on_frame(&heartbeat(Profile::Fw06, refused), t_s);
        }
        let report = c.outcome().unwrap();
        assert!(!report.succeeded);
        let reason = report.reason.unwrap();
        assert!(
            reason.contains("did not start") && reason.contains("DISARMED"),
            "{reason}"
        );
    }

    #[test]
    fn a_fw_0_6_failure_is_named_by_its_procedure_result() {
        let mut c =
            DriveCalibration::new(Profile::Fw06, 4, AxisState::FullCalibrationSequence).unwrap();
        c.request(0.0).unwrap();
        c.on_frame(
            &heartbeat(Profile::Fw06, in_state(AxisState::MotorCalibration)),
            0.1,
        );
        let failed = Heartbeat {
            axis_error: 0x4000_0000,
            procedure_result: ProcedureResult::PhaseResistanceOutOfRange,
            ..in_state(AxisState::Idle)
        };
        c.on_frame(&heartbeat(Profile::Fw06, failed), 1.1);
        assert!(
            c.follow_up(true).is_none(),
            "fw 0.6 says it all in the heartbeat"
        );
        let report = c.outcome().unwrap();
        assert!(!report.succeeded);
        assert_eq!(
            report.procedure_result.as_deref(),
            Some("PHASE_RESISTANCE_OUT_OF_RANGE")
        );
        assert_eq!(report.errors, ["CALIBRATION_ERROR"]);
        assert!(
            report
                .reason
                .unwrap()
                .contains("failed in MOTOR_CALIBRATION")
        );
    }

    #[test]
    fn a_fw_0_5_failure_asks_for_the_motor_error() {
        let mut c = DriveCalibration::new(Profile::Fw05, 4, AxisState::MotorCalibration).unwrap();
        c.request(0.0).unwrap();
        c.on_frame(
            &heartbeat(Profile::Fw05, in_state(AxisState::MotorCalibration)),
            0.1,
        );
        let failed = Heartbeat {
            axis_error: AxisErrorV05::MOTOR_FAILED.bits(),
            motor_error_flag: true,
            ..in_state(AxisState::Idle)
        };
        c.on_frame(&heartbeat(Profile::Fw05, failed), 1.1);
        assert!(c.outcome().is_none(), "the motor error is still to come");
        let ask = c.follow_up(false).unwrap().unwrap();
        assert_eq!((ask.id().raw(), ask.dlc()), (4 << 5 | 0x03, 0));
        assert!(c.follow_up(false).is_none(), "asked once");
        let reply = odrive::encode(Profile::Fw05, 4, &Message::MotorError(0x1)).unwrap();
        c.on_frame(&reply, 1.12);
        let report = c.outcome().unwrap();
        assert_eq!(report.errors, ["MOTOR_FAILED"]);
        assert_eq!(report.motor_errors, ["PHASE_RESISTANCE_OUT_OF_RANGE"]);
        assert_eq!(report.procedure_result, None);
        assert!(
            report
                .reason
                .unwrap()
                .contains("PHASE_RESISTANCE_OUT_OF_RANGE")
        );
    }
}
