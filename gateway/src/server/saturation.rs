//! Sustained saturation with oscillation: the torque command pinned at the drive's limit and
//! reversing, cycle after cycle. That is a loop that has gone unstable (gains too high for the
//! rate and the joint, a wrong model), whatever the mode: it shakes the joint at full torque
//! while every sample still looks plausible. A saturation that does not reverse (a step's
//! start, a hard push) is the limit doing its job and is left alone.
//!
//! ```
//! use canjoint_gateway::server::SaturationWatch;
//!
//! let mut watch = SaturationWatch::new(1000.0);
//! // Full torque one way, then the other, every cycle: unstable within the window.
//! let fault = (0..1000).find_map(|k| {
//!     let torque_nm = if k % 2 == 0 { 90.0 } else { -90.0 };
//!     watch.check(3, torque_nm, true).err()
//! });
//! assert!(fault.is_some());
//! ```

use std::collections::VecDeque;

use crate::session::Fault;

/// The window the watch looks at, s.
pub const WINDOW_S: f64 = 0.2;
/// Share of the window's cycles at the limit that counts as sustained.
pub const SATURATED_SHARE: f64 = 0.5;
/// Reversals of the saturated command within the window that count as an oscillation.
pub const MIN_REVERSALS: usize = 6;

/// The last [`WINDOW_S`] of a joint's torque commands: saturated or not, and each
/// saturation's sign.
#[derive(Debug, Clone)]
pub struct SaturationWatch {
    window_cycles: usize,
    /// Per cycle: the sign of a saturated command (`1`, `-1`), or `0`.
    recent: VecDeque<i8>,
    saturated: usize,
}

impl SaturationWatch {
    /// A watch for a loop at `rate_hz`.
    pub fn new(rate_hz: f64) -> Self {
        let window_cycles = (rate_hz * WINDOW_S).round().max(10.0) as usize;
        SaturationWatch {
            window_cycles,
            recent: VecDeque::with_capacity(window_cycles + 1),
            saturated: 0,
        }
    }

    /// Forgets the window (a new motion, the drives brought up again).
    pub fn clear(&mut self) {
        self.recent.clear();
        self.saturated = 0;
    }

    /// Adds one cycle's command of joint `node_id`; a fault once the window holds a sustained
    /// saturation that reverses.
    pub fn check(&mut self, node_id: u8, torque_nm: f64, saturated: bool) -> Result<(), Fault> {
        let sign = match (saturated, torque_nm >= 0.0) {
            (false, _) => 0,
            (true, true) => 1,
            (true, false) => -1,
        };
        self.recent.push_back(sign);
        self.saturated += usize::from(sign != 0);
        if self.recent.len() > self.window_cycles {
            let old = self.recent.pop_front().unwrap_or(0);
            self.saturated -= usize::from(old != 0);
        }
        let share = self.saturated as f64 / self.window_cycles as f64;
        if share < SATURATED_SHARE {
            return Ok(());
        }
        let mut last = 0;
        let mut reversals = 0;
        for &s in self.recent.iter().filter(|&&s| s != 0) {
            reversals += usize::from(last != 0 && s != last);
            last = s;
        }
        if reversals < MIN_REVERSALS {
            return Ok(());
        }
        Err(Fault::Control {
            reason: format!(
                "node {node_id}: the torque command oscillates at the drive's limit ({} of the last {} cycles saturated, reversing {reversals} times): the loop is unstable (gains too high for the loop rate and the joint's inertia?)",
                self.saturated, self.window_cycles
            ),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_saturation_that_does_not_reverse_is_no_fault() {
        let mut watch = SaturationWatch::new(1000.0);
        for _ in 0..2000 {
            watch.check(1, 90.0, true).unwrap();
        }
    }

    #[test]
    fn a_few_reversals_are_no_fault_but_a_sustained_chatter_is() {
        let mut watch = SaturationWatch::new(1000.0);
        // A swing every 50 cycles: 4 reversals per window.
        for k in 0..2000 {
            let torque_nm = if (k / 50) % 2 == 0 { 90.0 } else { -90.0 };
            watch.check(1, torque_nm, true).unwrap();
        }
        watch.clear();
        let stopped = (0..2000).position(|k| {
            let torque_nm = if (k / 10) % 2 == 0 { 90.0 } else { -90.0 };
            watch.check(1, torque_nm, true).is_err()
        });
        // It needs half a window at the limit and six reversals.
        assert_eq!(stopped, Some(99));
    }

    #[test]
    fn unsaturated_oscillation_is_left_to_the_other_checks() {
        let mut watch = SaturationWatch::new(1000.0);
        for k in 0..2000 {
            watch
                .check(1, if k % 2 == 0 { 5.0 } else { -5.0 }, false)
                .unwrap();
        }
    }
}
