//! `gateway encode MESSAGE ARGS…`: prints one frame in cansend syntax (`02E#0000803F`).
//!
//! ODrive: every host → drive message of the profile by its kebab-case name
//! (`set-input-torque 1.0`), arguments in the drive's units (turn, turn/s, N·m, A), enums by
//! name or number; `request get-encoder-estimates` (or `--rtr get-encoder-estimates`) gives the
//! remote frame. MIT: `enter`, `exit`, `zero`, `command POS_RAD VEL_RAD_S KP KD TORQUE_NM`
//! scaled with `--ranges`; Damiao (`--protocol damiao`) calls enter and exit `enable` and
//! `disable`, and has `clear-error` too.

use std::fmt::Display;
use std::str::FromStr;

use anyhow::{Context, anyhow, bail};
use canjoint_protocol::Frame;
use canjoint_protocol::candump::frame_text;
use canjoint_protocol::mit::{self, MitCommand, MitRanges};
use canjoint_protocol::odrive::{self, CmdId, Message, Profile};
use clap::Args;

use crate::args::Cli;

#[derive(Debug, Args)]
pub struct EncodeArgs {
    /// Encode the remote-frame request of a Get_* message instead.
    #[arg(long)]
    pub rtr: bool,
    /// MIT range preset used to scale `command`.
    #[arg(long, default_value = "ak80-6-v2")]
    pub ranges: String,
    /// The message name followed by its arguments, e.g. `set-input-torque 1.0`.
    #[arg(required = true, num_args = 1.., allow_negative_numbers = true, value_name = "MESSAGE ARGS")]
    pub words: Vec<String>,
}

pub fn run(cli: &Cli, args: &EncodeArgs) -> anyhow::Result<()> {
    let (name, rest) = args.words.split_first().context("no message given")?;
    let frame = match cli.protocol.assumed().odrive_profile() {
        Some(profile) => encode_odrive(
            profile,
            cli.node.first().copied().unwrap_or(0),
            args.rtr,
            name,
            rest,
        )?,
        None => encode_mit(
            cli.node.first().copied().unwrap_or(0),
            &args.ranges,
            cli.protocol.assumed() == canjoint_protocol::DriveProtocol::Damiao,
            name,
            rest,
        )?,
    };
    outln!("{}", frame_text(&frame));
    Ok(())
}

/// `Set_Input_Torque` → `set-input-torque`.
fn kebab(name: &str) -> String {
    name.to_ascii_lowercase().replace('_', "-")
}

fn find_cmd(profile: Profile, name: &str, pred: impl Fn(CmdId) -> bool) -> Option<CmdId> {
    CmdId::ALL
        .iter()
        .copied()
        .filter(|cmd| cmd.exists_in(profile) && pred(*cmd))
        .find(|cmd| kebab(cmd.name(profile)) == name)
}

fn names(profile: Profile, pred: impl Fn(CmdId) -> bool) -> String {
    let all: Vec<String> = CmdId::ALL
        .iter()
        .filter(|cmd| cmd.exists_in(profile) && pred(**cmd))
        .map(|cmd| kebab(cmd.name(profile)))
        .collect();
    all.join(", ")
}

fn encode_odrive(
    profile: Profile,
    node: u8,
    rtr: bool,
    name: &str,
    rest: &[String],
) -> anyhow::Result<Frame> {
    let (rtr, name, rest) = match (rtr, name, rest) {
        (false, "request", [target, rest @ ..]) => (true, target.as_str(), rest),
        (false, "request", []) => bail!(
            "request needs a Get_* message name ({})",
            names(profile, |c| c.is_requestable(profile))
        ),
        _ => (rtr, name, rest),
    };
    if rtr {
        let cmd = find_cmd(profile, name, |c| c.is_requestable(profile)).ok_or_else(|| {
            anyhow!(
                "'{name}' is not a Get_* message of {profile}; expected one of: {}",
                names(profile, |c| c.is_requestable(profile))
            )
        })?;
        if !rest.is_empty() {
            bail!("a request takes no arguments, got '{}'", rest.join(" "));
        }
        return Ok(odrive::request(profile, node, cmd)?);
    }
    let cmd = find_cmd(profile, name, |c| c.sent_by_host(profile)).ok_or_else(|| {
        anyhow!(
            "unknown message '{name}' for {profile}; expected one of: {}, request",
            names(profile, |c| c.sent_by_host(profile))
        )
    })?;
    let message = build(
        profile,
        cmd,
        &Params {
            message: name,
            values: rest,
        },
    )?;
    odrive::encode(profile, node, &message).with_context(|| format!("{name} for node {node}"))
}

/// A message's positional arguments.
struct Params<'a> {
    message: &'a str,
    values: &'a [String],
}

impl Params<'_> {
    /// Checks the argument count: `names` are the arguments, the first `required` mandatory.
    fn expect(&self, names: &[&str], required: usize) -> anyhow::Result<()> {
        if self.values.len() < required || self.values.len() > names.len() {
            let usage: Vec<String> = names
                .iter()
                .enumerate()
                .map(|(i, name)| {
                    if i < required {
                        (*name).to_owned()
                    } else {
                        format!("[{name}]")
                    }
                })
                .collect();
            bail!(
                "{} takes {}; got {} argument(s)",
                self.message,
                usage.join(" "),
                self.values.len()
            );
        }
        Ok(())
    }

    /// Argument `index` (named `name`), or `default` when it is absent.
    fn get<T: FromStr>(&self, index: usize, name: &str, default: T) -> anyhow::Result<T>
    where
        T::Err: Display,
    {
        match self.values.get(index) {
            None => Ok(default),
            Some(text) => text
                .parse()
                .map_err(|e| anyhow!("{} {name}: bad value '{text}': {e}", self.message)),
        }
    }
}

fn parse_bool(text: &str) -> Option<bool> {
    match text.to_ascii_lowercase().as_str() {
        "1" | "true" | "yes" => Some(true),
        "0" | "false" | "no" => Some(false),
        _ => None,
    }
}

fn build(profile: Profile, cmd: CmdId, p: &Params<'_>) -> anyhow::Result<Message> {
    let v05 = profile == Profile::Fw05;
    let one = |name: &str| -> anyhow::Result<f32> {
        p.expect(&[name], 1)?;
        p.get(0, name, 0.0)
    };
    let two = |a: &str, b: &str| -> anyhow::Result<(f32, f32)> {
        p.expect(&[a, b], 2)?;
        Ok((p.get(0, a, 0.0)?, p.get(1, b, 0.0)?))
    };
    Ok(match cmd {
        CmdId::Estop => {
            p.expect(&[], 0)?;
            Message::Estop
        }
        CmdId::StartAnticogging => {
            p.expect(&[], 0)?;
            Message::StartAnticogging
        }
        CmdId::EnterDfuMode => {
            p.expect(&[], 0)?;
            Message::EnterDfuMode
        }
        CmdId::RxSdo => {
            p.expect(&["OPCODE", "ENDPOINT_ID", "VALUE"], 3)?;
            Message::RxSdo {
                opcode: p.get(0, "OPCODE", 0)?,
                endpoint_id: p.get(1, "ENDPOINT_ID", 0)?,
                value: p.get(2, "VALUE", 0)?,
            }
        }
        CmdId::Address if v05 => {
            p.expect(&["NODE_ID"], 1)?;
            Message::SetAxisNodeId(p.get(0, "NODE_ID", 0)?)
        }
        CmdId::Address => {
            p.expect(&["NODE_ID", "SERIAL_NUMBER"], 2)?;
            Message::Address {
                node_id: p.get(0, "NODE_ID", 0)?,
                serial_number: p.get(1, "SERIAL_NUMBER", 0)?,
            }
        }
        CmdId::SetAxisState => {
            p.expect(&["AXIS_STATE"], 1)?;
            Message::SetAxisState(p.get(0, "AXIS_STATE", odrive::AxisState::Idle)?)
        }
        CmdId::SetControllerMode => {
            p.expect(&["CONTROL_MODE", "INPUT_MODE"], 2)?;
            Message::SetControllerMode {
                control_mode: p.get(0, "CONTROL_MODE", odrive::ControlMode::TorqueControl)?,
                input_mode: p.get(1, "INPUT_MODE", odrive::InputMode::Passthrough)?,
            }
        }
        CmdId::SetInputPos => {
            p.expect(&["POS_TURN", "VEL_FF_TURN_S", "TORQUE_FF_NM"], 1)?;
            Message::SetInputPos {
                pos_turn: p.get(0, "POS_TURN", 0.0)?,
                vel_ff_turn_s: p.get(1, "VEL_FF_TURN_S", 0.0)?,
                torque_ff_nm: p.get(2, "TORQUE_FF_NM", 0.0)?,
            }
        }
        CmdId::SetInputVel => {
            p.expect(&["VEL_TURN_S", "TORQUE_FF_NM"], 1)?;
            Message::SetInputVel {
                vel_turn_s: p.get(0, "VEL_TURN_S", 0.0)?,
                torque_ff_nm: p.get(1, "TORQUE_FF_NM", 0.0)?,
            }
        }
        CmdId::SetInputTorque => Message::SetInputTorque {
            torque_nm: one("TORQUE_NM")?,
        },
        CmdId::SetLimits => {
            let (vel_limit_turn_s, current_limit_a) = two("VEL_LIMIT_TURN_S", "CURRENT_LIMIT_A")?;
            Message::SetLimits {
                vel_limit_turn_s,
                current_limit_a,
            }
        }
        CmdId::SetTrajVelLimit => Message::SetTrajVelLimit {
            vel_limit_turn_s: one("VEL_LIMIT_TURN_S")?,
        },
        CmdId::SetTrajAccelLimits => {
            let (accel_limit_turn_s2, decel_limit_turn_s2) =
                two("ACCEL_LIMIT_TURN_S2", "DECEL_LIMIT_TURN_S2")?;
            Message::SetTrajAccelLimits {
                accel_limit_turn_s2,
                decel_limit_turn_s2,
            }
        }
        CmdId::SetTrajInertia => Message::SetTrajInertia {
            inertia_nm_per_turn_s2: one("INERTIA_NM_PER_TURN_S2")?,
        },
        CmdId::Reboot => {
            p.expect(&["ACTION"], 0)?;
            Message::Reboot(p.get(0, "ACTION", odrive::RebootAction::Reboot)?)
        }
        CmdId::ClearErrors => {
            p.expect(&["IDENTIFY"], 0)?;
            let identify = match p.values.first() {
                None => false,
                Some(text) => parse_bool(text).ok_or_else(|| {
                    anyhow!(
                        "{} IDENTIFY: bad value '{text}': expected 0, 1, true or false",
                        p.message
                    )
                })?,
            };
            Message::ClearErrors { identify }
        }
        CmdId::SetAbsolutePosition if v05 => {
            p.expect(&["COUNT"], 1)?;
            Message::SetLinearCount(p.get(0, "COUNT", 0)?)
        }
        CmdId::SetAbsolutePosition => Message::SetAbsolutePosition {
            pos_turn: one("POS_TURN")?,
        },
        CmdId::SetPosGain => Message::SetPosGain {
            pos_gain_turn_s_per_turn: one("POS_GAIN_TURN_S_PER_TURN")?,
        },
        CmdId::SetVelGains => {
            let (vel_gain_nm_s_per_turn, vel_integrator_gain_nm_per_turn) =
                two("VEL_GAIN_NM_S_PER_TURN", "VEL_INTEGRATOR_GAIN_NM_PER_TURN")?;
            Message::SetVelGains {
                vel_gain_nm_s_per_turn,
                vel_integrator_gain_nm_per_turn,
            }
        }
        CmdId::GetTorques if v05 => {
            p.expect(&["GPIO"], 1)?;
            Message::GetAdcVoltage {
                gpio: p.get(0, "GPIO", 0)?,
            }
        }
        _ => return Err(drive_reply(cmd, profile)),
    })
}

/// The error for a drive → host message (the name lookup in `encode_odrive` filters them out).
fn drive_reply(cmd: CmdId, profile: Profile) -> anyhow::Error {
    anyhow!("{} is sent by the drive, not the host", cmd.name(profile))
}

fn encode_mit(
    node: u8,
    ranges: &str,
    damiao: bool,
    name: &str,
    rest: &[String],
) -> anyhow::Result<Frame> {
    let p = Params {
        message: name,
        values: rest,
    };
    let special = match (damiao, name) {
        (false, "enter") | (true, "enable") => Some(mit::enter(node)?),
        (false, "exit") | (true, "disable") => Some(mit::exit(node)?),
        (_, "zero") => Some(mit::zero(node)?),
        (true, "clear-error") => Some(mit::clear_error(node)?),
        _ => None,
    };
    if let Some(frame) = special {
        p.expect(&[], 0)?;
        return Ok(frame);
    }
    let frame = match name {
        "command" => {
            let ranges = MitRanges::preset(ranges).context("--ranges")?;
            let fields = ["POS_RAD", "VEL_RAD_S", "KP", "KD", "TORQUE_NM"];
            p.expect(&fields, 5)?;
            let command = MitCommand {
                pos_rad: p.get(0, fields[0], 0.0)?,
                vel_rad_s: p.get(1, fields[1], 0.0)?,
                kp: p.get(2, fields[2], 0.0)?,
                kd: p.get(3, fields[3], 0.0)?,
                torque_ff_nm: p.get(4, fields[4], 0.0)?,
            };
            mit::encode_command(node, &command, &ranges)?
        }
        _ if damiao => bail!(
            "unknown Damiao message '{name}'; expected one of: enable, disable, zero, clear-error, command"
        ),
        _ => bail!("unknown MIT message '{name}'; expected one of: enter, exit, zero, command"),
    };
    Ok(frame)
}
