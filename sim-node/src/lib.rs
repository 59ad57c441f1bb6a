//! canjoint-sim: the simulated joint hardware — a physical plant (motor, gear, link, payload,
//! motor-side LuGre and link-side Stribeck friction, current loop, encoders, noise) behind an
//! emulated motor driver (ODrive CANSimple fw 0.6 / 0.5, MIT mode or Damiao's, mjbots moteus
//! over CAN FD, RobStride RS00–RS06 / EL05 or CyberGear) that speaks the same frames as the
//! real thing.
//!
//! This crate is test equipment. It stands in for the drives and the mechanics so that the
//! gateway can be developed, tested and benchmarked without hardware: in process (the
//! gateway's `--bus sim`, the test suites) or as the `sim-node` binary on socketcand TCP or a
//! SocketCAN interface. It is never part of what runs on a robot; a gateway built without its
//! `sim` feature does not depend on it. Its ground truth ([`plant::Truth`]) is what no real
//! drive reports, and exists to score the gateway's estimates against.
//!
//! Module map:
//! - [`plant`]: sans-IO physics stepped with explicit `dt`; [`plant::PlantConfig`] (TOML, validated)
//! - [`node`]: the emulated drivers; [`node_config`]: their settings
//! - [`virtual_bus`]: several nodes and a host on one in-process bus in lockstep virtual time
//!   (the gateway's `--bus sim` and the tests), classic and CAN FD frames on one wire;
//!   [`bus_config`]: its settings (latency, FD data bit rate)
//! - [`faults`]: fault injection (`--fault` specs)
//! - [`attach`]: wall-clock runners for the binary — socketcand raw-mode TCP server (classic
//!   frames only), SocketCAN (an FD socket for FD drives)
//! - [`config_file`]: how the files a user names are read (regular, of bounded size)
//!
//! # Example
//!
//! Drive an emulated ODrive with a constant torque in virtual time and watch the plant move:
//!
//! ```
//! use canjoint_protocol::odrive::{self, AxisState, ControlMode, InputMode, Message, Profile};
//! use canjoint_sim::node_config::NodeConfig;
//! use canjoint_sim::plant::PlantConfig;
//! use canjoint_sim::virtual_bus::VirtualBus;
//!
//! let mut bus = VirtualBus::new(7);
//! bus.add_node(canjoint_protocol::DriveProtocol::Odrive(Profile::Fw06), 1, PlantConfig::default(), NodeConfig::default()).unwrap();
//! let send = |bus: &mut VirtualBus, msg: Message| bus.send(odrive::encode(Profile::Fw06, 1, &msg).unwrap());
//! send(&mut bus, Message::SetControllerMode { control_mode: ControlMode::TorqueControl, input_mode: InputMode::Passthrough });
//! send(&mut bus, Message::SetAxisState(AxisState::ClosedLoopControl));
//! // 0.1 N·m at the motor is 0.1·η·N = 4.5 N·m at the link, above the 3.5 N·m stiction.
//! send(&mut bus, Message::SetInputTorque { torque_nm: 0.1 });
//! bus.step(0.5);
//! let truth = bus.truth(1).unwrap();
//! assert!(truth.qd_rad_s > 0.5, "the joint slides: {} rad/s", truth.qd_rad_s);
//! ```
#![deny(missing_docs)]

pub mod arm_file;
pub mod attach;
pub mod bus_config;
pub mod config_file;
pub mod faults;
pub mod node;
pub mod node_config;
pub mod plant;
pub mod rig;
pub mod virtual_bus;
