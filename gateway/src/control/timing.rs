//! Loop timing statistics: period jitter, feedback-to-command latency, missed deadlines,
//! bus load. Collected by the control loop, reported in every experiment's JSON.

use serde::Serialize;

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
    pub samples: usize,
}

impl Percentiles {
    /// Percentiles of `samples_s` (seconds), reported in µs (nearest-rank method).
    pub fn from_seconds(samples_s: &[f64]) -> Self {
        if samples_s.is_empty() {
            return Self::default();
        }
        let mut sorted: Vec<f64> = samples_s.iter().map(|s| s * 1e6).collect();
        sorted.sort_by(f64::total_cmp);
        let rank =
            |p: f64| sorted[((p * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1];
        Percentiles {
            p50_us: rank(0.50),
            p99_us: rank(0.99),
            max_us: sorted[sorted.len() - 1],
            samples: sorted.len(),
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
    /// Time from the cycle's last feedback frame to the command send.
    pub feedback_to_command_latency: Percentiles,
    /// Cycles whose feedback did not arrive by the deadline.
    pub missed_deadlines: u64,
    /// Frames per second on the bus, both directions.
    pub bus_frames_per_s: f64,
    /// Bus load in % of the configured bitrate, counting each frame at its worst-case stuffed length (135 bits for 8 data bytes).
    pub bus_load_pct: f64,
    /// Configured bitrate used for the load figure.
    pub bitrate_bit_s: f64,
}

/// Worst-case bits of a standard frame with `dlc` data bytes, bit stuffing included.
pub fn frame_bits_worst_case(dlc: u8) -> f64 {
    // 47 bits of overhead + 8 per data byte; stuffing adds up to one bit per 4 of the 34 + 8·dlc stuffed bits.
    let stuffed = 34.0 + 8.0 * f64::from(dlc);
    47.0 + 8.0 * f64::from(dlc) + ((stuffed - 1.0) / 4.0).floor()
}

/// Accumulates samples cycle by cycle; cheap enough for the hot path (push into preallocated vectors).
#[derive(Debug, Clone)]
pub struct TimingRecorder {
    rate_hz: f64,
    last_send_s: Option<f64>,
    jitter_s: Vec<f64>,
    latency_s: Vec<f64>,
    missed: u64,
    cycles: u64,
    bus_bits: f64,
    bus_frames: u64,
}

impl TimingRecorder {
    /// A recorder for a loop at `rate_hz`, with room for `expected_cycles` samples.
    pub fn new(rate_hz: f64, expected_cycles: usize) -> Self {
        TimingRecorder {
            rate_hz,
            last_send_s: None,
            jitter_s: Vec::with_capacity(expected_cycles),
            latency_s: Vec::with_capacity(expected_cycles),
            missed: 0,
            cycles: 0,
            bus_bits: 0.0,
            bus_frames: 0,
        }
    }

    /// One command sent at `send_s`, computed from feedback received at `feedback_s`.
    pub fn command_sent(&mut self, feedback_s: f64, send_s: f64) {
        self.cycles += 1;
        self.latency_s.push((send_s - feedback_s).max(0.0));
        if let Some(last) = self.last_send_s {
            self.jitter_s
                .push((send_s - last - 1.0 / self.rate_hz).abs());
        }
        self.last_send_s = Some(send_s);
    }

    /// A cycle whose feedback missed its deadline.
    pub fn deadline_missed(&mut self) {
        self.missed += 1;
    }

    /// A frame seen on the bus in either direction.
    pub fn frame_on_bus(&mut self, dlc: u8) {
        self.bus_frames += 1;
        self.bus_bits += frame_bits_worst_case(dlc);
    }

    /// The report over `elapsed_s` of bus time at `bitrate_bit_s`.
    pub fn report(&self, clock: &'static str, elapsed_s: f64, bitrate_bit_s: f64) -> TimingReport {
        let elapsed_s = elapsed_s.max(f64::MIN_POSITIVE);
        TimingReport {
            clock,
            rate_hz: self.rate_hz,
            cycles: self.cycles,
            period_jitter: Percentiles::from_seconds(&self.jitter_s),
            feedback_to_command_latency: Percentiles::from_seconds(&self.latency_s),
            missed_deadlines: self.missed,
            bus_frames_per_s: self.bus_frames as f64 / elapsed_s,
            bus_load_pct: 100.0 * self.bus_bits / elapsed_s / bitrate_bit_s,
            bitrate_bit_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_nearest_rank() {
        let s: Vec<f64> = (1..=100).map(|i| f64::from(i) * 1e-6).collect();
        let p = Percentiles::from_seconds(&s);
        assert!(
            (p.p50_us - 50.0).abs() < 1e-9
                && (p.p99_us - 99.0).abs() < 1e-9
                && (p.max_us - 100.0).abs() < 1e-9
        );
    }

    #[test]
    fn eight_byte_frame_is_at_most_135_bits() {
        assert_eq!(frame_bits_worst_case(8), 135.0);
        assert!(frame_bits_worst_case(0) >= 47.0);
    }

    #[test]
    fn one_khz_three_frames_is_about_a_third_of_1_mbit() {
        let mut r = TimingRecorder::new(1000.0, 1000);
        for k in 0..1000 {
            for _ in 0..3 {
                r.frame_on_bus(8);
            }
            let t = f64::from(k) * 1e-3;
            r.command_sent(t, t + 5e-6);
        }
        let rep = r.report("virtual", 1.0, 1e6);
        assert!(
            (35.0..45.0).contains(&rep.bus_load_pct),
            "{}",
            rep.bus_load_pct
        );
        assert!((rep.feedback_to_command_latency.p99_us - 5.0).abs() < 1e-6);
        assert!(rep.period_jitter.max_us < 1e-6);
    }
}
