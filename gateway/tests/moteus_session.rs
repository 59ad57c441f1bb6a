//! The moteus session on its own (sans-IO, no bus): the start-up's stop and what makes the
//! drive ready, the commands of either loop as register writes, the replies as samples, the
//! faults a reply reports, and the stop and what confirms it. Replies are built with the
//! protocol crate's multiplex writer, as the drive lays them out.

use std::f64::consts::TAU;

use canjoint_gateway::session::{
    DriveCommand, DriveSession, Fault, MoteusSession, MoteusSessionConfig, PdGains,
};
use canjoint_protocol::moteus::multiplex::{Action, Raw, Resolution, Subframe, Writer, subframes};
use canjoint_protocol::moteus::{Addressing, PositionResolution, QueryResolution};
use canjoint_protocol::{CanId, FdFlags, Frame, TimedFrame};

const NODE: u8 = 1;

fn config() -> MoteusSessionConfig {
    MoteusSessionConfig {
        addressing: Addressing::to(NODE),
        bus: 0,
        query: QueryResolution {
            q_current: Some(Resolution::F32),
            ..QueryResolution::default()
        },
        position: PositionResolution::default(),
        watchdog_timeout_s: 0.1,
        torque_limit_nm: 10.0,
        drive_gains: (4.0, 0.05),
        position_gains: None,
        reply_timeout_s: 0.05,
    }
}

/// A reply from node 1 to host 0 (id 0x100): mode, then position, velocity, torque and q
/// current as f32, then voltage, temperature and fault as int8.
fn reply(
    t_s: f64,
    mode: i8,
    pos_rev: f32,
    vel_rev_s: f32,
    torque_nm: f32,
    fault: i8,
) -> TimedFrame {
    let mut w = Writer::new();
    w.header(Action::Reply, Resolution::Int8, 1, 0).unwrap();
    w.value(Raw::I8(mode)).unwrap();
    w.header(Action::Reply, Resolution::F32, 4, 1).unwrap();
    for v in [pos_rev, vel_rev_s, torque_nm, 1.5] {
        w.value(Raw::F32(v)).unwrap();
    }
    w.header(Action::Reply, Resolution::Int8, 3, 0x00d).unwrap();
    for v in [24, 30, fault] {
        w.value(Raw::I8(v)).unwrap();
    }
    let frame = w
        .frame(CanId::standard(0x100).unwrap(), FdFlags::BRS)
        .unwrap();
    TimedFrame::received(t_s, frame)
}

/// The values a frame writes, by register.
fn writes(frame: &Frame) -> Vec<(u32, Raw)> {
    subframes(frame.payload())
        .filter_map(Result::ok)
        .filter_map(|s| match s {
            Subframe::Registers {
                action: Action::Write,
                ..
            } => Some(s.values().collect::<Vec<_>>()),
            _ => None,
        })
        .flatten()
        .collect()
}

fn f32_of(writes: &[(u32, Raw)], register: u32) -> f32 {
    match writes.iter().find(|(r, _)| *r == register) {
        Some((_, Raw::F32(v))) => *v,
        other => panic!("register {register:#x}: {other:?}"),
    }
}

#[test]
fn the_start_up_stop_clears_the_drive_and_a_stopped_reply_makes_it_ready() {
    let mut s = MoteusSession::new(config()).unwrap();
    let plan = s.startup_plan();
    assert_eq!(plan.len(), 1);
    let stop = &plan[0].frames[0];
    // FD with BRS, extended id 0x8001 (reply requested), mode 0 written first.
    assert!(stop.is_fd() && stop.id() == CanId::extended(0x8001).unwrap());
    assert_eq!(&stop.payload()[..3], [0x01, 0x00, 0x00]);
    assert!(!s.is_ready());
    // A fault the stop could not clear keeps it from being ready, naming the fault.
    s.on_frame(&reply(0.0, 1, 0.0, 0.0, 0.0, 40)).unwrap_err();
    assert!(
        s.not_ready_reason().contains("under voltage"),
        "{}",
        s.not_ready_reason()
    );
    s.on_frame(&reply(0.01, 0, 0.0, 0.0, 0.0, 0)).unwrap();
    assert!(s.is_ready());
    // Another host's reply (to source 2) is not ours.
    let mut other = reply(0.02, 0, 0.0, 0.0, 0.0, 0);
    other.frame = Frame::fd(
        CanId::standard(0x102).unwrap(),
        other.frame.payload(),
        FdFlags::BRS,
    )
    .unwrap();
    assert!(!s.accepts(&other));
}

#[test]
fn a_torque_is_position_mode_without_a_position_and_carries_the_watchdog() {
    let mut s = MoteusSession::new(config()).unwrap();
    let frame = s
        .command_frame(&DriveCommand::Torque { torque_nm: 1.25 })
        .unwrap();
    // No reply asked for: the poll asks.
    assert_eq!(frame.id(), CanId::standard(0x001).unwrap());
    let w = writes(&frame);
    assert_eq!(w[0], (0x000, Raw::I8(10)), "mode = position, first");
    assert!(f32_of(&w, 0x020).is_nan(), "no position");
    assert_eq!(f32_of(&w, 0x022), 1.25);
    assert_eq!((f32_of(&w, 0x023), f32_of(&w, 0x024)), (0.0, 0.0));
    assert_eq!(f32_of(&w, 0x025), 10.0, "torque limit");
    assert_eq!(f32_of(&w, 0x027), 0.1, "watchdog timeout");
}

#[test]
fn the_drives_loop_gets_its_gains_as_scales_of_the_drives_own() {
    let mut s = MoteusSession::new(config()).unwrap();
    let frame = s
        .command_frame(&DriveCommand::Position {
            q_rad: TAU,
            qd_rad_s: 0.5 * TAU,
            torque_ff_nm: 0.3,
            gains: Some(PdGains {
                kp_nm_per_rad: 2.0 / TAU,
                kd_nm_s_per_rad: 0.1 / TAU,
            }),
        })
        .unwrap();
    let w = writes(&frame);
    assert_eq!((f32_of(&w, 0x020), f32_of(&w, 0x021)), (1.0, 0.5));
    assert_eq!(f32_of(&w, 0x022), 0.3);
    // 2 N·m/rev of the drive's 4, 0.1 N·m·s/rev of its 0.05.
    assert!((f32_of(&w, 0x023) - 0.5).abs() < 1e-6);
    assert!((f32_of(&w, 0x024) - 2.0).abs() < 1e-6);
}

#[test]
fn replies_are_samples_in_link_units_and_faults_by_name() {
    let mut s = MoteusSession::new(config()).unwrap();
    s.on_frame(&reply(0.0, 0, 0.0, 0.0, 0.0, 0)).unwrap();
    let fb = s
        .on_frame(&reply(0.001, 10, 0.25, -1.0, 0.5, 0))
        .unwrap()
        .expect("a sample");
    assert!((fb.q_rad - 0.25 * TAU).abs() < 1e-9 && (fb.qd_rad_s + TAU).abs() < 1e-9);
    assert_eq!((fb.tau_m_nm, fb.iq_measured_a), (0.5, Some(1.5)));
    // The watchdog expired: mode 11, latched.
    let e = s
        .on_frame(&reply(0.002, 11, 0.25, 0.0, 0.0, 0))
        .unwrap_err();
    assert!(e.to_string().contains("watchdog"), "{e}");
    // A fault by name.
    let mut s = MoteusSession::new(config()).unwrap();
    let e = s.on_frame(&reply(0.0, 1, 0.0, 0.0, 0.0, 38)).unwrap_err();
    assert!(
        matches!(e, Fault::DriveError { node_id: NODE, .. })
            && e.to_string().contains("over temperature"),
        "{e}"
    );
    // Out of position mode during the run, without a stop: the drive left the loop.
    let mut s = MoteusSession::new(config()).unwrap();
    s.on_frame(&reply(0.0, 10, 0.0, 0.0, 0.0, 0)).unwrap();
    let e = s.on_frame(&reply(0.001, 0, 0.0, 0.0, 0.0, 0)).unwrap_err();
    assert!(matches!(e, Fault::LeftClosedLoop { .. }), "{e}");
    // Silent past the reply timeout.
    assert!(s.check(0.001 + 0.06).is_err());
}

#[test]
fn the_stop_is_mode_0_confirmed_by_the_reply_to_the_query_after_it() {
    let mut s = MoteusSession::new(config()).unwrap();
    s.on_frame(&reply(0.0, 10, 0.0, 0.0, 0.0, 0)).unwrap();
    let stop = s.stop_frames();
    assert_eq!(stop.len(), 2);
    assert_eq!(writes(&stop[0]), [(0x000, Raw::I8(0))]);
    assert!(!s.stop_confirmed());
    for f in &stop {
        s.sent(f, 0.01);
    }
    // A reply still in position mode (sent before the stop arrived) does not confirm it.
    s.on_frame(&reply(0.011, 10, 0.0, 0.0, 0.0, 0)).unwrap();
    assert!(!s.stop_confirmed());
    s.on_frame(&reply(0.012, 0, 0.0, 0.0, 0.0, 0)).unwrap();
    assert!(s.stop_confirmed());
}
