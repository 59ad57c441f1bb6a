//! Embedding the joint server in another Rust program.
//!
//! ```text
//! cargo run -p canjoint-gateway --example embed                       # the embedded simulated joint
//! cargo run -p canjoint-gateway --example embed -- vcan0              # a SocketCAN interface
//! cargo run -p canjoint-gateway --example embed -- socketcand://127.0.0.1:29536/vcan0
//! ```
//!
//! The program opens its run as the `gateway` command does, through the library's composition
//! root ([`canjoint_gateway::rig`]): from a [`GatewayConfig`] (here the defaults: one ODrive
//! axis, node 0, the reference bench joint; `GatewayConfig::load` reads a file instead) and
//! the bus, it asks the drive which firmware it runs before anything else is sent, listens
//! for another master, builds the drive session and the server, and starts it. It then holds
//! the joint, runs a velocity step and prints the observer's friction estimate from the state
//! snapshots every 0.2 s, and shuts the server down. Shutting down is the server's safe stop: zero
//! torque, then the drive IDLE, confirmed by the drive. SIGINT (Ctrl-C), SIGTERM, SIGHUP and
//! SIGQUIT lead to the same safe stop at any point.
//!
//! The simulated joint runs at real-time pace here, as a real joint would, so the program
//! takes about three seconds on any bus. On a real joint the step turns the link by about
//! 1 rad: make sure it is free to move.

use std::error::Error;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::Duration;

use canjoint_gateway::Interrupt;
use canjoint_gateway::bus::BusSpec;
use canjoint_gateway::config::GatewayConfig;
#[cfg(feature = "sim")]
use canjoint_gateway::rig::{RunOptions, SimOptions};
use canjoint_gateway::rig::{Sends, Setup};
use canjoint_gateway::server::{
    Command, JointServer, JointState, Outcome, Reply, Snapshot, Subscription, Then,
};
use canjoint_protocol::ProtocolChoice;

/// The joint's node id; its drive is an ODrive whose firmware is asked.
const NODE_ID: u8 = 0;
/// How long the joint holds before the step, s.
const HOLD_S: f64 = 0.5;
/// The step: final velocity, rad/s, and length, s.
const STEP_VEL_RAD_S: f64 = 0.5;
const STEP_S: f64 = 2.0;
/// Snapshot interval, s of bus time.
const PRINT_EVERY_S: f64 = 0.2;
/// The step's last part, where the velocity is steady, s: its estimates are averaged.
const STEADY_FROM_S: f64 = 1.0;

type AnyError = Box<dyn Error>;

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("embed: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), AnyError> {
    let spec: BusSpec = std::env::args()
        .nth(1)
        .as_deref()
        .unwrap_or("sim")
        .parse()?;
    let setup = Setup::new(
        spec,
        ProtocolChoice::DetectOdrive,
        vec![NODE_ID],
        GatewayConfig::default(),
        Interrupt::on_signals()?,
    );
    // The simulated joint runs at real-time pace, as a real joint would.
    #[cfg(feature = "sim")]
    let setup = Setup {
        options: RunOptions {
            sim: SimOptions {
                real_time: true,
                ..SimOptions::default()
            },
            ..setup.options
        },
        ..setup
    };
    let bench = setup.prepare(Sends::Commands)?;
    for note in bench.watchdog_notes() {
        eprintln!("embed: {note}");
    }
    let mut builder = bench.server_builder(false);
    let every = (bench.config.control.rate_hz * PRINT_EVERY_S).round() as u64;
    let states = builder.subscribe(Subscription::decimated(every));
    let server = bench.serve(builder)?;
    println!(
        "serving node {NODE_ID} on {} ({})",
        bench.bus, bench.protocol
    );

    // Whatever happens in the session, the server ends in its safe stop, and its outcome
    // says why it ended.
    let session = hold_and_step(&server, &states);
    let outcome = server.shutdown();
    report(session, &outcome)
}

/// What the session measured.
struct Summary {
    /// Mean friction estimate over the step's steady part, N·m.
    estimate_nm: f64,
    /// The plant's true friction over the same snapshots, N·m (simulated joint only).
    truth_nm: Option<f64>,
}

/// Holds the joint for [`HOLD_S`], then runs the velocity step, printing its snapshots.
fn hold_and_step(
    server: &JointServer,
    states: &Receiver<Arc<Snapshot>>,
) -> Result<Summary, AnyError> {
    let client = server.client();
    // The server takes commands once the drive is in closed loop.
    motion_id(client.send(Command::Hold { joint: None })?)?;
    let mut hold_until_s = None;
    loop {
        let (t_s, joint) = next_state(states)?;
        let until_s = *hold_until_s.get_or_insert(t_s + HOLD_S);
        if t_s >= until_s {
            print_state("hold", t_s, &joint);
            break;
        }
    }

    let step = client.send(Command::Step {
        joint: None,
        vel_rad_s: STEP_VEL_RAD_S,
        ramp_s: 0.0,
        duration_s: STEP_S,
        then: Then::Idle,
    })?;
    let step_id = motion_id(step)?;
    let (mut estimates, mut truths) = (Vec::new(), Vec::new());
    let mut seen = false;
    loop {
        let (t_s, joint) = next_state(states)?;
        if joint.motion.id == step_id {
            seen = true;
            print_state("step", t_s, &joint);
            if joint.motion.elapsed_s >= STEADY_FROM_S {
                estimates.push(joint.friction_est_nm);
                truths.extend(joint.probe.friction_nm);
            }
        } else if seen {
            // The step has ended; the joint holds again (the idle behaviour).
            print_state("hold", t_s, &joint);
            break;
        }
    }
    let estimate_nm = mean(&estimates).ok_or("no snapshot of the step's steady part")?;
    let truth_nm = (truths.len() == estimates.len())
        .then(|| mean(&truths))
        .flatten();
    Ok(Summary {
        estimate_nm,
        truth_nm,
    })
}

/// The next snapshot with the joint in it: its bus time and the joint's state.
fn next_state(states: &Receiver<Arc<Snapshot>>) -> Result<(f64, JointState), AnyError> {
    loop {
        match states.recv_timeout(Duration::from_secs(2)) {
            Ok(snapshot) => {
                if let Some(joint) = snapshot.joints.first() {
                    return Ok((snapshot.t_s, *joint));
                }
            }
            Err(RecvTimeoutError::Timeout) => return Err("no state from the server for 2 s".into()),
            Err(RecvTimeoutError::Disconnected) => return Err("the server has stopped".into()),
        }
    }
}

fn print_state(what: &str, t_s: f64, joint: &JointState) {
    let truth = match joint.probe.friction_nm {
        Some(nm) => format!(" (true {nm:6.3} N·m)"),
        None => String::new(),
    };
    println!(
        "t = {t_s:5.2} s  {what:<4}  q = {:6.3} rad  q̇ = {:6.3} rad/s  friction estimate {:6.3} N·m{truth}",
        joint.q_rad, joint.qd_rad_s, joint.friction_est_nm
    );
}

/// The motion id of an accepted command.
fn motion_id(reply: Reply) -> Result<u64, AnyError> {
    match reply {
        Reply::Ok {
            motion: Some(id), ..
        } => Ok(id),
        Reply::Ok { cmd, .. } => Err(format!("`{cmd}` started no motion").into()),
        Reply::Error { cmd, error, .. } => Err(format!("`{cmd}` refused: {error}").into()),
    }
}

/// Prints how the server ended; an error if it stopped on a fault or the stop failed.
fn report(session: Result<Summary, AnyError>, outcome: &Outcome) -> Result<(), AnyError> {
    if let Ok(summary) = &session {
        let truth = match summary.truth_nm {
            Some(nm) => format!(" (simulated plant: {nm:.3} N·m)"),
            None => String::new(),
        };
        println!(
            "friction at {STEP_VEL_RAD_S} rad/s: {:.3} N·m{truth}",
            summary.estimate_nm
        );
    }
    let timing = &outcome.timing;
    println!(
        "ended after {:.2} s of bus time: {} cycles, {} late, {} lost",
        outcome.elapsed_s, timing.cycles, timing.late_cycles, timing.lost_cycles
    );
    if let Some(e) = &outcome.stop_error {
        eprintln!("embed: the safe stop: {e}");
    }
    match (&outcome.fault, session) {
        (Some(fault), _) => Err(format!("the server stopped: {fault}").into()),
        (None, Err(e)) => Err(e),
        (None, Ok(_)) => {
            println!("safe stop confirmed by the drive");
            Ok(())
        }
    }
}

fn mean(values: &[f64]) -> Option<f64> {
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}
