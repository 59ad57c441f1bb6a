//! Command-line interface (design.md §7): global options and one subcommand per file.

mod decode;
mod encode;

use std::path::PathBuf;

use canjoint_protocol::odrive::Profile;
use clap::{Parser, Subcommand, ValueEnum};

/// Drive a robot joint over CAN: ODrive (fw 0.6 / 0.5) or MIT-mode actuators.
#[derive(Debug, Parser)]
#[command(name = "gateway", version, about)]
pub struct Cli {
    /// `sim` (embedded simulated joint), a SocketCAN interface (`can0`, `vcan0`) or `socketcand://HOST:PORT/CHANNEL`.
    #[arg(long, global = true, default_value = "sim")]
    pub bus: String,
    /// Drive protocol.
    #[arg(long, global = true, value_enum, default_value_t = Protocol::Odrive)]
    pub protocol: Protocol,
    /// Node id (ODrive axis node id, or MIT motor id).
    #[arg(long, global = true, default_value_t = 0)]
    pub node: u8,
    /// Configuration file (TOML).
    #[arg(long, global = true)]
    pub config: Option<PathBuf>,
    #[command(subcommand)]
    pub command: Command,
}

/// The drive protocol chosen with `--protocol`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Protocol {
    /// ODrive CANSimple, firmware 0.6.
    Odrive,
    /// ODrive CANSimple, firmware 0.5 (ODrive v3 boards).
    OdriveV3,
    /// MIT mode (Mini Cheetah protocol).
    Mit,
}

impl Protocol {
    /// The ODrive profile, or `None` for MIT mode.
    pub fn odrive_profile(self) -> Option<Profile> {
        match self {
            Protocol::Odrive => Some(Profile::Odrive),
            Protocol::OdriveV3 => Some(Profile::OdriveV3),
            Protocol::Mit => None,
        }
    }
}

/// One variant per command; each has its own argument struct in its own file.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Decode candump -L lines into one JSON object per line.
    Decode(decode::DecodeArgs),
    /// Print the cansend frame text of one message.
    Encode(encode::EncodeArgs),
}

/// Runs the chosen command.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    tracing::debug!(bus = %cli.bus, protocol = ?cli.protocol, node = cli.node, config = ?cli.config, "gateway");
    match &cli.command {
        Command::Decode(args) => decode::run(&cli, args),
        Command::Encode(args) => encode::run(&cli, args),
    }
}
