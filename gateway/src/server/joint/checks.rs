//! What a command asks of one joint, checked against its limits before any motion: the
//! motion's peaks, duration and range, a stream's path, a spring–damper and a compensation
//! change.

use crate::controller::Compensation;
use crate::impedance::Impedance;
use crate::trajectory::{Peaks, Trajectory};

use super::{JointController, ReferenceState};
use crate::server::command::{Command, Point};
use crate::server::motion::{Motion, check_points};
use crate::server::supervisor::{MAX_DURATION_S, MotionRefused};

impl JointController {
    /// A spring–damper for the drive's PD: its gains must lie within the drive's ranges.
    fn check_drive_gains(&self, law: &Impedance) -> Result<(), MotionRefused> {
        let max = self.reach.max_gains;
        if self.reach.stiffness_needs_damping && law.damping_nm_s_per_rad <= 0.0 {
            return Err(MotionRefused::ImpedanceNeedsDamping);
        }
        for (what, value, limit, unit) in [
            (
                "stiffness",
                law.stiffness_nm_per_rad,
                max.kp_nm_per_rad,
                "N·m/rad",
            ),
            (
                "damping",
                law.damping_nm_s_per_rad,
                max.kd_nm_s_per_rad,
                "N·m·s/rad",
            ),
        ] {
            if value > limit {
                return Err(MotionRefused::DriveGainOverRange {
                    what,
                    value,
                    limit,
                    unit,
                });
            }
        }
        Ok(())
    }

    fn friction_reserve_nm(&self, vel_rad_s: f64) -> f64 {
        self.config
            .friction_model
            .map_or(0.0, |m| m.torque_nm(vel_rad_s).abs())
    }

    fn check_run(&self, trajectory: &Trajectory, duration_s: f64) -> Result<(), MotionRefused> {
        trajectory.validate()?;
        if let Trajectory::VelocityStep { ramp_s, .. } = *trajectory {
            if ramp_s >= duration_s {
                return Err(MotionRefused::RampTooLong { ramp_s, duration_s });
            }
        }
        let peaks = trajectory.peaks();
        self.supervisor.check_motion(
            &peaks,
            duration_s,
            self.friction_reserve_nm(peaks.vel_rad_s),
        )?;
        if let Some(from) = self.present_rad() {
            let steps = 1000;
            let (mut lo, mut hi) = (0.0f64, 0.0f64);
            for k in 0..=steps {
                let q = ReferenceState::from(
                    trajectory.reference(duration_s * f64::from(k) / f64::from(steps)),
                )
                .q_rad;
                lo = lo.min(q);
                hi = hi.max(q);
            }
            self.supervisor.check_range(from, (lo, hi))?;
        }
        Ok(())
    }

    /// Streamed points, checked as a motion: the path from where the joint is (or from the
    /// stream's last point) through the points must keep the position, velocity and torque
    /// limits, the first point must be within the following-error bound of where the joint is
    /// (the reference goes there when its time comes), and the last within the longest motion.
    fn check_stream(&self, points: &[Point]) -> Result<(), MotionRefused> {
        let Some(last) = points.last() else {
            return Err(MotionRefused::NoPoints);
        };
        let queued = match &self.active.motion {
            Motion::Stream(queue) => queue.back().copied(),
            _ => None,
        };
        check_points(queued.map(|p| p.t_s), points)?;
        let now_s = self.last_sample.map_or(0.0, |s| s.t_s);
        let from = match queued {
            Some(p) => p,
            None => {
                let q_rad = self
                    .present_rad()
                    .ok_or(MotionRefused::NoFeedback { motion: "stream" })?;
                self.supervisor
                    .check_position_step(q_rad, points[0].q_rad)?;
                Point {
                    t_s: now_s.min(points[0].t_s),
                    q_rad,
                    qd_rad_s: Some(0.0),
                }
            }
        };
        let path: Vec<Point> = std::iter::once(from)
            .chain(points.iter().copied())
            .collect();
        let peaks = stream_peaks(&path);
        let (lo, hi) = path
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p.q_rad), hi.max(p.q_rad))
            });
        self.supervisor.check_range(0.0, (lo, hi))?;
        self.supervisor.check_motion(
            &peaks,
            (last.t_s - now_s).max(f64::MIN_POSITIVE),
            self.friction_reserve_nm(peaks.vel_rad_s),
        )
    }

    /// The motion a command asks of this joint, checked against its limits before any motion.
    pub(crate) fn motion_for(&self, command: &Command) -> Result<Option<Motion>, MotionRefused> {
        Ok(Some(match command {
            Command::Hold { .. } => Motion::Position(self.present_rad().unwrap_or(0.0)),
            Command::Torque { torque_nm, .. } => {
                self.supervisor.check_torque(*torque_nm)?;
                Motion::Torque(*torque_nm)
            }
            Command::Velocity { vel_rad_s, .. } => {
                let v = *vel_rad_s;
                let peaks = Peaks {
                    vel_rad_s: v.abs(),
                    accel_rad_s2: 0.0,
                    vel_jump_rad_s: (v - self.last_ref.map_or(0.0, |r| r.qd_rad_s)).abs(),
                };
                self.supervisor.check_motion(
                    &peaks,
                    MAX_DURATION_S,
                    self.friction_reserve_nm(v),
                )?;
                Motion::Velocity(v)
            }
            Command::Position { q_rad, .. } => {
                let from = self
                    .present_rad()
                    .ok_or(MotionRefused::NoFeedback { motion: "step" })?;
                self.supervisor.check_position_step(from, *q_rad)?;
                Motion::Position(*q_rad)
            }
            Command::Step {
                vel_rad_s,
                ramp_s,
                duration_s,
                then,
                ..
            } => {
                let trajectory = Trajectory::VelocityStep {
                    vel_rad_s: *vel_rad_s,
                    ramp_s: *ramp_s,
                    start_s: 0.0,
                };
                self.check_run(&trajectory, *duration_s)?;
                Motion::Run {
                    trajectory,
                    duration_s: *duration_s,
                    then: *then,
                }
            }
            Command::Sine {
                amplitude_rad,
                frequency_hz,
                duration_s,
                then,
                ..
            } => {
                let trajectory = Trajectory::Sine {
                    amplitude_rad: *amplitude_rad,
                    frequency_hz: *frequency_hz,
                };
                self.check_run(&trajectory, *duration_s)?;
                Motion::Run {
                    trajectory,
                    duration_s: *duration_s,
                    then: *then,
                }
            }
            Command::Run {
                trajectory,
                duration_s,
                then,
                ..
            } => {
                self.check_run(trajectory, *duration_s)?;
                Motion::Run {
                    trajectory: trajectory.clone(),
                    duration_s: *duration_s,
                    then: *then,
                }
            }
            Command::Ramp {
                to_rad,
                duration_s,
                then,
                ..
            } => {
                let from = self
                    .present_rad()
                    .ok_or(MotionRefused::NoFeedback { motion: "ramp" })?;
                if !to_rad.is_finite() {
                    return Err(MotionRefused::TargetNotANumber { to_rad: *to_rad });
                }
                self.check_run(
                    &Trajectory::Move {
                        delta_rad: to_rad - from,
                        duration_s: *duration_s,
                    },
                    *duration_s,
                )?;
                Motion::MoveTo {
                    to_rad: *to_rad,
                    duration_s: *duration_s,
                    then: *then,
                }
            }
            Command::Points { points, .. } => {
                self.check_stream(points)?;
                Motion::Stream(points.iter().copied().collect())
            }
            Command::Impedance {
                stiffness_nm_per_rad,
                damping_nm_s_per_rad,
                duration_s,
                then,
                ..
            } => {
                let law = Impedance::new(*stiffness_nm_per_rad, *damping_nm_s_per_rad)?;
                if self.config.drive_closes_loop {
                    self.check_drive_gains(&law)?;
                }
                self.supervisor.check_impedance(&law)?;
                check_impedance_compensation(self.config.compensation)?;
                self.supervisor
                    .check_motion(&Peaks::default(), *duration_s, 0.0)?;
                Motion::Impedance {
                    law,
                    duration_s: *duration_s,
                    then: *then,
                }
            }
            Command::Compensation {
                mode, k_mu_per_s, ..
            } => {
                if mode.is_none() && k_mu_per_s.is_none() {
                    return Err(MotionRefused::NothingToChange);
                }
                if let Some(k) = *k_mu_per_s {
                    if !(k.is_finite() && k > 0.0 && k <= 1e6) {
                        return Err(MotionRefused::KMuOutOfRange { k_mu_per_s: k });
                    }
                }
                if let (Some(mode), Motion::Impedance { .. }) = (mode, &self.active.motion) {
                    check_impedance_compensation(*mode)?;
                }
                if let Some(mode) = mode.filter(|m| m.needs_friction_model()) {
                    if self.config.friction_model.is_none() {
                        return Err(MotionRefused::NeedsFrictionModel { mode });
                    }
                }
                return Ok(None);
            }
            Command::Stop { .. } | Command::Shutdown => return Ok(None),
        }))
    }
}

/// The largest velocity, acceleration and velocity jump of the reference through `path`
/// (cubic Hermite segments, each point's velocity its own or the slope to the next point; the
/// acceleration of a cubic is largest at a segment's ends).
fn stream_peaks(path: &[Point]) -> Peaks {
    let mut peaks = Peaks::default();
    let mut arriving_rad_s: Option<f64> = None;
    for pair in path.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        let h = b.t_s - a.t_s;
        if h <= 0.0 {
            continue;
        }
        let slope = (b.q_rad - a.q_rad) / h;
        let (va, vb) = (a.qd_rad_s.unwrap_or(slope), b.qd_rad_s.unwrap_or(slope));
        let start_accel = 6.0 * slope / h - (4.0 * va + 2.0 * vb) / h;
        let end_accel = -6.0 * slope / h + (2.0 * va + 4.0 * vb) / h;
        // A cubic's velocity peaks at an end or where its acceleration is zero.
        let mid_s = start_accel / (start_accel - end_accel);
        let mid_vel = if (0.0..=1.0).contains(&mid_s) {
            va + h * mid_s * (start_accel + 0.5 * mid_s * (end_accel - start_accel))
        } else {
            0.0
        };
        peaks.vel_rad_s = peaks
            .vel_rad_s
            .max(va.abs())
            .max(vb.abs())
            .max(mid_vel.abs());
        peaks.accel_rad_s2 = peaks
            .accel_rad_s2
            .max(start_accel.abs())
            .max(end_accel.abs());
        if let Some(v) = arriving_rad_s {
            peaks.vel_jump_rad_s = peaks.vel_jump_rad_s.max((va - v).abs());
        }
        arriving_rad_s = Some(vb);
    }
    peaks
}

/// Impedance takes the friction model at the measured velocity or nothing: an observer's
/// estimate holds every torque the model misses, the push included, and would make the joint
/// rigid.
fn check_impedance_compensation(mode: Compensation) -> Result<(), MotionRefused> {
    match mode {
        Compensation::None | Compensation::Model => Ok(()),
        Compensation::Observer | Compensation::ModelObserver => {
            Err(MotionRefused::ImpedanceWithObserver { mode })
        }
    }
}
