//! MIT-mode behaviour of the emulated motor, driven only with frames the protocol crate builds.

use canjoint_protocol::mit::{self, MitCommand, MitRanges, MitReply};
use canjoint_protocol::{CanId, Frame};
use canjoint_sim::node_config::NodeConfig;
use canjoint_sim::plant::PlantConfig;
use canjoint_sim::virtual_bus::VirtualBus;

const MOTOR: u8 = 1;

fn rig() -> (VirtualBus, MitRanges) {
    let mut bus = VirtualBus::new(5);
    let config = NodeConfig::default();
    bus.add_node(
        canjoint_protocol::DriveProtocol::Mit,
        MOTOR,
        PlantConfig::default(),
        config.clone(),
    )
    .unwrap();
    (bus, config.mit.ranges().unwrap())
}

fn replies(bus: &mut VirtualBus, ranges: &MitRanges) -> Vec<MitReply> {
    std::iter::from_fn(|| bus.recv())
        .map(|t| mit::decode_reply(&t.frame, ranges).unwrap())
        .collect()
}

fn command(bus: &mut VirtualBus, ranges: &MitRanges, c: MitCommand) {
    bus.send(mit::encode_command(MOTOR, &c, ranges).unwrap());
}

fn torque_only(torque_ff_nm: f32) -> MitCommand {
    MitCommand {
        pos_rad: 0.0,
        vel_rad_s: 0.0,
        kp: 0.0,
        kd: 0.0,
        torque_ff_nm,
    }
}

#[test]
fn default_ranges_cover_the_default_plant() {
    let (_, ranges) = rig();
    assert_eq!(ranges.t_max_nm, 100.0);
    assert_eq!(ranges.v_max_rad_s, 76.0);
}

#[test]
fn one_reply_per_frame_and_none_for_other_ids() {
    let (mut bus, ranges) = rig();
    bus.send(mit::enter(MOTOR).unwrap());
    for _ in 0..10 {
        command(&mut bus, &ranges, torque_only(0.0));
        bus.step(0.001);
    }
    bus.send(mit::enter(2).unwrap());
    bus.send(mit::encode_command(2, &torque_only(1.0), &ranges).unwrap());
    bus.step(0.01);
    let all = replies(&mut bus, &ranges);
    assert_eq!(all.len(), 11);
    assert!(
        all.iter()
            .all(|r| r.motor_id == MOTOR && r.error == Some(0) && r.temperature_c.is_some())
    );
}

#[test]
fn drive_law_applies_feedforward_torque_only_in_motor_mode() {
    let (mut bus, ranges) = rig();
    command(&mut bus, &ranges, torque_only(20.0));
    bus.step(0.2);
    assert!(
        bus.truth(MOTOR).unwrap().qd_rad_s.abs() < 1e-9,
        "moved outside motor mode"
    );
    bus.send(mit::enter(MOTOR).unwrap());
    command(&mut bus, &ranges, torque_only(20.0));
    bus.step(0.2);
    let truth = bus.truth(MOTOR).unwrap();
    assert!((truth.tau_m_nm - 20.0).abs() < 0.5, "{}", truth.tau_m_nm);
    assert!(truth.qd_rad_s > 0.5);
    command(&mut bus, &ranges, torque_only(-20.0));
    bus.step(0.001);
    let last = *replies(&mut bus, &ranges).last().unwrap();
    assert!(last.vel_rad_s > 0.5 && last.pos_rad > 0.05, "{last:?}");
    bus.step(0.5);
    assert!(bus.truth(MOTOR).unwrap().qd_rad_s < -0.5);
}

#[test]
fn drive_law_pd_holds_the_commanded_position_and_zero_resets_it() {
    let (mut bus, ranges) = rig();
    bus.send(mit::enter(MOTOR).unwrap());
    let hold = MitCommand {
        pos_rad: 0.5,
        vel_rad_s: 0.0,
        kp: 100.0,
        kd: 3.0,
        torque_ff_nm: 0.0,
    };
    for _ in 0..150 {
        command(&mut bus, &ranges, hold);
        bus.step(0.01);
    }
    let last = *replies(&mut bus, &ranges).last().unwrap();
    // Coulomb friction 2.5 N·m against kp = 100 leaves at most ≈ 0.035 rad.
    assert!((last.pos_rad - 0.5).abs() < 0.05, "{last:?}");
    assert!((bus.truth(MOTOR).unwrap().q_rad - 0.5).abs() < 0.05);
    bus.send(mit::zero(MOTOR).unwrap());
    bus.send(mit::exit(MOTOR).unwrap());
    bus.step(0.01);
    let after = replies(&mut bus, &ranges);
    assert_eq!(after.len(), 2);
    assert!(after[1].pos_rad.abs() < 0.01, "{:?}", after[1]);
    assert!(
        bus.truth(MOTOR).unwrap().iq_a.abs() < 1e-3,
        "exit must cut the current"
    );
}

#[test]
fn command_timeout_zeroes_the_gains() {
    let (mut bus, ranges) = rig();
    bus.send(mit::enter(MOTOR).unwrap());
    command(&mut bus, &ranges, torque_only(20.0));
    bus.step(0.4);
    assert!(bus.truth(MOTOR).unwrap().tau_m_nm > 15.0);
    bus.step(0.2); // the 0.5 s timeout passes
    assert!(bus.truth(MOTOR).unwrap().tau_m_nm.abs() < 0.5);
}

#[test]
fn bad_frames_are_counted_and_not_answered() {
    let (mut bus, _ranges) = rig();
    bus.send(Frame::data(CanId::standard(u16::from(MOTOR)).unwrap(), &[1, 2, 3]).unwrap());
    bus.send(Frame::remote(CanId::standard(u16::from(MOTOR)).unwrap(), 8).unwrap());
    bus.step(0.01);
    assert!(bus.recv().is_none());
    assert_eq!(bus.node(MOTOR).unwrap().bad_frames(), 2);
}

#[test]
fn a_stiff_pd_holds_with_the_stiffness_of_its_kp() {
    // Without dry friction the deflection under a steady push is the PD's alone.
    let mut plant = PlantConfig::default();
    plant.friction.motor.coulomb_nm = 0.0;
    plant.friction.motor.stiction_nm = 0.0;
    plant.friction.link.coulomb_nm = 0.0;
    plant.friction.link.stiction_nm = 0.0;
    let mut bus = VirtualBus::new(5);
    let config = NodeConfig::default();
    bus.add_node(
        canjoint_protocol::DriveProtocol::Mit,
        MOTOR,
        plant,
        config.clone(),
    )
    .unwrap();
    let ranges = config.mit.ranges().unwrap();
    bus.send(mit::enter(MOTOR).unwrap());
    let hold = MitCommand {
        kp: 300.0,
        kd: 4.0,
        ..MitCommand::ZERO
    };
    // kp as the motor holds it: its 12-bit value.
    let frame = mit::encode_command(MOTOR, &hold, &ranges).unwrap();
    let mit::MitFrame::Command(held) = mit::decode_host_frame(&frame, &ranges).unwrap() else {
        panic!("a command")
    };
    let push_nm = 30.0;
    bus.plant_mut(MOTOR)
        .unwrap()
        .set_external_torque_nm(push_nm);
    let mut deflections = Vec::new();
    for k in 0..300 {
        command(&mut bus, &ranges, hold);
        bus.step(0.005);
        if k >= 200 {
            deflections.push(bus.truth(MOTOR).unwrap().q_rad);
        }
    }
    let deflection_rad = deflections.iter().sum::<f64>() / deflections.len() as f64;
    // The t_ff of 0 sits half a 12-bit step off zero; it is part of what the PD holds against.
    let stiffness = (push_nm + f64::from(held.torque_ff_nm)) / deflection_rad;
    let kp = f64::from(held.kp);
    assert!(
        (stiffness / kp - 1.0).abs() < 0.01,
        "closed-loop stiffness {stiffness} N·m/rad against kp {kp}"
    );
}

#[test]
fn a_mit_plant_integrates_at_its_pd_rate_and_a_slower_rate_given_is_refused() {
    let mut bus = VirtualBus::new(5);
    let mut plant = PlantConfig::default();
    plant.integration.rate_hz = Some(20_000.0);
    let refused = bus
        .add_node(
            canjoint_protocol::DriveProtocol::Damiao,
            MOTOR,
            plant.clone(),
            NodeConfig::default(),
        )
        .unwrap_err()
        .to_string();
    assert!(
        refused.contains("integration.rate_hz = 20000") && refused.contains("40000 Hz"),
        "{refused}"
    );
    // The same rate is an ODrive's own choice.
    bus.add_node(
        canjoint_protocol::DriveProtocol::Odrive(canjoint_protocol::odrive::Profile::Fw06),
        2,
        plant,
        NodeConfig::default(),
    )
    .unwrap();
    assert_eq!(bus.node(2).unwrap().loop_period_s(), 1.0 / 8000.0);
}

#[test]
fn a_mit_drive_on_a_shared_arm_makes_the_bus_step_at_its_pd_period() {
    use canjoint_sim::plant::{IntegrationConfig, Planar2Config};
    use std::sync::{Arc, Mutex};

    let at = |rate_hz| {
        let config = Planar2Config {
            integration: IntegrationConfig {
                rate_hz: Some(rate_hz),
            },
            ..Planar2Config::default()
        };
        Arc::new(Mutex::new(config.plant(3).unwrap()))
    };
    let mut bus = VirtualBus::new(3);
    let too_slow = bus.add_arm_node(
        canjoint_protocol::DriveProtocol::Mit,
        MOTOR,
        at(20_000.0),
        1,
        NodeConfig::default(),
    );
    assert!(
        too_slow
            .unwrap_err()
            .to_string()
            .contains("integration.rate_hz")
    );
    assert_eq!(bus.sub_step_s(), 50e-6);
    bus.add_arm_node(
        canjoint_protocol::DriveProtocol::Mit,
        MOTOR,
        at(40_000.0),
        1,
        NodeConfig::default(),
    )
    .unwrap();
    assert!((bus.sub_step_s() - 25e-6).abs() < 1e-15);
}
