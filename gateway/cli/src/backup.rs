//! `gateway config backup FILE.json` and `gateway config restore FILE.json [--save]`: one fw
//! 0.6 drive's configuration (its writable `config` endpoints) read into a JSON file, and
//! written back from it. Restore refuses a backup of other firmware, or one with a value its
//! endpoint cannot hold, before writing anything; it writes every value, reads each back and
//! names each that differs (exit 2). `--save` then saves to flash (the drive restarts) and
//! checks the values once more after the restart.

use std::path::PathBuf;

use anyhow::{Context, bail};
use canjoint_gateway::session::{ConfigBackup, DriveReboot, Mismatch, SdoAccess, SdoAnswer};
use canjoint_protocol::odrive::Profile;
use clap::{Args, Subcommand};

use crate::args::Cli;
use crate::exit::ExitError;
use crate::reboot::wait_reboot;
use crate::sdo::{EndpointArgs, SdoDrive};

/// Arguments of `config`.
#[derive(Debug, Clone, Args)]
pub struct ConfigArgs {
    #[command(subcommand)]
    pub action: ConfigAction,
    #[command(flatten)]
    pub endpoints: EndpointArgs,
}

/// `backup` or `restore`.
#[derive(Debug, Clone, Subcommand)]
pub enum ConfigAction {
    /// Read the drive's configuration into FILE (JSON).
    Backup {
        /// Where to write it.
        file: PathBuf,
    },
    /// Write FILE's values to the drive, read them back and verify each.
    Restore {
        /// A file `config backup` wrote.
        file: PathBuf,
        /// Then save the configuration to flash (the drive restarts) and verify again.
        #[arg(long)]
        save: bool,
        /// How long to wait for the drive to come back after --save, s (at most 60).
        #[arg(long, default_value_t = 10.0)]
        timeout: f64,
    },
}

/// Backup or restore.
pub fn run(cli: &Cli, args: &ConfigArgs) -> anyhow::Result<()> {
    let mut drive = SdoDrive::open(cli, &args.endpoints, "config")?;
    match &args.action {
        ConfigAction::Backup { file } => backup(&mut drive, file),
        ConfigAction::Restore {
            file,
            save,
            timeout,
        } => {
            crate::experiment::check_duration("--timeout", *timeout, 60.0)?;
            restore(&mut drive, file, *save, *timeout)
        }
    }
}

fn backup(drive: &mut SdoDrive, file: &PathBuf) -> anyhow::Result<()> {
    let targets: Vec<_> = ConfigBackup::endpoints(&drive.endpoints)
        .map(|(e, t)| (e.path.clone(), e.id, t))
        .collect();
    if targets.is_empty() {
        bail!(
            "{} has no writable configuration endpoints",
            drive.endpoints.origin()
        );
    }
    let accesses = targets
        .iter()
        .map(|(_, id, _)| SdoAccess::read(*id))
        .collect();
    let answers = drive.run(accesses, "config backup")?;
    let mut values = std::collections::BTreeMap::new();
    let mut unanswered = Vec::new();
    for ((path, _, t), answer) in targets.into_iter().zip(answers) {
        match answer {
            SdoAnswer::Value(raw) => {
                values.insert(path, t.to_json(raw));
            }
            _ => unanswered.push(path),
        }
    }
    if !unanswered.is_empty() {
        return Err(ExitError {
            code: 2,
            message: format!(
                "node {}: no answer for {} of {} endpoints ({}); no backup written",
                drive.node,
                unanswered.len(),
                unanswered.len() + values.len(),
                unanswered.join(", ")
            ),
        }
        .into());
    }
    let count = values.len();
    let backup = ConfigBackup {
        fw_version: drive.drive.firmware.clone(),
        hw_version: drive.drive.hardware_version.clone(),
        node: drive.node,
        values,
    };
    let text = serde_json::to_string_pretty(&backup)? + "\n";
    std::fs::write(file, text).with_context(|| format!("writing {}", file.display()))?;
    outln!(
        "node {}: {count} values of fw {} saved to {}",
        drive.node,
        backup.fw_version,
        file.display()
    );
    Ok(())
}

fn restore(
    drive: &mut SdoDrive,
    file: &std::path::Path,
    save: bool,
    timeout_s: f64,
) -> anyhow::Result<()> {
    let backup = ConfigBackup::from_file(file)?;
    let node = drive.node;
    if backup.fw_version != drive.drive.firmware {
        bail!(
            "{} is a backup of fw {}, but node {node} runs fw {}: endpoints differ between releases; nothing written",
            file.display(),
            backup.fw_version,
            drive.drive.firmware
        );
    }
    let writes = backup.plan(&drive.endpoints).map_err(|problems| {
        anyhow::anyhow!(
            "{} cannot be restored, nothing written:\n  {}",
            file.display(),
            problems.join("\n  ")
        )
    })?;
    let mut accesses: Vec<_> = writes
        .iter()
        .map(|w| SdoAccess::write(w.id, w.raw))
        .collect();
    accesses.extend(writes.iter().map(|w| SdoAccess::read(w.id)));
    let answers = drive.run(accesses, "config restore")?;
    let read_back = |answers: &[SdoAnswer]| -> Vec<Option<u32>> {
        answers
            .iter()
            .map(|a| match a {
                SdoAnswer::Value(raw) => Some(*raw),
                _ => None,
            })
            .collect()
    };
    check(
        node,
        "restore",
        &ConfigBackup::mismatches(&writes, &read_back(&answers[writes.len()..])),
    )?;
    outln!(
        "node {node}: {} values written and read back from {}",
        writes.len(),
        file.display()
    );
    if save {
        let mut saving = DriveReboot::new(Profile::Fw06, node).saving();
        let report = wait_reboot(
            &drive.bench,
            drive.bus.as_mut(),
            &mut saving,
            timeout_s,
            "save",
        )?;
        let answers = drive.run(
            writes.iter().map(|w| SdoAccess::read(w.id)).collect(),
            "config verify",
        )?;
        check(
            node,
            "the save and restart",
            &ConfigBackup::mismatches(&writes, &read_back(&answers)),
        )?;
        outln!(
            "node {node}: saved; back after {:.3} s with every value kept",
            report.back_after_s
        );
    }
    Ok(())
}

fn check(node: u8, after: &str, mismatches: &[Mismatch]) -> anyhow::Result<()> {
    if mismatches.is_empty() {
        return Ok(());
    }
    for m in mismatches {
        eprintln!(
            "node {node}: {}: wrote {}, read back {}",
            m.path, m.wrote, m.read
        );
    }
    Err(ExitError {
        code: 2,
        message: format!(
            "node {node}: {} of the values differ after {after} ({})",
            mismatches.len(),
            mismatches
                .iter()
                .map(|m| m.path.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
    .into())
}
