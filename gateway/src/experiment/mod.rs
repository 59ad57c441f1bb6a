//! The experiments of the paper, on any bus: velocity steps, position sinusoids, K_μ tuning,
//! Coulomb + viscous identification, and the comparison table. On the embedded sim they run
//! in virtual time (fast, deterministic, scored against the plant's ground truth).

mod bench;
mod compare;
mod evaluate;
mod identify;
mod joint_loop;
mod planar2;
mod plot;
mod progress;
mod record;
mod rig;
mod run;
mod tune;

pub use bench::{Bench, RunSpec};
pub use compare::{
    CompareCase, CompareReport, CompareRow, DEFAULT_REVERSAL_K_MU_PER_S, MODES, Motion, PAYLOAD_KG,
    compare, default_cases,
};
pub use evaluate::{RunMetrics, step_metrics, tracking_metrics};
pub use identify::{
    DEFAULT_DWELL_S, DEFAULT_PLATEAUS_RAD_S, IdentifyError, IdentifyReport, PlateauSample, identify,
};
pub use joint_loop::{JointLoop, JointLoopConfig, JointLoopError, LoopOwner};
pub use planar2::{PLANAR2_LADDER_PER_S, Planar2Error, Planar2Report, Planar2Rung, planar2_study};
pub use plot::{PlotError, write_svg};
pub use progress::Progress;
pub use record::{CycleRow, write_csv};
pub use rig::{ProtocolChoice, Rig, RigError, RigOptions, drive_position_gains};
pub use run::{RunResult, run_trajectory};
pub use tune::{DEFAULT_LADDER_PER_S, TuneReport, TuneRung, choose, tune};
