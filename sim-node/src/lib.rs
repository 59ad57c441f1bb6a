//! canjoint-sim: the emulated joint driver and its physical plant.
pub mod dynamics;
pub mod plant;
