//! Host → moteus commands: each writes the mode first (a mode write resets every command
//! register to its default), then the mode's registers, then an optional query.

use super::id::MoteusId;
use super::mode::Mode;
use super::multiplex::{Raw, Resolution, Writer};
use super::register::{Quantity, Register};
use crate::error::ProtocolError;
use crate::fd::FdFlags;
use crate::frame::Frame;

/// Who a command goes to and how.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Addressing {
    /// The device id, 1–0x7F (0x7F: broadcast).
    pub destination: u8,
    /// The host's id (0 by default).
    pub source: u8,
    /// The devices' `can.prefix` (0 by default).
    pub prefix: u16,
    /// Send the data phase at the data bit rate (the moteus library's default; the device
    /// answers with the same flag).
    pub brs: bool,
}

impl Addressing {
    /// Device `destination` from host 0, prefix 0, with BRS.
    pub fn to(destination: u8) -> Self {
        Addressing {
            destination,
            source: 0,
            prefix: 0,
            brs: true,
        }
    }

    /// The id of a command, with the reply bit if it asks for a reply.
    pub fn id(&self, reply_requested: bool) -> MoteusId {
        MoteusId {
            source: self.source,
            destination: self.destination,
            reply_requested,
            prefix: self.prefix,
        }
    }
}

/// Which registers a query asks for, and in which type (`None`: not asked for).
///
/// The default is the moteus library's: mode int8; position, velocity and torque f32;
/// voltage, temperature and fault int8 (a 22-byte reply, 24 with padding).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct QueryResolution {
    /// Mode (0x000).
    pub mode: Option<Resolution>,
    /// Position (0x001).
    pub position: Option<Resolution>,
    /// Velocity (0x002).
    pub velocity: Option<Resolution>,
    /// Torque (0x003).
    pub torque: Option<Resolution>,
    /// q current (0x004).
    pub q_current: Option<Resolution>,
    /// d current (0x005).
    pub d_current: Option<Resolution>,
    /// Voltage (0x00D).
    pub voltage: Option<Resolution>,
    /// Temperature (0x00E).
    pub temperature: Option<Resolution>,
    /// Fault (0x00F).
    pub fault: Option<Resolution>,
}

impl Default for QueryResolution {
    fn default() -> Self {
        QueryResolution {
            mode: Some(Resolution::Int8),
            position: Some(Resolution::F32),
            velocity: Some(Resolution::F32),
            torque: Some(Resolution::F32),
            q_current: None,
            d_current: None,
            voltage: Some(Resolution::Int8),
            temperature: Some(Resolution::Int8),
            fault: Some(Resolution::Int8),
        }
    }
}

impl QueryResolution {
    fn write(&self, writer: &mut Writer) -> Result<(), ProtocolError> {
        writer.read_run(
            Register::Mode.number(),
            &[
                self.mode,
                self.position,
                self.velocity,
                self.torque,
                self.q_current,
                self.d_current,
            ],
        )?;
        writer.read_run(
            Register::Voltage.number(),
            &[self.voltage, self.temperature, self.fault],
        )
    }
}

/// The types the position command's registers are sent in (all f32 by default, as the moteus
/// library does; int16 makes a command shorter and coarser).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PositionResolution {
    /// Position command.
    pub position: Resolution,
    /// Velocity command.
    pub velocity: Resolution,
    /// Feedforward torque.
    pub feedforward_torque: Resolution,
    /// kp scale.
    pub kp_scale: Resolution,
    /// kd scale.
    pub kd_scale: Resolution,
    /// Maximum torque.
    pub maximum_torque: Resolution,
    /// Watchdog timeout.
    pub watchdog_timeout: Resolution,
}

impl PositionResolution {
    /// Every register in `resolution`.
    pub fn all(resolution: Resolution) -> Self {
        PositionResolution {
            position: resolution,
            velocity: resolution,
            feedforward_torque: resolution,
            kp_scale: resolution,
            kd_scale: resolution,
            maximum_torque: resolution,
            watchdog_timeout: resolution,
        }
    }
}

impl Default for PositionResolution {
    fn default() -> Self {
        Self::all(Resolution::F32)
    }
}

/// A position-mode command: the drive applies
/// `torque = kp·kp_scale·(position − measured) + kd·kd_scale·(velocity − measured) + feedforward`
/// with its configured kp and kd (plus its integral term), limited to `maximum_torque_nm`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionCommand {
    /// Target position, rev; NaN holds the position the drive is at.
    pub position_rev: f32,
    /// Target velocity, rev/s.
    pub velocity_rev_s: f32,
    /// Feedforward torque, N·m.
    pub feedforward_torque_nm: f32,
    /// Scale of the configured kp, ≥ 0.
    pub kp_scale: f32,
    /// Scale of the configured kd, ≥ 0.
    pub kd_scale: f32,
    /// Largest torque, N·m (`None`: the configured limit).
    pub maximum_torque_nm: Option<f32>,
    /// The watchdog timeout this command arms, s (`None`: the drive's
    /// `servo.default_timeout_s`, 0.1 s unless configured). When it runs out the drive enters
    /// [`Mode::Timeout`] and stays there until a stop.
    pub watchdog_timeout_s: Option<f32>,
}

impl PositionCommand {
    /// Pure torque through position mode: NaN position, zero velocity, kp and kd scales 0, so
    /// the drive applies `torque_nm` alone (within its torque limit) and its watchdog stays
    /// armed (current mode has none).
    pub fn torque(torque_nm: f32, watchdog_timeout_s: Option<f32>) -> Self {
        PositionCommand {
            position_rev: f32::NAN,
            velocity_rev_s: 0.0,
            feedforward_torque_nm: torque_nm,
            kp_scale: 0.0,
            kd_scale: 0.0,
            maximum_torque_nm: None,
            watchdog_timeout_s,
        }
    }
}

/// `value`, refused (naming `field`) if NaN or negative.
fn non_negative(field: &'static str, value: f32) -> Result<f64, ProtocolError> {
    if value.is_nan() {
        return Err(ProtocolError::NotFinite { field, value });
    }
    if value < 0.0 {
        return Err(ProtocolError::ValueOutOfBounds {
            field,
            value: f64::from(value),
            min: 0.0,
            max: f64::INFINITY,
        });
    }
    Ok(f64::from(value))
}

/// `value`, refused (naming `field`) if NaN.
fn number(field: &'static str, value: f32) -> Result<f64, ProtocolError> {
    if value.is_nan() {
        return Err(ProtocolError::NotFinite { field, value });
    }
    Ok(f64::from(value))
}

fn finish(
    addressing: &Addressing,
    mut writer: Writer,
    query: Option<&QueryResolution>,
) -> Result<Frame, ProtocolError> {
    if let Some(query) = query {
        query.write(&mut writer)?;
    }
    let flags = if addressing.brs {
        FdFlags::BRS
    } else {
        FdFlags::empty()
    };
    writer.frame(addressing.id(query.is_some()).can_id()?, flags)
}

fn mode_first(mode: Mode) -> Result<Writer, ProtocolError> {
    let mut writer = Writer::new();
    writer.write_run(Register::Mode.number(), &[Some(Raw::I8(mode.code() as i8))])?;
    Ok(writer)
}

/// A position command, with a query if `query` is given. Fails, naming the field, for an
/// infinite value, a NaN anywhere but the position, a negative kp / kd scale, maximum torque
/// or timeout, or a value its type cannot carry.
pub fn encode_position(
    addressing: &Addressing,
    command: &PositionCommand,
    resolution: &PositionResolution,
    query: Option<&QueryResolution>,
) -> Result<Frame, ProtocolError> {
    let slot =
        |field, quantity: Quantity, value: f64, res| quantity.encode(field, value, res).map(Some);
    let c = command;
    let r = resolution;
    let optional = |field, quantity, value: Option<f32>, res| match value {
        Some(v) => slot(field, quantity, non_negative(field, v)?, res),
        None => Ok(None),
    };
    let slots = [
        slot(
            "position_rev",
            Quantity::Position,
            f64::from(c.position_rev),
            r.position,
        )?,
        slot(
            "velocity_rev_s",
            Quantity::Velocity,
            number("velocity_rev_s", c.velocity_rev_s)?,
            r.velocity,
        )?,
        slot(
            "feedforward_torque_nm",
            Quantity::Torque,
            number("feedforward_torque_nm", c.feedforward_torque_nm)?,
            r.feedforward_torque,
        )?,
        slot(
            "kp_scale",
            Quantity::Scale,
            non_negative("kp_scale", c.kp_scale)?,
            r.kp_scale,
        )?,
        slot(
            "kd_scale",
            Quantity::Scale,
            non_negative("kd_scale", c.kd_scale)?,
            r.kd_scale,
        )?,
        optional(
            "maximum_torque_nm",
            Quantity::Torque,
            c.maximum_torque_nm,
            r.maximum_torque,
        )?,
        None,
        optional(
            "watchdog_timeout_s",
            Quantity::Time,
            c.watchdog_timeout_s,
            r.watchdog_timeout,
        )?,
    ];
    let mut writer = mode_first(Mode::Position)?;
    writer.write_run(Register::CommandPosition.number(), &slots)?;
    finish(addressing, writer, query)
}

/// A current-mode command (mode 9): q and d current in A, in `resolution`. The drive's
/// watchdog does not cover current mode: for a host torque loop prefer
/// [`PositionCommand::torque`], whose torque the drive converts to q current itself.
pub fn encode_current(
    addressing: &Addressing,
    q_current_a: f32,
    d_current_a: f32,
    resolution: Resolution,
    query: Option<&QueryResolution>,
) -> Result<Frame, ProtocolError> {
    let q = number("q_current_a", q_current_a)?;
    let d = number("d_current_a", d_current_a)?;
    let mut writer = mode_first(Mode::Current)?;
    writer.write_run(
        Register::CommandQCurrent.number(),
        &[
            Some(Quantity::Current.encode("q_current_a", q, resolution)?),
            Some(Quantity::Current.encode("d_current_a", d, resolution)?),
        ],
    )?;
    finish(addressing, writer, query)
}

/// Stop (mode 0): the drive stops driving the motor, and clears a fault or timeout latch.
pub fn encode_stop(
    addressing: &Addressing,
    query: Option<&QueryResolution>,
) -> Result<Frame, ProtocolError> {
    finish(addressing, mode_first(Mode::Stopped)?, query)
}

/// Brake (mode 15): the drive shorts the motor's phases.
pub fn encode_brake(
    addressing: &Addressing,
    query: Option<&QueryResolution>,
) -> Result<Frame, ProtocolError> {
    finish(addressing, mode_first(Mode::Brake)?, query)
}

/// A query alone: reads the registers `query` names, writes nothing.
pub fn encode_query(
    addressing: &Addressing,
    query: &QueryResolution,
) -> Result<Frame, ProtocolError> {
    finish(addressing, Writer::new(), Some(query))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::CanId;

    fn command() -> PositionCommand {
        PositionCommand {
            position_rev: f32::NAN,
            velocity_rev_s: 0.5,
            feedforward_torque_nm: 0.1,
            kp_scale: 0.0,
            kd_scale: 1.0,
            maximum_torque_nm: None,
            watchdog_timeout_s: None,
        }
    }

    fn hex(text: &str) -> Vec<u8> {
        let text: String = text.split_whitespace().collect();
        ::hex::decode(text).expect("hex")
    }

    #[test]
    fn position_with_query_golden() {
        let frame = encode_position(
            &Addressing::to(1),
            &command(),
            &PositionResolution::default(),
            Some(&QueryResolution::default()),
        )
        .unwrap();
        assert_eq!(frame.id(), CanId::extended(0x8001).unwrap());
        assert_eq!(frame.fd_flags(), Some(FdFlags::BRS));
        assert_eq!(
            frame.payload(),
            hex("01000a 0c0520 0000c07f 0000003f cdcccc3d 00000000 0000803f 1100 1f01 130d")
        );
    }

    #[test]
    fn position_int16_golden_is_padded() {
        let frame = encode_position(
            &Addressing::to(1),
            &command(),
            &PositionResolution::all(Resolution::Int16),
            Some(&QueryResolution::default()),
        )
        .unwrap();
        assert_eq!(
            frame.payload(),
            hex("01000a 040520 0080 d007 0a00 0000 ff7f 11001f01130d 5050")
        );
    }

    #[test]
    fn docs_example_position_and_watchdog() {
        let frame = encode_position(
            &Addressing::to(1),
            &PositionCommand {
                position_rev: 1.0,
                velocity_rev_s: 2.0,
                feedforward_torque_nm: 0.0,
                kp_scale: 1.0,
                kd_scale: 1.0,
                maximum_torque_nm: Some(3.0),
                watchdog_timeout_s: Some(0.05),
            },
            &PositionResolution::default(),
            None,
        )
        .unwrap();
        assert_eq!(frame.id(), CanId::standard(0x001).unwrap());
        // Five f32 from 0x020, max torque at 0x025, nothing at 0x026, timeout at 0x027.
        assert_eq!(&frame.payload()[..6], hex("01000a 0c0620"));
        assert_eq!(&frame.payload()[30..36], hex("0d27cdcc4c3d"));
    }

    #[test]
    fn stop_brake_current_query_golden() {
        let to = Addressing::to(1);
        assert_eq!(
            encode_stop(&to, None).unwrap().payload(),
            [0x01, 0x00, 0x00]
        );
        assert_eq!(
            encode_brake(&to, None).unwrap().payload(),
            [0x01, 0x00, 0x0F]
        );
        assert_eq!(
            encode_current(&to, 1.5, 0.0, Resolution::F32, None)
                .unwrap()
                .payload(),
            hex("010009 0e1c 0000c03f 00000000 505050")
        );
        let query = encode_query(&to, &QueryResolution::default()).unwrap();
        assert_eq!(query.payload(), hex("11001f01130d"));
        assert_eq!(query.id(), CanId::extended(0x8001).unwrap());
    }

    #[test]
    fn bad_values_name_the_field() {
        let to = Addressing::to(1);
        let res = PositionResolution::default();
        for (cmd, field) in [
            (
                PositionCommand {
                    velocity_rev_s: f32::NAN,
                    ..command()
                },
                "velocity_rev_s",
            ),
            (
                PositionCommand {
                    feedforward_torque_nm: f32::INFINITY,
                    ..command()
                },
                "feedforward_torque_nm",
            ),
            (
                PositionCommand {
                    kp_scale: -0.5,
                    ..command()
                },
                "kp_scale",
            ),
            (
                PositionCommand {
                    watchdog_timeout_s: Some(f32::NAN),
                    ..command()
                },
                "watchdog_timeout_s",
            ),
        ] {
            let err = encode_position(&to, &cmd, &res, None).unwrap_err();
            assert!(err.to_string().contains(field), "{field}: {err}");
        }
        let coarse = PositionResolution::all(Resolution::Int8);
        let err = encode_position(
            &to,
            &PositionCommand {
                velocity_rev_s: 13.0,
                ..command()
            },
            &coarse,
            None,
        )
        .unwrap_err();
        assert!(err.to_string().contains("velocity_rev_s = 13"), "{err}");
    }

    #[test]
    fn torque_command_zeroes_the_gains() {
        let cmd = PositionCommand::torque(0.25, Some(0.02));
        assert!(cmd.position_rev.is_nan());
        assert_eq!(
            (cmd.kp_scale, cmd.kd_scale, cmd.velocity_rev_s),
            (0.0, 0.0, 0.0)
        );
        let frame = encode_position(
            &Addressing::to(2),
            &cmd,
            &PositionResolution::default(),
            None,
        )
        .unwrap();
        assert_eq!(&frame.payload()[..3], [0x01, 0x00, 0x0A]);
    }
}
