//! Opening a run from the Python arguments, through the gateway's composition root
//! ([`canjoint_gateway::rig`]) as the CLI does: the configuration read once (file or dict, the
//! arm file, the overrides), every ODrive's firmware asked, another master listened for.

use std::path::PathBuf;

use canjoint_gateway::Interrupt;
use canjoint_gateway::bus::BusSpec;
use canjoint_gateway::config::GatewayConfig;
use canjoint_gateway::controller::Compensation;
use canjoint_gateway::rig::{Bench, Sends, Setup, SimOptions};
use canjoint_gateway::server::rt::Realtime;
use canjoint_protocol::ProtocolChoice;

use crate::errors::{self, Raised};

/// Where the configuration comes from.
#[derive(Debug, Clone)]
pub enum ConfigSource {
    /// The defaults.
    Defaults,
    /// A TOML file.
    File(PathBuf),
    /// TOML text (a Python dict, converted), named by where it came from.
    Text(String),
}

/// The arguments of `Gateway(...)`, as Rust values.
#[derive(Debug, Clone)]
pub struct OpenArgs {
    /// `bus`.
    pub bus: String,
    /// `protocol`.
    pub protocol: String,
    /// `nodes`.
    pub nodes: Vec<u8>,
    /// `config`.
    pub config: ConfigSource,
    /// `arm`.
    pub arm: Option<PathBuf>,
    /// `compensation`.
    pub compensation: String,
    /// `k_mu`.
    pub k_mu_per_s: Option<f64>,
    /// `rate_hz`.
    pub rate_hz: Option<f64>,
    /// `faults` (embedded sim only).
    pub faults: Vec<String>,
    /// `seed` (embedded sim only).
    pub seed: Option<u64>,
    /// `payload_kg` (embedded sim only).
    pub payload_kg: Option<f64>,
    /// `real_time` (embedded sim only).
    pub real_time: bool,
    /// `candump`.
    pub candump: Option<PathBuf>,
}

/// A prepared run: the bench, the compensation the joints start with, and the stop flag.
pub struct Opened {
    /// The bench, every drive asked.
    pub bench: Bench,
    /// The friction compensation the joints start with.
    pub compensation: Compensation,
    /// The server's stop request (raised on Ctrl-C during a wait).
    pub interrupt: Interrupt,
}

/// The configuration of `args`, read once.
fn read_config(args: &OpenArgs) -> Result<GatewayConfig, Raised> {
    let mut config = match &args.config {
        ConfigSource::Defaults => GatewayConfig::default(),
        ConfigSource::File(path) => GatewayConfig::load(path).map_err(|e| errors::config(&e))?,
        ConfigSource::Text(text) => {
            GatewayConfig::from_toml_str(text, "config dict").map_err(|e| errors::config(&e))?
        }
    };
    if let Some(path) = &args.arm {
        config.set_arm_file(path).map_err(|e| errors::config(&e))?;
    }
    if let Some(k_mu) = args.k_mu_per_s {
        config.control.k_mu_per_s = k_mu;
    }
    if let Some(rate_hz) = args.rate_hz {
        config.control.rate_hz = rate_hz;
    }
    config
        .validate("Gateway arguments (k_mu, rate_hz)")
        .map_err(|e| errors::config(&e))?;
    Ok(config)
}

/// Opens the run of `args`: nothing but firmware requests is sent before it returns (the
/// drives come up with the first motion).
pub fn open(args: &OpenArgs) -> Result<Opened, Raised> {
    let spec: BusSpec = args
        .bus
        .parse()
        .map_err(|e| errors::argument(&errors::variant_name(&e), e_str(&e)))?;
    let protocol: ProtocolChoice = args
        .protocol
        .parse()
        .map_err(|e| errors::argument("protocol", e_str(e)))?;
    let compensation: Compensation = args
        .compensation
        .parse()
        .map_err(|e| errors::argument("compensation", e_str(e)))?;
    let config = read_config(args)?;
    if compensation.needs_friction_model() && config.friction_model.is_none() {
        return Err(errors::argument(
            "compensation",
            format!(
                "compensation {compensation} needs a [friction_model] section: run `gateway identify --output friction.toml` and pass config=\"friction.toml\""
            ),
        ));
    }
    let faults = args
        .faults
        .iter()
        .map(|f| {
            f.parse()
                .map_err(|e| errors::argument("faults", format!("fault {f}: {e}")))
        })
        .collect::<Result<Vec<_>, _>>()?;
    if let Some(kg) = args.payload_kg
        && !(kg.is_finite() && (0.0..=100.0).contains(&kg))
    {
        return Err(errors::argument(
            "payload_kg",
            format!("payload_kg {kg}: must be in [0, 100] kg"),
        ));
    }
    let interrupt = Interrupt::new();
    let mut setup = Setup::new(
        spec,
        protocol,
        args.nodes.clone(),
        config,
        interrupt.clone(),
    );
    let sim_only = [
        ("faults", !args.faults.is_empty()),
        ("seed", args.seed.is_some()),
        ("payload_kg", args.payload_kg.is_some()),
        ("real_time", args.real_time),
    ];
    if !setup.is_sim()
        && let Some((name, _)) = sim_only.iter().find(|(_, given)| *given)
    {
        return Err(errors::argument(
            name,
            format!(
                "{name} works on the embedded sim only, not on {}",
                setup.bus_names()
            ),
        ));
    }
    setup.options.sim = SimOptions {
        faults,
        payload_kg: args.payload_kg,
        seed: args.seed,
        real_time: args.real_time,
        ..SimOptions::default()
    };
    setup.options.candump = args.candump.clone();
    // An interpreter's process is no place for SCHED_FIFO and mlockall.
    setup.options.realtime = Realtime::Off;
    let bench = setup
        .prepare(Sends::Commands)
        .map_err(|e| errors::rig(&e))?;
    Ok(Opened {
        bench,
        compensation,
        interrupt,
    })
}

fn e_str(e: impl std::fmt::Display) -> String {
    e.to_string()
}
