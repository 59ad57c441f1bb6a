//! The torque commands a joint sent, with when it sent them: what a sample's measured torque is
//! held against. A sample stamped at `t` can only show commands sent before `t`; on a stalled
//! link or a busy machine the loop may act on a sample several periods old, and the commands
//! sent since then have not reached the drive by the time the sample was taken.

use std::collections::VecDeque;

/// Commands kept at most, whatever the horizon (a bound on memory, not a tuning).
const MAX_KEPT: usize = 4096;

/// The last torque commands, oldest first, each with its bus time of sending.
#[derive(Debug, Clone)]
pub(crate) struct SentTorques<const N: usize> {
    /// How far back a checked sample can be stamped (the feedback-age limit), s.
    horizon_s: f64,
    sent: VecDeque<(f64, f64)>,
}

impl<const N: usize> SentTorques<N> {
    /// Keeps what the newest `N` commands before any sample up to `horizon_s` old need.
    pub(crate) fn new(horizon_s: f64) -> Self {
        SentTorques {
            horizon_s,
            sent: VecDeque::new(),
        }
    }

    /// A torque command sent at bus time `sent_s`.
    pub(crate) fn push(&mut self, sent_s: f64, torque_nm: f64) {
        self.sent.push_back((sent_s, torque_nm));
        // Once the (N+1)-th oldest is beyond the horizon, no sample still to be checked
        // needs the oldest: its newest N before it start after it.
        while self.sent.len() > N
            && (self.sent.len() > MAX_KEPT || self.sent[N].0 <= sent_s - self.horizon_s)
        {
            self.sent.pop_front();
        }
    }

    /// Forgets every command (position control, or a restart).
    pub(crate) fn clear(&mut self) {
        self.sent.clear();
    }

    /// The newest `N` commands sent at or before `t_s`, newest first; `None` while fewer
    /// were sent by then.
    pub(crate) fn before(&self, t_s: f64) -> Option<[f64; N]> {
        let mut out = [0.0; N];
        let mut taken = 0;
        for &(_, torque_nm) in self.sent.iter().rev().skip_while(|(s, _)| *s > t_s) {
            out[taken] = torque_nm;
            taken += 1;
            if taken == N {
                return Some(out);
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sample_is_held_against_the_commands_sent_before_it() {
        let mut sent = SentTorques::<2>::new(10.0);
        for k in 0..10 {
            sent.push(f64::from(k) * 0.25, f64::from(k));
        }
        // The newest sample sees the newest two.
        assert_eq!(sent.before(2.25), Some([9.0, 8.0]));
        // A sample three periods old cannot show what was sent after it.
        assert_eq!(sent.before(1.5), Some([6.0, 5.0]));
        assert_eq!(sent.before(1.4), Some([5.0, 4.0]));
        assert_eq!(sent.before(0.2), None);
    }

    #[test]
    fn commands_beyond_the_horizon_are_dropped_but_n_of_them_stay() {
        let mut sent = SentTorques::<2>::new(0.01);
        for k in 0..100 {
            sent.push(f64::from(k) * 0.002, f64::from(k));
        }
        // Within the horizon: 0.188..0.198 (6 commands) and two before it.
        assert!(sent.sent.len() <= 8, "{}", sent.sent.len());
        assert_eq!(sent.before(99.0 * 0.002 - 0.01), Some([94.0, 93.0]));
        sent.clear();
        assert_eq!(sent.before(1.0), None);
    }
}
