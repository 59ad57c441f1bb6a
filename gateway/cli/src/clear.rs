//! `gateway clear`: clears each drive's errors (ODrive `Clear_Errors`; Damiao clear-error,
//! `…FB`) and names the ones it cleared and any whose cause persists. Sends no torque and no state change: a drive that
//! was disarmed stays IDLE until a run or `serve` brings it up. Exits 2 while errors remain.

use canjoint_gateway::bus::Bus;
use canjoint_gateway::rig::Bench;
use canjoint_gateway::session::{ClearReport, DamiaoClearing, ErrorClearing, MitDialect};
use canjoint_protocol::DriveProtocol;
use clap::Args;

use crate::args::Cli;
use crate::exit::ExitError;
use crate::experiment::{check_duration, odrive_profile_of, prepared_bench};
use canjoint_gateway::bus::listen;

/// Arguments of `clear`.
#[derive(Debug, Clone, Args)]
pub struct ClearArgs {
    /// How long to wait for each drive's heartbeats, s (at most 60; three heartbeats are
    /// needed: one before the clear, two after).
    #[arg(long, default_value_t = 1.0)]
    pub timeout: f64,
    /// Print one JSON object per node instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Clear and report.
pub fn run(cli: &Cli, args: &ClearArgs) -> anyhow::Result<()> {
    check_duration("--timeout", args.timeout, 60.0)?;
    let bench = prepared_bench(cli, canjoint_gateway::rig::Sends::Commands)?;
    let (mut bus, _probe) = bench.open_bus(None)?;
    let mut persisting = Vec::new();
    for &node in &bench.node_ids {
        let report = clear(&bench, bus.as_mut(), node, args.timeout)?;
        if args.json {
            outln!("{}", serde_json::to_string(&report)?);
        } else {
            print_text(&report);
        }
        if !report.remaining.is_empty() {
            persisting.push(format!("node {node}: {}", report.remaining.join(", ")));
        }
    }
    if !persisting.is_empty() {
        return Err(ExitError {
            code: 2,
            message: format!(
                "errors still active after the clear (their cause persists): {}",
                persisting.join("; ")
            ),
        }
        .into());
    }
    Ok(())
}

/// Clears one node's errors: a heartbeat to learn them, `Clear_Errors`, two heartbeats.
fn clear(
    bench: &Bench,
    bus: &mut dyn Bus,
    node: u8,
    timeout_s: f64,
) -> anyhow::Result<ClearReport> {
    if bench.config.protocol_of(bench.protocol, node) == DriveProtocol::Damiao {
        return clear_damiao(bench, bus, node, timeout_s);
    }
    let profile = odrive_profile_of(bench, node, "clear", "no message that clears errors")?;
    let deadline_s = bus.now_s() + timeout_s;
    let mut clearing = ErrorClearing::new(profile, node);
    let mut sent = false;
    let report = listen(
        bus,
        &bench.options.interrupt,
        node,
        deadline_s,
        |bus, timed| {
            clearing.on_frame(&timed.frame);
            if !sent && clearing.ready_to_clear() {
                bus.send(&clearing.clear_frame()?)?;
                sent = true;
            }
            Ok::<_, anyhow::Error>(clearing.report())
        },
    )?;
    report.ok_or_else(|| {
        let when = if sent {
            "after Clear_Errors"
        } else {
            "before the clear"
        };
        ExitError {
            code: 2,
            message: format!(
                "node {node} on {}: too few heartbeats within {timeout_s} s {when} (a heartbeat period is 0.1 s by default)",
                bus.bus_of(node)
            ),
        }
        .into()
    })
}

/// Clears a Damiao motor's error: its state from a zero command's reply, clear-error, the
/// state after from that frame's reply.
fn clear_damiao(
    bench: &Bench,
    bus: &mut dyn Bus,
    node: u8,
    timeout_s: f64,
) -> anyhow::Result<ClearReport> {
    let MitDialect::Damiao { master_id } =
        bench.config.mit_dialect_of(DriveProtocol::Damiao, node)?
    else {
        unreachable!("a Damiao node has the Damiao dialect");
    };
    let mut clearing = DamiaoClearing::new(node, master_id, bench.config.mit_ranges_of(node)?);
    let deadline_s = bus.now_s() + timeout_s;
    bus.send(&clearing.state_request()?)?;
    let report = listen(
        bus,
        &bench.options.interrupt,
        node,
        deadline_s,
        |bus, timed| {
            if let Some(clear) = clearing.on_frame(&timed.frame) {
                bus.send(&clear?)?;
            }
            Ok::<_, anyhow::Error>(clearing.report())
        },
    )?;
    report.ok_or_else(|| {
        ExitError {
            code: 2,
            message: format!(
                "motor {node} on {}: no reply under master id 0x{master_id:X} within {timeout_s} s (is `[mit] reply_id` its MST_ID?)",
                bus.bus_of(node)
            ),
        }
        .into()
    })
}

fn print_text(r: &ClearReport) {
    let state = r.axis_state.as_deref().unwrap_or("state unknown");
    let cleared = if r.cleared.is_empty() {
        "no errors to clear".to_owned()
    } else {
        format!("cleared {}", r.cleared.join(", "))
    };
    let remaining = if r.remaining.is_empty() {
        "none remain".to_owned()
    } else {
        format!("still active: {}", r.remaining.join(", "))
    };
    outln!("node {}: {cleared}; {remaining} ({state})", r.node);
}
