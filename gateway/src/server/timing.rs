//! Loop timing statistics: period jitter, feedback-to-command latency, feedback age, late and
//! lost cycles, bus load. Percentiles come from streaming histograms (HdrHistogram, 3
//! significant digits, 1 ns to 100 s), so a run of any length keeps the same few kilobytes:
//! nothing is stored per cycle.

use crate::bus::MAX_BUSES;
use hdrhistogram::Histogram;
use serde::Serialize;

/// Largest value a histogram holds, ns (larger ones count as this).
const MAX_NS: u64 = 100_000_000_000;

/// p50 / p99 / max of a sample set, in microseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Percentiles {
    /// Median in µs.
    pub p50_us: f64,
    /// 99th percentile in µs.
    pub p99_us: f64,
    /// Largest sample in µs.
    pub max_us: f64,
    /// Number of samples.
    pub samples: u64,
}

/// A streaming distribution of durations.
#[derive(Debug, Clone)]
pub struct Distribution(Histogram<u64>);

impl Default for Distribution {
    fn default() -> Self {
        Distribution(Histogram::new_with_bounds(1, MAX_NS, 3).expect("constant bounds are valid"))
    }
}

impl Distribution {
    /// Records one duration in s (negative and non-finite values count as 0).
    pub fn record_s(&mut self, value_s: f64) {
        let ns = if value_s.is_finite() && value_s > 0.0 {
            (value_s * 1e9).min(MAX_NS as f64) as u64
        } else {
            0
        };
        self.0.saturating_record(ns.max(1));
    }

    /// p50, p99 and max in µs.
    pub fn percentiles(&self) -> Percentiles {
        if self.0.is_empty() {
            return Percentiles::default();
        }
        let us = |ns: u64| ns as f64 * 1e-3;
        Percentiles {
            p50_us: us(self.0.value_at_quantile(0.50)),
            p99_us: us(self.0.value_at_quantile(0.99)),
            max_us: us(self.0.max()),
            samples: self.0.len(),
        }
    }
}

/// What the loop measured about itself.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct TimingReport {
    /// Whether times are virtual (embedded sim) or wall clock.
    pub clock: &'static str,
    /// Configured loop rate.
    pub rate_hz: f64,
    /// Control cycles run.
    pub cycles: u64,
    /// |actual period − nominal period| of consecutive command sends.
    pub period_jitter: Percentiles,
    /// Time from receiving the cycle's last feedback frame to sending the command.
    pub feedback_to_command_latency: Percentiles,
    /// Age of the cycle's feedback sample when the command went out (bus stamp to send).
    pub feedback_age: Percentiles,
    /// Cycles whose feedback came, and was used, after their deadline.
    pub late_cycles: u64,
    /// Cycles without a new sample (a sample lost on the bus, or superseded before use).
    pub lost_cycles: u64,
    /// Times the control thread itself did not run for longer than a period.
    pub stalls: u64,
    /// Late plus lost cycles (the field earlier versions reported).
    pub missed_deadlines: u64,
    /// Frames per second on the bus, both directions.
    pub bus_frames_per_s: f64,
    /// Bus load in % of the configured bitrate, counting each frame at its worst-case stuffed length (135 bits for 8 data bytes).
    pub bus_load_pct: f64,
    /// Configured bitrate used for the load figure.
    pub bitrate_bit_s: f64,
    /// Malformed messages from the transport.
    pub stream_errors: u64,
    /// CAN error frames (or socketcand error reports) seen during the run.
    pub can_error_frames: u64,
    /// The last of them, by name.
    pub last_can_error: Option<String>,
    /// Snapshots dropped because a subscriber fell behind.
    pub snapshots_dropped: u64,
    /// Whether the control thread ran under SCHED_FIFO.
    pub realtime: bool,
    /// Samples too old to act on, skipped (`[limits] max_feedback_age_s`).
    pub stale_samples: u64,
    /// Each bus, its drives and the load the loop's frames put on it (planned at start-up).
    pub buses: Vec<super::bus_load::BusLoad>,
}

/// Accumulates timing cycle by cycle in constant memory.
#[derive(Debug, Clone, Default)]
pub struct TimingRecorder {
    rate_hz: f64,
    last_send_s: Option<f64>,
    jitter: Distribution,
    latency: Distribution,
    age: Distribution,
    cycles: u64,
    late: u64,
    lost: u64,
    stale: u64,
    stalls: u64,
    bus_bits: f64,
    /// Per bus index.
    bus_bits_each: [f64; MAX_BUSES],
    bus_frames: u64,
}

impl TimingRecorder {
    /// A recorder for a loop at `rate_hz`.
    pub fn new(rate_hz: f64) -> Self {
        TimingRecorder {
            rate_hz,
            ..Self::default()
        }
    }

    /// One command sent at `send_s`, computed from feedback received at `rx_s` and sampled
    /// (bus stamp) at `sample_s`.
    pub fn command_sent(&mut self, sample_s: f64, rx_s: f64, send_s: f64) {
        self.cycles += 1;
        self.latency.record_s(send_s - rx_s);
        self.age.record_s(send_s - sample_s);
        if let Some(last) = self.last_send_s {
            self.jitter
                .record_s((send_s - last - 1.0 / self.rate_hz).abs());
        }
        self.last_send_s = Some(send_s);
    }

    /// A cycle that ran late.
    pub fn late(&mut self) {
        self.late += 1;
    }

    /// A sample too old to act on, skipped.
    pub fn stale(&mut self) {
        self.stale += 1;
    }

    /// `n` cycles without a new sample.
    pub fn lost(&mut self, n: u64) {
        self.lost += n;
    }

    /// The control thread did not run for longer than a period.
    pub fn stall(&mut self) {
        self.stalls += 1;
    }

    /// Cycles run so far.
    pub fn cycles(&self) -> u64 {
        self.cycles
    }

    /// Late and lost cycles so far.
    pub fn late_and_lost(&self) -> (u64, u64) {
        (self.late, self.lost)
    }

    /// A frame of `bits` (at the nominal bitrate, worst-case stuffing) seen on bus `bus` (its
    /// index) in either direction.
    pub fn frame_on_bus(&mut self, bus: u8, bits: f64) {
        self.bus_frames += 1;
        self.bus_bits += bits;
        if let Some(each) = self.bus_bits_each.get_mut(usize::from(bus)) {
            *each += bits;
        }
    }

    /// The load of all buses so far in % of `bitrate_bit_s` (theirs together), over
    /// `elapsed_s` (worst-case stuffing).
    pub fn bus_load_pct(&self, elapsed_s: f64, bitrate_bit_s: f64) -> f64 {
        100.0 * self.bus_bits / elapsed_s.max(f64::MIN_POSITIVE) / bitrate_bit_s
    }

    /// The load of bus `bus` (its index) so far in % of its `bitrate_bit_s`, over
    /// `elapsed_s` (worst-case stuffing).
    pub fn bus_load_pct_of(&self, bus: u8, elapsed_s: f64, bitrate_bit_s: f64) -> f64 {
        let bits = self
            .bus_bits_each
            .get(usize::from(bus))
            .copied()
            .unwrap_or(0.0);
        100.0 * bits / elapsed_s.max(f64::MIN_POSITIVE) / bitrate_bit_s
    }

    /// The report over `elapsed_s` of bus time at `bitrate_bit_s`.
    pub fn report(&self, clock: &'static str, elapsed_s: f64, bitrate_bit_s: f64) -> TimingReport {
        let bus_load_pct = self.bus_load_pct(elapsed_s, bitrate_bit_s);
        let elapsed_s = elapsed_s.max(f64::MIN_POSITIVE);
        TimingReport {
            clock,
            rate_hz: self.rate_hz,
            cycles: self.cycles,
            period_jitter: self.jitter.percentiles(),
            feedback_to_command_latency: self.latency.percentiles(),
            feedback_age: self.age.percentiles(),
            late_cycles: self.late,
            lost_cycles: self.lost,
            stalls: self.stalls,
            missed_deadlines: self.late + self.lost,
            bus_frames_per_s: self.bus_frames as f64 / elapsed_s,
            bus_load_pct,
            bitrate_bit_s,
            stream_errors: 0,
            can_error_frames: 0,
            last_can_error: None,
            snapshots_dropped: 0,
            realtime: false,
            stale_samples: self.stale,
            buses: Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use canjoint_protocol::wire::{Stuffing, frame_bits};

    #[test]
    fn percentiles_of_a_known_set() {
        let mut d = Distribution::default();
        for i in 1..=100 {
            d.record_s(f64::from(i) * 1e-6);
        }
        let p = d.percentiles();
        assert!((p.p50_us - 50.0).abs() < 0.1, "{p:?}");
        assert!((p.p99_us - 99.0).abs() < 0.1, "{p:?}");
        assert!((p.max_us - 100.0).abs() < 0.1, "{p:?}");
        assert_eq!(p.samples, 100);
    }

    #[test]
    fn one_khz_three_frames_is_405_kbit() {
        let mut r = TimingRecorder::new(1000.0);
        for k in 0..1000 {
            for _ in 0..3 {
                r.frame_on_bus(0, frame_bits(8, Stuffing::Worst));
            }
            let t = f64::from(k) * 1e-3;
            r.command_sent(t - 1e-6, t, t + 5e-6);
        }
        let rep = r.report("virtual", 1.0, 1e6);
        assert!(
            (rep.bus_load_pct - 40.5).abs() < 1e-9,
            "{}",
            rep.bus_load_pct
        );
        assert!((rep.feedback_to_command_latency.p99_us - 5.0).abs() < 0.01);
        assert!((rep.feedback_age.p50_us - 6.0).abs() < 0.01);
        assert!(rep.period_jitter.max_us < 0.01);
    }
}
