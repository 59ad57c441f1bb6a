//! The bus clock of a wall-clock transport: seconds since the bus was opened, on the
//! monotonic clock, with its Unix-time origin for logs and for the transport's own
//! timestamps.

use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// How far a transport's timestamp may lie from our receive time before it is not trusted
/// (a server whose clock is not synchronised with ours), s.
const MAX_STAMP_SKEW_S: f64 = 1.0;

/// Widest gap between the two monotonic readings around a reading of another clock for the
/// pair to count as taken at one instant.
const PAIR_GAP: Duration = Duration::from_micros(20);
/// Most tries at a pair that tight.
const PAIR_TRIES: usize = 8;

/// Reads `other` between two readings of the monotonic clock, again while those lie wider
/// apart than [`PAIR_GAP`] (this thread was descheduled in between, as happens on a busy
/// machine), and returns the midpoint of the tightest try with its reading of `other`.
/// Two clocks read without this may disagree by a whole time slice of another process.
pub(crate) fn read_with_instant<T>(mut other: impl FnMut() -> T) -> (Instant, T) {
    let mut take = || {
        let before = Instant::now();
        let value = other();
        let gap = before.elapsed();
        (gap, before + gap / 2, value)
    };
    let mut best = take();
    for _ in 1..PAIR_TRIES {
        if best.0 <= PAIR_GAP {
            break;
        }
        let next = take();
        if next.0 < best.0 {
            best = next;
        }
    }
    (best.1, best.2)
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct WallClock {
    epoch: Instant,
    unix_epoch_s: f64,
}

impl WallClock {
    pub(crate) fn start() -> Self {
        let (epoch, unix_epoch_s) = read_with_instant(|| {
            SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map_or(0.0, |d| d.as_secs_f64())
        });
        WallClock {
            epoch,
            unix_epoch_s,
        }
    }

    pub(crate) fn now_s(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    pub(crate) fn unix_epoch_s(&self) -> f64 {
        self.unix_epoch_s
    }

    /// The instant of bus time `t_s` (a deadline beyond the representable range is a century
    /// away, which is as good as never).
    pub(crate) fn instant_at(&self, t_s: f64) -> Instant {
        if t_s.is_nan() || t_s <= 0.0 {
            return self.epoch;
        }
        Duration::try_from_secs_f64(t_s)
            .ok()
            .and_then(|d| self.epoch.checked_add(d))
            .unwrap_or_else(|| Instant::now() + Duration::from_secs(100 * 365 * 86_400))
    }

    /// A transport's Unix timestamp of a frame received at `rx_s`, as bus time: the
    /// timestamp where it is plausible (not after the receipt, not more than a second
    /// before it), otherwise the receive time.
    pub(crate) fn stamp(&self, unix_s: f64, rx_s: f64) -> f64 {
        let t_s = unix_s - self.unix_epoch_s;
        if t_s.is_finite() && t_s <= rx_s && rx_s - t_s <= MAX_STAMP_SKEW_S {
            t_s
        } else {
            rx_s
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plausible_stamps_are_used_and_others_replaced_by_the_receipt() {
        let clock = WallClock::start();
        let unix0 = clock.unix_epoch_s();
        assert!((clock.stamp(unix0 + 4.99, 5.0) - 4.99).abs() < 1e-6);
        assert_eq!(clock.stamp(unix0 + 5.01, 5.0), 5.0);
        assert_eq!(clock.stamp(unix0 + 2.0, 5.0), 5.0);
        assert_eq!(clock.stamp(f64::NAN, 5.0), 5.0);
    }

    #[test]
    fn a_pair_of_readings_is_taken_between_its_monotonic_bounds() {
        let before = Instant::now();
        let (at, inside) = read_with_instant(Instant::now);
        let after = Instant::now();
        assert!(before <= at && at <= after);
        // The midpoint of the tightest try lies within a gap of the other clock's reading.
        let apart = if at > inside {
            at - inside
        } else {
            inside - at
        };
        assert!(apart <= after - before, "{apart:?}");
    }
}
