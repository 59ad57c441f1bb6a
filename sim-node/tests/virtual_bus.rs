//! The in-process bus: virtual time, ordering, determinism and injected faults.

use canjoint_protocol::odrive::{self, AxisState, Body, CmdId, Message, Profile};
use canjoint_sim::faults::FaultSpec;
use canjoint_sim::node_config::NodeConfig;
use canjoint_sim::plant::PlantConfig;
use canjoint_sim::virtual_bus::{TimedFrame, VirtualBus};

fn bus_with_node(seed: u64, faults: &[&str]) -> VirtualBus {
    let mut bus = VirtualBus::new(seed);
    bus.add_node(
        canjoint_protocol::DriveProtocol::Odrive(Profile::Fw06),
        1,
        PlantConfig::default(),
        NodeConfig::default(),
    )
    .unwrap();
    for fault in faults {
        bus.inject(fault.parse().unwrap());
    }
    bus
}

fn drain(bus: &mut VirtualBus) -> Vec<TimedFrame> {
    std::iter::from_fn(|| bus.recv()).collect()
}

fn is_heartbeat(frame: &TimedFrame) -> bool {
    frame.frame.id() == odrive::frame_id(1, CmdId::Heartbeat).unwrap()
}

#[test]
fn frames_come_out_in_time_order_and_the_run_is_reproducible() {
    let run = |seed| {
        let mut bus = bus_with_node(seed, &["jitter=300us"]);
        bus.step(0.5);
        drain(&mut bus)
    };
    let a = run(9);
    assert!(a.windows(2).all(|w| w[0].t_s <= w[1].t_s));
    assert_eq!(a, run(9));
    assert_ne!(a, run(10));
    // 2 × 500 1 kHz frames (encoder, Iq), 6 heartbeats, 5 + 5 at 10 Hz; jitter and wire
    // time hold back the last few.
    assert!((1000..=1016).contains(&a.len()), "{}", a.len());
}

#[test]
fn drop_loses_the_configured_fraction() {
    let mut bus = bus_with_node(1, &["drop=0.2"]);
    bus.step(2.0);
    let n = drain(&mut bus).len() as f64;
    let expected = 2000.0 * 2.0 + 21.0 + 40.0;
    assert!((n / expected - 0.8).abs() < 0.02, "{n} of {expected}");
}

#[test]
fn delay_shifts_every_frame() {
    let mut plain = bus_with_node(1, &[]);
    let mut delayed = bus_with_node(1, &["delay=2ms"]);
    plain.step(0.3);
    delayed.step(0.3);
    let first_plain = drain(&mut plain).into_iter().find(is_heartbeat).unwrap();
    let first_delayed = drain(&mut delayed).into_iter().find(is_heartbeat).unwrap();
    assert!((first_delayed.t_s - first_plain.t_s - 0.002).abs() < 1e-9);
}

#[test]
fn corrupt_flips_bits() {
    let mut bus = bus_with_node(1, &["corrupt=1"]);
    bus.step(0.001);
    let frames = drain(&mut bus);
    let heartbeat = frames.iter().find(|f| is_heartbeat(f)).unwrap();
    // The clean heartbeat of an idle fw 0.6 axis, and exactly one bit away from it.
    let clean = [0u8, 0, 0, 0, 1, 0, 1, 0];
    let flipped: u32 = heartbeat
        .frame
        .payload()
        .iter()
        .zip(clean)
        .map(|(a, b)| (a ^ b).count_ones())
        .sum();
    assert_eq!(flipped, 1, "{:?}", heartbeat.frame.payload());
    // Every frame of the millisecond carries exactly one flipped bit: compare with a clean bus.
    let mut plain = bus_with_node(1, &[]);
    plain.step(0.001);
    let clean_frames = drain(&mut plain);
    assert_eq!(frames.len(), clean_frames.len());
    for (a, b) in frames.iter().zip(&clean_frames) {
        let bits: u32 = a
            .frame
            .payload()
            .iter()
            .zip(b.frame.payload())
            .map(|(x, y)| (x ^ y).count_ones())
            .sum();
        assert_eq!(bits, 1, "{a:?} vs {b:?}");
    }
}

#[test]
fn silent_after_stops_all_traffic() {
    let mut bus = bus_with_node(1, &["silent-after=0.2s"]);
    bus.step(0.5);
    let frames = drain(&mut bus);
    // Frames queued before 0.2 s still go out: five fall due together just before it, and
    // take 0.62 ms of wire time at 1 Mbit/s.
    assert!(!frames.is_empty() && frames.iter().all(|f| f.t_s <= 0.2 + 0.7e-3));
}

#[test]
fn no_heartbeat_keeps_the_rest() {
    let mut bus = bus_with_node(1, &["no-heartbeat"]);
    bus.step(0.3);
    let frames = drain(&mut bus);
    assert!(frames.len() > 300 && !frames.iter().any(is_heartbeat));
}

#[test]
fn reboot_at_resets_the_axis() {
    let mut bus = bus_with_node(1, &["reboot-at=0.1s"]);
    bus.send(
        odrive::encode(
            Profile::Fw06,
            1,
            &Message::SetAxisState(AxisState::ClosedLoopControl),
        )
        .unwrap(),
    );
    bus.step(0.5);
    let frames = drain(&mut bus);
    assert!(
        frames
            .iter()
            .all(|f| f.t_s < 0.1 + 0.7e-3 || f.t_s > 0.3 - 1e-6),
        "silent while rebooting"
    );
    let last = frames.iter().rev().find(|f| is_heartbeat(f)).unwrap();
    let Body::Message(Message::Heartbeat(hb)) =
        odrive::decode(Profile::Fw06, &last.frame).unwrap().body
    else {
        panic!()
    };
    assert_eq!(hb.axis_state, AxisState::Idle);
}

#[test]
fn bus_off_stops_everything_and_says_so() {
    let mut bus = bus_with_node(1, &[]);
    bus.inject(FaultSpec::BusOff { at_s: 0.1 });
    bus.step(0.099);
    assert!(!bus.bus_off());
    bus.step(0.2);
    assert!(bus.bus_off());
    assert!(drain(&mut bus).iter().all(|f| f.t_s <= 0.1 + 1e-9));
    bus.send(odrive::encode(Profile::Fw06, 1, &Message::Estop).unwrap());
    bus.step(0.1);
    assert!(bus.recv().is_none());
}

#[test]
fn plant_access_and_truth() {
    let mut bus = bus_with_node(1, &[]);
    bus.plant_mut(1).unwrap().set_payload_kg(2.0).unwrap();
    bus.plant_mut(1).unwrap().set_external_torque_nm(30.0);
    bus.step(0.2);
    let truth = bus.truth(1).unwrap();
    assert_eq!(truth.payload_kg, 2.0);
    assert!(truth.qd_rad_s > 0.1 && (truth.t_s - 0.2).abs() < 1e-9);
    assert!(bus.truth(7).is_none() && bus.plant_mut(7).is_none());
    assert!(
        bus.add_node(
            canjoint_protocol::DriveProtocol::Odrive(Profile::Fw06),
            2,
            PlantConfig::default(),
            NodeConfig::default()
        )
        .is_err()
    );
}

#[test]
fn two_drives_on_one_arm_move_the_same_coupled_plant() {
    use canjoint_protocol::odrive::decode;
    use canjoint_sim::plant::{Planar2Config, lock_arm};
    use std::sync::{Arc, Mutex};

    // A vertical planar arm with idle drives: it falls under gravity, both joints at once.
    let mut config = Planar2Config::default();
    for j in &mut config.joints {
        j.friction.motor.coulomb_nm = 0.1;
        j.friction.motor.stiction_nm = 0.1;
        j.friction.link.coulomb_nm = 0.1;
        j.friction.link.stiction_nm = 0.1;
    }
    let arm = Arc::new(Mutex::new(config.plant(3).unwrap()));
    let mut bus = VirtualBus::new(3);
    bus.add_arm(Arc::clone(&arm));
    let odrive = canjoint_protocol::DriveProtocol::Odrive(Profile::Fw06);
    for (id, joint) in [(4, 0), (5, 1)] {
        bus.add_arm_node(odrive, id, Arc::clone(&arm), joint, NodeConfig::default())
            .unwrap();
    }
    let no_third_joint = bus.add_arm_node(odrive, 6, Arc::clone(&arm), 2, NodeConfig::default());
    assert!(no_third_joint.is_err());
    bus.step(0.3);
    let (shoulder, elbow) = (bus.truth(4).unwrap(), bus.truth(5).unwrap());
    assert!(
        shoulder.q_rad < -0.05,
        "the shoulder falls: {}",
        shoulder.q_rad
    );
    assert!(
        elbow.q_rad.abs() > 1e-3,
        "the elbow swings: {}",
        elbow.q_rad
    );
    assert_eq!(shoulder.t_s, lock_arm(&arm).time_s());
    assert!((bus.now_s() - 0.3).abs() < 1e-9 && (shoulder.t_s - 0.3).abs() < 1e-9);
    // Each drive reports its own joint (motor turns = N·q / 2π).
    let mut seen = [None, None];
    for f in drain(&mut bus) {
        if let Ok(d) = decode(Profile::Fw06, &f.frame) {
            if let Body::Message(Message::EncoderEstimates { pos_turn, .. }) = d.body {
                seen[usize::from(d.node_id - 4)] = Some(f64::from(pos_turn));
            }
        }
    }
    let turns = |q: f64| 50.0 * q / std::f64::consts::TAU;
    assert!((seen[0].unwrap() - turns(shoulder.q_rad)).abs() < 0.05);
    assert!((seen[1].unwrap() - turns(elbow.q_rad)).abs() < 0.05);
    assert!(
        bus.plant_mut(4).is_none(),
        "an arm joint has no plant of its own"
    );
}

#[test]
fn the_bus_latency_adds_twice_itself_to_a_round_trip_and_adds_to_a_delay() {
    use canjoint_sim::bus_config::BusConfig;

    // The time from a Get_Version request to its answer, on an ideal wire (no wire time, so
    // no contention with the cyclic frames that would depend on the latency).
    let round_trip_s = |latency_s: f64, faults: &[&str]| {
        let mut bus = bus_with_node(1, faults);
        bus.set_bitrate(None);
        bus.configure(&BusConfig {
            latency_s,
            ..BusConfig::default()
        })
        .unwrap();
        bus.step(0.01);
        drain(&mut bus);
        let asked_s = bus.now_s();
        bus.send(odrive::request_empty_data(Profile::Fw06, 1, CmdId::GetVersion).unwrap());
        bus.step(0.02);
        let answer = drain(&mut bus)
            .into_iter()
            .find(|f| f.frame.id() == odrive::frame_id(1, CmdId::GetVersion).unwrap())
            .expect("the version is answered");
        answer.t_s - asked_s
    };
    let plain_s = round_trip_s(0.0, &[]);
    assert!(plain_s.abs() < 1e-9, "{plain_s}");
    let grown_s = round_trip_s(0.001, &[]) - plain_s;
    assert!((grown_s - 0.002).abs() < 1e-9, "{grown_s}");
    let with_delay_s = round_trip_s(0.001, &["delay=500us"]) - plain_s;
    assert!((with_delay_s - 0.003).abs() < 1e-9, "{with_delay_s}");

    let mut bus = bus_with_node(1, &[]);
    let refused = bus
        .configure(&BusConfig {
            latency_s: 0.2,
            ..BusConfig::default()
        })
        .unwrap_err();
    assert!(
        refused.to_string().contains("bus.latency_s = 0.2"),
        "{refused}"
    );
}

#[test]
fn a_push_fault_starts_and_ends_on_time_in_the_plants_external_torque() {
    let mut bus = bus_with_node(1, &["push=0.1:5:0.05"]);
    let (mut on_s, mut off_s) = (None, None);
    while bus.now_s() < 0.2 {
        bus.step(50e-6);
        let truth = bus.truth(1).unwrap();
        match (truth.tau_external_nm, on_s) {
            (5.0, None) => on_s = Some(truth.t_s),
            (0.0, Some(_)) if off_s.is_none() => off_s = Some(truth.t_s),
            (torque_nm, _) => assert!(torque_nm == 0.0 || torque_nm == 5.0, "{torque_nm}"),
        }
    }
    // The torque of a sub-step is the push's at its start: it shows one sub-step after.
    let (on_s, off_s) = (on_s.unwrap(), off_s.unwrap());
    assert!((on_s - 0.1).abs() < 60e-6, "on at {on_s}");
    assert!((off_s - 0.15).abs() < 60e-6, "off at {off_s}");
    assert!(
        bus.truth(1).unwrap().qd_rad_s.abs() > 1e-6,
        "the push moved the joint"
    );
}
