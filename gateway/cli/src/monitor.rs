//! `gateway monitor`: live decoded bus traffic, as text or JSON lines, until `--duration`
//! passes or a signal. Sends nothing.
//!
//! The bus is read on this thread and the lines are printed by another one, through a bounded
//! queue: a stdout that blocks (a pager, a full pipe) never holds the reading or a stop, and
//! lines that do not fit the queue are dropped and counted instead of piling up in memory.

use std::io::Write;
use std::sync::mpsc::{self, TrySendError};

use anyhow::bail;
use canjoint_protocol::DriveProtocol;
use canjoint_protocol::candump::frame_text;
use clap::Args;
use serde_json::{Value, json};

use crate::args::Cli;
use crate::decode::{Decoder, frame_json};
use crate::exit::ExitError;
use crate::experiment::{check_duration, prepared_bench};

/// Lines waiting for stdout.
const QUEUE_LINES: usize = 4096;

/// Arguments of `monitor`.
#[derive(Debug, Clone, Args)]
pub struct MonitorArgs {
    /// Stop after this many seconds (default: until Ctrl-C; 1 s on the embedded sim).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Print JSON lines (the `decode` objects plus `t_s`) instead of text.
    #[arg(long)]
    pub json: bool,
    /// Show frames of every node, not only those of `--node`.
    #[arg(long)]
    pub all_nodes: bool,
}

/// Listen and print.
pub fn run(cli: &Cli, args: &MonitorArgs) -> anyhow::Result<()> {
    let bench = prepared_bench(cli, canjoint_gateway::rig::Sends::Nothing)?;
    let duration_s = match (args.duration, &bench.bus) {
        (Some(d), _) => {
            check_duration("--duration", d, 1e7)?;
            d
        }
        (None, spec) if spec.is_sim() => 1.0,
        (None, _) => f64::INFINITY,
    };
    let decoder = match bench.protocol {
        DriveProtocol::Odrive(profile) => Decoder::Odrive(profile),
        protocol @ (DriveProtocol::Mit | DriveProtocol::Damiao) => {
            let node = bench.first_node();
            Decoder::Mit(
                bench.config.mit_ranges_of(node)?,
                bench.config.mit_dialect_of(protocol, node)?,
            )
        }
        other => bail!("monitor: no decoder for protocol {other}"),
    };
    let (mut bus, _probe) = bench.open_bus(None)?;
    let (lines, queue) = mpsc::sync_channel::<String>(QUEUE_LINES);
    let printer = std::thread::spawn(move || {
        let mut out = std::io::stdout().lock();
        for line in queue {
            if writeln!(out, "{line}").is_err() {
                return;
            }
        }
        let _ = out.flush();
    });
    let mut dropped = 0u64;
    let mut error_frames_seen = bus.stats().error_events;
    let end_s = bus.now_s() + duration_s;
    while bus.now_s() < end_s {
        if let Some(signal) = bench.options.interrupt.raised() {
            // Whatever is still queued may never be printed (stdout may be blocked).
            return Err(ExitError {
                code: 130,
                message: format!("interrupted ({signal})"),
            }
            .into());
        }
        let slice_end_s = (bus.now_s() + 0.05).min(end_s);
        let received = bus.recv_until(slice_end_s)?;
        let stats = bus.stats();
        if stats.error_events > error_frames_seen {
            error_frames_seen = stats.error_events;
            let names = stats
                .last_error
                .map_or_else(|| "error report".to_owned(), |e| e.names());
            let line = if args.json {
                json!({"t_s": bus.now_s(), "can_error": names, "can_error_frames": error_frames_seen}).to_string()
            } else {
                format!(
                    "{:>10.4} s  CAN error frame: {names} ({error_frames_seen} in all)",
                    bus.now_s()
                )
            };
            if lines.try_send(line).is_err() {
                dropped += 1;
            }
        }
        let Some(timed) = received else {
            continue;
        };
        let fields = match frame_json(&decoder, &timed.frame) {
            Ok(Value::Object(fields)) => fields,
            Ok(_) => serde_json::Map::new(),
            Err(e) => {
                let mut m = serde_json::Map::new();
                m.insert(
                    "error".into(),
                    json!(format!("{}: {e}", frame_text(&timed.frame))),
                );
                m
            }
        };
        let node = fields.get("node").and_then(Value::as_u64);
        if !args.all_nodes
            && node.is_some_and(|n| !bench.node_ids.iter().any(|&mine| u64::from(mine) == n))
        {
            continue;
        }
        let line = if args.json {
            let mut object = serde_json::Map::new();
            object.insert("t_s".into(), json!(timed.t_s));
            object.extend(fields);
            Value::Object(object).to_string()
        } else {
            let message = fields.get("message").and_then(Value::as_str).unwrap_or("?");
            let body = fields.get("fields").map_or(String::new(), Value::to_string);
            let error = fields.get("error").and_then(Value::as_str).unwrap_or("");
            format!(
                "{:>10.4} s  node {}  {message} {body}{error}",
                timed.t_s,
                node.map_or("-".to_owned(), |n| n.to_string())
            )
        };
        match lines.try_send(line) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => dropped += 1,
            Err(TrySendError::Disconnected(_)) => break,
        }
    }
    drop(lines);
    // Let the printer write what is queued, but never wait on a blocked stdout for long.
    let give_up = std::time::Instant::now() + std::time::Duration::from_secs(2);
    while !printer.is_finished() && bench.options.interrupt.raised().is_none() {
        if std::time::Instant::now() >= give_up {
            eprintln!("gateway: monitor: stdout is blocked; lines still queued are not printed");
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    if dropped > 0 {
        eprintln!("gateway: monitor: {dropped} lines dropped (stdout did not keep up)");
    }
    Ok(())
}
