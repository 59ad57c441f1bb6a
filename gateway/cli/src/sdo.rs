//! What `param` and `config` share: one fw 0.6 drive, the endpoint file of its firmware
//! (checked against the version the drive reports), and SDO accesses run over the bus with
//! a progress line on stderr.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use canjoint_gateway::Interrupt;
use canjoint_gateway::bus::{Bus, listen};
use canjoint_gateway::rig::Bench;
use canjoint_gateway::session::{DetectedDrive, Endpoints, SdoAccess, SdoAnswer, SdoExchange};
use canjoint_protocol::odrive::Profile;
use clap::Args;

use crate::args::Cli;
use crate::experiment::{odrive_profile_of, prepared_bench};

/// The endpoint file option.
#[derive(Debug, Clone, Args)]
pub struct EndpointArgs {
    /// The `flat_endpoints.json` of the drive's firmware release (default: `[drive]
    /// endpoints_file` of --config). A file of another release is refused.
    #[arg(long, global = true, value_name = "FILE")]
    pub endpoints: Option<PathBuf>,
}

/// One drive, open for SDO.
pub struct SdoDrive {
    /// The bench (its interrupt ends long exchanges).
    pub bench: Bench,
    /// The open bus.
    pub bus: Box<dyn Bus>,
    /// The node.
    pub node: u8,
    /// What detection found about it.
    pub drive: DetectedDrive,
    /// Its endpoint ids.
    pub endpoints: Endpoints,
}

impl SdoDrive {
    /// The one node of `--node`, asked for its firmware, which must be fw 0.6, and its
    /// endpoint file, which must be that firmware's.
    pub fn open(cli: &Cli, args: &EndpointArgs, command: &str) -> anyhow::Result<Self> {
        let bench = prepared_bench(cli, canjoint_gateway::rig::Sends::Commands)?;
        let [node] = bench.node_ids[..] else {
            bail!(
                "{command}: one node at a time (--node N); got {:?}",
                bench.node_ids
            );
        };
        let profile = odrive_profile_of(&bench, node, command, "no endpoints over CAN")?;
        if profile == Profile::Fw05 {
            bail!(
                "{command}: node {node} runs ODrive fw 0.5, which has no SDO over CAN (0x004/0x005 are Get_Encoder_Error and Get_Sensorless_Error there); use odrivetool over USB"
            );
        }
        let drive = bench
            .detected()
            .iter()
            .find(|d| d.node == node)
            .cloned()
            .context("the drive's firmware was not detected")?;
        let path = args
            .endpoints
            .clone()
            .or_else(|| bench.config.drive.endpoints_file.clone())
            .with_context(|| {
                format!(
                    "{command}: name the flat_endpoints.json of fw {} with --endpoints FILE (or [drive] endpoints_file)",
                    drive.firmware
                )
            })?;
        let endpoints = Endpoints::load(&path)?;
        endpoints.check_drive(node, &drive.firmware, drive.hardware_version.as_deref())?;
        let (bus, _probe) = bench.open_bus(None)?;
        Ok(SdoDrive {
            bench,
            bus,
            node,
            drive,
            endpoints,
        })
    }

    /// Runs `accesses` in order and returns one answer each. `label` names them in the
    /// progress line, printed every half second while they last.
    pub fn run(&mut self, accesses: Vec<SdoAccess>, label: &str) -> anyhow::Result<Vec<SdoAnswer>> {
        run_accesses(
            self.bus.as_mut(),
            &self.bench.options.interrupt,
            self.node,
            accesses,
            label,
        )
    }
}

/// Runs `accesses` to `node` on `bus` in order and returns one answer each. `label` names them
/// in the progress line, printed every half second while they last; `interrupt` ends the wait.
pub fn run_accesses(
    bus: &mut dyn Bus,
    interrupt: &Interrupt,
    node: u8,
    accesses: Vec<SdoAccess>,
    label: &str,
) -> anyhow::Result<Vec<SdoAnswer>> {
    let mut sdo = SdoExchange::new(node, accesses);
    let mut printed = Instant::now();
    let mut shown = false;
    while !sdo.done() {
        if let Some(frame) = sdo.poll(bus.now_s())? {
            bus.send(&frame)?;
        }
        let Some(wake_s) = sdo.wake_s() else {
            continue;
        };
        listen(bus, interrupt, node, wake_s, |bus, timed| {
            sdo.on_frame(&timed.frame);
            if let Some(frame) = sdo.poll(bus.now_s())? {
                bus.send(&frame)?;
            }
            Ok::<_, anyhow::Error>(sdo.done().then_some(()))
        })?;
        if printed.elapsed() >= Duration::from_millis(500) {
            let (done, all) = sdo.progress();
            eprintln!("{label}: {done} of {all}");
            printed = Instant::now();
            shown = true;
        }
    }
    if shown {
        let (done, all) = sdo.progress();
        eprintln!("{label}: {done} of {all}, done");
    }
    Ok(sdo.answers().to_vec())
}
