//! The demo's steps that make files: the world, and the three training stages (committed or
//! trained here). Each step finds its own finished output and skips, or continues its
//! interrupted run from the last checkpoint.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context as _, bail};
use burn::tensor::Device;
use monoscale_data::synth::{DatasetOptions, WorldConfig};
use monoscale_learn::train::{
    RunDir, ScaleLosses, Stage, TrainOptions, Trainer, read_iteration_rows,
};
use serde::Serialize;

use super::UnscaledRuns;
use super::plan::{DemoPlan, SEQUENCES, SIZE, WORLD_SEED};
use crate::synth;
use crate::train::run_with_progress;

/// Where a stage's weights came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum StageSource {
    /// Loaded from a checkpoint committed to the repository.
    Checkpoint,
    /// Trained by this demo.
    Live,
}

/// One stage of the demo, for the report.
#[derive(Debug, Clone, Serialize)]
pub struct StageRecord {
    /// `depth-pose`, `plane` or `scaled`.
    pub stage: &'static str,
    /// The run folder.
    pub run: PathBuf,
    /// Committed or trained here.
    pub source: StageSource,
    /// Iterations the run holds.
    pub iterations: usize,
    /// Seconds of all its training steps (from its `metrics.jsonl`, across resumes; the
    /// steps only, without validation and checkpoints).
    pub training_seconds: f64,
    /// Wall-clock seconds this invocation spent on the stage (0 when it was already done).
    pub seconds: f64,
}

impl StageRecord {
    /// The record of the run at `run`, from its metrics file.
    fn of_run(stage: Stage, run: &Path, source: StageSource, seconds: f64) -> anyhow::Result<Self> {
        let rows = read_iteration_rows(&RunDir::new(run).metrics_path())?;
        Ok(Self {
            stage: stage.name(),
            run: run.to_path_buf(),
            source,
            iterations: rows.last().map_or(0, |r| r.iteration),
            training_seconds: rows.iter().map(|r| r.step_s).sum(),
            seconds,
        })
    }
}

/// The committed runs of the source tree this binary was built from.
pub fn default_models_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/demo")
}

/// Renders the world into `OUT/world` unless it is there: into a temporary folder first,
/// renamed when complete, so an interrupted render is never taken for a world.
pub fn render_world(plan: &DemoPlan, out: &Path) -> anyhow::Result<PathBuf> {
    let world = out.join("world");
    if world.join("world.toml").is_file() {
        return Ok(world);
    }
    let partial = out.join("world.partial");
    if partial.exists() {
        std::fs::remove_dir_all(&partial)
            .with_context(|| format!("removing the unfinished {}", partial.display()))?;
    }
    let options = DatasetOptions {
        out_dir: partial.clone(),
        world: WorldConfig {
            height: SIZE.0,
            width: SIZE.1,
            frames: plan.frames,
            ..WorldConfig::default()
        },
        sequences: SEQUENCES,
        seed: WORLD_SEED,
        force: false,
    };
    synth::write_with_progress(&options)?;
    std::fs::rename(&partial, &world)
        .with_context(|| format!("moving {} to {}", partial.display(), world.display()))?;
    Ok(world)
}

/// The committed stage-1 and stage-2 runs under `dir`, checked to be what the demo needs.
pub fn committed_unscaled(dir: &Path) -> anyhow::Result<(UnscaledRuns, Vec<StageRecord>)> {
    let runs = UnscaledRuns {
        depth_pose: dir.join("depth-pose"),
        plane: dir.join("plane"),
    };
    let mut records = Vec::new();
    for (path, stage) in [
        (&runs.depth_pose, Stage::DepthPose),
        (&runs.plane, Stage::Plane),
    ] {
        let (info, _) = RunDir::new(path).open().with_context(|| {
            format!(
                "the demo starts from the committed runs in {} (give --models DIR, or \
                 --from-scratch to train them)",
                dir.display()
            )
        })?;
        if info.stage != stage {
            bail!(
                "{}: a `{}` run where the demo expects a `{}` run",
                path.display(),
                info.stage.name(),
                stage.name()
            );
        }
        records.push(StageRecord::of_run(
            stage,
            path,
            StageSource::Checkpoint,
            0.0,
        )?);
    }
    Ok((runs, records))
}

/// Trains stages 1 and 2 into `OUT/depth-pose` and `OUT/plane` (`--from-scratch`).
pub fn train_unscaled(
    plan: &DemoPlan,
    out: &Path,
    world: &Path,
    device: &Device,
) -> anyhow::Result<(UnscaledRuns, Vec<StageRecord>)> {
    let runs = UnscaledRuns {
        depth_pose: out.join("depth-pose"),
        plane: out.join("plane"),
    };
    let depth_pose = train_stage(
        stage_options(
            plan,
            Stage::DepthPose,
            world,
            &runs.depth_pose,
            None,
            ScaleLosses::NONE,
        )?,
        device,
    )?;
    let plane = train_stage(
        stage_options(
            plan,
            Stage::Plane,
            world,
            &runs.plane,
            Some((&runs.depth_pose, None)),
            ScaleLosses::NONE,
        )?,
        device,
    )?;
    Ok((runs, vec![depth_pose, plane]))
}

/// Trains stage 3 with `scale_losses` into `run`, from the unscaled model.
pub fn train_scaled(
    plan: &DemoPlan,
    run: &Path,
    world: &Path,
    unscaled: &UnscaledRuns,
    scale_losses: ScaleLosses,
    device: &Device,
) -> anyhow::Result<StageRecord> {
    let start = (
        unscaled.depth_pose.as_path(),
        Some(unscaled.plane.as_path()),
    );
    train_stage(
        stage_options(plan, Stage::Scaled, world, run, Some(start), scale_losses)?,
        device,
    )
}

/// The options of a stage the demo trains into `out` on `world`, sized by `plan`, from
/// `start` (the `--init` run and the `--plane` run).
fn stage_options(
    plan: &DemoPlan,
    stage: Stage,
    world: &Path,
    out: &Path,
    start: Option<(&Path, Option<&Path>)>,
    scale_losses: ScaleLosses,
) -> anyhow::Result<TrainOptions> {
    Ok(TrainOptions {
        stage,
        data: format!("synthetic:{}", world.display()),
        out: out.to_path_buf(),
        config: plan.config(stage)?,
        init: start.map(|(init, _)| init.to_path_buf()),
        plane: start.and_then(|(_, plane)| plane.map(Path::to_path_buf)),
        scale_losses,
        camera_height_m: None,
    })
}

/// Starts the run `options.out`, or continues it when it is there (a finished run returns at
/// once).
fn train_stage(options: TrainOptions, device: &Device) -> anyhow::Result<StageRecord> {
    let started = Instant::now();
    let run = RunDir::new(&options.out);
    let (stage, path) = (options.stage, options.out.clone());
    let mut trainer = if run.info_path().is_file() {
        Trainer::resume(&path, device)
            .with_context(|| format!("continuing the run in {}", path.display()))?
    } else {
        Trainer::start(options, device)?
    };
    run_with_progress(&mut trainer)?;
    StageRecord::of_run(
        stage,
        &path,
        StageSource::Live,
        started.elapsed().as_secs_f64(),
    )
}
