//! `compare --mismatch`: the comparison table again with the controller's and observer's
//! rigid-body model wrong, as it is on a real joint, and how much of each mode's improvement
//! survives.
//!
//! Each corner of ±20 % inertia (link and rotor) and ±10 % `K_t` is run twice, with the `K_t`
//! error in one of two places:
//! - in the motor: its true `K_t` differs from the datasheet value its drive and the gateway
//!   both use (the datasheet's tolerance, magnets that lose flux when hot). The drive's torque
//!   is off by the error and the gateway's measured torque by its inverse (embedded sim only);
//! - in the gateway: its `K_t` differs from its drive's, which is right (a configuration
//!   error). Only the measured torque is off. A fw 0.6 drive with `[drive] endpoints_file`
//!   refuses to start so (it reads the drive's `K_t` back), so on the embedded sim these runs
//!   drop the file, and on a real drive the command is refused with it.
//!
//! Either way `identify` measured friction through the same `K_t`, so the identified friction
//! model is scaled by the error too. A mode's improvement is measured, as in the table,
//! against `none` with the same wrong model; what it keeps is that improvement over its
//! improvement with the right model.

use std::fmt::{self, Write as _};

use serde::Serialize;

use crate::friction_model::CoulombViscous;

use super::compare::{CompareReport, Comparison};
use crate::rig::{Bench, RigError};

/// Where a `K_t` error sits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum KtErrorSite {
    /// The motor's true `K_t` differs from the value its drive and the gateway share.
    Motor,
    /// The gateway's `K_t` differs from its drive's, which is the motor's true one.
    Gateway,
}

impl KtErrorSite {
    /// What the table's section says of it.
    fn describe(self) -> &'static str {
        match self {
            KtErrorSite::Motor => {
                "K_t error in the motor (its drive and the gateway share the datasheet value)"
            }
            KtErrorSite::Gateway => "K_t error in the gateway (its drive's is the true one)",
        }
    }
}

/// How wrong the model is: factors on the model's inertia and on `K_t`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ModelMismatch {
    /// Factor on the model's link and rotor inertia.
    pub inertia_factor: f64,
    /// The gateway's `K_t` over the motor's true one.
    pub kt_factor: f64,
    /// Where the `K_t` error sits.
    pub kt_error: KtErrorSite,
}

const fn corner(inertia_factor: f64, kt_factor: f64, kt_error: KtErrorSite) -> ModelMismatch {
    ModelMismatch {
        inertia_factor,
        kt_factor,
        kt_error,
    }
}

/// The four corners of ±20 % inertia and ±10 % `K_t`, with the `K_t` error in the motor, then
/// in the gateway.
pub const MISMATCHES: [ModelMismatch; 8] = [
    corner(0.8, 0.9, KtErrorSite::Motor),
    corner(0.8, 1.1, KtErrorSite::Motor),
    corner(1.2, 0.9, KtErrorSite::Motor),
    corner(1.2, 1.1, KtErrorSite::Motor),
    corner(0.8, 0.9, KtErrorSite::Gateway),
    corner(0.8, 1.1, KtErrorSite::Gateway),
    corner(1.2, 0.9, KtErrorSite::Gateway),
    corner(1.2, 1.1, KtErrorSite::Gateway),
];

impl fmt::Display for ModelMismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let site = match self.kt_error {
            KtErrorSite::Motor => "motor",
            KtErrorSite::Gateway => "gateway",
        };
        write!(
            f,
            "inertia ×{}, {site} K_t ×{}",
            self.inertia_factor, self.kt_factor
        )
    }
}

impl ModelMismatch {
    /// `bench` with this error in its model and `K_t`, and `friction_model` as `identify`
    /// would have found it through that `K_t`. An error in the motor needs the embedded sim.
    pub fn apply(&self, bench: &Bench, friction_model: CoulombViscous) -> Result<Bench, RigError> {
        let mut wrong = bench.clone();
        let config = &mut wrong.config;
        config.model.link_inertia_kg_m2 *= self.inertia_factor;
        config.model.rotor_inertia_kg_m2 *= self.inertia_factor;
        config.friction_model = Some(self.identified_through(friction_model));
        match self.kt_error {
            KtErrorSite::Gateway => {
                config.drive.units.kt_nm_per_a *= self.kt_factor;
                // With the endpoint file a fw 0.6 start-up reads the drive's K_t back and
                // refuses the very disagreement these runs are about; the embedded sim's runs
                // need none of the watchdog the file also arms.
                if bench.is_sim() {
                    config.drive.endpoints_file = None;
                }
            }
            KtErrorSite::Motor => {
                if !bench.is_sim() {
                    return Err(RigError::MismatchNeedsSim {
                        mismatch: self.to_string(),
                    });
                }
                #[cfg(feature = "sim")]
                {
                    wrong.options.sim.kt_true_factor = Some(1.0 / self.kt_factor);
                }
            }
        }
        Ok(wrong)
    }

    /// `friction_model` as `identify` would have found it through this `K_t`: every torque
    /// it measured was `kt_factor` times the true one.
    pub fn identified_through(&self, friction_model: CoulombViscous) -> CoulombViscous {
        CoulombViscous {
            coulomb_nm: friction_model.coulomb_nm * self.kt_factor,
            viscous_nm_s_per_rad: friction_model.viscous_nm_s_per_rad * self.kt_factor,
            ..friction_model
        }
    }
}

/// One (mismatch, case, mode) result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MismatchRow {
    /// The model error.
    pub mismatch: ModelMismatch,
    /// Case label.
    pub case: String,
    /// Mode name.
    pub mode: &'static str,
    /// Velocity improvement over `none` with the right model, %.
    pub matched_vel_improvement_pct: f64,
    /// Velocity improvement over `none` with the same wrong model, %.
    pub vel_improvement_pct: f64,
    /// `100 · vel_improvement_pct / matched_vel_improvement_pct`, %.
    pub kept_pct: f64,
    /// The mode's RMS velocity error with the wrong model over its error with the right one
    /// (dimensionless; below 1: it tracks better with the wrong model).
    pub rms_vel_error_ratio: f64,
    /// The same for `none`, the reference both improvements are measured against (NaN if the
    /// table has no `none` row): a wrong model can make `none` itself track better (a stiffer
    /// loop), and so shrink what the mode keeps while the mode tracks better too.
    pub none_rms_vel_error_ratio: f64,
    /// Why the mismatched run stopped, if it did: then it kept nothing of its improvement,
    /// whatever its cycles scored.
    pub fault: Option<String>,
}

impl MismatchRow {
    /// What the row kept for ranking corners: a stopped run ranks below any that finished.
    fn kept_rank(&self) -> f64 {
        if self.fault.is_some() {
            f64::NEG_INFINITY
        } else {
            self.kept_pct
        }
    }
}

/// The matched table and every mismatched row.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MismatchReport {
    /// The table with the right model.
    pub matched: CompareReport,
    /// Every mode that compensates, per mismatch and case (a stopped run's row carries its
    /// fault and ranks as its mode's worst corner).
    pub rows: Vec<MismatchRow>,
    /// Every mismatched run that stopped on a fault (any mode), with why.
    pub stopped: Vec<String>,
}

impl Comparison<'_> {
    /// Runs the cases with the right model, then with each of [`MISMATCHES`] (off the embedded
    /// sim, only those with the `K_t` error in the gateway, and refused with an endpoint file,
    /// whose start-up check refuses that error). `on_run` hears each run's number, the total and
    /// its label.
    pub fn run_mismatch(
        &self,
        on_run: &mut dyn FnMut(usize, usize, &str),
    ) -> Result<MismatchReport, RigError> {
        let Comparison {
            bench,
            cases,
            friction_model,
            ..
        } = *self;
        if !bench.is_sim() && bench.config.drive.endpoints_file.is_some() {
            return Err(RigError::MismatchWithEndpoints {
                bus: bench.bus.to_string(),
            });
        }
        let mismatches: Vec<ModelMismatch> = MISMATCHES
            .into_iter()
            .filter(|m| m.kt_error == KtErrorSite::Gateway || bench.is_sim())
            .collect();
        let per_table = cases.len() * super::compare::MODES.len();
        let total = per_table * (mismatches.len() + 1);
        let mut table = |bench: &Bench, model: CoulombViscous, offset: usize, prefix: String| {
            Comparison {
                bench,
                friction_model: model,
                ..*self
            }
            .run(&mut |i, _, label| on_run(offset + i, total, &format!("{prefix}{label}")))
        };
        let matched = table(bench, friction_model, 0, String::new())?;
        let (mut rows, mut stopped) = (Vec::new(), Vec::new());
        for (n, mismatch) in mismatches.iter().enumerate() {
            let prefix = format!("{mismatch}: ");
            let report = table(
                &mismatch.apply(bench, friction_model)?,
                mismatch.identified_through(friction_model),
                per_table * (n + 1),
                prefix.clone(),
            )?;
            for row in report.rows.iter().filter(|r| r.fault.is_some()) {
                stopped.push(format!(
                    "{prefix}{} {}: {}",
                    row.case,
                    row.mode,
                    row.fault.as_deref().unwrap_or_default()
                ));
            }
            for (right, row) in matched.rows.iter().zip(&report.rows) {
                if !compensates(row.mode) {
                    continue;
                }
                let none_ratio = rms_vel_error_of("none", &row.case, &report)
                    / rms_vel_error_of("none", &row.case, &matched);
                rows.push(MismatchRow {
                    mismatch: *mismatch,
                    case: row.case.clone(),
                    mode: row.mode,
                    matched_vel_improvement_pct: right.vel_improvement_pct,
                    vel_improvement_pct: row.vel_improvement_pct,
                    kept_pct: 100.0 * row.vel_improvement_pct / right.vel_improvement_pct,
                    rms_vel_error_ratio: row.rms_vel_error_rad_s / right.rms_vel_error_rad_s,
                    none_rms_vel_error_ratio: none_ratio,
                    fault: row.fault.clone(),
                });
            }
        }
        Ok(MismatchReport {
            matched,
            rows,
            stopped,
        })
    }
}

/// The RMS velocity error of `mode` on `case` in `report` (NaN if the table has no such row).
fn rms_vel_error_of(mode: &str, case: &str, report: &CompareReport) -> f64 {
    report
        .rows
        .iter()
        .find(|r| r.mode == mode && r.case == case)
        .map_or(f64::NAN, |r| r.rms_vel_error_rad_s)
}

/// Whether the table's mode `mode` compensates friction (so has an improvement to keep).
fn compensates(mode: &str) -> bool {
    super::compare::MODES
        .iter()
        .any(|(name, owner, _)| *name == mode && owner.compensates())
}

impl MismatchReport {
    /// Per `K_t` error site, case and mode, the improvement with the right model, the least kept
    /// of it, and in that corner the RMS velocity errors of `none` and of the mode over those
    /// with the right model.
    pub fn to_text(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "velocity improvement with the right model, and with inertia ±20 % and K_t ±10 % (the worst corner);\n\
             none × / mode ×: their RMS velocity errors in that corner over those with the right model"
        );
        for site in [KtErrorSite::Motor, KtErrorSite::Gateway] {
            if !self.rows.iter().any(|r| r.mismatch.kt_error == site) {
                continue;
            }
            let _ = writeln!(out, "\n{}", site.describe());
            let _ = writeln!(
                out,
                "{:<20} {:<14} {:>9} {:>11} {:>8} {:>7} {:>7}  worst corner",
                "case", "mode", "matched %", "mismatch %", "kept %", "none ×", "mode ×"
            );
            for right in &self.matched.rows {
                let worst = self
                    .rows
                    .iter()
                    .filter(|r| {
                        r.mismatch.kt_error == site && r.case == right.case && r.mode == right.mode
                    })
                    .min_by(|a, b| a.kept_rank().total_cmp(&b.kept_rank()));
                let Some(w) = worst else { continue };
                let (mismatch, kept, ratio) = match w.fault {
                    Some(_) => ("stopped".to_owned(), "stopped".to_owned(), "-".to_owned()),
                    None => (
                        format!("{:.1}", w.vel_improvement_pct),
                        format!("{:.1}", w.kept_pct),
                        format!("{:.2}", w.rms_vel_error_ratio),
                    ),
                };
                let _ = writeln!(
                    out,
                    "{:<20} {:<14} {:>9.1} {:>11} {:>8} {:>7.2} {:>7}  inertia ×{}, K_t ×{}",
                    w.case,
                    w.mode,
                    w.matched_vel_improvement_pct,
                    mismatch,
                    kept,
                    w.none_rms_vel_error_ratio,
                    ratio,
                    w.mismatch.inertia_factor,
                    w.mismatch.kt_factor
                );
            }
        }
        out.push_str(&self.stopped_text());
        out
    }

    /// The runs that stopped, one line each.
    pub fn stopped_text(&self) -> String {
        self.stopped
            .iter()
            .map(|s| format!("STOPPED {s}\n"))
            .collect()
    }

    /// The least a mode kept over `cases` (labels) with the `K_t` error at `site`, %
    /// (−∞ when a run stopped).
    pub fn least_kept_pct(&self, mode: &str, cases: &[&str], site: KtErrorSite) -> Option<f64> {
        self.rows
            .iter()
            .filter(|r| {
                r.mode == mode && r.mismatch.kt_error == site && cases.contains(&r.case.as_str())
            })
            .map(MismatchRow::kept_rank)
            .min_by(f64::total_cmp)
    }
}
