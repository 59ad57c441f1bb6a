//! `gateway enumerate`: lists the ODrives on a bus, whatever their node ids and firmware.
//! It listens for heartbeats (both firmwares send them unasked), then asks each drive heard
//! for `Get_Version`. An answer says fw 0.6, with the firmware and hardware versions; where
//! the bus carries remote frames the drive is then asked for its serial number too. A drive
//! that lets three heartbeats pass without an answer runs fw 0.5. Each line names the
//! `--protocol` for that drive. Sends no command that moves anything.

use std::collections::BTreeMap;

use anyhow::bail;
use canjoint_gateway::session::{
    DetectedDrive, FirmwareDetection, SILENT_HEARTBEATS, heartbeat_node,
};
use clap::Args;

use crate::args::Cli;
use crate::exit::ExitError;
use crate::experiment::{check_duration, setup};
use canjoint_gateway::bus::listen_on;

/// Arguments of `enumerate`.
#[derive(Debug, Clone, Args)]
pub struct EnumerateArgs {
    /// How long to listen for heartbeats, s (at most 60; ODrives send one every 0.1 s by
    /// default).
    #[arg(long, default_value_t = 0.5)]
    pub listen: f64,
    /// How long to wait for the drives' answers after that, s (at most 60; fw 0.5 is told
    /// by three heartbeats without one).
    #[arg(long, default_value_t = 1.0)]
    pub timeout: f64,
    /// Print one JSON object per drive instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Listen, ask and list.
pub fn run(cli: &Cli, args: &EnumerateArgs) -> anyhow::Result<()> {
    check_duration("--listen", args.listen, 60.0)?;
    check_duration("--timeout", args.timeout, 60.0)?;
    if !cli.protocol.is_odrive() {
        bail!(
            "enumerate: {} motors send nothing unasked, so a bus of them cannot be listed; name them with --node and use status",
            cli.protocol
        );
    }
    let setup = setup(cli, cli.config()?)?;
    let (mut bus, _probe) = setup.open_unprepared()?;
    let bus = bus.as_mut();
    let mut found: BTreeMap<u8, FirmwareDetection> = BTreeMap::new();
    let listen_until_s = bus.now_s() + args.listen;
    listen_on(
        bus,
        &setup.options.interrupt,
        None,
        listen_until_s,
        |_, timed| {
            if let Some(node) = heartbeat_node(&timed.frame) {
                found
                    .entry(node)
                    .or_insert_with(|| FirmwareDetection::new(node));
            }
            Ok::<_, anyhow::Error>(None::<()>)
        },
    )?;
    if found.is_empty() {
        return Err(ExitError {
            code: 2,
            message: format!(
                "no heartbeat on {} within {} s: no ODrive there, or it is unpowered or its heartbeat is off",
                bus.describe(),
                args.listen
            ),
        }
        .into());
    }
    let rtr = bus.carries_remote_frames();
    for detection in found.values_mut() {
        bus.send(&detection.request(rtr)?)?;
    }
    let deadline_s = bus.now_s() + args.timeout;
    listen_on(
        bus,
        &setup.options.interrupt,
        None,
        deadline_s,
        |bus, timed| {
            for detection in found.values_mut() {
                detection.on_frame(&timed.frame);
                if let Some(follow_up) = detection.follow_up() {
                    bus.send(&follow_up?)?;
                }
            }
            Ok::<_, anyhow::Error>(found.values().all(|d| d.outcome().is_some()).then_some(()))
        },
    )?;
    for (&node, detection) in &found {
        match detection.outcome() {
            Some(drive) if args.json => outln!("{}", serde_json::to_string(&drive)?),
            Some(drive) => print_text(&drive),
            None if args.json => outln!(
                "{}",
                serde_json::json!({"node": node, "protocol": null, "firmware": null})
            ),
            None => outln!(
                "node {node}: firmware unknown (no version reply and fewer than {SILENT_HEARTBEATS} heartbeats within {} s)",
                args.timeout
            ),
        }
    }
    Ok(())
}

fn print_text(d: &DetectedDrive) {
    let mut line = format!("node {}: ODrive fw {}", d.node, d.firmware);
    if let Some(hw) = &d.hardware_version {
        line += &format!(", hardware {hw}");
    }
    if let Some(serial) = &d.serial_number {
        line += &format!(", serial {serial}");
    }
    outln!("{line}   (--protocol {})", d.protocol);
}
