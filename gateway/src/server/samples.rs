//! The coming cycle's samples: per joint, the newest usable sample heard since the last cycle
//! (the schedule, [`Pacer`], says which are usable) and how many samples the drive sent
//! since the one the last cycle took. Sans-IO: samples in, the cycle's samples out.

use crate::session::JointFeedback;

use super::pacing::Pacer;

/// The schedule and the samples waiting for the coming cycle.
#[derive(Debug, Clone)]
pub(crate) struct CycleSamples {
    pacer: Pacer,
    pending: Vec<Option<JointFeedback>>,
    /// Per joint, the samples heard since the last one taken into a cycle.
    heard_since: Vec<u32>,
}

impl CycleSamples {
    /// Samples of as many joints as `pacer` schedules (`joints`).
    pub(crate) fn new(pacer: Pacer, joints: usize) -> Self {
        CycleSamples {
            pacer,
            pending: vec![None; joints],
            heard_since: vec![0; joints],
        }
    }

    /// The schedule.
    pub(crate) fn pacer(&self) -> &Pacer {
        &self.pacer
    }

    /// The schedule, to account a cycle or a poll.
    pub(crate) fn pacer_mut(&mut self) -> &mut Pacer {
        &mut self.pacer
    }

    /// Joint `j` sent `fb` (standing for `fb.samples_since` samples); with `collect`, it
    /// becomes the coming cycle's if the schedule says it may.
    pub(crate) fn heard(&mut self, j: usize, fb: JointFeedback, collect: bool) {
        self.heard_since[j] += fb.samples_since.max(1);
        self.pacer.heard(j, fb.t_s);
        if collect && self.pacer.usable(j, fb.t_s) {
            self.pending[j] = Some(fb);
        }
    }

    /// Whether every joint has a sample for the coming cycle.
    pub(crate) fn complete(&self) -> bool {
        self.pending.iter().all(Option::is_some)
    }

    /// Whether any joint has.
    pub(crate) fn any(&self) -> bool {
        self.pending.iter().any(Option::is_some)
    }

    /// The samples waiting, per joint.
    pub(crate) fn pending(&self) -> &[Option<JointFeedback>] {
        &self.pending
    }

    /// Joint `j`'s sample for this cycle, counting every sample heard since the last one
    /// taken.
    pub(crate) fn take(&mut self, j: usize) -> Option<JointFeedback> {
        let mut fb = self.pending[j].take()?;
        fb.samples_since = std::mem::take(&mut self.heard_since[j]);
        Some(fb)
    }

    /// Forgets the samples waiting (a new poll, or the drives stopped).
    pub(crate) fn drop_pending(&mut self) {
        self.pending.iter_mut().for_each(|p| *p = None);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::server::PacingConfig;

    fn sample(t_s: f64, samples_since: u32) -> JointFeedback {
        JointFeedback {
            t_s,
            rx_s: t_s,
            samples_since,
            ..JointFeedback::default()
        }
    }

    #[test]
    fn a_cycle_takes_the_newest_sample_and_counts_every_one_since_the_last() {
        let pacer = Pacer::new(1000.0, 2, false, PacingConfig::default(), 0.0);
        let mut s = CycleSamples::new(pacer, 2);
        s.heard(0, sample(0.010, 0), false);
        s.heard(0, sample(0.011, 1), true);
        assert!(s.any() && !s.complete());
        s.heard(1, sample(0.0112, 3), true);
        assert!(s.complete());
        let fb = s.take(0).unwrap();
        assert_eq!((fb.t_s, fb.samples_since), (0.011, 2));
        assert_eq!(s.take(1).unwrap().samples_since, 3);
        assert!(s.take(0).is_none() && !s.any());
        s.heard(0, sample(0.012, 1), true);
        s.drop_pending();
        assert!(s.pending().iter().all(Option::is_none));
        // Dropped, it still counts for the next sample taken.
        s.heard(0, sample(0.013, 1), true);
        assert_eq!(s.take(0).unwrap().samples_since, 2);
    }
}
