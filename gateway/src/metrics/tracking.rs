//! Recorded tracking series and their RMS errors.

use serde::Serialize;

use super::rms_error;

/// Series of equal length could not be formed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MetricsError {
    /// A series is shorter or longer than `t_s`.
    #[error("metrics: `{name}` has {len} samples, `t_s` has {expected}")]
    LengthMismatch {
        /// The series' name.
        name: &'static str,
        /// Its length.
        len: usize,
        /// The length of `t_s`.
        expected: usize,
    },
    /// The record is empty.
    #[error("metrics: the record has no samples")]
    Empty,
}

/// One joint's recorded run: times, measured and desired angle and velocity, all the same
/// length (checked by [`new`](Self::new)). `qd_rad_s` is the velocity the metric is about: the
/// plant's true velocity in simulation, the drive's estimate on hardware.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingSeries<'a> {
    t_s: &'a [f64],
    q_rad: &'a [f64],
    q_ref_rad: &'a [f64],
    qd_rad_s: &'a [f64],
    qd_ref_rad_s: &'a [f64],
}

impl<'a> TrackingSeries<'a> {
    /// Checks that every series has the length of `t_s` and that there are samples.
    pub fn new(
        t_s: &'a [f64],
        q_rad: &'a [f64],
        q_ref_rad: &'a [f64],
        qd_rad_s: &'a [f64],
        qd_ref_rad_s: &'a [f64],
    ) -> Result<Self, MetricsError> {
        if t_s.is_empty() {
            return Err(MetricsError::Empty);
        }
        for (name, series) in [
            ("q_rad", q_rad),
            ("q_ref_rad", q_ref_rad),
            ("qd_rad_s", qd_rad_s),
            ("qd_ref_rad_s", qd_ref_rad_s),
        ] {
            if series.len() != t_s.len() {
                return Err(MetricsError::LengthMismatch {
                    name,
                    len: series.len(),
                    expected: t_s.len(),
                });
            }
        }
        Ok(Self {
            t_s,
            q_rad,
            q_ref_rad,
            qd_rad_s,
            qd_ref_rad_s,
        })
    }

    /// Sample times in s, increasing.
    pub fn t_s(&self) -> &'a [f64] {
        self.t_s
    }

    /// Measured angle in rad.
    pub fn q_rad(&self) -> &'a [f64] {
        self.q_rad
    }

    /// Desired angle in rad.
    pub fn q_ref_rad(&self) -> &'a [f64] {
        self.q_ref_rad
    }

    /// Measured velocity in rad/s.
    pub fn qd_rad_s(&self) -> &'a [f64] {
        self.qd_rad_s
    }

    /// Desired velocity in rad/s.
    pub fn qd_ref_rad_s(&self) -> &'a [f64] {
        self.qd_ref_rad_s
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    /// Whether there are no samples (only after [`from_time`](Self::from_time) or
    /// [`skip`](Self::skip) past the end).
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    /// The samples from `skip_s` after the first one on.
    pub fn skip(&self, skip_s: f64) -> TrackingSeries<'a> {
        self.from_time(self.t_s.first().map_or(0.0, |t0| t0 + skip_s))
    }

    /// The samples at `t_s >= start_s`.
    pub fn from_time(&self, start_s: f64) -> TrackingSeries<'a> {
        let from = self.t_s.partition_point(|t| *t < start_s);
        TrackingSeries {
            t_s: &self.t_s[from..],
            q_rad: &self.q_rad[from..],
            q_ref_rad: &self.q_ref_rad[from..],
            qd_rad_s: &self.qd_rad_s[from..],
            qd_ref_rad_s: &self.qd_ref_rad_s[from..],
        }
    }
}

/// Tracking errors of a run (e.g. a sinusoid, skipping its first second).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrackingMetrics {
    /// RMS position error in rad.
    pub rms_pos_error_rad: f64,
    /// RMS velocity error in rad/s.
    pub rms_vel_error_rad_s: f64,
    /// Largest absolute position error in rad.
    pub max_abs_pos_error_rad: f64,
    /// Largest absolute velocity error in rad/s.
    pub max_abs_vel_error_rad_s: f64,
    /// Samples the metrics cover.
    pub samples: usize,
}

impl TrackingMetrics {
    /// Errors over the samples from `skip_s` after the first one on.
    pub fn compute(series: &TrackingSeries<'_>, skip_s: f64) -> Self {
        let s = series.skip(skip_s);
        let max_abs = |a: &[f64], b: &[f64]| {
            a.iter()
                .zip(b)
                .map(|(x, y)| (x - y).abs())
                .fold(f64::NAN, f64::max)
        };
        TrackingMetrics {
            rms_pos_error_rad: rms_error(s.q_rad, s.q_ref_rad),
            rms_vel_error_rad_s: rms_error(s.qd_rad_s, s.qd_ref_rad_s),
            max_abs_pos_error_rad: max_abs(s.q_rad, s.q_ref_rad),
            max_abs_vel_error_rad_s: max_abs(s.qd_rad_s, s.qd_ref_rad_s),
            samples: s.len(),
        }
    }
}
