//! One second of bus time with one ODrive node streaming encoder, Iq and torques at 1 kHz,
//! as the gateway's `sim` bus runs it (1 ms steps, every frame received).

use canjoint_protocol::odrive::{self, AxisState, ControlMode, InputMode, Message, Profile};
use canjoint_sim::node_config::NodeConfig;
use canjoint_sim::plant::PlantConfig;
use canjoint_sim::virtual_bus::VirtualBus;
use criterion::{Criterion, criterion_group, criterion_main};

fn one_second_at_1khz(c: &mut Criterion) {
    c.bench_function("virtual_bus 1 s, one node streaming at 1 kHz", |b| {
        b.iter(|| {
            let mut bus = VirtualBus::new(1);
            bus.add_node(
                canjoint_protocol::DriveProtocol::Odrive(Profile::Fw06),
                0,
                PlantConfig::default(),
                NodeConfig::default(),
            )
            .unwrap();
            let mode = Message::SetControllerMode {
                control_mode: ControlMode::TorqueControl,
                input_mode: InputMode::Passthrough,
            };
            bus.send(odrive::encode(Profile::Fw06, 0, &mode).unwrap());
            bus.send(
                odrive::encode(
                    Profile::Fw06,
                    0,
                    &Message::SetAxisState(AxisState::ClosedLoopControl),
                )
                .unwrap(),
            );
            let mut frames = 0usize;
            for cycle in 0..1000 {
                let torque_nm = if cycle < 500 { 0.2 } else { -0.2 };
                bus.send(
                    odrive::encode(Profile::Fw06, 0, &Message::SetInputTorque { torque_nm })
                        .unwrap(),
                );
                bus.step(0.001);
                frames += std::iter::from_fn(|| bus.recv()).count();
            }
            assert!(frames >= 3000);
            frames
        });
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = one_second_at_1khz
}
criterion_main!(benches);
