//! Fault injection: what can go wrong on the bus and in the drive, parsed from `--fault` strings
//! and applied by [`crate::virtual_bus::VirtualBus`] with its seeded RNG.
//!
//! | spec | effect |
//! |---|---|
//! | `drop=P` | each frame (either direction) is lost with probability P |
//! | `delay=D` | each frame arrives D late (`2ms`, `500us`, `0.1s`; a bare number is seconds; at most 1 s) |
//! | `jitter=D` | each frame arrives a further uniform 0..D late (frames stay in order; at most 1 s) |
//! | `corrupt=P` | with probability P one random payload bit of a frame flips |
//! | `corrupt-feedback=P` | the same, for the frames the nodes send only |
//! | `silent-after=T` | from bus time T the nodes neither send nor receive (unplugged) |
//! | `reboot-at=T` | the nodes reboot at T |
//! | `no-heartbeat` | the nodes never send heartbeats |
//! | `calibration-fails` | every motor calibration fails (PHASE_RESISTANCE_OUT_OF_RANGE) |
//! | `drive-error=KIND[@T]` | the drive raises KIND at T (default 0) |
//! | `bus-off@T` | the bus goes bus-off at T: no frame moves any more (in-process); the sim-node reports it as a bus-off error frame (`< error 40 … >` over socketcand) and restarts the controller 0.1 s later, as `restart-ms 100` does |
//! | `push=T:NM[:D]` | a torque of NM on each single joint's link from T on, for D s (for ever without): the disturbance `step:T:NM[:D]` ([`crate::plant::Disturbance`]), part of the plant's external torque; not on an arm |
//!
//! Drive error kinds: `motor-over-temp`, `fet-over-temp`, `over-voltage`, `under-voltage`,
//! `over-current`.

use std::fmt;
use std::str::FromStr;

use rand::Rng;

use canjoint_protocol::Frame;

use crate::plant::Disturbance;

/// A drive error that a fault can raise.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DriveErrorKind {
    /// Motor thermistor over temperature.
    MotorOverTemp,
    /// Power stage (FET) over temperature.
    FetOverTemp,
    /// DC bus over voltage.
    OverVoltage,
    /// DC bus under voltage.
    UnderVoltage,
    /// Over current.
    OverCurrent,
}

impl DriveErrorKind {
    const ALL: [DriveErrorKind; 5] = [
        DriveErrorKind::MotorOverTemp,
        DriveErrorKind::FetOverTemp,
        DriveErrorKind::OverVoltage,
        DriveErrorKind::UnderVoltage,
        DriveErrorKind::OverCurrent,
    ];

    /// The name used in `--fault drive-error=NAME`.
    pub fn name(self) -> &'static str {
        match self {
            DriveErrorKind::MotorOverTemp => "motor-over-temp",
            DriveErrorKind::FetOverTemp => "fet-over-temp",
            DriveErrorKind::OverVoltage => "over-voltage",
            DriveErrorKind::UnderVoltage => "under-voltage",
            DriveErrorKind::OverCurrent => "over-current",
        }
    }

    /// Every kind's name, comma-separated.
    fn names() -> String {
        let names: Vec<_> = DriveErrorKind::ALL.iter().map(|k| k.name()).collect();
        names.join(", ")
    }
}

impl fmt::Display for DriveErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One injected fault.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultSpec {
    /// Lose each frame with this probability.
    Drop {
        /// Probability per frame, in `0..=1` (the parser rejects anything else).
        probability: f64,
    },
    /// Deliver each frame this much later.
    Delay {
        /// Extra latency added to every frame, s, in `0..=MAX_LATENCY_S` (the parser rejects
        /// anything else).
        delay_s: f64,
    },
    /// Deliver each frame a further uniform 0..jitter later.
    Jitter {
        /// Upper bound of the uniform extra latency, s, in `0..=MAX_LATENCY_S` (0 = no jitter).
        jitter_s: f64,
    },
    /// Flip one payload bit of a frame with this probability (of a frame the nodes send only,
    /// with `feedback_only`).
    Corrupt {
        /// The probability per frame, in `0..=1`.
        probability: f64,
        /// Leave the host's frames alone.
        feedback_only: bool,
    },
    /// From this bus time on the nodes neither send nor receive.
    SilentAfter {
        /// Bus time from which the nodes are silent, s since the bus started, ≥ 0.
        t_s: f64,
    },
    /// Reboot the nodes at this bus time.
    RebootAt {
        /// Bus time of the reboot, s since the bus started, ≥ 0.
        t_s: f64,
    },
    /// Never send heartbeats.
    NoHeartbeat,
    /// Every motor calibration fails.
    CalibrationFails,
    /// Raise a drive error at this bus time.
    DriveError {
        /// The error the drives latch.
        kind: DriveErrorKind,
        /// Bus time at which it is raised, s since the bus started, ≥ 0 (default 0: at once).
        at_s: f64,
    },
    /// Go bus-off at this bus time.
    BusOff {
        /// Bus time from which no frame moves, s since the bus started, ≥ 0.
        at_s: f64,
    },
    /// Push the single joints' links: an external torque over time.
    Push {
        /// The push, a [`Disturbance::Step`] (plant time, which is bus time).
        disturbance: Disturbance,
    },
}

/// A `--fault` string that could not be understood; the message names it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("bad fault '{spec}': {reason}")]
pub struct FaultParseError {
    /// The offending text.
    pub spec: String,
    /// What is wrong with it.
    pub reason: FaultReason,
}

/// What is wrong with a `--fault` string.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FaultReason {
    /// Neither `KEY=VALUE` nor one of the faults without a value.
    #[error(
        "expected KEY=VALUE, no-heartbeat, calibration-fails or bus-off@T (keys: drop, delay, jitter, corrupt, corrupt-feedback, \
         silent-after, reboot-at, drive-error, push)"
    )]
    NotKeyValue,
    /// A key that names no fault.
    #[error(
        "unknown fault '{0}' (expected drop, delay, jitter, corrupt, corrupt-feedback, silent-after, reboot-at, \
         drive-error, push, no-heartbeat, calibration-fails, bus-off@T)"
    )]
    UnknownFault(String),
    /// A `push=` that is no `T:NM[:DURATION]`.
    #[error("expected push=T:NM[:DURATION] (start s, N·m, s): {0}")]
    Push(String),
    /// A `drive-error=KIND` whose kind is none of [`DriveErrorKind`]'s names.
    #[error(
        "unknown drive error '{name}' (expected one of: {})",
        DriveErrorKind::names()
    )]
    UnknownDriveError {
        /// The kind given.
        name: String,
    },
    /// A probability outside 0..=1 or no number.
    #[error("probability '{0}' must be a number in 0..=1")]
    Probability(String),
    /// A duration that is negative, no number or has an unknown unit.
    #[error("duration '{0}' must be a non-negative number with unit us, ms or s")]
    Duration(String),
    /// A `delay` or `jitter` longer than [`MAX_LATENCY_S`].
    #[error("latency '{0}' is more than the {MAX_LATENCY_S} s a frame may be delayed")]
    Latency(String),
}

impl FaultSpec {
    /// True for a `push`, which acts on a single joint's plant only.
    pub fn pushes(&self) -> bool {
        matches!(self, FaultSpec::Push { .. })
    }
}

impl FromStr for FaultSpec {
    type Err = FaultParseError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let fail = |reason: FaultReason| FaultParseError {
            spec: s.to_owned(),
            reason,
        };
        let text = s.trim();
        if text == "no-heartbeat" {
            return Ok(FaultSpec::NoHeartbeat);
        }
        if text == "calibration-fails" {
            return Ok(FaultSpec::CalibrationFails);
        }
        if let Some(at) = text.strip_prefix("bus-off@") {
            return Ok(FaultSpec::BusOff {
                at_s: parse_duration_s(at).map_err(fail)?,
            });
        }
        let Some((key, value)) = text.split_once('=') else {
            return Err(fail(FaultReason::NotKeyValue));
        };
        match key {
            "drop" => Ok(FaultSpec::Drop {
                probability: parse_probability(value).map_err(fail)?,
            }),
            "corrupt" | "corrupt-feedback" => Ok(FaultSpec::Corrupt {
                probability: parse_probability(value).map_err(fail)?,
                feedback_only: key == "corrupt-feedback",
            }),
            "delay" => Ok(FaultSpec::Delay {
                delay_s: parse_latency_s(value).map_err(fail)?,
            }),
            "jitter" => Ok(FaultSpec::Jitter {
                jitter_s: parse_latency_s(value).map_err(fail)?,
            }),
            "silent-after" => Ok(FaultSpec::SilentAfter {
                t_s: parse_duration_s(value).map_err(fail)?,
            }),
            "reboot-at" => Ok(FaultSpec::RebootAt {
                t_s: parse_duration_s(value).map_err(fail)?,
            }),
            "push" => format!("step:{value}")
                .parse::<Disturbance>()
                .map(|disturbance| FaultSpec::Push { disturbance })
                .map_err(|e| fail(FaultReason::Push(e.to_string()))),
            "drive-error" => {
                let (name, at) = value.split_once('@').unwrap_or((value, "0"));
                let kind = DriveErrorKind::ALL
                    .into_iter()
                    .find(|k| k.name() == name)
                    .ok_or_else(|| {
                        fail(FaultReason::UnknownDriveError {
                            name: name.to_owned(),
                        })
                    })?;
                Ok(FaultSpec::DriveError {
                    kind,
                    at_s: parse_duration_s(at).map_err(fail)?,
                })
            }
            other => Err(fail(FaultReason::UnknownFault(other.to_owned()))),
        }
    }
}

fn parse_probability(value: &str) -> Result<f64, FaultReason> {
    match value.parse::<f64>() {
        Ok(p) if (0.0..=1.0).contains(&p) => Ok(p),
        _ => Err(FaultReason::Probability(value.to_owned())),
    }
}

/// A non-negative duration: `2ms`, `500us`, `1.5s`, or a bare number of seconds.
fn parse_duration_s(value: &str) -> Result<f64, FaultReason> {
    let (number, scale) = if let Some(n) = value.strip_suffix("us") {
        (n, 1e-6)
    } else if let Some(n) = value.strip_suffix("ms") {
        (n, 1e-3)
    } else if let Some(n) = value.strip_suffix('s') {
        (n, 1.0)
    } else {
        (value, 1.0)
    };
    match number.parse::<f64>() {
        Ok(x) if x.is_finite() && x >= 0.0 => Ok(x * scale),
        _ => Err(FaultReason::Duration(value.to_owned())),
    }
}

/// Longest `delay` and `jitter`, s: every frame on its way waits in the bus's queues, so the
/// latency bounds them (and a CAN frame a second late is lost to any controller).
pub const MAX_LATENCY_S: f64 = 1.0;

/// A `delay` or `jitter`: a duration of at most [`MAX_LATENCY_S`].
fn parse_latency_s(value: &str) -> Result<f64, FaultReason> {
    let latency_s = parse_duration_s(value)?;
    if latency_s <= MAX_LATENCY_S {
        Ok(latency_s)
    } else {
        Err(FaultReason::Latency(value.to_owned()))
    }
}

/// The link faults in force on a bus: what happens to each frame in flight.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LinkFaults {
    /// Probability that a frame is lost.
    pub drop_probability: f64,
    /// The bus's configured one-way latency in s (`[bus] latency_s`,
    /// [`crate::bus_config::BusConfig`]): not a fault, the adapter's, so a `delay` adds to it.
    pub latency_s: f64,
    /// Fixed extra latency in s.
    pub delay_s: f64,
    /// Upper bound of the uniform random extra latency in s.
    pub jitter_s: f64,
    /// Probability that one payload bit flips.
    pub corrupt_probability: f64,
    /// Corrupt only the frames the nodes send.
    pub corrupt_feedback_only: bool,
}

impl LinkFaults {
    /// Takes a link fault into force (a later spec of the same kind replaces the earlier);
    /// returns false for a fault that is not a link fault.
    pub fn apply_spec(&mut self, spec: FaultSpec) -> bool {
        match spec {
            FaultSpec::Drop { probability } => self.drop_probability = probability,
            FaultSpec::Delay { delay_s } => self.delay_s = delay_s,
            FaultSpec::Jitter { jitter_s } => self.jitter_s = jitter_s,
            FaultSpec::Corrupt {
                probability,
                feedback_only,
            } => {
                self.corrupt_probability = probability;
                self.corrupt_feedback_only = feedback_only;
            }
            _ => return false,
        }
        true
    }

    /// What becomes of `frame`, sent by a node (`from_node`) or by the host: `None` if lost,
    /// else the (maybe corrupted) frame and its latency in s beyond the wire (the configured
    /// latency, the delay and the jitter).
    pub fn transmit(
        &self,
        frame: Frame,
        from_node: bool,
        rng: &mut impl Rng,
    ) -> Option<(Frame, f64)> {
        if self.drop_probability > 0.0 && rng.random_bool(self.drop_probability) {
            return None;
        }
        let mut frame = frame;
        if self.corrupt_probability > 0.0
            && (from_node || !self.corrupt_feedback_only)
            && !frame.payload().is_empty()
            && rng.random_bool(self.corrupt_probability)
        {
            let mut bytes = [0u8; 8];
            let len = frame.payload().len();
            bytes[..len].copy_from_slice(frame.payload());
            let bit = rng.random_range(0..len * 8);
            bytes[bit / 8] ^= 1 << (bit % 8);
            frame = Frame::data(frame.id(), &bytes[..len]).ok()?;
        }
        let jitter_s = if self.jitter_s > 0.0 {
            rng.random_range(0.0..self.jitter_s)
        } else {
            0.0
        };
        Some((frame, self.latency_s + self.delay_s + jitter_s))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use canjoint_protocol::CanId;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn parses_every_fault() {
        let cases = [
            ("drop=0.1", FaultSpec::Drop { probability: 0.1 }),
            ("delay=2ms", FaultSpec::Delay { delay_s: 0.002 }),
            ("jitter=500us", FaultSpec::Jitter { jitter_s: 0.0005 }),
            (
                "corrupt=0.01",
                FaultSpec::Corrupt {
                    probability: 0.01,
                    feedback_only: false,
                },
            ),
            (
                "corrupt-feedback=0.01",
                FaultSpec::Corrupt {
                    probability: 0.01,
                    feedback_only: true,
                },
            ),
            ("silent-after=3s", FaultSpec::SilentAfter { t_s: 3.0 }),
            ("reboot-at=2", FaultSpec::RebootAt { t_s: 2.0 }),
            ("no-heartbeat", FaultSpec::NoHeartbeat),
            ("calibration-fails", FaultSpec::CalibrationFails),
            (
                "drive-error=motor-over-temp@2s",
                FaultSpec::DriveError {
                    kind: DriveErrorKind::MotorOverTemp,
                    at_s: 2.0,
                },
            ),
            (
                "drive-error=under-voltage",
                FaultSpec::DriveError {
                    kind: DriveErrorKind::UnderVoltage,
                    at_s: 0.0,
                },
            ),
            ("bus-off@1.5s", FaultSpec::BusOff { at_s: 1.5 }),
            (
                "push=2:-15:0.3",
                FaultSpec::Push {
                    disturbance: Disturbance::Step {
                        at_s: 2.0,
                        torque_nm: -15.0,
                        duration_s: Some(0.3),
                    },
                },
            ),
            (
                "push=1:4",
                FaultSpec::Push {
                    disturbance: Disturbance::Step {
                        at_s: 1.0,
                        torque_nm: 4.0,
                        duration_s: None,
                    },
                },
            ),
        ];
        for (text, expected) in cases {
            assert_eq!(text.parse::<FaultSpec>().unwrap(), expected, "{text}");
        }
    }

    #[test]
    fn errors_name_the_value() {
        for (text, needle) in [
            ("drop=1.5", "'1.5'"),
            ("delay=-2ms", "'-2ms'"),
            ("delay=2min", "'2min'"),
            ("delay=1.5s", "'1.5s' is more than the 1 s"),
            ("jitter=2", "'2' is more than the 1 s"),
            ("drive-error=melted@1s", "'melted'"),
            ("explode=1", "'explode'"),
            ("whatever", "'whatever'"),
            ("bus-off@soon", "'soon'"),
            ("push=1", "expected push=T:NM[:DURATION]"),
            ("push=1:2:0", "the duration 0.0 s"),
            ("push=1:1e9", "the torque 1000000000.0 N·m"),
        ] {
            let err = text.parse::<FaultSpec>().unwrap_err().to_string();
            assert!(err.contains(needle) && err.contains(text), "{err}");
        }
    }

    #[test]
    fn link_faults_drop_and_corrupt_at_the_configured_rate() {
        let frame = Frame::data(CanId::standard(0x29).unwrap(), &[0; 8]).unwrap();
        let mut faults = LinkFaults::default();
        assert!(faults.apply_spec(FaultSpec::Drop { probability: 0.25 }));
        assert!(faults.apply_spec(FaultSpec::Corrupt {
            probability: 0.5,
            feedback_only: false,
        }));
        assert!(!faults.apply_spec(FaultSpec::NoHeartbeat));
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (mut delivered, mut corrupted) = (0, 0);
        for _ in 0..10_000 {
            if let Some((out, latency_s)) = faults.transmit(frame, true, &mut rng) {
                delivered += 1;
                assert_eq!(latency_s, 0.0);
                let ones: u32 = out.payload().iter().map(|b| b.count_ones()).sum();
                assert!(ones <= 1);
                corrupted += ones;
            }
        }
        assert!((7_250..7_750).contains(&delivered), "{delivered}");
        assert!((3_400..4_100).contains(&corrupted), "{corrupted}");
    }

    #[test]
    fn latency_is_the_configured_latency_plus_delay_plus_bounded_jitter() {
        let frame = Frame::data(CanId::standard(1).unwrap(), &[1]).unwrap();
        let mut faults = LinkFaults {
            latency_s: 0.001,
            jitter_s: 0.001,
            ..LinkFaults::default()
        };
        // A delay fault adds to the bus's latency, it does not replace it.
        assert!(faults.apply_spec(FaultSpec::Delay { delay_s: 0.002 }));
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let latencies: Vec<f64> = (0..1000)
            .map(|_| faults.transmit(frame, true, &mut rng).unwrap().1)
            .collect();
        assert!(latencies.iter().all(|l| (0.003..0.004).contains(l)));
        let mean = latencies.iter().sum::<f64>() / 1000.0;
        assert!((mean - 0.0035).abs() < 1e-4, "{mean}");
    }
}
