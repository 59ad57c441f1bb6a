//! External torque on the link over time, to score how a controller holds against a push: a
//! sum of steps, sinusoids and ramps on the plant's clock.
//!
//! | spec | torque at plant time `t` |
//! |---|---|
//! | `step:T:NM[:D]` | `NM` from `T` s on (for `D` s: a push; `--fault push=T:NM[:D]` is this) |
//! | `sine:NM:HZ[:T]` | `NM·sin(2π·HZ·(t − T))` from `T` s on (default 0) |
//! | `ramp:T:NM_PER_S:MAX_NM` | from `T` s on, rising at `NM_PER_S` until `MAX_NM` (signs alike) |
//!
//! Torques (`NM`, `MAX_NM`) are at most [`MAX_TORQUE_NM`] either way, start times and durations
//! at most [`MAX_START_S`], frequencies at most [`MAX_FREQUENCY_HZ`]: a spec beyond them is refused,
//! naming the value, before it can drive the plant to infinity.
//!
//! ```
//! use canjoint_sim::plant::Disturbance;
//!
//! let push: Disturbance = "step:1.0:2.5".parse().unwrap();
//! assert_eq!(push.torque_nm(0.5), 0.0);
//! assert_eq!(push.torque_nm(1.5), 2.5);
//! let short: Disturbance = "step:1.0:2.5:0.2".parse().unwrap();
//! assert_eq!(short.torque_nm(1.1), 2.5);
//! assert_eq!(short.torque_nm(1.3), 0.0);
//! let ramp: Disturbance = "ramp:1:0.5:2".parse().unwrap();
//! assert_eq!(ramp.torque_nm(3.0), 1.0);
//! assert_eq!(ramp.torque_nm(9.0), 2.0);
//! ```

use std::f64::consts::TAU;
use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// Largest torque of a component, N·m, either way: ten times what the default plant's drive
/// can hold against.
pub const MAX_TORQUE_NM: f64 = 1e4;
/// Latest start of a component, plant time, s (≈ 11.6 days).
pub const MAX_START_S: f64 = 1e6;
/// Highest frequency of a sine, Hz: half the plant's default 20 kHz sub-step rate.
pub const MAX_FREQUENCY_HZ: f64 = 1e4;

/// One component of the external torque (link side, positive accelerates `q` positively).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum Disturbance {
    /// `step:T:NM[:D]`.
    Step {
        /// When it starts, s.
        at_s: f64,
        /// Its torque, N·m.
        torque_nm: f64,
        /// How long it lasts, s (`None`: for ever).
        duration_s: Option<f64>,
    },
    /// `sine:NM:HZ[:T]`.
    Sine {
        /// Amplitude, N·m.
        amplitude_nm: f64,
        /// Frequency, Hz.
        frequency_hz: f64,
        /// When it starts, s.
        at_s: f64,
    },
    /// `ramp:T:NM_PER_S:MAX_NM`.
    Ramp {
        /// When it starts, s.
        at_s: f64,
        /// Rate, N·m/s.
        rate_nm_per_s: f64,
        /// Where it stops rising, N·m.
        max_nm: f64,
    },
}

impl Disturbance {
    /// The torque at plant time `t_s`, N·m.
    pub fn torque_nm(&self, t_s: f64) -> f64 {
        match *self {
            Disturbance::Step {
                at_s,
                torque_nm,
                duration_s,
            } if t_s >= at_s && duration_s.is_none_or(|d| t_s < at_s + d) => torque_nm,
            Disturbance::Sine {
                amplitude_nm,
                frequency_hz,
                at_s,
            } if t_s >= at_s => amplitude_nm * (TAU * frequency_hz * (t_s - at_s)).sin(),
            Disturbance::Ramp {
                at_s,
                rate_nm_per_s,
                max_nm,
            } if t_s >= at_s => {
                let rising_nm = rate_nm_per_s * (t_s - at_s);
                if rising_nm.abs() >= max_nm.abs() {
                    max_nm
                } else {
                    rising_nm
                }
            }
            _ => 0.0,
        }
    }
}

/// A disturbance spec that does not parse; the message names it and what was expected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "disturbance `{spec}`: {reason} (expected step:T:NM[:D], sine:NM:HZ[:T] or ramp:T:NM_PER_S:MAX_NM)"
)]
pub struct DisturbanceError {
    spec: String,
    reason: String,
}

impl FromStr for Disturbance {
    type Err = DisturbanceError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let fail = |reason: String| DisturbanceError {
            spec: s.to_owned(),
            reason,
        };
        let mut parts = s.split(':');
        let kind = parts.next().unwrap_or_default();
        let numbers = parts
            .map(|p| {
                p.trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| fail(format!("`{p}` is not a finite number")))
            })
            .collect::<Result<Vec<f64>, _>>()?;
        let start = |at_s: f64| {
            if (0.0..=MAX_START_S).contains(&at_s) {
                Ok(at_s)
            } else {
                Err(fail(format!(
                    "the start time {at_s:?} s must be in [0, {MAX_START_S:?}] s"
                )))
            }
        };
        let torque = |what: &str, torque_nm: f64| {
            if torque_nm.abs() <= MAX_TORQUE_NM {
                Ok(torque_nm)
            } else {
                Err(fail(format!(
                    "the {what} {torque_nm:?} N·m is beyond ±{MAX_TORQUE_NM:?} N·m"
                )))
            }
        };
        match (kind, numbers.as_slice()) {
            ("step", &[at_s, torque_nm, ref rest @ ..]) if rest.len() <= 1 => {
                let duration_s = match rest.first() {
                    Some(&d) if d > 0.0 && d <= MAX_START_S => Some(d),
                    Some(&d) => {
                        return Err(fail(format!(
                            "the duration {d:?} s must be in (0, {MAX_START_S:?}] s"
                        )));
                    }
                    None => None,
                };
                Ok(Disturbance::Step {
                    at_s: start(at_s)?,
                    torque_nm: torque("torque", torque_nm)?,
                    duration_s,
                })
            }
            ("sine", &[amplitude_nm, frequency_hz, ref rest @ ..]) if rest.len() <= 1 => {
                if !(frequency_hz > 0.0 && frequency_hz <= MAX_FREQUENCY_HZ) {
                    return Err(fail(format!(
                        "the frequency {frequency_hz:?} Hz must be in (0, {MAX_FREQUENCY_HZ:?}] Hz"
                    )));
                }
                Ok(Disturbance::Sine {
                    amplitude_nm: torque("amplitude", amplitude_nm)?,
                    frequency_hz,
                    at_s: start(rest.first().copied().unwrap_or(0.0))?,
                })
            }
            ("ramp", &[at_s, rate_nm_per_s, max_nm]) => {
                if rate_nm_per_s == 0.0 || rate_nm_per_s.signum() != max_nm.signum() {
                    return Err(fail(format!(
                        "the rate {rate_nm_per_s:?} and the end {max_nm:?} must be non-zero and of one sign"
                    )));
                }
                Ok(Disturbance::Ramp {
                    at_s: start(at_s)?,
                    rate_nm_per_s,
                    max_nm: torque("end", max_nm)?,
                })
            }
            ("step" | "sine" | "ramp", _) => Err(fail("wrong number of values".into())),
            _ => Err(fail(format!("unknown kind `{kind}`"))),
        }
    }
}

impl fmt::Display for Disturbance {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Disturbance::Step {
                at_s,
                torque_nm,
                duration_s: None,
            } => write!(f, "step:{at_s}:{torque_nm}"),
            Disturbance::Step {
                at_s,
                torque_nm,
                duration_s: Some(d),
            } => write!(f, "step:{at_s}:{torque_nm}:{d}"),
            Disturbance::Sine {
                amplitude_nm,
                frequency_hz,
                at_s,
            } => write!(f, "sine:{amplitude_nm}:{frequency_hz}:{at_s}"),
            Disturbance::Ramp {
                at_s,
                rate_nm_per_s,
                max_nm,
            } => write!(f, "ramp:{at_s}:{rate_nm_per_s}:{max_nm}"),
        }
    }
}

impl TryFrom<String> for Disturbance {
    type Error = DisturbanceError;

    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

impl From<Disturbance> for String {
    fn from(d: Disturbance) -> String {
        d.to_string()
    }
}

/// The sum of `profile`'s components at `t_s`, N·m.
pub fn total_nm(profile: &[Disturbance], t_s: f64) -> f64 {
    profile.iter().map(|d| d.torque_nm(t_s)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn components_follow_their_specs() {
        let sine: Disturbance = "sine:2:0.5:1".parse().unwrap();
        assert_eq!(sine.torque_nm(0.9), 0.0);
        assert!((sine.torque_nm(1.5) - 2.0).abs() < 1e-12);
        let ramp: Disturbance = "ramp:0:-1:-3".parse().unwrap();
        assert_eq!(ramp.torque_nm(2.0), -2.0);
        assert_eq!(ramp.torque_nm(5.0), -3.0);
        let profile = ["step:0:1".parse().unwrap(), ramp];
        assert_eq!(total_nm(&profile, 2.0), -1.0);
    }

    #[test]
    fn a_push_starts_and_ends_on_time() {
        let push: Disturbance = "step:1:3:0.5".parse().unwrap();
        assert_eq!(push.torque_nm(0.999_999), 0.0);
        assert_eq!(push.torque_nm(1.0), 3.0);
        assert_eq!(push.torque_nm(1.499_999), 3.0);
        assert_eq!(push.torque_nm(1.5), 0.0);
        assert_eq!(push.torque_nm(100.0), 0.0);
    }

    #[test]
    fn the_largest_specs_allowed_are_taken() {
        for spec in ["step:1e6:1e4", "sine:-1e4:1e4:0", "ramp:0:-1e9:-1e4"] {
            assert!(spec.parse::<Disturbance>().is_ok(), "{spec}");
        }
        // A fast ramp stops at its end, however late: the torque stays finite.
        let ramp: Disturbance = "ramp:0:1e300:1e4".parse().unwrap();
        assert_eq!(ramp.torque_nm(1e300), 1e4);
    }

    #[test]
    fn specs_round_trip_through_text() {
        for spec in [
            "step:1:2.5",
            "step:1:2.5:0.25",
            "sine:0.5:2:0",
            "ramp:1:0.5:6",
        ] {
            let d: Disturbance = spec.parse().unwrap();
            assert_eq!(d.to_string().parse::<Disturbance>().unwrap(), d);
        }
    }

    #[test]
    fn bad_specs_name_the_value() {
        for (spec, needle) in [
            ("push:1:2", "unknown kind `push`"),
            ("step:1", "wrong number"),
            ("step:1:2:3:4", "wrong number"),
            (
                "step:1:2:0",
                "the duration 0.0 s must be in (0, 1000000.0] s",
            ),
            ("step:1:2:-1", "the duration -1.0 s"),
            ("step:-1:2", "start time -1"),
            ("step:1:abc", "`abc` is not a finite number"),
            ("sine:1:0", "frequency 0"),
            ("ramp:0:1:-2", "one sign"),
            ("step:1:inf", "`inf`"),
            (
                "step:1:1e300",
                "the torque 1e300 N·m is beyond ±10000.0 N·m",
            ),
            ("step:1:-10000.5", "the torque -10000.5 N·m"),
            ("sine:2e4:1", "the amplitude 20000.0 N·m"),
            ("ramp:0:1:1e5", "the end 100000.0 N·m"),
            (
                "step:1e7:1",
                "the start time 10000000.0 s must be in [0, 1000000.0] s",
            ),
            ("sine:1:0.5:2e6", "the start time 2000000.0 s"),
            (
                "sine:1:2e4",
                "the frequency 20000.0 Hz must be in (0, 10000.0] Hz",
            ),
        ] {
            let e = spec.parse::<Disturbance>().unwrap_err().to_string();
            assert!(e.contains(needle) && e.contains(spec), "{spec}: {e}");
        }
    }
}
