//! When a drive's control loop runs: every `period` of the node's own time, whatever lengths
//! of time the bus advances it by. [`LoopClock::next_s`] says how far the plant may be stepped
//! before the next evaluation, so that each evaluation falls on its instant and finds the
//! sensors of the plant stepped up to it.

use crate::plant::DrivenJoint;

/// A remainder within this of a whole period is rounding noise, s.
const EPS_S: f64 = 1e-12;

/// A fixed-rate loop's schedule.
#[derive(Debug, Clone)]
pub(crate) struct LoopClock {
    period_s: f64,
    /// Time since the last evaluation, in `0..period_s`.
    since_s: f64,
    /// The evaluation at the present instant is still to run.
    due: bool,
}

impl LoopClock {
    /// A loop of `rate_hz` (> 0) whose first evaluation is due now.
    pub fn new(rate_hz: f64) -> Self {
        LoopClock {
            period_s: 1.0 / rate_hz,
            since_s: 0.0,
            due: true,
        }
    }

    /// The loop's period, s.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// True once per period, at its start: the caller evaluates its loop now.
    pub fn take_due(&mut self) -> bool {
        std::mem::replace(&mut self.due, false)
    }

    /// Time until the next evaluation, s.
    pub fn next_s(&self) -> f64 {
        self.period_s - self.since_s
    }

    /// Moves `dt_s` (at most [`Self::next_s`]) on.
    pub fn advance(&mut self, dt_s: f64) {
        self.since_s += dt_s;
        if self.since_s >= self.period_s - EPS_S {
            self.since_s = 0.0;
            self.due = true;
        }
    }
}

/// A drive whose control loop runs on a [`LoopClock`] over its plant, and that may be
/// rebooting: the ODrive-less nodes (MIT, moteus, RobStride) advance alike.
pub(crate) trait ClockedDrive {
    /// The loop's clock and the plant.
    fn clock_and_plant(&mut self) -> (&mut LoopClock, &mut DrivenJoint);

    /// The end of a reboot under way, plant time, s.
    fn rebooting_until_s(&mut self) -> &mut Option<f64>;

    /// One evaluation of the drive's control loop.
    fn control(&mut self);

    /// Advances the drive and its plant by `dt_s`: the loop at each of its instants, each
    /// finding the plant stepped up to it; a reboot ends once its time has come.
    fn run_loop_for(&mut self, dt_s: f64) {
        let mut remaining_s = dt_s;
        while remaining_s > EPS_S {
            if self.clock_and_plant().0.take_due() {
                self.control();
            }
            let (clock, plant) = self.clock_and_plant();
            let h_s = remaining_s.min(clock.next_s());
            plant.step(h_s);
            clock.advance(h_s);
            let now_s = plant.time_s();
            remaining_s -= h_s;
            let rebooting = self.rebooting_until_s();
            if rebooting.is_some_and(|until_s| now_s + 1e-9 >= until_s) {
                *rebooting = None;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_8_khz_loop_advanced_in_50_us_runs_every_125_us() {
        let mut clock = LoopClock::new(8000.0);
        let (mut t_s, mut evaluations) = (0.0, Vec::new());
        // 1 ms in bus sub-steps of 50 µs, each split at the loop's instants.
        for _ in 0..20 {
            let mut left_s = 50e-6;
            while left_s > 1e-12 {
                if clock.take_due() {
                    evaluations.push(t_s);
                }
                let h_s = clock.next_s().min(left_s);
                clock.advance(h_s);
                t_s += h_s;
                left_s -= h_s;
            }
        }
        assert_eq!(evaluations.len(), 8);
        for (k, t_s) in evaluations.iter().enumerate() {
            assert!((t_s - k as f64 * 125e-6).abs() < 1e-12, "{k}: {t_s}");
        }
    }
}
