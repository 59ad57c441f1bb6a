//! The collision detector of one joint: an excess of the external torque over its allowance
//! beyond a threshold, held for a minimum duration. Sans-IO: stepped with sample times.

use super::Estimate;

/// Sample times this close count as equal, s (bus clocks add and subtract their periods).
const TIME_TOLERANCE_S: f64 = 1e-9;

/// Whether an excess since `onset_s` has lasted `min_duration_s` at the sample `t_s`.
pub fn lasted(onset_s: f64, t_s: f64, min_duration_s: f64) -> bool {
    t_s - onset_s >= min_duration_s - TIME_TOLERANCE_S
}

/// A detection: the excess has been beyond the threshold since `onset_s`, for at least the
/// minimum duration, at the sample `t_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// The sample time of the detection, s.
    pub t_s: f64,
    /// When the excess crossed the threshold, s.
    pub onset_s: f64,
    /// The external torque then, N·m.
    pub torque_nm: f64,
    /// The bound it crossed (threshold plus allowance), N·m.
    pub bound_nm: f64,
}

/// Raises one detection per excursion beyond the threshold that lasts `min_duration_s`.
#[derive(Debug, Clone, PartialEq)]
pub struct CollisionDetector {
    threshold_nm: f64,
    min_duration_s: f64,
    /// Since when the excess has been beyond the threshold, and whether this excursion has
    /// been raised.
    beyond: Option<(f64, bool)>,
}

impl CollisionDetector {
    /// A detector with `threshold_nm` (> 0) and `min_duration_s` (≥ 0; 0 raises at the first
    /// sample beyond).
    pub fn new(threshold_nm: f64, min_duration_s: f64) -> Self {
        CollisionDetector {
            threshold_nm,
            min_duration_s,
            beyond: None,
        }
    }

    /// The sample at `t_s`: its estimate, or `None` where the detector does not watch (it
    /// forgets an excursion in progress). A detection the first time an excursion has lasted
    /// the minimum duration.
    pub fn step(&mut self, t_s: f64, estimate: Option<Estimate>) -> Option<Detection> {
        let Some(estimate) = estimate.filter(|e| e.excess_nm() > self.threshold_nm) else {
            self.beyond = None;
            return None;
        };
        let (onset_s, raised) = self.beyond.get_or_insert((t_s, false));
        if *raised || !lasted(*onset_s, t_s, self.min_duration_s) {
            return None;
        }
        *raised = true;
        Some(Detection {
            t_s,
            onset_s: *onset_s,
            torque_nm: estimate.torque_nm,
            bound_nm: self.threshold_nm + estimate.allowance_nm,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(torque_nm: f64) -> Option<Estimate> {
        Some(Estimate {
            torque_nm,
            allowance_nm: 0.5,
        })
    }

    #[test]
    fn an_excess_held_for_the_duration_is_raised_once() {
        let mut d = CollisionDetector::new(1.0, 0.005);
        // Beyond the bound 1.5 N·m from 10 ms on, either sign.
        let mut raised = Vec::new();
        for k in 0..40 {
            let t_s = f64::from(k) * 1e-3;
            let torque = if k >= 10 { -1.6 } else { 1.4 };
            raised.extend(d.step(t_s, at(torque)));
        }
        assert_eq!(raised.len(), 1, "{raised:?}");
        let r = raised[0];
        assert!((r.onset_s - 0.010).abs() < 1e-12 && (r.t_s - 0.015).abs() < 1e-12);
        assert_eq!((r.torque_nm, r.bound_nm), (-1.6, 1.5));
    }

    #[test]
    fn short_spikes_and_unwatched_samples_raise_nothing() {
        let mut d = CollisionDetector::new(1.0, 0.005);
        for k in 0..100 {
            let t_s = f64::from(k) * 1e-3;
            // 4 ms beyond, 1 ms within, over and over.
            let torque = if k % 5 == 4 { 0.0 } else { 3.0 };
            assert_eq!(d.step(t_s, at(torque)), None, "{k}");
        }
        // Unwatched samples break an excursion too.
        for k in 0..100 {
            let t_s = 1.0 + f64::from(k) * 1e-3;
            let estimate = if k % 5 == 4 { None } else { at(3.0) };
            assert_eq!(d.step(t_s, estimate), None, "{k}");
        }
    }

    #[test]
    fn a_new_excursion_is_a_new_detection() {
        let mut d = CollisionDetector::new(1.0, 0.0);
        assert!(d.step(0.0, at(2.0)).is_some());
        assert!(d.step(0.001, at(2.0)).is_none());
        assert!(d.step(0.002, at(0.0)).is_none());
        assert!(d.step(0.003, at(2.0)).is_some());
    }
}
