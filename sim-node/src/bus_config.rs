//! The simulated bus's own settings: `[bus]` of the sim-node file, `[sim.bus]` of the gateway's
//! configuration for its embedded simulator.
//!
//! ```toml
//! [bus]
//! latency_s = 0.001   # one way, each direction: a USB-CAN adapter's
//! data_bitrate_bit_s = 5000000.0   # CAN FD data phase (frames with BRS); default 5 Mbit/s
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

/// Data bit rate of CAN FD frames with BRS unless configured, bit/s (moteus's 5 Mbit/s).
pub const DEFAULT_DATA_BITRATE_BIT_S: f64 = 5e6;

/// Highest data bit rate accepted, bit/s (CAN FD transceivers go to 8 Mbit/s, some SIC ones
/// beyond; 20 Mbit/s is more than any).
pub const MAX_DATA_BITRATE_BIT_S: f64 = 20e6;

/// The simulated bus's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BusConfig {
    /// One-way latency of every frame in either direction, s, in `0..=MAX_BUS_LATENCY_S`.
    /// Default 0 (the host sits on the wire).
    pub latency_s: f64,
    /// Bit rate of the data phase of CAN FD frames that switch (BRS), bit/s, in
    /// `0 < rate ≤ MAX_DATA_BITRATE_BIT_S`. Default [`DEFAULT_DATA_BITRATE_BIT_S`].
    pub data_bitrate_bit_s: f64,
}

impl Default for BusConfig {
    fn default() -> Self {
        BusConfig {
            latency_s: 0.0,
            data_bitrate_bit_s: DEFAULT_DATA_BITRATE_BIT_S,
        }
    }
}

impl BusConfig {
    /// Checks the latency's and the data bit rate's ranges; the error names the key
    /// (`bus.latency_s`, `bus.data_bitrate_bit_s`) and the value.
    pub fn validate(&self) -> Result<(), SimConfigError> {
        if !(0.0..=MAX_BUS_LATENCY_S).contains(&self.latency_s) {
            return Err(SimConfigError::Invalid {
                key: "bus.latency_s".into(),
                value: self.latency_s.to_string(),
                reason: format!("must be a number of seconds in 0..={MAX_BUS_LATENCY_S}"),
            });
        }
        if !(self.data_bitrate_bit_s > 0.0 && self.data_bitrate_bit_s <= MAX_DATA_BITRATE_BIT_S) {
            return Err(SimConfigError::Invalid {
                key: "bus.data_bitrate_bit_s".into(),
                value: self.data_bitrate_bit_s.to_string(),
                reason: format!("must be a bit rate in 0 < rate ≤ {MAX_DATA_BITRATE_BIT_S}"),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_range_is_checked_and_the_error_names_key_and_value() {
        for latency_s in [0.0, 0.001, MAX_BUS_LATENCY_S] {
            let config = BusConfig {
                latency_s,
                ..BusConfig::default()
            };
            assert!(config.validate().is_ok(), "{latency_s}");
        }
        for latency_s in [-1e-6, 0.2, f64::NAN, f64::INFINITY] {
            let config = BusConfig {
                latency_s,
                ..BusConfig::default()
            };
            let e = config.validate().unwrap_err().to_string();
            assert!(
                e.contains("bus.latency_s") && e.contains(&latency_s.to_string()),
                "{e}"
            );
        }
        for data_bitrate_bit_s in [0.0, -1.0, 25e6, f64::NAN] {
            let config = BusConfig {
                data_bitrate_bit_s,
                ..BusConfig::default()
            };
            let e = config.validate().unwrap_err().to_string();
            assert!(e.contains("bus.data_bitrate_bit_s"), "{e}");
        }
    }
}
