//! The RobStride private protocol (RS00–RS06, EL05) and Xiaomi CyberGear's, which is the same
//! with fewer frame types and parameters.
//!
//! Classic CAN at 1 Mbit/s with 29-bit ids ([`RsId`]): the communication type in bits 24–28,
//! "data area 2" in bits 8–23 (usually the host id), the target in bits 0–7. Operation
//! control ([`encode_control`], type 1) carries the torque in the id and position, velocity,
//! kp and kd big-endian in the data, scaled to the [`Model`]'s ranges; the drive answers with
//! feedback ([`decode_feedback`], type 2) that carries its fault bits and mode in the id.
//! Parameters go by name ([`Param::named`]; [`encode_read`], [`encode_write`],
//! [`decode_read_reply`]), among them `run_mode`, `iq_ref` for current mode, the limits,
//! `mechPos` / `mechVel`, and `canTimeout`, the drive's watchdog ([`CAN_TIMEOUT_STEP_S`]).
//! The motor's side (what an emulated motor reads and answers) is in [`node`].
//!
//! ```
//! use canjoint_protocol::robstride::{self, Control, Model};
//!
//! let model = Model::from_name("rs-03")?;
//! let command = Control { pos_rad: 0.0, vel_rad_s: 0.0, kp: 0.0, kd: 1.0, torque_ff_nm: 0.0 };
//! let frame = robstride::encode_control(1, &command, &model.ranges())?;
//! assert_eq!(frame.id().raw() >> 24, 1);
//! # Ok::<(), canjoint_protocol::ProtocolError>(())
//! ```

mod frame;
mod model;
pub mod node;
mod param;

pub use frame::{
    Control, FaultReport, Feedback, FeedbackFaults, MotorMode, ReportFaults, RsId,
    decode_fault_report, decode_feedback, decode_get_id_reply, encode_control, encode_enable,
    encode_get_id, encode_save, encode_set_zero, encode_stop, kind,
};
pub use model::{Model, P_MAX_RAD};
pub use param::{
    CAN_TIMEOUT_STEP_S, PARAMS, Param, ParamType, ParamValue, RunMode, decode_read_reply,
    encode_read, encode_write,
};
