//! `gateway status`: one look at the drive — state, errors by name, bus voltage, temperature,
//! firmware version where the profile has one, whether its watchdog can be armed, whether its
//! torque constant agrees with the gateway's (fw 0.6 with an endpoint file), and the load
//! a control loop at the configured rate would put on its CAN bus, and the CAN error frames
//! seen while listening (bus health). Sends no torque. Every
//! wait is bounded by `--timeout` and honours Ctrl-C.

use anyhow::bail;
use canjoint_gateway::bus::Bus;
use canjoint_gateway::rig::Bench;
use canjoint_gateway::server::plan_bus_loads;
use canjoint_gateway::session::{
    Endpoints, KT_AGREEMENT, OdriveStatus, SdoAccess, SdoAnswer, StatusReport, kt_disagreement,
    mit_status, mit_status_frames,
};
use canjoint_protocol::DriveProtocol;
use canjoint_protocol::odrive::Profile;
use clap::Args;

use crate::args::Cli;
use crate::exit::ExitError;
use crate::experiment::{check_duration, prepared_bench};
use crate::sdo::run_accesses;
use canjoint_gateway::bus::listen;

/// Arguments of `status`.
#[derive(Debug, Clone, Args)]
pub struct StatusArgs {
    /// How long to listen for the answers, s (at most 60).
    #[arg(long, default_value_t = 0.5)]
    pub timeout: f64,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Ask and print.
pub fn run(cli: &Cli, args: &StatusArgs) -> anyhow::Result<()> {
    check_duration("--timeout", args.timeout, 60.0)?;
    let bench = prepared_bench(cli, canjoint_gateway::rig::Sends::Requests)?;
    let (mut bus, _probe) = bench.open_bus(None)?;
    let sessions = bench.sessions(bus.as_ref(), false)?;
    let control = &bench.config.control;
    let loads = plan_bus_loads(
        bus.as_ref(),
        &sessions,
        control.rate_hz,
        control.bandwidth_hz,
        control.bitrate_bit_s,
        control.data_bitrate_bit_s,
    );
    for (session, &node) in sessions.iter().zip(&bench.node_ids) {
        let mut report = status_of(&bench, bus.as_mut(), node, args.timeout)?;
        report.protocol = Some(bench.config.protocol_of(bench.protocol, node).cli_name());
        if let Some(drive) = bench.detected().iter().find(|d| d.node == node) {
            report
                .firmware_version
                .get_or_insert_with(|| drive.firmware.clone());
            report.hardware_version = report
                .hardware_version
                .take()
                .or(drive.hardware_version.clone());
        }
        kt_check(&bench, bus.as_mut(), node, &mut report)?;
        report.can_bus = Some(bus.bus_of(node));
        for load in &loads {
            match load {
                Ok(load) if load.nodes.contains(&node) => {
                    report.can_bus_planned_load_pct = Some(load.planned_load_pct);
                }
                Err(refused) if refused.bus() == bus.bus_of(node) => {
                    report.can_bus_refusal = Some(refused.to_string());
                }
                _ => {}
            }
        }
        let stats = bus.stats();
        report.can_bus_error_frames = Some(stats.error_events);
        report.can_bus_last_error = stats.last_error.map(|e| e.names());
        report.watchdog = Some(match session.watchdog_frames(true) {
            Ok(_) => format!(
                "armed over CAN for each run ({} s timeout, from [drive] endpoints_file)",
                bench.config.drive.watchdog_timeout_s
            ),
            Err(why) => why.to_string(),
        });
        if args.json {
            outln!("{}", serde_json::to_string(&report)?);
        } else {
            print_text(&report);
        }
    }
    Ok(())
}

/// The drive's torque constant against the gateway's, read over SDO where the drive runs
/// fw 0.6 and `[drive] endpoints_file` names its endpoints: the check every run's start-up
/// makes there.
fn kt_check(
    bench: &Bench,
    bus: &mut dyn Bus,
    node: u8,
    report: &mut StatusReport,
) -> anyhow::Result<()> {
    let fw06 =
        bench.config.protocol_of(bench.protocol, node) == DriveProtocol::Odrive(Profile::Fw06);
    let Some(path) = bench.config.drive.endpoints_file.as_ref().filter(|_| fw06) else {
        return Ok(());
    };
    let endpoints = Endpoints::load(path)?;
    if let Some(firmware) = &report.firmware_version {
        if let Err(e) = endpoints.check_drive(node, firmware, report.hardware_version.as_deref()) {
            report.kt_check = Some(format!("not checked: {e}"));
            return Ok(());
        }
    }
    let Some(id) = endpoints.torque_constant_id() else {
        report.kt_check = Some(format!(
            "not checked: {} has no float axis0.config.motor.torque_constant",
            path.display()
        ));
        return Ok(());
    };
    let answers = run_accesses(
        bus,
        &bench.options.interrupt,
        node,
        vec![SdoAccess::read(id)],
        "K_t",
    )?;
    let gateway_kt = bench.config.drive_of(node).units.kt_nm_per_a;
    report.kt_check = Some(match answers.first() {
        Some(&SdoAnswer::Value(raw)) => {
            let drive_kt = f32::from_bits(raw);
            report.drive_kt_nm_per_a = Some(f64::from(drive_kt));
            match kt_disagreement(drive_kt, gateway_kt) {
                None => format!(
                    "the drive's {drive_kt} N·m/A agrees with the gateway's {gateway_kt} N·m/A (within {:.0} %)",
                    100.0 * KT_AGREEMENT
                ),
                Some(why) => format!("{why}; a run's start-up refuses this"),
            }
        }
        _ => "not checked: the drive did not answer the read of axis0.config.motor.torque_constant"
            .to_owned(),
    });
    Ok(())
}

/// Ask one node and collect its report.
fn status_of(
    bench: &Bench,
    bus: &mut dyn Bus,
    node: u8,
    timeout_s: f64,
) -> anyhow::Result<StatusReport> {
    let deadline_s = bus.now_s() + timeout_s;
    let bus_name = bus.bus_of(node);
    let silent = || ExitError {
        code: 2,
        message: format!("node {node} silent on {bus_name}: nothing heard within {timeout_s} s"),
    };
    Ok(match bench.config.protocol_of(bench.protocol, node) {
        DriveProtocol::Odrive(profile) => {
            let mut status = OdriveStatus::new(profile, node);
            for frame in status.requests(bus.carries_remote_frames())? {
                bus.send(&frame)?;
            }
            listen(
                bus,
                &bench.options.interrupt,
                node,
                deadline_s,
                |_, timed| {
                    status.on_frame(&timed.frame);
                    Ok::<_, anyhow::Error>(status.is_complete().then_some(()))
                },
            )?;
            if !status.heard() {
                return Err(silent().into());
            }
            status.report().clone()
        }
        protocol @ (DriveProtocol::Mit | DriveProtocol::Damiao) => {
            let ranges = bench.config.mit_ranges_of(node)?;
            let dialect = bench.config.mit_dialect_of(protocol, node)?;
            let [enter, zero, exit] = mit_status_frames(node, &ranges)?;
            // A Damiao motor answers a command even while disabled, with its state: it is
            // not enabled for a look. A MIT motor answers in motor mode only.
            let mit = protocol == DriveProtocol::Mit;
            if mit {
                bus.send(&enter)?;
            }
            bus.send(&zero)?;
            let report = listen(
                bus,
                &bench.options.interrupt,
                node,
                deadline_s,
                |_, timed| Ok::<_, anyhow::Error>(mit_status(&timed.frame, node, &ranges, dialect)),
            )?;
            if mit {
                bus.send(&exit)?;
            }
            report.ok_or_else(silent)?
        }
        other => bail!("status: no status for protocol {other}"),
    })
}

fn print_text(r: &StatusReport) {
    let show = |v: Option<f64>, unit: &str| v.map_or("-".to_owned(), |x| format!("{x:.3} {unit}"));
    match r.protocol {
        Some(protocol) => outln!("node {} ({protocol})", r.node),
        None => outln!("node {}", r.node),
    }
    if let Some(state) = &r.axis_state {
        outln!("  state: {state}");
    }
    outln!(
        "  errors: {}",
        if r.errors.is_empty() {
            "none".to_owned()
        } else {
            r.errors.join(", ")
        }
    );
    if !r.disarm_reason.is_empty() {
        outln!("  disarm reason: {}", r.disarm_reason.join(", "));
    }
    if let Some(p) = &r.procedure_result {
        outln!("  procedure result: {p}");
    }
    match (&r.firmware_version, &r.hardware_version) {
        (Some(v), Some(hw)) => outln!("  firmware {v}, hardware {hw}"),
        (Some(v), None) => outln!("  firmware {v}"),
        _ => {}
    }
    outln!(
        "  bus: {} / {}",
        show(r.bus_voltage_v, "V"),
        show(r.bus_current_a, "A")
    );
    outln!(
        "  temperature: FET {} / motor {}",
        show(r.fet_temperature_c, "°C"),
        show(r.motor_temperature_c, "°C")
    );
    outln!(
        "  position {}   velocity {}{}",
        show(r.position, r.position_unit.unwrap_or("")),
        show(r.velocity, r.velocity_unit.unwrap_or("")),
        r.torque_nm
            .map_or(String::new(), |t| format!("   torque {t:.3} N·m"))
    );
    if let Some(w) = &r.watchdog {
        outln!("  watchdog: {w}");
    }
    if let Some(k) = &r.kt_check {
        outln!("  K_t: {k}");
    }
    if let Some(can_bus) = &r.can_bus {
        match (r.can_bus_planned_load_pct, &r.can_bus_refusal) {
            (Some(pct), _) => {
                outln!("  on {can_bus}: the control loop would load it to {pct:.1} %")
            }
            (None, Some(why)) => {
                outln!("  on {can_bus}: the control loop would be refused: {why}")
            }
            (None, None) => outln!("  on {can_bus}"),
        }
        match (r.can_bus_error_frames, &r.can_bus_last_error) {
            (Some(0), _) => outln!("  bus health: no CAN error frames"),
            (Some(n), Some(last)) => {
                outln!("  bus health: {n} CAN error frames, the last: {last}")
            }
            (Some(n), None) => outln!("  bus health: {n} CAN error reports"),
            (None, _) => {}
        }
    }
}
