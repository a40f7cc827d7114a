//! `monoscale train depth-pose | plane | scaled`: maps the arguments to `TrainOptions`, shows
//! a progress bar per epoch with the loss and the running scale factor, and redraws the
//! training curves into `RUN/plots/` after every epoch.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use monoscale_eval::plot::{CurvePanel, plot_curves};
use monoscale_learn::device::DeviceSpec;
use monoscale_learn::train::{
    IterationRow, RunDir, RunSummary, ScaleLosses, Stage, TrainConfig, TrainObserver, TrainOptions,
    Trainer, ValidationRow, read_iteration_rows, read_validation_rows,
};

/// Arguments of `monoscale train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The stage: depth-pose (1), plane (2) or scaled (3).
    #[arg(value_enum)]
    stage: StageArg,
    /// The data: synthetic:DIR, kitti-odometry:DIR, kitti-raw:DIR, robotcar:RUN,MODELS or
    /// folder:DIR.
    #[arg(long, required_unless_present = "resume")]
    data: Option<String>,
    /// The run folder to create (it must not hold a run yet).
    #[arg(long, required_unless_present = "resume")]
    out: Option<PathBuf>,
    /// Continue the run in this folder from its last checkpoint.
    #[arg(long, conflicts_with_all = ["data", "out", "config", "preset", "init", "plane"])]
    resume: Option<PathBuf>,
    /// A config file (every key; start from a preset's file).
    #[arg(long, conflicts_with = "preset")]
    config: Option<PathBuf>,
    /// A checked-in preset: kitti, robotcar, synthetic, demo or tiny.
    #[arg(long, default_value = "kitti")]
    preset: String,
    /// The run this stage starts from (plane: a depth-pose run; scaled: a depth-pose or scaled run).
    #[arg(long)]
    init: Option<PathBuf>,
    /// The plane run whose net the scaled stage uses (default: --init's, if it has one).
    #[arg(long)]
    plane: Option<PathBuf>,
    /// Camera-height scale terms of the scaled stage: ds,ts (the paper), ds, ts, cam or none
    /// [default: ds,ts with --scale-source camera-height, none otherwise].
    #[arg(long)]
    scale_losses: Option<String>,
    /// Where the scaled stage takes the metric scale from: camera-height (the paper's
    /// method), pose-supervision (ground-truth poses) or stereo (the rectified partner
    /// camera's images and known baseline): the paper's comparisons.
    #[arg(long, value_enum, default_value = "camera-height")]
    scale_source: ScaleSourceArg,
    /// The known camera height in metres, overriding the dataset's (retraining in a new place).
    #[arg(long, allow_negative_numbers = true)]
    camera_height: Option<f64>,
    /// Epochs of this stage, overriding the config (with --resume: train the run longer).
    #[arg(long)]
    epochs: Option<usize>,
    /// The device: cpu, cuda:N or wgpu.
    #[arg(long, default_value = "cpu")]
    device: String,
}

/// `--scale-source`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum ScaleSourceArg {
    CameraHeight,
    PoseSupervision,
    Stereo,
}

/// The scale terms of `--scale-source` and `--scale-losses`: the camera-height terms
/// (`ds,ts` unless given), or pose supervision alone.
fn scale_terms(source: ScaleSourceArg, losses: Option<&str>) -> anyhow::Result<ScaleLosses> {
    match (source, losses) {
        (ScaleSourceArg::CameraHeight, losses) => {
            Ok(ScaleLosses::parse(losses.unwrap_or("ds,ts"))?)
        }
        (ScaleSourceArg::PoseSupervision, None | Some("none")) => Ok(ScaleLosses::POSE_SUPERVISION),
        (ScaleSourceArg::Stereo, None | Some("none")) => Ok(ScaleLosses::STEREO),
        (_, Some(losses)) => bail!(
            "--scale-losses {losses} is for --scale-source camera-height; pose supervision \
             and stereo replace the camera-height terms"
        ),
    }
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum StageArg {
    DepthPose,
    Plane,
    Scaled,
}

impl From<StageArg> for Stage {
    fn from(stage: StageArg) -> Self {
        match stage {
            StageArg::DepthPose => Self::DepthPose,
            StageArg::Plane => Self::Plane,
            StageArg::Scaled => Self::Scaled,
        }
    }
}

/// Runs `monoscale train`.
pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    let device = args.device.parse::<DeviceSpec>()?.autodiff_device()?;
    let mut trainer = match &args.resume {
        Some(run) => {
            if let Some(epochs) = args.epochs {
                RunDir::new(run).set_stage_epochs(epochs)?;
            }
            Trainer::resume(run, &device)
                .with_context(|| format!("resuming the run in {}", run.display()))?
        }
        None => Trainer::start(options(&args)?, &device)?,
    };
    let summary = run_with_progress(&mut trainer)?;
    let run = trainer.run_dir();
    println!(
        "{} iterations ({} skipped), best validation loss {}; run in {}",
        summary.iterations,
        summary.bad_steps,
        summary
            .best_validation
            .map_or("-".into(), |v| format!("{v:.5}")),
        run.root.display()
    );
    Ok(())
}

fn options(args: &TrainArgs) -> anyhow::Result<TrainOptions> {
    let stage = Stage::from(args.stage);
    let mut config = match &args.config {
        Some(path) => TrainConfig::read(path)?,
        None => TrainConfig::preset(&args.preset)?,
    };
    if let Some(epochs) = args.epochs {
        stage.set_epochs(&mut config, epochs);
    }
    let scale_losses = scale_terms(args.scale_source, args.scale_losses.as_deref())?;
    let weights = [
        (
            scale_losses.pose_supervision,
            config.loss.pose_supervision,
            "pose_supervision",
        ),
        (scale_losses.stereo, config.loss.stereo, "stereo"),
    ];
    for (on, weight, key) in weights {
        if on && !(weight.is_finite() && weight > 0.0) {
            bail!(
                "--scale-source with loss.{key} = {weight}: nothing would carry the scale; \
                 give loss.{key} a positive weight (the presets have one)"
            );
        }
    }
    Ok(TrainOptions {
        stage,
        data: args.data.clone().context("--data is required")?,
        out: args.out.clone().context("--out is required")?,
        config,
        init: args.init.clone(),
        plane: args.plane.clone(),
        scale_losses,
        camera_height_m: args.camera_height,
    })
}

/// Runs `trainer` to the end of its stage with a progress bar per epoch, redrawing the
/// training plots after each epoch and at the end (so a finished run resumed draws them
/// again).
pub fn run_with_progress(trainer: &mut Trainer) -> anyhow::Result<RunSummary> {
    let mut progress = Progress::default();
    let summary = trainer.run(&mut progress);
    progress.finish();
    let summary = summary?;
    let run = trainer.run_dir();
    if let Err(e) = plot_training(&run.metrics_path(), &run.plots_dir()) {
        log::warn!("training plots not written: {e:#}");
    }
    Ok(summary)
}

/// A progress bar per epoch, and the plots after each epoch.
#[derive(Default)]
struct Progress {
    bar: Option<ProgressBar>,
    scale_sum: f64,
    scale_count: usize,
}

impl Progress {
    fn finish(&mut self) {
        if let Some(bar) = self.bar.take() {
            bar.finish_and_clear();
        }
    }
}

impl TrainObserver for Progress {
    fn epoch_started(
        &mut self,
        stage: Stage,
        epoch: usize,
        epochs: usize,
        batches: usize,
        done: usize,
    ) {
        self.finish();
        let bar = ProgressBar::new(batches as u64).with_position(done as u64);
        bar.set_style(
            ProgressStyle::with_template(
                "{prefix} [{bar:30}] {pos}/{len} {msg} ({elapsed} < {eta})",
            )
            .expect("a valid template")
            .progress_chars("=> "),
        );
        bar.set_prefix(format!("{} epoch {}/{}", stage.name(), epoch + 1, epochs));
        self.bar = Some(bar);
        (self.scale_sum, self.scale_count) = (0.0, 0);
    }

    fn iteration(&mut self, row: &IterationRow) {
        if let Some(s) = row.scale_mean {
            self.scale_sum += s;
            self.scale_count += 1;
        }
        let Some(bar) = &self.bar else { return };
        let mut message = format!(
            "loss {}",
            row.loss.map_or("NaN".into(), |l| format!("{l:.4}"))
        );
        for (name, short) in [("reconstruction", "rec"), ("plane_consistency", "plane")] {
            if let Some(v) = row.terms.get(name) {
                message.push_str(&format!(" {short} {v:.4}"));
            }
        }
        if self.scale_count > 0 {
            message.push_str(&format!(
                " s {:.3}",
                self.scale_sum / self.scale_count as f64
            ));
        }
        if row.bad_steps > 0 {
            message.push_str(&format!(" skipped {}", row.bad_steps));
        }
        bar.set_message(message);
        bar.inc(1);
    }

    fn epoch_finished(&mut self, run: &RunDir, row: &ValidationRow) {
        if let Some(bar) = &self.bar {
            bar.println(format!(
                "epoch {}: validation loss {}{}",
                row.epoch + 1,
                row.loss.map_or("-".into(), |l| format!("{l:.5}")),
                if row.best { " (best)" } else { "" }
            ));
        }
        if let Err(e) = plot_training(&run.metrics_path(), &run.plots_dir()) {
            log::warn!("training plots not written: {e:#}");
        }
    }
}

/// Draws `losses.{png,svg}` (one panel per term) and `scale_factor.{png,svg}` (the paper's
/// Fig. 3: the plane-fit factor of the training batches over iterations, and of the validation
/// split after each epoch) from `metrics.jsonl`.
fn plot_training(metrics: &Path, dir: &Path) -> anyhow::Result<()> {
    let rows = read_iteration_rows(metrics)?;
    let mut terms: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
    let mut scale = Vec::new();
    for row in &rows {
        let x = row.iteration as f64;
        if let Some(loss) = row.loss {
            terms.entry("total".into()).or_default().push((x, loss));
        }
        for (name, value) in &row.terms {
            terms.entry(name.clone()).or_default().push((x, *value));
        }
        if let Some(s) = row.scale_mean {
            scale.push((x, s));
        }
    }
    let panels = terms
        .into_iter()
        .map(|(name, points)| CurvePanel {
            y_desc: name,
            lines: vec![("train".into(), points)],
        })
        .collect();
    plot_curves(
        "Loss terms (unweighted)",
        "iteration",
        panels,
        dir,
        "losses",
    )?;
    if !scale.is_empty() {
        let validation: Vec<(f64, f64)> = read_validation_rows(metrics)?
            .iter()
            .filter_map(|row| Some((row.iteration as f64, row.scale_mean?)))
            .collect();
        let mut lines = vec![("training batches".into(), scale)];
        if !validation.is_empty() {
            lines.push(("validation split".into(), validation));
        }
        let panel = CurvePanel {
            y_desc: "s = h_known / h".into(),
            lines,
        };
        plot_curves(
            "Scale factor",
            "iteration",
            vec![panel],
            dir,
            "scale_factor",
        )?;
    }
    Ok(())
}
