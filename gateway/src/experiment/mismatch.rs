//! `compare --mismatch`: the comparison table again with the controller's and observer's
//! rigid-body model wrong, as it is on a real joint, and how much of each mode's improvement
//! survives.
//!
//! Each of the four corners of ±20 % inertia (link and rotor) and ±10 % `K_t` is run. A `K_t`
//! error also scales the identified friction model, since `identify` measures friction through
//! the same `K_t`. A mode's improvement is measured, as in the table, against `none` with the
//! same wrong model; what it keeps is that improvement over its improvement with the right
//! model.

use std::fmt::Write as _;

use serde::Serialize;

use crate::config::GatewayConfig;
use crate::friction_model::CoulombViscous;

use super::bench::{Bench, RigError};
use super::compare::{CompareCase, CompareReport, compare};

/// How wrong the model is: factors on the model's inertia and on the drive's `K_t`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ModelMismatch {
    /// Factor on the model's link and rotor inertia.
    pub inertia_factor: f64,
    /// Factor on the configured torque constant.
    pub kt_factor: f64,
}

/// The four corners of ±20 % inertia and ±10 % `K_t`.
pub const MISMATCHES: [ModelMismatch; 4] = [
    ModelMismatch {
        inertia_factor: 0.8,
        kt_factor: 0.9,
    },
    ModelMismatch {
        inertia_factor: 0.8,
        kt_factor: 1.1,
    },
    ModelMismatch {
        inertia_factor: 1.2,
        kt_factor: 0.9,
    },
    ModelMismatch {
        inertia_factor: 1.2,
        kt_factor: 1.1,
    },
];

impl ModelMismatch {
    /// `config` with this error in its model and `K_t`, and `friction_model` as `identify`
    /// would have found it through that `K_t`.
    pub fn apply(&self, config: &GatewayConfig, friction_model: CoulombViscous) -> GatewayConfig {
        let mut config = config.clone();
        config.model.link_inertia_kg_m2 *= self.inertia_factor;
        config.model.rotor_inertia_kg_m2 *= self.inertia_factor;
        config.drive.units.kt_nm_per_a *= self.kt_factor;
        config.friction_model = Some(self.identified_through(friction_model));
        config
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
}

/// The matched table and every mismatched row.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MismatchReport {
    /// The table with the right model.
    pub matched: CompareReport,
    /// Every mode that compensates, per mismatch and case (a stopped run's row is scored on
    /// the cycles it ran).
    pub rows: Vec<MismatchRow>,
    /// Every mismatched run that stopped on a fault (any mode), with why.
    pub stopped: Vec<String>,
}

/// Runs `cases` with the right model, then with each of [`MISMATCHES`]. `on_run` hears each
/// run's number, the total and its label.
pub fn compare_mismatch(
    bench: &Bench,
    cases: &[CompareCase],
    k_mu_per_s: f64,
    reversal_k_mu_per_s: f64,
    friction_model: CoulombViscous,
    on_run: &mut dyn FnMut(usize, usize, &str),
) -> Result<MismatchReport, RigError> {
    let per_table = cases.len() * super::compare::MODES.len();
    let total = per_table * (MISMATCHES.len() + 1);
    let mut table = |bench: &Bench, model: CoulombViscous, offset: usize, prefix: String| {
        compare(
            bench,
            cases,
            k_mu_per_s,
            reversal_k_mu_per_s,
            model,
            &mut |i, _, label| on_run(offset + i, total, &format!("{prefix}{label}")),
        )
    };
    let matched = table(bench, friction_model, 0, String::new())?;
    let (mut rows, mut stopped) = (Vec::new(), Vec::new());
    for (n, mismatch) in MISMATCHES.iter().enumerate() {
        let mut wrong = bench.clone();
        wrong.config = mismatch.apply(&bench.config, friction_model);
        let prefix = format!(
            "inertia ×{}, K_t ×{}: ",
            mismatch.inertia_factor, mismatch.kt_factor
        );
        let report = table(
            &wrong,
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
            if row.mode == "none" || row.compensation_rmse_nm.is_none() {
                continue;
            }
            rows.push(MismatchRow {
                mismatch: *mismatch,
                case: row.case.clone(),
                mode: row.mode,
                matched_vel_improvement_pct: right.vel_improvement_pct,
                vel_improvement_pct: row.vel_improvement_pct,
                kept_pct: 100.0 * row.vel_improvement_pct / right.vel_improvement_pct,
            });
        }
    }
    Ok(MismatchReport {
        matched,
        rows,
        stopped,
    })
}

impl MismatchReport {
    /// Per case and mode, the improvement with the right model and the least kept of it.
    pub fn to_text(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "velocity improvement with the right model, and with inertia ±20 % and K_t ±10 % (the worst corner)"
        );
        let _ = writeln!(
            out,
            "{:<20} {:<14} {:>9} {:>11} {:>8}  worst corner",
            "case", "mode", "matched %", "mismatch %", "kept %"
        );
        for right in &self.matched.rows {
            let worst = self
                .rows
                .iter()
                .filter(|r| r.case == right.case && r.mode == right.mode)
                .min_by(|a, b| a.kept_pct.total_cmp(&b.kept_pct));
            let Some(w) = worst else { continue };
            let _ = writeln!(
                out,
                "{:<20} {:<14} {:>9.1} {:>11.1} {:>8.1}  inertia ×{}, K_t ×{}",
                w.case,
                w.mode,
                w.matched_vel_improvement_pct,
                w.vel_improvement_pct,
                w.kept_pct,
                w.mismatch.inertia_factor,
                w.mismatch.kt_factor
            );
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

    /// The least a mode kept over `cases` (labels), %.
    pub fn least_kept_pct(&self, mode: &str, cases: &[&str]) -> Option<f64> {
        self.rows
            .iter()
            .filter(|r| r.mode == mode && cases.contains(&r.case.as_str()))
            .map(|r| r.kept_pct)
            .min_by(f64::total_cmp)
    }
}
