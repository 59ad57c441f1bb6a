//! `gateway param get PATH…` and `gateway param set PATH VALUE`: one fw 0.6 drive's
//! settings by name, through SDO, with the ids and types of the firmware's endpoint file.
//! `set` reads the old value, writes, reads back, and exits 2 if the drive kept another.

use anyhow::bail;
use canjoint_gateway::session::{Endpoint, SdoAccess, SdoAnswer, ValueType};
use clap::{Args, Subcommand};
use serde_json::json;

use crate::args::Cli;
use crate::exit::ExitError;
use crate::sdo::{EndpointArgs, SdoDrive};

/// Arguments of `param`.
#[derive(Debug, Clone, Args)]
pub struct ParamArgs {
    #[command(subcommand)]
    pub action: ParamAction,
    #[command(flatten)]
    pub endpoints: EndpointArgs,
    /// Print one JSON object per endpoint instead of text.
    #[arg(long, global = true)]
    pub json: bool,
}

/// `get` or `set`.
#[derive(Debug, Clone, Subcommand)]
pub enum ParamAction {
    /// Read endpoints, e.g. `axis0.controller.config.vel_limit`.
    Get {
        /// Endpoint paths as the endpoint file names them.
        #[arg(required = true)]
        paths: Vec<String>,
    },
    /// Write one endpoint and read it back.
    Set {
        /// The endpoint's path.
        path: String,
        /// The value: a number, or true/false for a bool.
        #[arg(allow_negative_numbers = true)]
        value: String,
    },
}

/// The endpoint at `path` with its value type, or why it holds no value.
fn value_endpoint<'a>(
    drive: &'a SdoDrive,
    path: &str,
) -> anyhow::Result<(&'a Endpoint, ValueType)> {
    let endpoint = drive.endpoints.get(path)?;
    match ValueType::of(&endpoint.kind) {
        Some(t) => Ok((endpoint, t)),
        None => bail!(
            "{path} is a {} endpoint, which SDO cannot carry as a value (functions, references and 64-bit values)",
            endpoint.kind
        ),
    }
}

fn read_value(answer: SdoAnswer, node: u8, path: &str) -> anyhow::Result<u32> {
    match answer {
        SdoAnswer::Value(raw) => Ok(raw),
        _ => Err(ExitError {
            code: 2,
            message: format!("node {node}: no TxSdo answer for {path}"),
        }
        .into()),
    }
}

/// Get or set.
pub fn run(cli: &Cli, args: &ParamArgs) -> anyhow::Result<()> {
    let mut drive = SdoDrive::open(cli, &args.endpoints, "param")?;
    let node = drive.node;
    match &args.action {
        ParamAction::Get { paths } => {
            let mut targets = Vec::new();
            for path in paths {
                let (e, t) = value_endpoint(&drive, path)?;
                targets.push((path.clone(), e.id, t));
            }
            let accesses = targets
                .iter()
                .map(|(_, id, _)| SdoAccess::read(*id))
                .collect();
            let answers = drive.run(accesses, "param get")?;
            for ((path, _, t), answer) in targets.iter().zip(answers) {
                let raw = read_value(answer, node, path)?;
                if args.json {
                    let j = json!({"node": node, "path": path, "type": t.name(), "value": t.to_json(raw)});
                    outln!("{j}");
                } else {
                    outln!("node {node}: {path} = {} ({})", t.show(raw), t.name());
                }
            }
        }
        ParamAction::Set { path, value } => {
            let (e, t) = value_endpoint(&drive, path)?;
            if !e.writable {
                bail!("{path} is read-only in {}", drive.endpoints.origin());
            }
            let id = e.id;
            let raw = t
                .parse(value)
                .map_err(|reason| anyhow::anyhow!("{path}: {reason}"))?;
            let answers = drive.run(
                vec![
                    SdoAccess::read(id),
                    SdoAccess::write(id, raw),
                    SdoAccess::read(id),
                ],
                "param set",
            )?;
            let was = read_value(answers[0], node, path)?;
            let now = read_value(answers[2], node, path)?;
            if args.json {
                let j = json!({"node": node, "path": path, "type": t.name(), "was": t.to_json(was), "value": t.to_json(now)});
                outln!("{j}");
            } else {
                outln!(
                    "node {node}: {path} = {} (was {}; read back after the write)",
                    t.show(now),
                    t.show(was)
                );
            }
            if !t.same(raw, now) {
                return Err(ExitError {
                    code: 2,
                    message: format!(
                        "node {node}: wrote {} to {path}, read back {} (the drive refused or limited it)",
                        t.show(raw),
                        t.show(now)
                    ),
                }
                .into());
            }
        }
    }
    Ok(())
}
