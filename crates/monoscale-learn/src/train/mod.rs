//! Training: the paper's three stages as one loop over a stage's objective, with the run
//! folder (config, checkpoints, metrics) that makes a run repeatable, resumable and
//! comparable (docs/architecture.md, "Training").
//!
//! - [`TrainConfig`]: every knob, read from TOML; the presets are checked-in files.
//! - [`depth_pose_objective`] and [`plane_objective`]: the losses of one step.
//! - [`Trainer`]: start, resume, run; [`TrainObserver`] for progress bars and plots.
//! - [`RunDir`]: the layout of a run folder.

mod batch;
mod config;
mod error;
mod loading;
mod metrics;
mod objective;
mod run_dir;
mod source;
mod trainer;
mod validation;

pub use batch::{StereoBatch, TrainBatch, intrinsics_tensors};
pub use config::{DataConfig, ModelConfig, OptimConfig, PRESETS, ScheduleConfig, TrainConfig};
pub use error::TrainError;
pub use metrics::{IterationRow, ValidationRow, read_iteration_rows, read_validation_rows};
pub use objective::{
    DepthPoseLosses, PhaseClock, ScaleLosses, StepPhase, depth_pose_objective,
    depth_pose_objective_timed, plane_objective,
};
pub use run_dir::{Progress, RUN_FORMAT, RunDir, RunInfo, load_net};
pub use source::{DataSource, OpenedSource};
pub use trainer::{RunSummary, Silent, Stage, TrainObserver, TrainOptions, Trainer};
