//! The simulated bus's own settings: `[bus]` of the sim-node file, `[sim.bus]` of the gateway's
//! configuration for its embedded simulator.
//!
//! ```toml
//! [bus]
//! latency_s = 0.001   # one way, each direction: a USB-CAN adapter's
//! ```
//!
//! The latency stands for what lies between the host and the wire on a real bench (a USB-CAN
//! adapter holds a frame for about a millisecond each way): every frame, the host's and the
//! drives', reaches the other side that much later than the wire carried it, so a request's
//! round trip grows by twice the latency. It adds to an injected `delay=D` fault
//! ([`crate::faults`]), by the same path through [`crate::faults::LinkFaults`].

use serde::{Deserialize, Serialize};

use crate::node_config::SimConfigError;

/// Longest one-way latency of the simulated bus, s: far beyond any adapter (they hold a frame
/// for a millisecond or two), and short enough that no frame waits in the bus's queues for long.
pub const MAX_BUS_LATENCY_S: f64 = 0.1;

/// The simulated bus's settings.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BusConfig {
    /// One-way latency of every frame in either direction, s, in `0..=MAX_BUS_LATENCY_S`.
    /// Default 0 (the host sits on the wire).
    pub latency_s: f64,
}

impl BusConfig {
    /// Checks the latency's range; the error names `bus.latency_s` and the value.
    pub fn validate(&self) -> Result<(), SimConfigError> {
        if (0.0..=MAX_BUS_LATENCY_S).contains(&self.latency_s) {
            Ok(())
        } else {
            Err(SimConfigError::Invalid {
                key: "bus.latency_s".into(),
                value: self.latency_s.to_string(),
                reason: format!("must be a number of seconds in 0..={MAX_BUS_LATENCY_S}"),
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_range_is_checked_and_the_error_names_key_and_value() {
        for latency_s in [0.0, 0.001, MAX_BUS_LATENCY_S] {
            assert!(BusConfig { latency_s }.validate().is_ok(), "{latency_s}");
        }
        for latency_s in [-1e-6, 0.2, f64::NAN, f64::INFINITY] {
            let e = BusConfig { latency_s }.validate().unwrap_err().to_string();
            assert!(
                e.contains("bus.latency_s") && e.contains(&latency_s.to_string()),
                "{e}"
            );
        }
    }
}
