//! The training loop of the three stages: epochs of loader batches through the stage's
//! objective, backward, a guard against non-finite values, Adam; metrics rows, periodic and
//! end-of-epoch checkpoints, validation and the `best` nets; starting fresh, from an earlier
//! stage's run, or resuming a killed run exactly where its last checkpoint left it.

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use monoscale_data::loader::Loader;
use serde::{Deserialize, Serialize};

use super::loading::loaders;
use super::metrics::{IterationRow, MetricsWriter, ValidationRow, truncate_metrics};
use super::objective::{ScaleLosses, depth_pose_objective, plane_objective};
use super::run_dir::{
    Progress, RUN_FORMAT, RunDir, RunInfo, iteration_checkpoint_name, load_net, load_optim,
    read_progress, save_net, write_progress,
};
use super::validation::{ValidationScores, keeps_reconstruction, validation_value};
use super::{DataSource, TrainBatch, TrainConfig, TrainError};
use crate::checkpoint::{Checkpointed, checkpoint_paths};
use crate::device::with_seeded;
use crate::losses::{LossTerm, LossTerms};
use crate::nets::{DepthNet, EgomotionNet, PlaneNet};
use crate::scale::GroundPlane;
use monoscale_ops::optim::FusedAdamConfig;

/// The paper's three training stages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Stage {
    /// Stage 1: depth and egomotion with the base loss.
    DepthPose,
    /// Stage 2: the plane net on the frozen stage-1 depth.
    Plane,
    /// Stage 3: depth and egomotion with the scale terms.
    Scaled,
}

impl Stage {
    /// The command-line name (`depth-pose`, `plane`, `scaled`).
    pub fn name(self) -> &'static str {
        match self {
            Self::DepthPose => "depth-pose",
            Self::Plane => "plane",
            Self::Scaled => "scaled",
        }
    }

    /// Epochs of this stage in `config`.
    pub fn epochs(self, config: &TrainConfig) -> usize {
        match self {
            Self::DepthPose => config.schedule.depth_pose_epochs,
            Self::Plane => config.schedule.plane_epochs,
            Self::Scaled => config.schedule.scaled_epochs,
        }
    }

    /// Sets the epochs of this stage in `config`.
    pub fn set_epochs(self, config: &mut TrainConfig, epochs: usize) {
        match self {
            Self::DepthPose => config.schedule.depth_pose_epochs = epochs,
            Self::Plane => config.schedule.plane_epochs = epochs,
            Self::Scaled => config.schedule.scaled_epochs = epochs,
        }
    }
}

/// What a new run is asked to do.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    /// The stage.
    pub stage: Stage,
    /// The data, as given on the command line (`KIND:PATH`).
    pub data: String,
    /// The run folder to create.
    pub out: PathBuf,
    /// Every setting.
    pub config: TrainConfig,
    /// The run to start from (stage 2: a depth run; stage 3: a depth-pose or scaled run).
    pub init: Option<PathBuf>,
    /// The run whose plane net stage 3 uses (default: `init`'s, if it has one).
    pub plane: Option<PathBuf>,
    /// The scale terms of stage 3.
    pub scale_losses: ScaleLosses,
    /// Overrides the dataset's camera height, metres (online retraining in a new place).
    pub camera_height_m: Option<f64>,
}

/// Hooks for a person watching: progress bars, plots.
pub trait TrainObserver {
    /// An epoch starts: `done` of its `batches` were already done before a resume.
    fn epoch_started(
        &mut self,
        _stage: Stage,
        _epoch: usize,
        _epochs: usize,
        _batches: usize,
        _done: usize,
    ) {
    }
    /// An iteration finished.
    fn iteration(&mut self, _row: &IterationRow) {}
    /// An epoch finished and was validated and checkpointed.
    fn epoch_finished(&mut self, _run: &RunDir, _row: &ValidationRow) {}
}

/// An observer that shows nothing.
pub struct Silent;
impl TrainObserver for Silent {}

/// A net and, when it trains, its optimiser.
struct Slot<N> {
    net: N,
    optim: Option<ModuleOptimizer>,
}

/// The nets a run holds: the ones it trains and the frozen ones it reads.
struct Nets {
    depth: Option<Slot<DepthNet>>,
    egomotion: Option<Slot<EgomotionNet>>,
    plane: Option<Slot<PlaneNet>>,
}

impl Nets {
    /// The nets with the depth encoder's BatchNorm set for `stage`: batch statistics in
    /// stage 1, running statistics in stage 3 when `optim.scaled_frozen_batch_norm` says so
    /// (set after every load, so a resumed run trains as it started).
    fn with_batch_norm_mode(mut self, stage: Stage, config: &TrainConfig) -> Self {
        let batch_statistics = !(stage == Stage::Scaled && config.optim.scaled_frozen_batch_norm);
        if let Some(slot) = self.depth.take() {
            self.depth = Some(Slot {
                net: slot.net.with_batch_statistics(batch_statistics),
                optim: slot.optim,
            });
        }
        self
    }
}

/// A training run ready to go.
pub struct Trainer {
    run: RunDir,
    info: RunInfo,
    config: TrainConfig,
    device: Device,
    nets: Nets,
    train: Loader,
    validation: Option<Loader>,
    progress: Progress,
}

/// How a finished run ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunSummary {
    /// Iterations done.
    pub iterations: usize,
    /// Steps skipped for non-finite values.
    pub bad_steps: usize,
    /// The best validation loss.
    pub best_validation: Option<f64>,
}

impl Trainer {
    /// Creates the run folder of a new run and builds its nets (fresh, or from `init`/`plane`).
    /// Nothing is written when a check fails (a bad `--init`, a bad camera height, a folder
    /// that already holds a run, data that does not open).
    pub fn start(options: TrainOptions, device: &Device) -> Result<Self, TrainError> {
        if let Some(h) = options.camera_height_m
            && !(h.is_finite() && h > 0.0)
        {
            return Err(TrainError::BadValue {
                what: "--camera-height",
                value: h.to_string(),
                expected: "a height above the ground > 0 m",
            });
        }
        let data = DataSource::parse(&options.data)?;
        let (train, validation) = loaders(
            &data,
            &options.config,
            options.stage,
            options.camera_height_m,
            options.scale_losses,
        )?;
        let nets = seeded_initial_nets(&options, device)?
            .with_batch_norm_mode(options.stage, &options.config);
        let config = options.config;
        let info = RunInfo {
            format: RUN_FORMAT,
            stage: options.stage,
            init: options.init.clone(),
            plane: options.plane.clone(),
            scale_losses: options.scale_losses,
            camera_height_m: options.camera_height_m,
            data: options.data.clone(),
        };
        let run = RunDir::new(&options.out);
        run.create(&info, &config)?;
        Ok(Self {
            run,
            info,
            config,
            device: device.clone(),
            nets,
            train,
            validation,
            progress: Progress::START,
        })
    }

    /// Reopens the run at `root` from its newest checkpoint (or from its start when it has
    /// none yet), cutting `metrics.jsonl` back to that checkpoint.
    pub fn resume(root: &Path, device: &Device) -> Result<Self, TrainError> {
        let run = RunDir::new(root);
        let (info, config) = run.open()?;
        let data = DataSource::parse(&info.data)?;
        let (train, validation) = loaders(
            &data,
            &config,
            info.stage,
            info.camera_height_m,
            info.scale_losses,
        )?;
        let (nets, progress) = match run.latest_checkpoint()? {
            Some(dir) => (
                checkpoint_nets(&dir, info.stage, &config, device)?,
                read_progress(&dir)?,
            ),
            None => {
                let options = TrainOptions {
                    stage: info.stage,
                    data: info.data.clone(),
                    out: root.to_path_buf(),
                    config: config.clone(),
                    init: info.init.clone(),
                    plane: info.plane.clone(),
                    scale_losses: info.scale_losses,
                    camera_height_m: info.camera_height_m,
                };
                (seeded_initial_nets(&options, device)?, Progress::START)
            }
        };
        let nets = nets.with_batch_norm_mode(info.stage, &config);
        truncate_metrics(&run.metrics_path(), &progress)?;
        Ok(Self {
            run,
            info,
            config,
            device: device.clone(),
            nets,
            train,
            validation,
            progress,
        })
    }

    /// The run folder.
    pub fn run_dir(&self) -> &RunDir {
        &self.run
    }

    /// The depth net as it stands.
    pub fn depth_net(&self) -> Option<&DepthNet> {
        self.nets.depth.as_ref().map(|s| &s.net)
    }

    /// The first non-empty batch of the training split's first epoch, on the training device.
    pub fn first_batch(&self) -> Result<TrainBatch, TrainError> {
        for batch in self.train.epoch(0) {
            let batch = batch?;
            if batch.len > 0 {
                return Ok(TrainBatch::from_batch(&batch, &self.device));
            }
        }
        Err(TrainError::BadValue {
            what: "training split",
            value: "no readable batch".into(),
            expected: "at least one sample",
        })
    }

    /// One iteration on `batch` in epoch `epoch`, counted in the run's progress like any
    /// other (for driving training by hand; [`Trainer::run`] calls it for every batch).
    pub fn step(&mut self, batch: &TrainBatch, epoch: usize) -> Result<IterationRow, TrainError> {
        self.timed_step(batch, epoch, 0.0)
    }

    /// Trains to the configured number of epochs.
    pub fn run(&mut self, observer: &mut dyn TrainObserver) -> Result<RunSummary, TrainError> {
        let stage = self.info.stage;
        let epochs = stage.epochs(&self.config);
        let mut metrics = MetricsWriter::open(&self.run.metrics_path())?;
        while self.progress.epoch < epochs {
            let epoch = self.progress.epoch;
            let batches = self.batches_per_epoch();
            observer.epoch_started(stage, epoch, epochs, batches, self.progress.batch);
            let mut batch_iter = self.train.epoch_from(epoch as u64, self.progress.batch);
            while self.progress.batch < batches {
                let waited = Instant::now();
                let Some(batch) = batch_iter.next() else {
                    break;
                };
                let batch = batch?;
                let wait_s = waited.elapsed().as_secs_f64();
                if batch.len == 0 {
                    self.progress.batch += 1;
                    continue; // every sample of it was skipped as unreadable
                }
                let batch = TrainBatch::from_batch(&batch, &self.device);
                let row = self.timed_step(&batch, epoch, wait_s)?;
                metrics.write(&row)?;
                observer.iteration(&row);
                if self.progress.consecutive_bad_steps >= self.config.schedule.max_bad_steps {
                    return Err(TrainError::TooManyBadSteps {
                        count: self.progress.consecutive_bad_steps,
                        iteration: self.progress.iteration,
                        reason: row.skipped.unwrap_or_default(),
                    });
                }
                if self
                    .progress
                    .iteration
                    .is_multiple_of(self.config.schedule.checkpoint_every)
                {
                    self.checkpoint()?;
                }
            }
            drop(batch_iter);
            let scores = self.validate(epoch)?;
            let (loss, scale_mean) = (scores.value, scores.scale_mean);
            let lowest = match (self.progress.lowest_reconstruction, scores.reconstruction) {
                (Some(a), Some(b)) => Some(a.min(b)),
                (a, b) => a.or(b),
            };
            self.progress.lowest_reconstruction = lowest;
            let eligible =
                stage != Stage::Scaled || keeps_reconstruction(scores.reconstruction, lowest);
            let best = eligible
                && match (loss, self.progress.best_validation) {
                    (Some(l), Some(b)) => l < b,
                    (Some(_), None) => true,
                    // Without a validation split the newest nets are the best there are.
                    (None, _) => true,
                };
            if best {
                self.progress.best_validation = loss.or(self.progress.best_validation);
                self.write_nets("best", false, false)?;
            }
            let row = ValidationRow {
                kind: "validation".into(),
                stage,
                epoch,
                iteration: self.progress.iteration,
                loss,
                scale_mean,
                best,
            };
            metrics.write(&row)?;
            self.progress.epoch += 1;
            self.progress.batch = 0;
            self.checkpoint()?;
            observer.epoch_finished(&self.run, &row);
        }
        Ok(RunSummary {
            iterations: self.progress.iteration,
            bad_steps: self.progress.bad_steps,
            best_validation: self.progress.best_validation,
        })
    }

    fn batches_per_epoch(&self) -> usize {
        let all = self.train.batches_per_epoch();
        match self.config.schedule.max_iterations_per_epoch {
            0 => all,
            n => all.min(n),
        }
    }

    /// One iteration: objective, backward, the finiteness guard, Adam. A step whose loss or
    /// gradients are not finite changes no weight and no optimiser state.
    fn timed_step(
        &mut self,
        batch: &TrainBatch,
        epoch: usize,
        wait_s: f64,
    ) -> Result<IterationRow, TrainError> {
        let started = Instant::now();
        let (terms, plane) = self.objective(batch, epoch, true)?;
        let total: f32 = terms.total.clone().into_scalar();
        let log = terms.to_log();
        let mut skipped = (!total.is_finite()).then(|| format!("loss = {total}"));
        if skipped.is_none() {
            skipped = self.backward_and_step(terms.total, epoch);
        }
        self.progress.iteration += 1;
        self.progress.batch += 1;
        if skipped.is_some() {
            self.progress.bad_steps += 1;
            self.progress.consecutive_bad_steps += 1;
            log::warn!(
                "iteration {}: step skipped ({})",
                self.progress.iteration,
                skipped.as_deref().unwrap_or_default()
            );
        } else {
            self.progress.consecutive_bad_steps = 0;
        }
        let step_s = started.elapsed().as_secs_f64();
        Ok(IterationRow {
            kind: "train".into(),
            stage: self.info.stage,
            epoch,
            batch: self.progress.batch - 1,
            iteration: self.progress.iteration,
            loss: Some(f64::from(total)).filter(|v| v.is_finite()),
            terms: log
                .into_iter()
                .filter(|(_, v, _)| v.is_finite())
                .map(|(name, v, _)| (name.to_string(), f64::from(v)))
                .collect(),
            scale_mean: plane.as_ref().and_then(mean_scale),
            lr: match self.info.stage {
                Stage::Plane => self.learning_rates(epoch).plane,
                _ => self.learning_rates(epoch).depth,
            },
            step_s,
            wait_s,
            samples_per_s: batch.len as f64 / (step_s + wait_s).max(1e-9),
            skipped,
            bad_steps: self.progress.bad_steps,
        })
    }

    /// The stage's objective on `batch`; the plane fit comes back for the logged scale factor.
    fn objective(
        &self,
        batch: &TrainBatch,
        epoch: usize,
        training: bool,
    ) -> Result<(LossTerms, Option<GroundPlane>), TrainError> {
        let nets = &self.nets;
        match self.info.stage {
            Stage::DepthPose | Stage::Scaled => {
                let (depth, ego) = (
                    &nets
                        .depth
                        .as_ref()
                        .expect("depth-pose runs hold a depth net")
                        .net,
                    &nets
                        .egomotion
                        .as_ref()
                        .expect("depth-pose runs hold an egomotion net")
                        .net,
                );
                let (depth, ego) = if training {
                    (depth.clone(), ego.clone())
                } else {
                    (depth.valid(), ego.valid())
                };
                let plane = nets.plane.as_ref().map(|p| p.net.valid());
                let scale = if self.info.stage == Stage::Scaled {
                    self.info.scale_losses
                } else {
                    ScaleLosses::NONE
                };
                let out = depth_pose_objective(
                    &depth,
                    &ego,
                    plane.as_ref(),
                    batch,
                    &self.config.loss,
                    scale,
                    epoch,
                )?;
                Ok((out.terms, out.plane))
            }
            Stage::Plane => {
                let depth = nets
                    .depth
                    .as_ref()
                    .expect("plane runs hold a depth net")
                    .net
                    .valid();
                let plane = &nets
                    .plane
                    .as_ref()
                    .expect("plane runs hold a plane net")
                    .net;
                let plane = if training {
                    plane.clone()
                } else {
                    plane.valid()
                };
                let terms = plane_objective(&depth, &plane, batch, &self.config.loss, epoch)?;
                Ok((terms, None))
            }
        }
    }

    /// Backward and Adam for every trained net; `Some(reason)` (and nothing applied) when a
    /// gradient is not finite.
    fn backward_and_step(&mut self, total: Tensor<1>, epoch: usize) -> Option<String> {
        let mut grads = total.backward();
        let rates = self.learning_rates(epoch);
        let nets = &mut self.nets;
        let depth_grads = trained_grads(&mut grads, nets.depth.as_ref());
        let ego_grads = trained_grads(&mut grads, nets.egomotion.as_ref());
        let plane_grads = trained_grads(&mut grads, nets.plane.as_ref());
        let sums = [
            (
                "depth",
                slot_grad_sum(nets.depth.as_ref(), depth_grads.as_ref()),
            ),
            (
                "egomotion",
                slot_grad_sum(nets.egomotion.as_ref(), ego_grads.as_ref()),
            ),
            (
                "plane",
                slot_grad_sum(nets.plane.as_ref(), plane_grads.as_ref()),
            ),
        ];
        for (name, sum) in sums {
            if let Some(sum) = sum
                && !sum.is_finite()
            {
                return Some(format!("{name} gradient sum = {sum}"));
            }
        }
        step_slot(&mut nets.depth, depth_grads, rates.depth);
        step_slot(&mut nets.egomotion, ego_grads, rates.egomotion);
        step_slot(&mut nets.plane, plane_grads, rates.plane);
        None
    }

    /// The learning rates of `epoch`.
    fn learning_rates(&self, epoch: usize) -> LearningRates {
        let o = &self.config.optim;
        let factor = self.config.lr_factor(self.info.stage, epoch);
        LearningRates {
            depth: o.lr_depth * factor,
            egomotion: o.lr_egomotion * factor,
            plane: o.lr_plane * self.config.plane_lr_factor(epoch),
        }
    }

    /// The validation scores over the validation split, nets in eval mode on the plain
    /// device.
    fn validate(&self, epoch: usize) -> Result<ValidationScores, TrainError> {
        let Some(loader) = &self.validation else {
            return Ok(ValidationScores::default());
        };
        let device = self.device.clone().inner();
        let limit = match self.config.schedule.validation_batches {
            0 => usize::MAX,
            n => n,
        };
        let (mut loss_sum, mut scale_sum, mut n, mut n_scale) = (0.0, 0.0, 0usize, 0usize);
        let (mut reconstruction_sum, mut n_reconstruction) = (0.0, 0usize);
        for batch in loader.epoch(0).take(limit) {
            let batch = batch?;
            if batch.len == 0 {
                continue;
            }
            let batch = TrainBatch::from_batch(&batch, &device);
            let (terms, plane) = self.objective(&batch, epoch, false)?;
            let reconstruction = terms
                .get(LossTerm::Reconstruction)
                .map(|t| t.into_scalar::<f32>());
            let value =
                validation_value(self.info.stage, reconstruction, &terms, &self.config.loss);
            if value.is_finite() {
                loss_sum += f64::from(value);
                n += 1;
            }
            if let Some(r) = reconstruction.filter(|r| r.is_finite()) {
                reconstruction_sum += f64::from(r);
                n_reconstruction += 1;
            }
            if let Some(s) = plane.as_ref().and_then(mean_scale) {
                scale_sum += s;
                n_scale += 1;
            }
        }
        let mean = |sum: f64, count: usize| (count > 0).then(|| sum / count as f64);
        Ok(ValidationScores {
            value: mean(loss_sum, n),
            reconstruction: mean(reconstruction_sum, n_reconstruction),
            scale_mean: mean(scale_sum, n_scale),
        })
    }

    /// Writes the newest checkpoint (nets, optimiser states, progress).
    fn checkpoint(&self) -> Result<(), TrainError> {
        self.write_nets(
            &iteration_checkpoint_name(self.progress.iteration),
            true,
            true,
        )
        .map(|_| ())
    }

    /// Writes every net of the run into `checkpoints/NAME`, with optimiser states when
    /// `with_optim`, and moves the `latest` pointer when `latest`.
    fn write_nets(
        &self,
        name: &str,
        latest: bool,
        with_optim: bool,
    ) -> Result<PathBuf, TrainError> {
        let nets = &self.nets;
        let config = &self.config;
        let progress = self.progress;
        self.run.write_checkpoint(name, latest, |dir| {
            save_slot(dir, &config.depth_net(), nets.depth.as_ref(), with_optim)?;
            save_slot(
                dir,
                &config.egomotion_net(),
                nets.egomotion.as_ref(),
                with_optim,
            )?;
            save_slot(dir, &config.plane_net(), nets.plane.as_ref(), with_optim)?;
            write_progress(dir, &progress)
        })
    }
}

/// The learning rates of one epoch.
struct LearningRates {
    depth: f64,
    egomotion: f64,
    plane: f64,
}

/// `Some(g)` for `g` the gradients of a trained net.
fn trained_grads<N: Module>(
    grads: &mut burn::tensor::Gradients,
    slot: Option<&Slot<N>>,
) -> Option<GradientsParams> {
    slot.filter(|s| s.optim.is_some())
        .map(|s| GradientsParams::from_module(grads, &s.net))
}

/// `Σ |g|` of a trained net's gradients, when it has both.
fn slot_grad_sum<N: Module>(
    slot: Option<&Slot<N>>,
    grads: Option<&GradientsParams>,
) -> Option<f32> {
    slot.zip(grads).and_then(|(s, g)| grad_sum(&s.net, g))
}

/// Adam on a trained net.
fn step_slot<N: Module>(slot: &mut Option<Slot<N>>, grads: Option<GradientsParams>, lr: f64) {
    if let (Some(s), Some(grads)) = (slot.as_mut(), grads)
        && let Some(optim) = s.optim.as_mut()
    {
        let net = s.net.clone();
        s.net = optim.step(lr, net, grads);
    }
}

/// `Σ |g|` over every gradient of `net` (one device read): not finite when any gradient is.
fn grad_sum<N: Module>(net: &N, grads: &GradientsParams) -> Option<f32> {
    struct Sum<'a> {
        grads: &'a GradientsParams,
        sums: Vec<Tensor<1>>,
    }
    impl ModuleVisitor for Sum<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if let Some(g) = self.grads.get::<D>(param.id) {
                self.sums.push(g.abs().sum());
            }
        }
    }
    let mut sum = Sum {
        grads,
        sums: Vec::new(),
    };
    net.visit(&mut sum);
    (!sum.sums.is_empty()).then(|| Tensor::cat(sum.sums, 0).sum().into_scalar())
}

/// The mean scale factor over the valid planes of a batch.
fn mean_scale(plane: &GroundPlane) -> Option<f64> {
    let scale: Vec<f32> = plane.scale.clone().into_data().try_into_vec().ok()?;
    let valid = plane.valid_flags();
    let kept: Vec<f64> = scale
        .iter()
        .zip(&valid)
        .filter(|(_, v)| **v)
        .map(|(s, _)| f64::from(*s))
        .collect();
    (!kept.is_empty()).then(|| kept.iter().sum::<f64>() / kept.len() as f64)
}

/// [`initial_nets`] with the device's generator seeded from the config first
/// ([`with_seeded`]), so two runs started at once in one process (tests, a sweep) each get the
/// weights of their own seed.
fn seeded_initial_nets(options: &TrainOptions, device: &Device) -> Result<Nets, TrainError> {
    with_seeded(device, options.config.seed, || {
        let nets = initial_nets(options, device)?;
        // burn initialises parameters lazily, at their first use: draw them all now, under
        // the lock, or another run's draws could interleave with this run's first forward.
        if let Some(s) = &nets.depth {
            materialize(&s.net);
        }
        if let Some(s) = &nets.egomotion {
            materialize(&s.net);
        }
        if let Some(s) = &nets.plane {
            materialize(&s.net);
        }
        Ok(nets)
    })
}

/// Runs every lazy parameter initialiser of `net`.
fn materialize<N: Module>(net: &N) {
    struct Touch;
    impl ModuleVisitor for Touch {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let _ = param.val();
        }
    }
    net.visit(&mut Touch);
}

/// The nets of a new run: fresh ones for what it trains, the start run's for the rest.
fn initial_nets(options: &TrainOptions, device: &Device) -> Result<Nets, TrainError> {
    let config = &options.config;
    let adam = adam(config);
    let init_dir = || -> Result<(RunInfo, PathBuf), TrainError> {
        let path = options.init.as_ref().ok_or_else(|| TrainError::BadValue {
            what: "--init",
            value: "missing".into(),
            expected: "the run this stage starts from",
        })?;
        let run = RunDir::new(path);
        let (info, init_config) = run.open()?;
        same_model(path, &init_config, config)?;
        Ok((info, run.weights_dir()?))
    };
    let need_depth_run = |info: &RunInfo, path: &Path| {
        if info.stage == Stage::Plane {
            Err(TrainError::BadRun {
                path: path.to_path_buf(),
                message: format!(
                    "is a `{}` run; --init needs a `depth-pose` or `scaled` run",
                    info.stage.name()
                ),
            })
        } else {
            Ok(())
        }
    };
    match options.stage {
        Stage::DepthPose => {
            if options.init.is_some() || options.plane.is_some() {
                return Err(TrainError::BadValue {
                    what: "--init/--plane",
                    value: "given".into(),
                    expected: "none for depth-pose (stage 1 starts from fresh weights)",
                });
            }
            Ok(Nets {
                depth: Some(trained_slot(config.depth_net().init(device)?, &adam)),
                egomotion: Some(trained_slot(config.egomotion_net().init(device)?, &adam)),
                plane: None,
            })
        }
        Stage::Plane => {
            let (info, dir) = init_dir()?;
            need_depth_run(&info, options.init.as_deref().unwrap_or(Path::new("")))?;
            let depth = load_net::<DepthNet>(&dir, &config.depth_net(), device)?;
            Ok(Nets {
                depth: Some(Slot {
                    net: depth,
                    optim: None,
                }),
                egomotion: None,
                plane: Some(trained_slot(config.plane_net().init(device)?, &adam)),
            })
        }
        Stage::Scaled => {
            let init_path = options.init.clone().unwrap_or_default();
            let (info, dir) = init_dir()?;
            need_depth_run(&info, &init_path)?;
            let depth = load_net::<DepthNet>(&dir, &config.depth_net(), device)?;
            let ego = load_net::<EgomotionNet>(&dir, &config.egomotion_net(), device)?;
            let plane_dir = match &options.plane {
                Some(path) => {
                    let run = RunDir::new(path);
                    let (plane_info, plane_config) = run.open()?;
                    same_model(path, &plane_config, config)?;
                    if plane_info.stage == Stage::DepthPose {
                        return Err(TrainError::BadRun {
                            path: path.clone(),
                            message:
                                "is a `depth-pose` run; --plane needs a `plane` or `scaled` run"
                                    .into(),
                        });
                    }
                    run.weights_dir()?
                }
                None => dir.clone(),
            };
            let plane = if options.scale_losses.needs_plane()
                || checkpoint_paths::<PlaneNet>(&plane_dir).1.is_file()
            {
                if !checkpoint_paths::<PlaneNet>(&plane_dir).1.is_file() {
                    return Err(TrainError::BadRun {
                        path: plane_dir,
                        message: "holds no plane net: give --plane RUN (a `plane` run)".into(),
                    });
                }
                Some(Slot {
                    net: load_net::<PlaneNet>(&plane_dir, &config.plane_net(), device)?,
                    optim: None,
                })
            } else {
                None
            };
            Ok(Nets {
                depth: Some(trained_slot(depth, &adam)),
                egomotion: Some(trained_slot(ego, &adam)),
                plane,
            })
        }
    }
}

/// Checks that the run at `path`, whose config is `start`, trained its nets under the same
/// model settings as this run's `config` (`ModelConfig::first_difference`): loading its
/// weights under another depth range or output scale would give silently wrong depth.
fn same_model(path: &Path, start: &TrainConfig, config: &TrainConfig) -> Result<(), TrainError> {
    match start.model.first_difference(&config.model) {
        None => Ok(()),
        Some((key, theirs, ours)) => Err(TrainError::BadRun {
            path: path.to_path_buf(),
            message: format!(
                "was trained with {key} = {theirs}, this run's config has {ours}: a stage \
                 that starts from a run needs its model settings (give the same preset or \
                 config)"
            ),
        }),
    }
}

/// Writes a slot's net (and its optimiser state when `with_optim` and it trains) into `dir`.
fn save_slot<N: Checkpointed>(
    dir: &Path,
    config: &N::Config,
    slot: Option<&Slot<N>>,
    with_optim: bool,
) -> Result<(), TrainError> {
    match slot {
        Some(s) => save_net(dir, config, &s.net, s.optim.as_ref().filter(|_| with_optim)),
        None => Ok(()),
    }
}

/// A net that trains, with a fresh optimiser.
fn trained_slot<N>(net: N, adam: &FusedAdamConfig) -> Slot<N> {
    Slot {
        net,
        optim: Some(adam.init()),
    }
}

/// The nets (and optimiser states) of a checkpoint, for resuming; a net the stage needs and
/// the checkpoint lacks is an error naming the folder.
fn checkpoint_nets(
    dir: &Path,
    stage: Stage,
    config: &TrainConfig,
    device: &Device,
) -> Result<Nets, TrainError> {
    let adam = adam(config);
    let trains_depth = stage != Stage::Plane;
    Ok(Nets {
        depth: load_slot(dir, &config.depth_net(), trains_depth, true, &adam, device)?,
        egomotion: load_slot(
            dir,
            &config.egomotion_net(),
            true,
            stage != Stage::Plane,
            &adam,
            device,
        )?,
        plane: load_slot(
            dir,
            &config.plane_net(),
            stage == Stage::Plane,
            stage == Stage::Plane,
            &adam,
            device,
        )?,
    })
}

/// One net of a checkpoint (with its optimiser state when it `trains`); `None` when the
/// checkpoint has none and it is not `required`.
fn load_slot<N: Checkpointed>(
    dir: &Path,
    config: &N::Config,
    trains: bool,
    required: bool,
    adam: &FusedAdamConfig,
    device: &Device,
) -> Result<Option<Slot<N>>, TrainError> {
    if !checkpoint_paths::<N>(dir).1.is_file() {
        if required {
            return Err(TrainError::BadRun {
                path: dir.to_path_buf(),
                message: format!("checkpoint without the {} net this stage needs", N::NAME),
            });
        }
        return Ok(None);
    }
    let net = load_net::<N>(dir, config, device)?;
    let optim = if trains {
        Some(load_optim::<N>(dir, adam.init())?)
    } else {
        None
    };
    Ok(Some(Slot { net, optim }))
}

/// Adam as the config sets it.
fn adam(config: &TrainConfig) -> FusedAdamConfig {
    FusedAdamConfig::new()
        .with_beta_1(config.optim.beta_1)
        .with_beta_2(config.optim.beta_2)
        .with_epsilon(config.optim.epsilon)
}
