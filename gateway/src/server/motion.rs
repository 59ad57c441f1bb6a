//! What one joint is doing: the motion a command started, and the reference it gives at each
//! sample time. Sans-IO: times and positions in, references out.

use std::collections::VecDeque;

use crate::impedance::Impedance;
use crate::trajectory::Trajectory;

use super::command::{Point, Then};
use super::joint::ReferenceState;
use super::refused::MotionRefused;

/// Most points a joint's stream holds at once.
pub const MAX_STREAM_POINTS: usize = 4096;

/// The kinds of motion, as snapshots name them.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Motion {
    /// The idle behaviour: hold where it began (or zero torque, see [`Motion::ZeroTorque`]).
    Hold,
    /// Closed loop with zero torque.
    ZeroTorque,
    /// A torque setpoint, sent as is.
    Torque(f64),
    /// A constant velocity from the present reference.
    Velocity(f64),
    /// A position setpoint.
    Position(f64),
    /// A trajectory relative to the start, for a duration.
    Run {
        trajectory: Trajectory,
        duration_s: f64,
        then: Then,
    },
    /// A move to an absolute position: a [`Trajectory::Move`] once the start is known.
    MoveTo {
        to_rad: f64,
        duration_s: f64,
        then: Then,
    },
    /// Streamed points.
    Stream(VecDeque<Point>),
    /// A virtual spring–damper around the position where it began, for a duration.
    Impedance {
        law: Impedance,
        duration_s: f64,
        then: Then,
    },
    /// The joint floats after a collision (`[collision] reaction = "float"`): no position or
    /// velocity feedback, only the model torque and the friction model, so it yields to the
    /// contact. `ends`: the interrupted motion's duration (from its start) and what follows
    /// it; without one it floats until the next command.
    Float { ends: Option<(f64, Then)> },
}

impl Motion {
    pub(crate) fn kind(&self) -> &'static str {
        match self {
            Motion::Hold => "hold",
            Motion::ZeroTorque => "zero-torque",
            Motion::Torque(_) => "torque",
            Motion::Velocity(_) => "velocity",
            Motion::Position(_) => "position",
            Motion::Run { .. } => "run",
            Motion::MoveTo { .. } => "ramp",
            Motion::Stream(_) => "points",
            Motion::Impedance { .. } => "impedance",
            Motion::Float { .. } => "float",
        }
    }
}

/// What a motion asks for at one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Demand {
    /// Track this reference (with the compensation).
    Track(ReferenceState),
    /// Send this torque.
    Torque(f64),
    /// Hold this spring–damper around `rest_rad` (with the compensation at the measured
    /// velocity).
    Impedance { rest_rad: f64, law: Impedance },
    /// Float: the model torque (gravity, Coriolis) and the friction model at the measured
    /// velocity, no feedback. The gateway's loop sends it as a torque; a drive that closes
    /// the loop itself would float with its position and velocity gains at zero.
    Float,
}

/// A motion in progress: the motion, its id, and where and when it started.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Active {
    pub motion: Motion,
    pub id: u64,
    /// Sample time and reference position of the motion's first cycle.
    pub start: Option<(f64, f64)>,
}

/// A motion that has ended by itself at this sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Ended {
    pub id: u64,
    pub then: Then,
}

impl Active {
    pub(crate) fn new(motion: Motion, id: u64) -> Self {
        Active {
            motion,
            id,
            start: None,
        }
    }

    /// Seconds since the motion's first cycle.
    pub(crate) fn elapsed_s(&self, t_s: f64) -> f64 {
        self.start.map_or(0.0, |(t0, _)| t_s - t0)
    }

    /// Ends the motion after a collision: the joint floats, until the motion would have ended
    /// (and then does what it would have done), or, for a motion without an end, until the
    /// next command. The id and start stay the motion's.
    pub(crate) fn float(&mut self) {
        let ends = match self.motion {
            Motion::Run {
                duration_s, then, ..
            }
            | Motion::MoveTo {
                duration_s, then, ..
            }
            | Motion::Impedance {
                duration_s, then, ..
            } => Some((duration_s, then)),
            Motion::Float { ends } => ends,
            Motion::Hold
            | Motion::ZeroTorque
            | Motion::Torque(_)
            | Motion::Velocity(_)
            | Motion::Position(_)
            | Motion::Stream(_) => None,
        };
        self.motion = Motion::Float { ends };
    }

    /// The position the motion is relative to.
    pub(crate) fn origin_rad(&self) -> f64 {
        self.start.map_or(0.0, |(_, q0)| q0)
    }

    /// The motion's demand at sample time `t_s`; `from_rad` is where it starts if this is its
    /// first cycle (the previous reference, or the measured position). A motion that ends
    /// here says so, and its demand is the hold at its end.
    pub(crate) fn demand(&mut self, t_s: f64, from_rad: f64) -> (Demand, Option<Ended>) {
        let (t0, q0) = *self.start.get_or_insert((t_s, from_rad));
        if let Motion::MoveTo {
            to_rad,
            duration_s,
            then,
        } = self.motion
        {
            self.motion = Motion::Run {
                trajectory: Trajectory::Move {
                    delta_rad: to_rad - q0,
                    duration_s,
                },
                duration_s,
                then,
            };
        }
        if let Motion::Stream(points) = &mut self.motion {
            // The points behind the present are done with.
            while points.len() >= 2 && points[1].t_s <= t_s {
                points.pop_front();
            }
        }
        self.demand_at(t_s, t0, q0)
    }

    /// The reference the motion, started, will have at `t_s` (a later time than the present
    /// sample's: what a drive that applies a setpoint later is to get); `None` for a motion
    /// without one.
    pub(crate) fn reference_ahead(&self, t_s: f64) -> Option<ReferenceState> {
        let (t0, q0) = self.start?;
        match self.demand_at(t_s, t0, q0).0 {
            Demand::Track(reference) => Some(reference),
            Demand::Torque(_) | Demand::Impedance { .. } | Demand::Float => None,
        }
    }

    fn demand_at(&self, t_s: f64, t0: f64, q0: f64) -> (Demand, Option<Ended>) {
        let t_rel = t_s - t0;
        let hold = |q: f64| Demand::Track(ReferenceState::hold(q));
        match &self.motion {
            Motion::Hold => (hold(q0), None),
            Motion::ZeroTorque => (Demand::Torque(0.0), None),
            Motion::Torque(torque_nm) => (Demand::Torque(*torque_nm), None),
            Motion::Position(q_rad) => (hold(*q_rad), None),
            Motion::Velocity(vel_rad_s) => {
                let v = *vel_rad_s;
                (
                    Demand::Track(ReferenceState {
                        q_rad: q0 + v * t_rel,
                        qd_rad_s: v,
                        qdd_rad_s2: 0.0,
                    }),
                    None,
                )
            }
            Motion::Run {
                trajectory,
                duration_s,
                then,
            } => {
                let ended = (t_rel >= *duration_s).then_some(Ended {
                    id: self.id,
                    then: *then,
                });
                let mut reference =
                    ReferenceState::from(trajectory.reference(t_rel.min(*duration_s)));
                reference.q_rad += q0;
                if ended.is_some() {
                    reference.qd_rad_s = 0.0;
                    reference.qdd_rad_s2 = 0.0;
                }
                (Demand::Track(reference), ended)
            }
            Motion::MoveTo { .. } => unreachable!("a move becomes a run on its first cycle"),
            Motion::Stream(points) => (Demand::Track(stream_reference(points, t_s, q0)), None),
            Motion::Impedance {
                law,
                duration_s,
                then,
            } => (
                Demand::Impedance {
                    rest_rad: q0,
                    law: *law,
                },
                (t_rel >= *duration_s).then_some(Ended {
                    id: self.id,
                    then: *then,
                }),
            ),
            Motion::Float { ends } => (
                Demand::Float,
                ends.filter(|(duration_s, _)| t_rel >= *duration_s)
                    .map(|(_, then)| Ended { id: self.id, then }),
            ),
        }
    }

    /// What follows the motion if it has ended by sample time `t_s`.
    pub(crate) fn ended_by(&self, t_s: f64) -> Option<Then> {
        match (&self.motion, self.start) {
            (
                Motion::Run {
                    duration_s, then, ..
                }
                | Motion::Impedance {
                    duration_s, then, ..
                },
                Some((t0, _)),
            ) if t_s - t0 >= *duration_s => Some(*then),
            (
                Motion::Float {
                    ends: Some((duration_s, then)),
                },
                Some((t0, _)),
            ) if t_s - t0 >= *duration_s => Some(*then),
            _ => None,
        }
    }

    /// Appends streamed points; the motion must be a stream.
    pub(crate) fn extend(&mut self, points: &[Point]) -> Result<(), MotionRefused> {
        let Motion::Stream(queue) = &mut self.motion else {
            return Err(MotionRefused::NotStreaming);
        };
        if queue.len() + points.len() > MAX_STREAM_POINTS {
            return Err(MotionRefused::StreamFull {
                points: queue.len() + points.len(),
            });
        }
        check_points(queue.back().map(|p| p.t_s), points)?;
        queue.extend(points.iter().copied());
        Ok(())
    }
}

/// Points must be finite and in strictly increasing time after `after_s`.
pub(crate) fn check_points(after_s: Option<f64>, points: &[Point]) -> Result<(), MotionRefused> {
    let mut last = after_s.unwrap_or(f64::NEG_INFINITY);
    for (index, p) in points.iter().enumerate() {
        if !(p.t_s.is_finite() && p.q_rad.is_finite() && p.qd_rad_s.is_none_or(f64::is_finite)) {
            return Err(MotionRefused::PointNotFinite { index });
        }
        if p.t_s <= last {
            return Err(MotionRefused::PointNotAfter {
                index,
                t_s: p.t_s,
                after_s: last,
            });
        }
        last = p.t_s;
    }
    Ok(())
}

/// The reference between streamed points: cubic Hermite on position and velocity (velocity
/// from the slope where a point gives none); before the first point it holds the start, after
/// the last it holds the last point. Points that are behind are dropped.
fn stream_reference(points: &VecDeque<Point>, t_s: f64, start_rad: f64) -> ReferenceState {
    // The segment `t_s` is in: the last point at or before it, and the next.
    let at = points.iter().skip(1).take_while(|p| p.t_s <= t_s).count();
    let reference = |q_rad, qd_rad_s, qdd_rad_s2| ReferenceState {
        q_rad,
        qd_rad_s,
        qdd_rad_s2,
    };
    match (points.get(at), points.get(at + 1)) {
        (None, _) => reference(start_rad, 0.0, 0.0),
        (Some(p), _) if t_s < p.t_s => reference(start_rad, 0.0, 0.0),
        (Some(p), None) => reference(p.q_rad, 0.0, 0.0),
        (Some(a), Some(b)) => {
            let h = b.t_s - a.t_s;
            let slope = (b.q_rad - a.q_rad) / h;
            let (va, vb) = (a.qd_rad_s.unwrap_or(slope), b.qd_rad_s.unwrap_or(slope));
            let s = (t_s - a.t_s) / h;
            let (s2, s3) = (s * s, s * s * s);
            let q = (2.0 * s3 - 3.0 * s2 + 1.0) * a.q_rad
                + (s3 - 2.0 * s2 + s) * h * va
                + (-2.0 * s3 + 3.0 * s2) * b.q_rad
                + (s3 - s2) * h * vb;
            let qd = ((6.0 * s2 - 6.0 * s) * a.q_rad
                + (3.0 * s2 - 4.0 * s + 1.0) * h * va
                + (-6.0 * s2 + 6.0 * s) * b.q_rad
                + (3.0 * s2 - 2.0 * s) * h * vb)
                / h;
            let qdd = ((12.0 * s - 6.0) * a.q_rad
                + (6.0 * s - 4.0) * h * va
                + (-12.0 * s + 6.0) * b.q_rad
                + (6.0 * s - 2.0) * h * vb)
                / (h * h);
            reference(q, qd, qdd)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn track(d: Demand) -> ReferenceState {
        match d {
            Demand::Track(r) => r,
            Demand::Torque(_) | Demand::Impedance { .. } | Demand::Float => {
                panic!("expected a reference")
            }
        }
    }

    #[test]
    fn a_run_starts_where_the_joint_is_and_ends_holding() {
        let mut run = Active::new(
            Motion::Run {
                trajectory: Trajectory::VelocityStep {
                    vel_rad_s: 1.0,
                    ramp_s: 0.0,
                    start_s: 0.0,
                },
                duration_s: 1.0,
                then: Then::Shutdown,
            },
            7,
        );
        let (d, ended) = run.demand(10.0, 2.0);
        assert_eq!(track(d).q_rad, 2.0);
        assert!(ended.is_none());
        let (d, _) = run.demand(10.5, 99.0);
        assert!((track(d).q_rad - 2.5).abs() < 1e-12);
        let (d, ended) = run.demand(11.0, 99.0);
        assert_eq!(
            ended,
            Some(Ended {
                id: 7,
                then: Then::Shutdown
            })
        );
        assert_eq!(track(d).qd_rad_s, 0.0);
    }

    #[test]
    fn a_ramp_goes_to_its_absolute_target() {
        let mut ramp = Active::new(
            Motion::MoveTo {
                to_rad: 1.0,
                duration_s: 2.0,
                then: Then::Idle,
            },
            1,
        );
        ramp.demand(0.0, 0.4);
        let (d, ended) = ramp.demand(2.0, 0.0);
        assert!((track(d).q_rad - 1.0).abs() < 1e-12);
        assert!(ended.is_some());
    }

    #[test]
    fn a_floating_run_ends_when_the_run_would_have() {
        let mut run = Active::new(
            Motion::Run {
                trajectory: Trajectory::VelocityStep {
                    vel_rad_s: 1.0,
                    ramp_s: 0.0,
                    start_s: 0.0,
                },
                duration_s: 1.0,
                then: Then::Shutdown,
            },
            7,
        );
        run.demand(10.0, 2.0);
        run.float();
        assert_eq!(run.motion.kind(), "float");
        assert_eq!(run.demand(10.5, 0.0), (Demand::Float, None));
        assert_eq!(run.ended_by(10.9), None);
        assert_eq!(run.ended_by(11.0), Some(Then::Shutdown));
        let (_, ended) = run.demand(11.0, 0.0);
        assert_eq!(ended.map(|e| (e.id, e.then)), Some((7, Then::Shutdown)));
        // A motion without an end floats until the next command.
        let mut hold = Active::new(Motion::Velocity(0.5), 2);
        hold.demand(0.0, 0.0);
        hold.float();
        assert_eq!(hold.demand(1e6, 0.0), (Demand::Float, None));
    }

    #[test]
    fn streamed_points_interpolate_through_the_points() {
        let p = |t_s, q_rad| Point {
            t_s,
            q_rad,
            qd_rad_s: None,
        };
        let mut stream = Active::new(Motion::Stream(VecDeque::new()), 1);
        stream
            .extend(&[p(1.0, 0.0), p(2.0, 1.0), p(3.0, 1.0)])
            .unwrap();
        assert!(stream.extend(&[p(2.5, 0.0)]).is_err());
        let (d, _) = stream.demand(0.5, 0.0);
        assert_eq!(track(d).q_rad, 0.0);
        let (d, _) = stream.demand(1.5, 0.0);
        assert!((track(d).q_rad - 0.5).abs() < 1e-12);
        let (d, _) = stream.demand(2.0, 0.0);
        assert!((track(d).q_rad - 1.0).abs() < 1e-12);
        let (d, _) = stream.demand(9.0, 0.0);
        assert_eq!(track(d).q_rad, 1.0);
    }
}
