//! `gateway reboot`: reboots each drive (ODrive `Reboot`) and waits until it is back: two
//! heartbeats give its period, then the drive must fall silent for more than 1.5 periods and
//! send a heartbeat again. Says how long it was silent and the state it came back in. A drive
//! whose heartbeats go on without a gap for ten periods did not reboot (exit 2).

use canjoint_gateway::bus::Bus;
use canjoint_gateway::rig::Bench;
use canjoint_gateway::session::{DriveReboot, RebootReport};
use clap::Args;

use crate::args::Cli;
use crate::exit::ExitError;
use crate::experiment::{check_duration, odrive_profile_of, prepared_bench};
use canjoint_gateway::bus::listen;

/// Arguments of `reboot`.
#[derive(Debug, Clone, Args)]
pub struct RebootArgs {
    /// How long to wait for each drive to come back, s (at most 60).
    #[arg(long, default_value_t = 5.0)]
    pub timeout: f64,
    /// Print one JSON object per node instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Reboot and report.
pub fn run(cli: &Cli, args: &RebootArgs) -> anyhow::Result<()> {
    check_duration("--timeout", args.timeout, 60.0)?;
    let bench = prepared_bench(cli, canjoint_gateway::rig::Sends::Commands)?;
    let (mut bus, _probe) = bench.open_bus(None)?;
    for &node in &bench.node_ids {
        let report = reboot(&bench, bus.as_mut(), node, args.timeout)?;
        if args.json {
            outln!("{}", serde_json::to_string(&report)?);
        } else {
            outln!(
                "node {}: back after {:.3} s ({:.3} s silent; heartbeat every {:.3} s), {}",
                report.node,
                report.back_after_s,
                report.silent_s,
                report.heartbeat_period_s,
                report.axis_state
            );
        }
    }
    Ok(())
}

fn reboot(
    bench: &Bench,
    bus: &mut dyn Bus,
    node: u8,
    timeout_s: f64,
) -> anyhow::Result<RebootReport> {
    let profile = odrive_profile_of(bench, node, "reboot", "no reboot message")?;
    wait_reboot(
        bench,
        bus,
        &mut DriveReboot::new(profile, node),
        timeout_s,
        "reboot",
    )
}

/// Sends `rebooting`'s request once its heartbeat period is known and waits until the drive
/// is back; `what` names the request in errors ("reboot", "save").
pub fn wait_reboot(
    bench: &Bench,
    bus: &mut dyn Bus,
    rebooting: &mut DriveReboot,
    timeout_s: f64,
    what: &str,
) -> anyhow::Result<RebootReport> {
    let node = rebooting.node_id();
    let deadline_s = bus.now_s() + timeout_s;
    let mut sent = false;
    listen(
        bus,
        &bench.options.interrupt,
        node,
        deadline_s,
        |bus, timed| {
            rebooting.on_frame(&timed.frame, timed.t_s);
            if !sent && rebooting.ready() {
                let frame = rebooting.reboot_frame(bus.now_s())?;
                bus.send(&frame)?;
                sent = true;
            }
            Ok::<_, anyhow::Error>(
                (rebooting.outcome().is_some() || rebooting.ignored()).then_some(()),
            )
        },
    )?;
    if let Some(report) = rebooting.outcome() {
        return Ok(report.clone());
    }
    let bus_name = bus.bus_of(node);
    let message = match rebooting.heard_since_request_s() {
        _ if !sent => format!(
            "node {node} on {bus_name}: fewer than two heartbeats within {timeout_s} s, so no {what} was asked for"
        ),
        Some(heard_s) => format!(
            "node {node} on {bus_name} did not restart after the {what} request: its heartbeats went on without a gap for {heard_s:.3} s"
        ),
        None => format!(
            "node {node} on {bus_name}: silent since the {what} request, not back within {timeout_s} s"
        ),
    };
    Err(ExitError { code: 2, message }.into())
}
