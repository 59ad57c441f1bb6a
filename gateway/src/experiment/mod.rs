//! The experiments of the paper, as clients of the joint server, on any bench
//! ([`crate::rig::Bench`]): velocity steps,
//! position sinusoids, K_μ tuning, Coulomb + viscous identification, the comparison table, and
//! an arm's joint-space experiments, and impedance control scored against a push.
//! On the embedded sim they run in virtual time (fast, deterministic, scored against the
//! plant's ground truth through the simulator's probe).

mod arm;
mod compare;
mod evaluate;
mod external_torque;
mod identify;
mod impedance;
mod limits;
mod mismatch;
mod run;
mod tune;

pub use arm::{
    ARM_SKIP_S, ArmJointResult, ArmMotion, ArmReport, ArmTiming, LadderReport, LadderRung,
    PLANAR2_AMPLITUDE_RAD, PLANAR2_FREQUENCY_HZ, PLANAR2_LADDER_PER_S, compare_arm, k_mu_ladder,
};
pub use compare::{
    CompareCase, CompareReport, CompareRow, Comparison, DEFAULT_REVERSAL_K_MU_PER_S, MODES, Motion,
    PAYLOAD_KG, default_cases,
};
pub use evaluate::{RunMetrics, SINE_SKIP_S, step_metrics, tracking_metrics};
pub use external_torque::{ExternalTorqueSummary, identification_noise};
pub use identify::{
    DEFAULT_DWELL_S, DEFAULT_PLATEAUS_RAD_S, IdentifyError, IdentifyReport, PlateauSample, identify,
};
#[cfg(feature = "sim")]
pub use impedance::default_push;
pub use impedance::{
    FrictionLearning, LearnedFriction, impedance_series, impedance_spec, learn_friction,
    run_impedance, score_impedance,
};
pub use limits::MAX_EXPERIMENT_S;
pub use mismatch::{KtErrorSite, MISMATCHES, MismatchReport, MismatchRow, ModelMismatch};
pub use run::{LoopOwner, RunResult, RunSpec};
pub use tune::{DEFAULT_LADDER_PER_S, TuneReport, TuneRung, choose, tune};
