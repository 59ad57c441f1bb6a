//! The loop's schedule: when a cycle's samples are due, which received sample belongs to a
//! cycle, and how a cycle that is late or lost is counted. Sans-IO: times in, decisions out.
//!
//! - **Streamed feedback** (ODrive cyclic messages): the drives' samples pace the loop. Each
//!   drive streams on its own clock, at its own phase (drives on separate buses share no
//!   clock at all), so each joint's stream has its own schedule: its first sample sets the
//!   phase, and each later one nudges the expected time of the next by [`PHASE_GAIN`] of its
//!   error, so one late delivery hardly moves the schedule and the schedule follows the
//!   drive's clock drift. A cycle is due when the last joint's sample is. Times are the
//!   samples' bus timestamps, so a late wake-up of this thread does not move the schedule
//!   either.
//! - **Polled feedback** (MIT, ODrive with `poll_feedback`): the loop sends its requests every
//!   period on its own schedule and takes the first reply after each.
//! - A cycle runs when every joint has a new sample, or half a period after it was due with
//!   the joints that have one. A sample that comes late is still used (the cycle is late, not
//!   lost) while no newer one has come. A period without a new sample is lost.
//! - Sustained failure stops the loop: more than `overrun_max_fraction` of the last
//!   `overrun_window_cycles` cycles late or lost. A joint without a new sample for
//!   `max_missed_cycles` periods, while the loop was awake to hear it, is silent.

use serde::{Deserialize, Serialize};

use crate::session::Fault;

/// Fraction of a sample's early/late error that moves the expected time of the next one.
pub const PHASE_GAIN: f64 = 1.0 / 16.0;

/// The schedule's thresholds (`[control]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PacingConfig {
    /// Periods without a new sample of a joint before it counts as silent.
    pub max_missed_cycles: u32,
    /// Cycles over which late and lost cycles are counted.
    pub overrun_window_cycles: u32,
    /// Largest share of late or lost cycles in the window.
    pub overrun_max_fraction: f64,
}

impl Default for PacingConfig {
    fn default() -> Self {
        PacingConfig {
            max_missed_cycles: 20,
            overrun_window_cycles: 1000,
            overrun_max_fraction: 0.5,
        }
    }
}

/// The loop's schedule.
#[derive(Debug, Clone)]
pub(crate) struct Pacer {
    period_s: f64,
    polling: bool,
    config: PacingConfig,
    /// Polled: time of the next request.
    next_poll_s: Option<f64>,
    /// Streamed, per joint: the expected bus time of its next sample.
    next_sample_s: Vec<Option<f64>>,
    /// Per joint: the sample time of the last sample a cycle used.
    used_s: Vec<Option<f64>>,
    /// Per joint: bus time of the last new sample (for silence).
    heard_s: Vec<f64>,
    /// The newest sample time of the last cycle that had one.
    cycle_sample_s: Option<f64>,
    /// From the newest sample of the cycle before that to it, s.
    cycle_period_s: f64,
    window: Vec<bool>,
    pos: usize,
    bad: u32,
}

/// How the samples of one cycle arrived.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct CycleVerdict {
    /// The cycle ran after its deadline.
    pub late: bool,
    /// Periods without a new sample before this one (summed over joints, at most the most
    /// of any joint).
    pub lost: u64,
}

impl Pacer {
    pub(crate) fn new(
        rate_hz: f64,
        joints: usize,
        polling: bool,
        config: PacingConfig,
        now_s: f64,
    ) -> Self {
        Pacer {
            period_s: 1.0 / rate_hz,
            polling,
            config,
            next_poll_s: None,
            next_sample_s: vec![None; joints],
            used_s: vec![None; joints],
            heard_s: vec![now_s; joints],
            cycle_sample_s: None,
            cycle_period_s: 0.0,
            window: vec![false; config.overrun_window_cycles.max(1) as usize],
            pos: 0,
            bad: 0,
        }
    }

    /// Whether requests are sent each cycle.
    pub(crate) fn polling(&self) -> bool {
        self.polling
    }

    /// Polled: when the next requests go out.
    pub(crate) fn next_poll_s(&self, now_s: f64) -> f64 {
        self.next_poll_s.unwrap_or(now_s)
    }

    /// Polled: the requests went out at `now_s`.
    pub(crate) fn polled(&mut self, now_s: f64) {
        let next = self.next_poll_s.unwrap_or(now_s) + self.period_s;
        // After a long gap, do not try to catch up on requests that were never sent.
        self.next_poll_s = Some(if next < now_s {
            now_s + self.period_s
        } else {
            next
        });
    }

    /// When the cycle runs with whatever samples it has, given that it has some.
    pub(crate) fn soft_deadline_s(&self, now_s: f64) -> f64 {
        if self.polling {
            return self.next_poll_s.unwrap_or(now_s);
        }
        self.due_sample_s()
            .map_or(now_s, |due| due + 0.5 * self.period_s)
    }

    /// Streamed: when the coming cycle's last sample is expected, once any joint's schedule
    /// is set.
    fn due_sample_s(&self) -> Option<f64> {
        self.next_sample_s
            .iter()
            .flatten()
            .copied()
            .reduce(f64::max)
    }

    /// When joint `j` counts as silent if nothing new comes.
    pub(crate) fn silent_at_s(&self, j: usize) -> f64 {
        self.heard_s[j] + f64::from(self.config.max_missed_cycles) * self.period_s
    }

    /// The earliest time any joint counts as silent.
    pub(crate) fn silence_deadline_s(&self) -> f64 {
        (0..self.heard_s.len())
            .map(|j| self.silent_at_s(j))
            .fold(f64::INFINITY, f64::min)
    }

    /// The silence fault of the first silent joint at `now_s`, if any.
    pub(crate) fn silence(&self, now_s: f64, node_ids: &[u8]) -> Option<Fault> {
        (0..self.heard_s.len())
            .find(|&j| now_s >= self.silent_at_s(j) - 1e-9)
            .map(|j| Fault::NodeSilent {
                node_id: node_ids[j],
                what: "feedback",
                silent_for_ms: (now_s - self.heard_s[j]) * 1e3,
                limit_ms: f64::from(self.config.max_missed_cycles) * self.period_s * 1e3,
            })
    }

    /// Whether a new sample of joint `j` taken at `t_s` may be used for the coming cycle: a
    /// streamed sample more than half a period before it is due belongs to a drive that
    /// streams faster than the loop runs, and waits.
    pub(crate) fn usable(&self, j: usize, t_s: f64) -> bool {
        if self.used_s[j].is_some_and(|used| t_s <= used) {
            return false;
        }
        match self.next_sample_s[j] {
            Some(expected) if !self.polling => t_s >= expected - 0.5 * self.period_s,
            _ => true,
        }
    }

    /// A new sample of joint `j` arrived at bus time `t_s` (counts against silence).
    pub(crate) fn heard(&mut self, j: usize, t_s: f64) {
        self.heard_s[j] = self.heard_s[j].max(t_s);
    }

    /// Accounts one cycle that used samples at `samples` (per joint: sample time, or `None`
    /// for a joint without a new sample) and ran at `run_s`; moves the schedule. Errs when
    /// the late and lost cycles have become sustained.
    pub(crate) fn cycle(
        &mut self,
        samples: &[Option<f64>],
        run_s: f64,
    ) -> Result<CycleVerdict, Fault> {
        let mut verdict = CycleVerdict::default();
        let due_s = if self.polling {
            self.next_poll_s.map(|t| t - self.period_s)
        } else {
            self.due_sample_s()
        };
        let mut newest_s = f64::NEG_INFINITY;
        for (j, sample) in samples.iter().enumerate() {
            match (sample, self.used_s[j]) {
                (Some(t), Some(used)) => {
                    let periods = ((t - used) / self.period_s).round();
                    verdict.lost = verdict.lost.max(periods.max(1.0) as u64 - 1);
                }
                (None, _) => verdict.lost = verdict.lost.max(1),
                (Some(_), None) => {}
            }
            if let Some(t) = sample {
                self.used_s[j] = Some(*t);
                newest_s = newest_s.max(*t);
                if !self.polling {
                    self.next_sample_s[j] = Some(self.next_after(self.next_sample_s[j], *t));
                }
            }
        }
        if newest_s.is_finite() {
            if let Some(before_s) = self.cycle_sample_s.replace(newest_s) {
                self.cycle_period_s = newest_s - before_s;
            }
        }
        // Late against the later of the slot it was due in and its own sample: a sample after
        // a gap is due at its own time, not in the slot of the samples that were lost.
        verdict.late = due_s.is_some_and(|due| run_s > due.max(newest_s) + 0.5 * self.period_s);
        let bad = verdict.late || verdict.lost > 0;
        if self.window[self.pos] {
            self.bad -= 1;
        }
        self.window[self.pos] = bad;
        if bad {
            self.bad += 1;
        }
        self.pos = (self.pos + 1) % self.window.len();
        let limit = (self.config.overrun_max_fraction * self.window.len() as f64) as u32;
        if self.bad > limit {
            return Err(Fault::LoopOverrun {
                bad: self.bad,
                window: self.window.len() as u32,
                limit,
            });
        }
        Ok(verdict)
    }

    /// The cycle's period as its samples measure it: from the newest sample of the cycle
    /// before the last one that had samples to the last one's, s (0 until two have run since
    /// the start or the last restart).
    pub(crate) fn cycle_period_s(&self) -> f64 {
        self.cycle_period_s
    }

    /// When a stream whose sample was expected at `expected_s` and came at `t_s` is
    /// expected next.
    fn next_after(&self, expected_s: Option<f64>, t_s: f64) -> f64 {
        match expected_s {
            None => t_s + self.period_s,
            Some(expected) => {
                let error_s = t_s - expected;
                // After a gap of more than a period, lock to the stream again.
                if error_s.abs() > self.period_s {
                    t_s + self.period_s
                } else {
                    expected + self.period_s + PHASE_GAIN * error_s
                }
            }
        }
    }

    /// Forget the schedule (the drives were idle): the next sample sets it again.
    pub(crate) fn restart(&mut self, now_s: f64) {
        self.next_poll_s = None;
        self.next_sample_s.iter_mut().for_each(|t| *t = None);
        self.used_s.iter_mut().for_each(|u| *u = None);
        self.heard_s.iter_mut().for_each(|h| *h = now_s);
        self.cycle_sample_s = None;
        self.cycle_period_s = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pacer() -> Pacer {
        Pacer::new(1000.0, 1, false, PacingConfig::default(), 0.0)
    }

    #[test]
    fn a_steady_stream_is_on_time_and_a_gap_counts_the_lost_periods() {
        let mut p = pacer();
        for k in 0..10 {
            let t = 0.0105 + f64::from(k) * 1e-3;
            let v = p.cycle(&[Some(t)], t + 20e-6).unwrap();
            assert_eq!(v, CycleVerdict::default(), "cycle {k}");
        }
        // Two samples missing: the next one is three periods on.
        let t = 0.0105 + 12e-3;
        let v = p.cycle(&[Some(t)], t + 20e-6).unwrap();
        assert_eq!(v.lost, 2);
        assert!(!v.late);
    }

    #[test]
    fn the_cycle_period_is_between_the_newest_samples_of_two_cycles() {
        let mut p = Pacer::new(1000.0, 2, false, PacingConfig::default(), 0.0);
        p.cycle(&[Some(0.010), Some(0.0104)], 0.0105).unwrap();
        assert_eq!(p.cycle_period_s(), 0.0);
        p.cycle(&[Some(0.011), Some(0.0115)], 0.0116).unwrap();
        assert!((p.cycle_period_s() - 1.1e-3).abs() < 1e-12);
        // A cycle without samples measures nothing: the next one spans it.
        p.cycle(&[None, None], 0.0126).unwrap();
        assert!((p.cycle_period_s() - 1.1e-3).abs() < 1e-12);
        p.cycle(&[None, Some(0.0135)], 0.0136).unwrap();
        assert!((p.cycle_period_s() - 2e-3).abs() < 1e-12);
        p.restart(0.02);
        assert_eq!(p.cycle_period_s(), 0.0);
    }

    #[test]
    fn a_late_delivery_is_late_but_does_not_drag_the_schedule() {
        let mut p = pacer();
        for k in 0..10 {
            let t = f64::from(k) * 1e-3;
            p.cycle(&[Some(t)], t).unwrap();
        }
        // Sampled on time at 10 ms, but received and run 0.8 ms late.
        let v = p.cycle(&[Some(0.010)], 0.0108).unwrap();
        assert!(v.late && v.lost == 0);
        assert!((p.soft_deadline_s(0.0) - 0.0115).abs() < 1e-9);
    }

    #[test]
    fn sustained_lateness_is_an_overrun_and_a_burst_is_not() {
        let config = PacingConfig {
            overrun_window_cycles: 100,
            overrun_max_fraction: 0.5,
            ..PacingConfig::default()
        };
        let mut p = Pacer::new(1000.0, 1, false, config, 0.0);
        let run = |p: &mut Pacer, k: u32, late: bool| {
            let t = f64::from(k) * 1e-3;
            p.cycle(&[Some(t)], t + if late { 0.9e-3 } else { 0.0 })
        };
        for k in 0..40 {
            run(&mut p, k, true).unwrap();
        }
        for k in 40..200 {
            run(&mut p, k, false).unwrap();
        }
        let mut result = Ok(CycleVerdict::default());
        for k in 200..300 {
            result = run(&mut p, k, true);
            if result.is_err() {
                break;
            }
        }
        assert!(
            matches!(
                result,
                Err(Fault::LoopOverrun {
                    bad: 51,
                    window: 100,
                    limit: 50
                })
            ),
            "{result:?}"
        );
    }

    #[test]
    fn silence_names_the_joint_and_the_time() {
        let mut p = Pacer::new(1000.0, 2, false, PacingConfig::default(), 0.0);
        p.heard(0, 0.050);
        p.heard(1, 0.010);
        assert!(p.silence(0.029, &[4, 5]).is_none());
        let fault = p.silence(0.030, &[4, 5]).unwrap().to_string();
        assert!(
            fault.contains("node 5 silent") && fault.contains("limit 20 ms"),
            "{fault}"
        );
    }

    /// Runs `p` as the loop does on streams of samples (per joint: the sample times, each
    /// received the moment it is taken) and returns how many cycles ran late or lost one.
    fn bad_cycles(p: &mut Pacer, streams: &[Vec<f64>]) -> usize {
        let mut events: Vec<(f64, usize)> = streams
            .iter()
            .enumerate()
            .flat_map(|(j, s)| s.iter().map(move |&t| (t, j)))
            .collect();
        events.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut pending = vec![None; streams.len()];
        let mut bad = 0;
        let mut run = |p: &mut Pacer, pending: &mut Vec<Option<f64>>, run_s: f64| {
            let v = p.cycle(pending, run_s).unwrap();
            bad += usize::from(v.late || v.lost > 0);
            pending.iter_mut().for_each(|s| *s = None);
        };
        for (t, j) in events {
            if pending.iter().any(Option::is_some) && p.soft_deadline_s(t) < t {
                let deadline_s = p.soft_deadline_s(t);
                run(p, &mut pending, deadline_s);
            }
            p.heard(j, t);
            if p.usable(j, t) {
                pending[j] = Some(t);
            }
            let any = pending.iter().any(Option::is_some);
            if pending.iter().all(Option::is_some) || (any && p.soft_deadline_s(t) <= t) {
                run(p, &mut pending, t);
            }
        }
        bad
    }

    #[test]
    fn drives_streaming_out_of_phase_lose_no_cycle_at_any_phase() {
        // Two drives on separate buses, each with its own clock: their streams keep whatever
        // phase they started with, and each sample is up to ±60 µs off its grid.
        let period_s = 1e-3;
        let mut seed: u32 = 12345;
        let mut jitter_s = move || {
            seed = seed.wrapping_mul(1_103_515_245).wrapping_add(12_345);
            (f64::from(seed >> 16) / 65_535.0 - 0.5) * 120e-6
        };
        for phase in [0.0, 0.1, 0.3, 0.45, 0.5, 0.55, 0.7, 0.9, 0.98] {
            let streams: Vec<Vec<f64>> = [0.0, phase]
                .iter()
                .map(|offset| {
                    (0..2000)
                        .map(|k| 0.01 + (f64::from(k) + offset) * period_s + jitter_s())
                        .collect()
                })
                .collect();
            let mut p = Pacer::new(1000.0, 2, false, PacingConfig::default(), 0.0);
            let bad = bad_cycles(&mut p, &streams);
            assert!(
                bad <= 2,
                "phase {phase} of a period: {bad} of 2000 cycles late or lost"
            );
        }
    }

    #[test]
    fn a_drive_whose_clock_drifts_a_whole_period_against_another_costs_a_cycle_or_two() {
        // 250 ppm apart over 4 s: the second stream slips one period past the first.
        let period_s = 1e-3;
        let streams: Vec<Vec<f64>> = [1.0, 1.0 + 250e-6]
            .iter()
            .map(|scale| {
                (0..4000)
                    .map(|k| 0.01 + f64::from(k) * period_s * scale)
                    .collect()
            })
            .collect();
        let mut p = Pacer::new(1000.0, 2, false, PacingConfig::default(), 0.0);
        let bad = bad_cycles(&mut p, &streams);
        assert!(bad <= 3, "{bad} of 4000 cycles late or lost");
    }
}
