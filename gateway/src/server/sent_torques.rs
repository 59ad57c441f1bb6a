//! The torque commands a joint sent, with when it sent them: what a sample's measured torque is
//! held against. A sample stamped at `t` can only show commands sent before `t`; on a stalled
//! link or a busy machine the loop may act on a sample several periods old, and the commands
//! sent since then have not reached the drive by the time the sample was taken. Nor need the
//! commands sent just before `t` have reached it: a command waits on the way out as a sample
//! waits on the way back (a frozen or busy drive link, a queue in an adapter), so those count
//! as possibly in effect as well.

use std::collections::VecDeque;

/// Commands kept at most, whatever the horizon (a bound on memory, not a tuning).
const MAX_KEPT: usize = 4096;

/// The last torque commands, oldest first, each with its bus time of sending.
#[derive(Debug, Clone)]
pub(crate) struct SentTorques<const N: usize> {
    /// How far back a checked sample can be stamped (the feedback-age limit), and how long a
    /// command may take to reach the drive, s.
    horizon_s: f64,
    sent: VecDeque<(f64, f64)>,
}

impl<const N: usize> SentTorques<N> {
    /// Keeps what a sample up to `horizon_s` old needs: the commands of the `horizon_s` before
    /// it and the newest `N` before those.
    pub(crate) fn new(horizon_s: f64) -> Self {
        SentTorques {
            horizon_s,
            sent: VecDeque::new(),
        }
    }

    /// A torque command sent at bus time `sent_s`.
    pub(crate) fn push(&mut self, sent_s: f64, torque_nm: f64) {
        self.sent.push_back((sent_s, torque_nm));
        // The oldest sample still to be checked is stamped `sent_s − horizon`; it needs the
        // commands from a horizon before it and N older ones. Once the (N+1)-th oldest is
        // before that, the oldest is not needed.
        while self.sent.len() > N
            && (self.sent.len() > MAX_KEPT || self.sent[N].0 <= sent_s - 2.0 * self.horizon_s)
        {
            self.sent.pop_front();
        }
    }

    /// The largest |command| that may have acted on the joint between bus times `from_s` and
    /// `to_s`: those sent before `to_s`, back to a horizon before `from_s`, N·m (0 if none).
    pub(crate) fn peak_between_nm(&self, from_s: f64, to_s: f64) -> f64 {
        self.sent
            .iter()
            .filter(|(sent_s, _)| *sent_s <= to_s && *sent_s >= from_s - self.horizon_s)
            .fold(0.0, |peak, (_, torque_nm)| peak.max(torque_nm.abs()))
    }

    /// The newest command, N·m.
    pub(crate) fn last_nm(&self) -> Option<f64> {
        self.sent.back().map(|&(_, torque_nm)| torque_nm)
    }

    /// Forgets every command (position control, or a restart).
    pub(crate) fn clear(&mut self) {
        self.sent.clear();
    }

    /// The commands a sample stamped `t_s` may show, newest first: those sent in the horizon
    /// before it (possibly still on their way) and the newest `N` sent before that; `None`
    /// while fewer than `N` were sent by then.
    pub(crate) fn in_effect(&self, t_s: f64) -> Option<Vec<f64>> {
        let settled_s = t_s - self.horizon_s;
        let mut out = Vec::new();
        let mut settled = 0;
        for &(sent_s, torque_nm) in self.sent.iter().rev().skip_while(|(s, _)| *s > t_s) {
            out.push(torque_nm);
            if sent_s <= settled_s {
                settled += 1;
                if settled == N {
                    return Some(out);
                }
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
        let mut sent = SentTorques::<2>::new(0.3);
        for k in 0..10 {
            sent.push(f64::from(k) * 0.25, f64::from(k));
        }
        // The newest sample: the two sent within the horizon before it, and two before those.
        assert_eq!(sent.in_effect(2.25), Some(vec![9.0, 8.0, 7.0, 6.0]));
        // A sample a period old cannot show what was sent after it.
        assert_eq!(sent.in_effect(2.0), Some(vec![8.0, 7.0, 6.0, 5.0]));
        assert_eq!(sent.in_effect(1.9), Some(vec![7.0, 6.0, 5.0]));
        let mut one = SentTorques::<2>::new(0.3);
        one.push(0.0, 1.0);
        assert_eq!(one.in_effect(1.0), None);
    }

    #[test]
    fn commands_still_on_their_way_count_as_possibly_in_effect() {
        // A command every 1 ms; a sample stamped 10 ms on may still show any command of the
        // horizon (5 ms) before it, or the newest two before those.
        let mut sent = SentTorques::<2>::new(0.005);
        for k in 0..=10 {
            sent.push(f64::from(k) * 1e-3, f64::from(k));
        }
        let seen = sent.in_effect(0.0105).unwrap();
        assert_eq!(seen, vec![10.0, 9.0, 8.0, 7.0, 6.0, 5.0, 4.0]);
    }

    #[test]
    fn commands_beyond_twice_the_horizon_are_dropped_but_n_of_them_stay() {
        let mut sent = SentTorques::<2>::new(0.01);
        for k in 0..100 {
            sent.push(f64::from(k) * 0.002, f64::from(k));
        }
        // Within two horizons: 0.178..0.198 (11 commands) and two before them.
        assert!(sent.sent.len() <= 13, "{}", sent.sent.len());
        // The oldest sample still checked (a horizon old) sees what it needs.
        let oldest = sent.in_effect(99.0 * 0.002 - 0.01).unwrap();
        assert_eq!(oldest, vec![94.0, 93.0, 92.0, 91.0, 90.0, 89.0, 88.0]);
        sent.clear();
        assert_eq!(sent.in_effect(1.0), None);
    }
}
