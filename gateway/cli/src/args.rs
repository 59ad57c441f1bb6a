//! The command line: global options and one subcommand per file.

use std::path::PathBuf;

use canjoint_gateway::bus::BusSpec;
use canjoint_gateway::config::GatewayConfig;
use canjoint_protocol::ProtocolChoice;
use clap::builder::TypedValueParser;
use clap::{Parser, Subcommand};

use crate::{
    backup, calibrate, clear, compare, decode, encode, enumerate, identify, impedance, monitor,
    param, reboot, remote, serve, sine, status, step, tune,
};

/// Drive a robot joint over CAN: ODrive (fw 0.6 / 0.5) or MIT-mode actuators.
#[derive(Debug, Parser)]
#[command(name = "gateway", version, about)]
pub struct Cli {
    /// `sim` (embedded simulated joint), a SocketCAN interface (`can0`, `vcan0`) or `socketcand://HOST:PORT/CHANNEL`.
    #[arg(long, global = true, default_value = "sim")]
    pub bus: BusSpec,
    /// Drive protocol: odrive (an ODrive; its firmware is asked before anything else is
    /// sent), an ODrive firmware (checked against the drive), mit or damiao. `encode` and
    /// `decode` have no drive to ask: odrive is fw 0.6 there.
    #[arg(long, global = true, default_value = "odrive", value_parser = protocol_parser())]
    pub protocol: ProtocolChoice,
    /// Node id (ODrive axis node id, or MIT motor id); experiments, `serve`, `status` and
    /// `monitor` take several, comma separated, for several joints on one bus [default: 0, or
    /// the arm's joints].
    #[arg(long, global = true, value_delimiter = ',')]
    pub node: Vec<u8>,
    /// Configuration file (TOML).
    #[arg(long, global = true)]
    pub config: Option<PathBuf>,
    /// Arm file (TOML with an `[arm]`: its model, URDF or planar, and a drive per joint);
    /// replaces the configuration's `[arm]`. The joints then act on each other: one coupled
    /// observer and inverse-dynamics law for all of them.
    #[arg(long, global = true, value_name = "FILE")]
    pub arm: Option<PathBuf>,
    #[command(subcommand)]
    pub command: Command,
}

/// One variant per command; each has its own argument struct in its own file.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Decode candump -L lines into one JSON object per line.
    Decode(decode::DecodeArgs),
    /// Print the cansend frame text of one message.
    Encode(encode::EncodeArgs),
    /// Velocity step from rest, with or without friction compensation.
    Step(step::StepArgs),
    /// Position sinusoid tracking.
    Sine(sine::SineArgs),
    /// Hold a virtual spring–damper with friction compensation (scored against a push on the
    /// embedded sim).
    Impedance(impedance::ImpedanceArgs),
    /// Choose K_μ by the paper's rule from a ladder of velocity steps.
    Tune(tune::TuneArgs),
    /// Identify Coulomb + viscous friction from velocity plateaus.
    Identify(identify::IdentifyArgs),
    /// The paper's comparison table (or the 2-DOF study with --model planar2).
    Compare(compare::CompareArgs),
    /// Run the joint server: bring the joints up, hold them, take commands on stdin.
    Serve(serve::ServeArgs),
    /// One look at the drive: state, errors, bus voltage, temperature, firmware.
    Status(status::StatusArgs),
    /// Clear the drives' errors and name the ones cleared and any that persist.
    Clear(clear::ClearArgs),
    /// Run a calibration procedure on the drives and report its outcome.
    Calibrate(calibrate::CalibrateArgs),
    /// Reboot the drives and wait until they are back.
    Reboot(reboot::RebootArgs),
    /// Read or write a fw 0.6 drive's setting by its endpoint path.
    Param(param::ParamArgs),
    /// Back up a fw 0.6 drive's configuration to JSON, or restore and verify it.
    Config(backup::ConfigArgs),
    /// List the ODrives on the bus with their node ids and firmware.
    Enumerate(enumerate::EnumerateArgs),
    /// Live decoded feedback, as text or JSON lines.
    Monitor(monitor::MonitorArgs),
    /// Step, sine, hold, status or monitor through a running `serve --zenoh`.
    Remote(remote::RemoteArgs),
}

impl Cli {
    /// The configuration file's contents, or the defaults.
    pub fn config(&self) -> anyhow::Result<GatewayConfig> {
        let mut config = match &self.config {
            Some(path) => GatewayConfig::load(path)?,
            None => GatewayConfig::default(),
        };
        if let Some(path) = &self.arm {
            config.set_arm_file(path)?;
        }
        Ok(config)
    }
}

/// Runs the chosen command.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    tracing::debug!(bus = %cli.bus, protocol = %cli.protocol, node = ?cli.node, config = ?cli.config, arm = ?cli.arm, "gateway");
    match &cli.command {
        Command::Decode(args) => decode::run(&cli, args),
        Command::Encode(args) => encode::run(&cli, args),
        Command::Step(args) => step::run(&cli, args),
        Command::Sine(args) => sine::run(&cli, args),
        Command::Impedance(args) => impedance::run(&cli, args),
        Command::Tune(args) => tune::run(&cli, args),
        Command::Identify(args) => identify::run(&cli, args),
        Command::Compare(args) => compare::run(&cli, args),
        Command::Serve(args) => serve::run(&cli, args),
        Command::Status(args) => status::run(&cli, args),
        Command::Clear(args) => clear::run(&cli, args),
        Command::Calibrate(args) => calibrate::run(&cli, args),
        Command::Reboot(args) => reboot::run(&cli, args),
        Command::Param(args) => param::run(&cli, args),
        Command::Config(args) => backup::run(&cli, args),
        Command::Enumerate(args) => enumerate::run(&cli, args),
        Command::Monitor(args) => monitor::run(&cli, args),
        Command::Remote(args) => remote::run(args),
    }
}

/// `--protocol`: every name [`ProtocolChoice::names`] lists, shown by `--help`.
fn protocol_parser() -> impl clap::builder::TypedValueParser<Value = ProtocolChoice> {
    clap::builder::PossibleValuesParser::new(ProtocolChoice::names())
        .try_map(|name| name.parse::<ProtocolChoice>())
}
