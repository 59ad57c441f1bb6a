//! The emulated moteus, driven only with frames the protocol crate's host encoders build:
//! golden replies, mode semantics, the watchdog's timeout latch, faults, and closed loops
//! through the drive that move the plant.

use std::f64::consts::TAU;

use canjoint_protocol::moteus::{
    self, Addressing, Fault, Mode, MoteusReply, PositionCommand, PositionResolution,
    QueryResolution, Resolution,
};
use canjoint_protocol::{CanId, DriveProtocol, FdFlags, Frame};
use canjoint_sim::faults::{DriveErrorKind, FaultSpec};
use canjoint_sim::node_config::{MoteusTimeoutMode, NodeConfig};
use canjoint_sim::plant::PlantConfig;
use canjoint_sim::virtual_bus::{VirtualBus, VirtualBusError};

const DRIVE: u8 = 1;

fn quiet_plant() -> PlantConfig {
    let mut plant = PlantConfig::default();
    plant.sensors.current_noise_std_a = 0.0;
    plant
}

fn rig_with(node: NodeConfig) -> VirtualBus {
    let mut bus = VirtualBus::new(3);
    bus.add_node(DriveProtocol::Moteus, DRIVE, quiet_plant(), node)
        .unwrap();
    bus
}

fn rig() -> VirtualBus {
    rig_with(NodeConfig::default())
}

fn to() -> Addressing {
    Addressing::to(DRIVE)
}

fn query() -> QueryResolution {
    QueryResolution {
        q_current: Some(Resolution::F32),
        ..QueryResolution::default()
    }
}

fn frames(bus: &mut VirtualBus) -> Vec<Frame> {
    std::iter::from_fn(|| bus.recv()).map(|t| t.frame).collect()
}

/// Sends `frame`, steps 1 ms and returns the last reply.
fn exchange(bus: &mut VirtualBus, frame: Frame) -> Option<MoteusReply> {
    bus.send(frame);
    bus.step(0.001);
    frames(bus)
        .last()
        .map(|f| moteus::decode_reply(f.payload()).unwrap())
}

fn ask(bus: &mut VirtualBus) -> MoteusReply {
    exchange(bus, moteus::encode_query(&to(), &query()).unwrap()).expect("a reply")
}

fn position(bus: &mut VirtualBus, command: &PositionCommand) -> MoteusReply {
    let frame = moteus::encode_position(
        &to(),
        command,
        &PositionResolution::default(),
        Some(&query()),
    )
    .unwrap();
    exchange(bus, frame).expect("a reply")
}

fn hold_at(position_rev: f32) -> PositionCommand {
    PositionCommand {
        position_rev,
        velocity_rev_s: 0.0,
        feedforward_torque_nm: 0.0,
        kp_scale: 1.0,
        kd_scale: 1.0,
        maximum_torque_nm: None,
        watchdog_timeout_s: Some(100.0),
    }
}

/// Position mode with no watchdog (a NaN timeout, which the host encoder refuses), zero
/// gains and `torque_nm` feedforward, with the default query.
fn no_watchdog(torque_nm: f32) -> Frame {
    let mut payload = hex("01000a 0c0520 0000c07f 00000000");
    payload.extend(torque_nm.to_le_bytes());
    payload.extend(hex("00000000 00000000 0d27 0000c07f 1100 1f01 130d"));
    Frame::fd_padded(
        CanId::extended(0x8001).unwrap(),
        &payload,
        FdFlags::BRS,
        0x50,
    )
    .unwrap()
}

fn hex(text: &str) -> Vec<u8> {
    let text: String = text.split_whitespace().collect();
    ::hex::decode(text).expect("hex")
}

#[test]
fn the_golden_position_command_gets_the_golden_reply() {
    let mut bus = rig();
    // moteus 1.1.1's make_position with the default resolutions, byte for byte.
    let request = Frame::fd(
        CanId::extended(0x8001).unwrap(),
        &hex("01000a 0c0520 0000c07f 0000003f cdcccc3d 00000000 0000803f 1100 1f01 130d"),
        FdFlags::BRS,
    )
    .unwrap();
    bus.send(request);
    bus.step(0.001);
    let replies = frames(&mut bus);
    assert_eq!(replies.len(), 1);
    let reply = replies[0];
    assert_eq!(reply.id(), CanId::standard(0x100).unwrap());
    assert_eq!(reply.fd_flags(), Some(FdFlags::BRS));
    // Mode 10; at rest at 0 with no current yet; 24 V (int8 ×0.5 V), 25 °C, no fault; two NOPs.
    assert_eq!(
        reply.payload(),
        hex("21000a 2f01 00000000 00000000 00000000 230d 301900 5050")
    );
}

#[test]
fn replies_follow_the_reply_bit_the_destination_the_prefix_and_brs() {
    let mut bus = rig();
    let stop = moteus::encode_stop(&to(), None).unwrap();
    assert!(exchange(&mut bus, stop).is_none(), "no reply bit, no reply");
    let other = moteus::encode_query(&Addressing::to(2), &query()).unwrap();
    assert!(exchange(&mut bus, other).is_none(), "not addressed");
    let prefixed = Addressing { prefix: 3, ..to() };
    assert!(exchange(&mut bus, moteus::encode_query(&prefixed, &query()).unwrap()).is_none());
    let broadcast = Addressing::to(0x7F);
    assert_eq!(
        exchange(
            &mut bus,
            moteus::encode_query(&broadcast, &query()).unwrap()
        )
        .unwrap()
        .mode,
        Some(Mode::Stopped)
    );
    let no_brs = Addressing { brs: false, ..to() };
    bus.send(moteus::encode_query(&no_brs, &query()).unwrap());
    bus.step(0.001);
    let reply = frames(&mut bus)[0];
    assert_eq!(reply.fd_flags(), Some(FdFlags::empty()));
    let host_5 = Addressing { source: 5, ..to() };
    bus.send(moteus::encode_query(&host_5, &query()).unwrap());
    bus.step(0.001);
    assert_eq!(frames(&mut bus)[0].id(), CanId::standard(0x105).unwrap());
    assert_eq!(bus.node(DRIVE).unwrap().bad_frames(), 0);
}

#[test]
fn a_query_at_int16_is_answered_at_int16_in_the_drives_f32_scaling() {
    let mut bus = rig();
    let coarse = QueryResolution {
        position: Some(Resolution::Int16),
        velocity: Some(Resolution::Int16),
        torque: Some(Resolution::Int16),
        ..QueryResolution::default()
    };
    bus.send(moteus::encode_query(&to(), &coarse).unwrap());
    bus.step(0.001);
    let reply = frames(&mut bus)[0];
    // int8 mode, three int16 from 0x001 (short form), three int8 from 0x00D: 14 bytes → 16.
    assert_eq!(&reply.payload()[..5], hex("2100002701"));
    assert_eq!(reply.dlc(), 16);
}

#[test]
fn position_mode_holds_a_target_with_the_drives_own_loop() {
    let mut node = NodeConfig::default();
    node.moteus.kp_nm_per_rev = 150.0;
    node.moteus.kd_nm_s_per_rev = 15.0;
    let mut bus = rig_with(node);
    let reply = position(&mut bus, &hold_at(0.1));
    assert_eq!(reply.mode, Some(Mode::Position));
    bus.step(2.0);
    let reply = ask(&mut bus);
    let q_rev = bus.truth(DRIVE).unwrap().q_rad / TAU;
    // Within stiction over kp (1.4 N·m link-side Stribeck and the motor's reflected friction).
    assert!((q_rev - 0.1).abs() < 0.02, "q = {q_rev} rev");
    assert!((f64::from(reply.position_rev.unwrap()) - q_rev).abs() < 1e-3);
    assert_eq!(reply.mode, Some(Mode::Position));
}

#[test]
fn the_nan_position_holds_where_the_joint_is_and_the_velocity_moves_the_target() {
    let mut node = NodeConfig::default();
    node.moteus.kp_nm_per_rev = 150.0;
    node.moteus.kd_nm_s_per_rev = 15.0;
    let mut bus = rig_with(node);
    let command = PositionCommand {
        velocity_rev_s: 0.2,
        ..hold_at(f32::NAN)
    };
    position(&mut bus, &command);
    bus.step(1.0);
    let moved_rev = bus.truth(DRIVE).unwrap().q_rad / TAU;
    assert!((moved_rev - 0.2).abs() < 0.03, "{moved_rev} rev after 1 s");
    // A NaN position with no velocity now holds there.
    position(&mut bus, &hold_at(f32::NAN));
    bus.step(1.0);
    let held_rev = bus.truth(DRIVE).unwrap().q_rad / TAU;
    assert!(
        (held_rev - moved_rev).abs() < 0.02,
        "{held_rev} vs {moved_rev}"
    );
}

#[test]
fn a_host_pd_through_torque_commands_holds_a_position() {
    let mut bus = rig();
    let target_rev = 0.05;
    let (kp_nm_per_rev, kd_nm_s_per_rev) = (300.0, 8.0);
    let mut reply = ask(&mut bus);
    for _ in 0..2000 {
        let q = f64::from(reply.position_rev.unwrap());
        let qd = f64::from(reply.velocity_rev_s.unwrap());
        let torque_nm = kp_nm_per_rev * (target_rev - q) - kd_nm_s_per_rev * qd;
        let command = PositionCommand::torque(torque_nm.clamp(-40.0, 40.0) as f32, Some(0.02));
        reply = position(&mut bus, &command);
        assert_eq!(reply.mode, Some(Mode::Position));
    }
    let q_rev = bus.truth(DRIVE).unwrap().q_rad / TAU;
    assert!((q_rev - target_rev).abs() < 0.01, "q = {q_rev} rev");
    assert!(q_rev > 0.03, "the joint moved: {q_rev} rev");
}

#[test]
fn current_mode_applies_the_q_current_and_reports_its_torque() {
    let mut bus = rig();
    let frame = moteus::encode_current(&to(), 4.0, 0.0, Resolution::F32, Some(&query())).unwrap();
    exchange(&mut bus, frame).unwrap();
    bus.step(0.3);
    let reply = ask(&mut bus);
    assert_eq!(reply.mode, Some(Mode::Current));
    let q_current_a = f64::from(reply.q_current_a.unwrap());
    assert!((q_current_a - 4.0).abs() < 0.05, "{q_current_a} A");
    let params = bus.node(DRIVE).unwrap().plant().params();
    let expected_nm = params.torque_per_amp_nm_per_a * q_current_a;
    assert!((f64::from(reply.torque_nm.unwrap()) - expected_nm).abs() < 1e-3);
    assert!(bus.truth(DRIVE).unwrap().qd_rad_s > 0.5, "the joint turns");
    // No watchdog outside position mode: still in current mode half a second later.
    bus.step(0.5);
    assert_eq!(ask(&mut bus).mode, Some(Mode::Current));
}

#[test]
fn the_watchdog_latches_the_timeout_until_a_stop() {
    let mut bus = rig();
    let mut command = PositionCommand::torque(0.0, Some(0.05));
    position(&mut bus, &command);
    bus.step(0.03);
    assert_eq!(
        ask(&mut bus).mode,
        Some(Mode::Position),
        "a query does not expire it"
    );
    bus.step(0.03);
    assert_eq!(ask(&mut bus).mode, Some(Mode::Timeout));
    // Latched: another position command, current or brake does not leave mode 11.
    assert_eq!(position(&mut bus, &command).mode, Some(Mode::Timeout));
    let brake = moteus::encode_brake(&to(), Some(&query())).unwrap();
    assert_eq!(exchange(&mut bus, brake).unwrap().mode, Some(Mode::Timeout));
    let stop = moteus::encode_stop(&to(), Some(&query())).unwrap();
    assert_eq!(exchange(&mut bus, stop).unwrap().mode, Some(Mode::Stopped));
    assert_eq!(position(&mut bus, &command).mode, Some(Mode::Position));
    // Unset: the default 0.1 s. NaN: no watchdog.
    command.watchdog_timeout_s = None;
    position(&mut bus, &command);
    bus.step(0.08);
    assert_eq!(ask(&mut bus).mode, Some(Mode::Position));
    bus.step(0.04);
    assert_eq!(ask(&mut bus).mode, Some(Mode::Timeout));
    exchange(&mut bus, moteus::encode_stop(&to(), None).unwrap());
    assert_eq!(
        exchange(&mut bus, no_watchdog(0.0)).unwrap().mode,
        Some(Mode::Position)
    );
    bus.step(1.0);
    assert_eq!(ask(&mut bus).mode, Some(Mode::Position));
}

/// Spins the joint with 20 N·m for 0.3 s, then lets the watchdog expire; returns the link
/// velocity 0.2 s after the expiry, rad/s.
fn coast_after_timeout(timeout_mode: MoteusTimeoutMode) -> (f64, f64) {
    let mut node = NodeConfig::default();
    node.moteus.timeout_mode = timeout_mode;
    let mut bus = rig_with(node);
    for _ in 0..300 {
        position(&mut bus, &PositionCommand::torque(20.0, Some(0.01)));
    }
    let spinning = bus.truth(DRIVE).unwrap().qd_rad_s;
    bus.step(0.2);
    assert_eq!(ask(&mut bus).mode, Some(Mode::Timeout));
    let sensors = bus.node(DRIVE).unwrap().plant().sensors();
    let link_nm = sensors.iq_setpoint_a
        * bus
            .node(DRIVE)
            .unwrap()
            .plant()
            .params()
            .torque_per_amp_nm_per_a;
    assert!(spinning > 1.0, "spinning at {spinning} rad/s");
    (bus.truth(DRIVE).unwrap().qd_rad_s, link_nm)
}

#[test]
fn after_a_timeout_the_drive_damps_toward_zero_velocity_or_stops() {
    let (damped_rad_s, damping_nm) = coast_after_timeout(MoteusTimeoutMode::ZeroVelocity);
    let (coasting_rad_s, stopped_nm) = coast_after_timeout(MoteusTimeoutMode::Stop);
    assert_eq!(stopped_nm, 0.0);
    // kd·(0 − v): against the motion, within the 5 N·m cap.
    assert!(
        damped_rad_s <= 0.0 || damping_nm < 0.0,
        "{damping_nm} N·m at {damped_rad_s} rad/s"
    );
    assert!(damping_nm.abs() <= 5.0 + 1e-9);
    assert!(
        damped_rad_s < coasting_rad_s,
        "{damped_rad_s} vs {coasting_rad_s}"
    );
}

#[test]
fn an_injected_fault_stops_the_drive_until_a_stop_clears_it() {
    let mut bus = rig();
    bus.inject(FaultSpec::DriveError {
        kind: DriveErrorKind::UnderVoltage,
        at_s: 0.05,
    });
    exchange(&mut bus, no_watchdog(20.0)).unwrap();
    bus.step(0.1);
    let reply = ask(&mut bus);
    assert_eq!(reply.mode, Some(Mode::Fault));
    assert_eq!(reply.fault, Some(Fault::Fault(40)));
    assert_eq!(reply.fault.unwrap().name(), "under voltage");
    let sensors = bus.node(DRIVE).unwrap().plant().sensors();
    assert_eq!(sensors.iq_setpoint_a, 0.0);
    assert_eq!(
        position(&mut bus, &PositionCommand::torque(20.0, None)).mode,
        Some(Mode::Fault),
        "latched"
    );
    let stop = moteus::encode_stop(&to(), Some(&query())).unwrap();
    let cleared = exchange(&mut bus, stop).unwrap();
    assert_eq!(
        (cleared.mode, cleared.fault),
        (Some(Mode::Stopped), Some(Fault::None))
    );
}

#[test]
fn brake_mode_slows_the_joint_harder_than_stopped() {
    let slowed = |brake: bool| {
        let mut bus = rig();
        for _ in 0..300 {
            position(&mut bus, &PositionCommand::torque(20.0, Some(0.01)));
        }
        let frame = if brake {
            moteus::encode_brake(&to(), None)
        } else {
            moteus::encode_stop(&to(), None)
        };
        bus.send(frame.unwrap());
        bus.step(0.1);
        bus.truth(DRIVE).unwrap().qd_rad_s
    };
    let (braked, stopped) = (slowed(true), slowed(false));
    assert!(braked < 0.5 * stopped, "{braked} vs {stopped} rad/s");
}

#[test]
fn registers_the_drive_lacks_or_keeps_are_answered_with_errors() {
    let mut bus = rig();
    // Write position (read-only, 0x001) and register 0x060 (unknown), read 0x000 and 0x050.
    let request = Frame::fd_padded(
        CanId::extended(0x8001).unwrap(),
        &hex("0d01 00000000 0d60 00000000 1100 1150"),
        FdFlags::BRS,
        0x50,
    )
    .unwrap();
    bus.send(request);
    bus.step(0.001);
    let reply = frames(&mut bus)[0];
    assert_eq!(&reply.payload()[..12], hex("300102 306001 210000 315001"));
    assert_eq!(
        moteus::decode_reply(reply.payload())
            .unwrap()
            .register_error,
        Some((1, 2))
    );
    // Garbage addressed to the drive is counted, not answered.
    bus.send(Frame::fd(CanId::extended(0x8001).unwrap(), &[0x40], FdFlags::BRS).unwrap());
    bus.step(0.001);
    assert!(frames(&mut bus).is_empty());
    assert_eq!(bus.node(DRIVE).unwrap().bad_frames(), 1);
}

#[test]
fn ids_outside_1_to_126_are_refused_and_the_loop_rate_is_configurable() {
    for id in [0, 127] {
        let mut bus = VirtualBus::new(1);
        let err = bus
            .add_node(
                DriveProtocol::Moteus,
                id,
                quiet_plant(),
                NodeConfig::default(),
            )
            .unwrap_err();
        assert!(matches!(err, VirtualBusError::Moteus(_)), "{err}");
        assert!(err.to_string().contains("126"), "{err}");
    }
    let bus = rig();
    assert!((bus.node(DRIVE).unwrap().loop_period_s() - 1.0 / 30e3).abs() < 1e-12);
    let mut node = NodeConfig::default();
    node.moteus.control_rate_hz = 15e3;
    let bus = rig_with(node);
    assert!((bus.node(DRIVE).unwrap().loop_period_s() - 1.0 / 15e3).abs() < 1e-12);
    let mut node = NodeConfig::default();
    node.moteus.control_rate_hz = 500.0;
    let mut bus = VirtualBus::new(1);
    let err = bus
        .add_node(DriveProtocol::Moteus, DRIVE, quiet_plant(), node)
        .unwrap_err();
    assert!(
        err.to_string().contains("node.moteus.control_rate_hz"),
        "{err}"
    );
}
