//! The health of the server's buses: each bus's planned load, and once a health window the
//! traffic since the last one: a flood of frames, or a stream of malformed transport
//! messages, stops the run; a load above [`WARN_PCT`] is warned about once. Sans-IO: the
//! bus's counters and the time in, a fault out.

use crate::bus::BusStats;
use crate::session::Fault;

use super::bus_load::{BusLoad, WARN_PCT};

/// How often the bus's traffic is checked for a flood and for malformed messages, s.
const HEALTH_WINDOW_S: f64 = 1.0;

/// Malformed transport messages per health window before the run stops.
const MAX_STREAM_ERRORS: u32 = 100;

/// Shortest classic frame on the wire, bits (no data, no stuffing, with the inter-frame space).
const MIN_FRAME_BITS: f64 = 47.0;

/// The buses' planned loads and the health window in progress.
#[derive(Debug, Clone)]
pub(crate) struct Traffic {
    bus_loads: Vec<BusLoad>,
    bitrate_bit_s: f64,
    /// The window's start, s, and the bus's counters then.
    since_s: f64,
    rx_frames: u64,
    stream_errors: u64,
    warned_load: bool,
}

impl Traffic {
    /// The health of buses at `bitrate_bit_s` each with `bus_loads` planned, from `now_s`
    /// with the bus's counters `stats`.
    pub(crate) fn new(
        bus_loads: Vec<BusLoad>,
        bitrate_bit_s: f64,
        now_s: f64,
        stats: &BusStats,
    ) -> Self {
        Traffic {
            bus_loads,
            bitrate_bit_s,
            since_s: now_s,
            rx_frames: stats.rx_frames,
            stream_errors: stats.stream_errors,
            warned_load: false,
        }
    }

    /// Each bus's planned load, as checked.
    pub(crate) fn bus_loads(&self) -> &[BusLoad] {
        &self.bus_loads
    }

    /// The bitrate of all the buses together, bit/s: the measured load figures and the flood
    /// limit are over all of them (each bus's own planned load is in [`Self::bus_loads`]).
    pub(crate) fn total_bitrate_bit_s(&self) -> f64 {
        self.bitrate_bit_s * self.bus_loads.len().max(1) as f64
    }

    /// A new window from `now_s` (the drives came up again).
    pub(crate) fn restart(&mut self, now_s: f64, stats: &BusStats) {
        self.since_s = now_s;
        self.rx_frames = stats.rx_frames;
        self.stream_errors = stats.stream_errors;
    }

    /// At `now_s`, with the bus's counters `stats`: once a window has passed, a flood or a
    /// stream of malformed messages (on the bus `describe` names) is a fault, and a load
    /// (`load_pct`, % of [`Self::total_bitrate_bit_s`]) above [`WARN_PCT`] is warned about
    /// once; then a new window starts.
    pub(crate) fn check(
        &mut self,
        now_s: f64,
        stats: &BusStats,
        describe: impl FnOnce() -> String,
        load_pct: impl FnOnce() -> f64,
    ) -> Result<(), Fault> {
        let span_s = now_s - self.since_s;
        if span_s < HEALTH_WINDOW_S {
            return Ok(());
        }
        let frames_per_s = (stats.rx_frames - self.rx_frames) as f64 / span_s;
        let limit_per_s = 1.5 * self.total_bitrate_bit_s() / MIN_FRAME_BITS;
        if frames_per_s > limit_per_s {
            return Err(Fault::Flood {
                frames_per_s,
                limit_per_s,
            });
        }
        let errors = stats.stream_errors - self.stream_errors;
        if errors > u64::from(MAX_STREAM_ERRORS) {
            return Err(Fault::StreamErrors {
                what: describe(),
                count: u32::try_from(errors).unwrap_or(u32::MAX),
                limit: MAX_STREAM_ERRORS,
                last: "see the log".into(),
            });
        }
        let load_pct = load_pct();
        if load_pct > WARN_PCT && !self.warned_load {
            self.warned_load = true;
            tracing::warn!(
                "bus load {load_pct:.0} % of {:.0} kbit/s (worst-case stuffing): frames queue on the wire and feedback arrives late; lower `[control] rate_hz` or spread the joints over more buses",
                self.bitrate_bit_s / 1e3
            );
        }
        self.restart(now_s, stats);
        Ok(())
    }

    /// Whether the load warning has been given.
    #[cfg(test)]
    fn warned(&self) -> bool {
        self.warned_load
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn traffic() -> Traffic {
        let load = BusLoad {
            bus: "can0".into(),
            index: 0,
            nodes: vec![1],
            planned_load_pct: 10.0,
            measured_load_pct: None,
        };
        Traffic::new(vec![load.clone(), load], 1e6, 0.0, &BusStats::default())
    }

    fn stats(rx_frames: u64, stream_errors: u64) -> BusStats {
        BusStats {
            rx_frames,
            stream_errors,
            ..BusStats::default()
        }
    }

    #[test]
    fn a_flood_over_a_window_is_a_fault_and_within_one_nothing_is_checked() {
        let mut t = traffic();
        assert_eq!(t.total_bitrate_bit_s(), 2e6);
        // 1.5 × 2 Mbit/s of 47-bit frames: about 63 830 frames/s.
        let flood = stats(70_000, 0);
        t.check(0.5, &flood, String::new, || 0.0).unwrap();
        let fault = t.check(1.0, &flood, String::new, || 0.0).unwrap_err();
        assert!(
            matches!(fault, Fault::Flood { frames_per_s, .. } if frames_per_s == 70_000.0),
            "{fault}"
        );
        t.check(2.0, &stats(100_000, 0), String::new, || 0.0)
            .unwrap();
    }

    #[test]
    fn malformed_messages_beyond_the_limit_stop_the_run_and_name_the_bus() {
        let mut t = traffic();
        t.check(1.0, &stats(0, 100), String::new, || 0.0).unwrap();
        let fault = t
            .check(2.0, &stats(0, 201), || "can0".into(), || 0.0)
            .unwrap_err();
        assert!(
            matches!(&fault, Fault::StreamErrors { what, count: 101, .. } if what == "can0"),
            "{fault}"
        );
    }

    #[test]
    fn a_high_load_is_warned_about_once() {
        let mut t = traffic();
        t.check(1.0, &stats(0, 0), String::new, || 50.0).unwrap();
        assert!(!t.warned());
        t.check(2.0, &stats(0, 0), String::new, || 95.0).unwrap();
        assert!(t.warned());
    }
}
