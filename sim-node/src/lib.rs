//! canjoint-sim: the emulated joint driver and its physical plant.
pub mod dynamics;
pub mod plant;
pub mod faults;
pub mod node;
pub mod node_config;
pub mod virtual_bus;
pub mod attach;
