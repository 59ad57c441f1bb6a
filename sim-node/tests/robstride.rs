//! The emulated RobStride and CyberGear motors, driven only with frames the protocol crate's
//! host encoders build: golden replies, modes, parameters, the CAN timeout, faults, and a
//! closed loop through the motor that moves the plant.

use canjoint_protocol::robstride::{
    self, Control, FeedbackFaults, Model, MotorMode, Param, ParamValue, ReportFaults,
};
use canjoint_protocol::{CanId, DriveProtocol, Frame};
use canjoint_sim::faults::{DriveErrorKind, FaultSpec};
use canjoint_sim::node_config::NodeConfig;
use canjoint_sim::plant::PlantConfig;
use canjoint_sim::virtual_bus::{VirtualBus, VirtualBusError};

const MOTOR: u8 = 0x7F;
const HOST: u8 = 0xFD;

fn quiet_plant() -> PlantConfig {
    let mut plant = PlantConfig::default();
    plant.sensors.current_noise_std_a = 0.0;
    plant
}

fn rig_with(protocol: DriveProtocol, node: NodeConfig) -> VirtualBus {
    let mut bus = VirtualBus::new(4);
    bus.add_node(protocol, MOTOR, quiet_plant(), node).unwrap();
    bus
}

fn rig() -> VirtualBus {
    rig_with(DriveProtocol::Robstride, NodeConfig::default())
}

fn frames(bus: &mut VirtualBus) -> Vec<Frame> {
    std::iter::from_fn(|| bus.recv()).map(|t| t.frame).collect()
}

/// Sends `frame`, steps 1 ms and returns what came back.
fn exchange(bus: &mut VirtualBus, frame: Frame) -> Vec<Frame> {
    bus.send(frame);
    bus.step(0.001);
    frames(bus)
}

fn feedback(bus: &mut VirtualBus, frame: Frame, model: Model) -> robstride::Feedback {
    let replies = exchange(bus, frame);
    assert_eq!(replies.len(), 1, "{replies:?}");
    robstride::decode_feedback(&replies[0], &model.ranges()).unwrap()
}

fn control(bus: &mut VirtualBus, c: &Control) -> robstride::Feedback {
    let frame = robstride::encode_control(MOTOR, c, &Model::Rs03.ranges()).unwrap();
    feedback(bus, frame, Model::Rs03)
}

fn param(model: Model, name: &str) -> Param {
    Param::named(model, name).unwrap()
}

fn write(bus: &mut VirtualBus, model: Model, name: &str, value: ParamValue) {
    let frame = robstride::encode_write(HOST, MOTOR, &param(model, name), value).unwrap();
    let fb = feedback(bus, frame, model);
    assert_eq!(fb.host_id, HOST);
}

fn read(bus: &mut VirtualBus, model: Model, name: &str) -> Option<ParamValue> {
    let frame = robstride::encode_read(HOST, MOTOR, &param(model, name)).unwrap();
    let replies = exchange(bus, frame);
    assert_eq!(replies.len(), 1);
    robstride::decode_read_reply(&replies[0])
        .ok()
        .map(|(m, p, v)| {
            assert_eq!((m, p.name), (MOTOR, name));
            v
        })
}

fn enable(bus: &mut VirtualBus, model: Model) -> robstride::Feedback {
    feedback(bus, robstride::encode_enable(HOST, MOTOR).unwrap(), model)
}

fn torque(torque_ff_nm: f32) -> Control {
    Control {
        pos_rad: 0.0,
        vel_rad_s: 0.0,
        kp: 0.0,
        kd: 0.0,
        torque_ff_nm,
    }
}

fn ext(raw: u32, data: &[u8]) -> Frame {
    Frame::data(CanId::extended(raw).unwrap(), data).unwrap()
}

#[test]
fn golden_get_id_and_enable_replies() {
    let mut bus = rig();
    let reply = exchange(&mut bus, robstride::encode_get_id(HOST, MOTOR).unwrap());
    assert_eq!(
        reply,
        [ext(0x0000_7FFE, &[0x52, 0x53, 0x7F, 0, 0, 0, 0, 1])]
    );
    let reply = exchange(&mut bus, robstride::encode_enable(HOST, MOTOR).unwrap());
    // Run mode (2 in bits 22–23), no faults, motor 0x7F to host 0xFD; at rest at the middle
    // of every range, 25.0 °C.
    assert_eq!(
        reply,
        [ext(
            0x0280_7FFD,
            &[0x7F, 0xFF, 0x7F, 0xFF, 0x7F, 0xFF, 0x00, 0xFA]
        )]
    );
    // Other motors, and 11-bit frames, are not answered.
    assert!(exchange(&mut bus, robstride::encode_enable(HOST, 5).unwrap()).is_empty());
    let standard = Frame::data(CanId::standard(0x07F).unwrap(), &[0; 8]).unwrap();
    assert!(exchange(&mut bus, standard).is_empty());
    assert_eq!(bus.node(MOTOR).unwrap().bad_frames(), 0);
}

#[test]
fn operation_control_holds_a_position_only_when_enabled() {
    let mut bus = rig();
    let hold = Control {
        pos_rad: 0.5,
        vel_rad_s: 0.0,
        kp: 400.0,
        kd: 10.0,
        torque_ff_nm: 0.0,
    };
    let fb = control(&mut bus, &hold);
    assert_eq!(fb.mode, MotorMode::Reset);
    bus.step(0.5);
    assert_eq!(bus.truth(MOTOR).unwrap().q_rad, 0.0, "moved while disabled");
    assert_eq!(enable(&mut bus, Model::Rs03).mode, MotorMode::Run);
    control(&mut bus, &hold);
    bus.step(2.0);
    let q = bus.truth(MOTOR).unwrap().q_rad;
    assert!((q - 0.5).abs() < 0.03, "q = {q} rad");
    let fb = control(&mut bus, &hold);
    assert!((f64::from(fb.pos_rad) - q).abs() < 1e-3);
    let mech = read(&mut bus, Model::Rs03, "mechPos").unwrap();
    let ParamValue::F32(mech_rad) = mech else {
        panic!("{mech:?}")
    };
    assert!((f64::from(mech_rad) - q).abs() < 1e-3);
}

#[test]
fn a_host_pd_on_the_feedback_holds_a_position() {
    let mut bus = rig();
    enable(&mut bus, Model::Rs03);
    let target_rad = 0.3;
    let mut fb = control(&mut bus, &torque(0.0));
    for _ in 0..2000 {
        let tau = 60.0 * (target_rad - f64::from(fb.pos_rad)) - 3.0 * f64::from(fb.vel_rad_s);
        fb = control(&mut bus, &torque(tau.clamp(-50.0, 50.0) as f32));
    }
    let q = bus.truth(MOTOR).unwrap().q_rad;
    assert!((q - target_rad).abs() < 0.05, "q = {q} rad");
}

#[test]
fn the_torque_limit_caps_operation_control() {
    let mut bus = rig();
    write(&mut bus, Model::Rs03, "limit_torque", ParamValue::F32(2.0));
    enable(&mut bus, Model::Rs03);
    control(&mut bus, &torque(40.0));
    bus.step(0.01);
    let node = bus.node(MOTOR).unwrap();
    let link_nm =
        node.plant().sensors().iq_setpoint_a * node.plant().params().torque_per_amp_nm_per_a;
    assert!((link_nm - 2.0).abs() < 1e-6, "{link_nm} N·m");
}

#[test]
fn current_mode_applies_iq_ref_within_limit_cur() {
    let mut bus = rig();
    let m = Model::Rs03;
    write(&mut bus, m, "run_mode", ParamValue::U8(3));
    write(&mut bus, m, "iq_ref", ParamValue::F32(4.0));
    enable(&mut bus, m);
    bus.step(0.3);
    let fb = control(&mut bus, &torque(0.0));
    let per_a = bus
        .node(MOTOR)
        .unwrap()
        .plant()
        .params()
        .torque_per_amp_nm_per_a;
    assert!(
        (f64::from(fb.torque_nm) - 4.0 * per_a).abs() < 0.01,
        "{} N·m",
        fb.torque_nm
    );
    assert!(bus.truth(MOTOR).unwrap().qd_rad_s > 0.5, "the joint turns");
    write(&mut bus, m, "limit_cur", ParamValue::F32(1.5));
    bus.step(0.01);
    let iq_a = bus.node(MOTOR).unwrap().plant().sensors().iq_setpoint_a;
    assert!((iq_a - 1.5).abs() < 1e-6, "{iq_a} A");
    assert_eq!(read(&mut bus, m, "run_mode"), Some(ParamValue::U8(3)));
    // A mode the motor does not emulate is not taken.
    write(&mut bus, m, "run_mode", ParamValue::U8(2));
    assert_eq!(read(&mut bus, m, "run_mode"), Some(ParamValue::U8(3)));
}

#[test]
fn parameters_read_back_with_model_defaults_and_refuse_what_the_model_lacks() {
    let mut bus = rig_with(
        DriveProtocol::Robstride,
        NodeConfig {
            model: "rs-05".into(),
            ..NodeConfig::default()
        },
    );
    let m = Model::Rs05;
    assert_eq!(
        read(&mut bus, m, "limit_torque"),
        Some(ParamValue::F32(5.5))
    );
    assert_eq!(read(&mut bus, m, "canTimeout"), Some(ParamValue::U32(0)));
    assert_eq!(read(&mut bus, m, "VBUS"), Some(ParamValue::F32(24.0)));
    write(&mut bus, m, "spd_kp", ParamValue::F32(7.5));
    assert_eq!(read(&mut bus, m, "spd_kp"), Some(ParamValue::F32(7.5)));
    let unknown = exchange(&mut bus, ext(0x1100_FD7F, &[0x99, 0x70, 0, 0, 0, 0, 0, 0]));
    assert_eq!(unknown[0].id().raw(), 0x1101_7FFD, "status 1: failed");

    let mut gear = rig_with(DriveProtocol::Cybergear, NodeConfig::default());
    let timeout = Param::named(Model::Rs03, "canTimeout").unwrap();
    let reply = exchange(
        &mut gear,
        robstride::encode_read(HOST, MOTOR, &timeout).unwrap(),
    );
    assert!(
        robstride::decode_read_reply(&reply[0]).is_err(),
        "no canTimeout on a CyberGear"
    );
    let cg = Model::CyberGear;
    assert_eq!(
        read(&mut gear, cg, "limit_torque"),
        Some(ParamValue::F32(12.0))
    );
}

#[test]
fn the_can_timeout_stops_a_motor_the_host_stopped_talking_to() {
    let mut bus = rig();
    let m = Model::Rs03;
    // 2000 steps of 50 µs: 0.1 s.
    write(&mut bus, m, "canTimeout", ParamValue::U32(2000));
    enable(&mut bus, m);
    for _ in 0..10 {
        control(&mut bus, &torque(10.0));
        bus.step(0.05);
    }
    assert!(bus.node(MOTOR).unwrap().plant().sensors().iq_setpoint_a > 0.0);
    bus.step(0.15);
    assert_eq!(
        bus.node(MOTOR).unwrap().plant().sensors().iq_setpoint_a,
        0.0
    );
    let fb = control(&mut bus, &torque(10.0));
    assert_eq!(fb.mode, MotorMode::Reset, "the next feedback shows it");
    bus.step(0.05);
    assert_eq!(
        bus.node(MOTOR).unwrap().plant().sensors().iq_setpoint_a,
        0.0
    );
    // Off (0): a silent host leaves it running.
    write(&mut bus, m, "canTimeout", ParamValue::U32(0));
    enable(&mut bus, m);
    control(&mut bus, &torque(10.0));
    bus.step(1.0);
    assert!(bus.node(MOTOR).unwrap().plant().sensors().iq_setpoint_a > 0.0);
}

#[test]
fn a_cybergear_times_out_with_its_configured_can_timeout() {
    let mut node = NodeConfig::default();
    node.robstride.can_timeout_s = 0.1;
    let mut bus = rig_with(DriveProtocol::Cybergear, node);
    let cg = Model::CyberGear;
    enable(&mut bus, cg);
    let frame = robstride::encode_control(MOTOR, &torque(5.0), &cg.ranges()).unwrap();
    assert_eq!(feedback(&mut bus, frame, cg).mode, MotorMode::Run);
    bus.step(0.2);
    assert_eq!(feedback(&mut bus, frame, cg).mode, MotorMode::Reset);
}

#[test]
fn a_fault_is_reported_latched_and_cleared_by_a_stop_that_clears() {
    let mut bus = rig();
    let m = Model::Rs03;
    enable(&mut bus, m);
    control(&mut bus, &torque(10.0));
    bus.inject(FaultSpec::DriveError {
        kind: DriveErrorKind::OverCurrent,
        at_s: 0.01,
    });
    bus.step(0.02);
    let sent = frames(&mut bus);
    assert_eq!(sent.len(), 1, "{sent:?}");
    let report = robstride::decode_fault_report(&sent[0]).unwrap();
    assert_eq!(
        (report.motor_id, report.host_id, report.faults),
        (MOTOR, HOST, ReportFaults::PHASE_A_OVER_CURRENT)
    );
    assert_eq!(
        bus.node(MOTOR).unwrap().plant().sensors().iq_setpoint_a,
        0.0
    );
    let fb = enable(&mut bus, m);
    assert_eq!(
        (fb.mode, fb.faults),
        (MotorMode::Reset, FeedbackFaults::OVER_CURRENT)
    );
    let stop = robstride::encode_stop(HOST, MOTOR, false).unwrap();
    assert_eq!(
        feedback(&mut bus, stop, m).faults,
        FeedbackFaults::OVER_CURRENT
    );
    let clear = robstride::encode_stop(HOST, MOTOR, true).unwrap();
    assert_eq!(feedback(&mut bus, clear, m).faults, FeedbackFaults::empty());
    assert_eq!(enable(&mut bus, m).mode, MotorMode::Run);
}

#[test]
fn save_keeps_parameters_over_a_reboot_and_set_zero_moves_the_zero() {
    let mut bus = rig();
    let m = Model::Rs03;
    write(&mut bus, m, "limit_torque", ParamValue::F32(10.0));
    bus.inject(FaultSpec::RebootAt { t_s: 0.01 });
    bus.step(0.5);
    assert_eq!(
        read(&mut bus, m, "limit_torque"),
        Some(ParamValue::F32(60.0))
    );
    write(&mut bus, m, "limit_torque", ParamValue::F32(10.0));
    let save = robstride::encode_save(m, HOST, MOTOR).unwrap();
    feedback(&mut bus, save, m);
    bus.inject(FaultSpec::RebootAt {
        t_s: bus.now_s() + 0.01,
    });
    bus.step(0.5);
    assert_eq!(
        read(&mut bus, m, "limit_torque"),
        Some(ParamValue::F32(10.0))
    );

    enable(&mut bus, m);
    control(&mut bus, &torque(8.0));
    bus.step(0.3);
    feedback(
        &mut bus,
        robstride::encode_stop(HOST, MOTOR, false).unwrap(),
        m,
    );
    bus.step(0.5);
    let q = bus.truth(MOTOR).unwrap().q_rad;
    assert!(q.abs() > 0.1, "moved: {q}");
    let fb = feedback(
        &mut bus,
        robstride::encode_set_zero(HOST, MOTOR).unwrap(),
        m,
    );
    assert!(fb.pos_rad.abs() < 1e-3, "{}", fb.pos_rad);

    // A CyberGear's type 22 is its baud rate: not taken, not answered.
    let mut gear = rig_with(DriveProtocol::Cybergear, NodeConfig::default());
    let save_frame = ext(0x1600_FD7F, &[1, 2, 3, 4, 5, 6, 7, 8]);
    assert!(exchange(&mut gear, save_frame).is_empty());
    assert_eq!(gear.node(MOTOR).unwrap().bad_frames(), 1);
}

#[test]
fn ids_and_models_are_checked() {
    let mut bus = VirtualBus::new(1);
    let err = bus
        .add_node(
            DriveProtocol::Robstride,
            0,
            quiet_plant(),
            NodeConfig::default(),
        )
        .unwrap_err();
    assert!(matches!(err, VirtualBusError::Robstride(_)), "{err}");
    for model in ["rs-07", "cybergear"] {
        let node = NodeConfig {
            model: model.into(),
            ..NodeConfig::default()
        };
        let err = VirtualBus::new(1)
            .add_node(DriveProtocol::Robstride, 1, quiet_plant(), node)
            .unwrap_err();
        assert!(err.to_string().contains("node.model"), "{err}");
    }
    let node = NodeConfig {
        model: "el-05".into(),
        ..NodeConfig::default()
    };
    let mut bus = rig_with(DriveProtocol::Robstride, node);
    // EL05's torque range is ±6 N·m: a feedback at 0 torque decodes with it.
    let fb = enable(&mut bus, Model::El05);
    assert!(fb.torque_nm.abs() < 1e-3);
}
