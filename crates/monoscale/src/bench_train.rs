//! `monoscale bench train`: one full stage-3 training iteration (a loader batch in; depth on
//! the 3 frames, egomotion on the 4 pairs, SE(3) exp, warp, SSIM, every loss term, the frozen
//! plane net's mask and the plane fit, the depth- and translation-scaling losses, backward,
//! Adam for depth and egomotion) timed as a whole, against `bench/torch_train_step.py` doing
//! the same iteration in PyTorch in the same invocation.
//!
//! Rounds alternate monoscale and PyTorch (as in `monoscale bench nets`): each round times one
//! warm-up step and `--iters` steps and keeps the fastest, so the headline `train_step_s` is
//! the minimum over all timed steps of all rounds. The step excludes waiting for the loader
//! and copying its batch into tensors (PyTorch's input preparation is excluded too); the wait
//! is reported apart. A separate instrumented pass runs the same objective with a phase clock
//! (`depth_pose_objective_timed`, which waits for each phase's results before it reports the
//! phase's end) to split the time into nets, warp + losses, plane fit, backward and
//! optimiser.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, bail};
use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::Device;
use clap::Args;
use monoscale_data::loader::{Batch, EpochIter, FlowMode, Loader, LoaderConfig};
use monoscale_data::synth::{DatasetOptions, WorldConfig, write_dataset};
use monoscale_learn::device::DeviceSpec;
use monoscale_learn::nets::{DepthNet, EgomotionNet, PlaneNet, trainable_param_count};
use monoscale_learn::train::{
    DataSource, PhaseClock, ScaleLosses, Stage, StepPhase, TrainBatch, TrainConfig,
    depth_pose_objective_timed,
};
use monoscale_ops::optim::FusedAdamConfig;
use serde_json::{Value, json};

use crate::bench::{cpu_model, load_average};

/// The epoch the iteration is timed in: the second, where the scale terms count (stage 3's
/// `scale_start_epoch`).
const EPOCH: usize = 1;

/// Options of `monoscale bench train`.
#[derive(Debug, Args)]
pub struct TrainBenchArgs {
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
    /// Compute device: cpu, cuda:N or wgpu (GPU devices need the matching cargo feature; the
    /// phase split assumes an eagerly executing device such as the CPU).
    #[arg(long, default_value = "cpu")]
    device: String,
    /// Image height (pixels; a multiple of 32).
    #[arg(long, default_value_t = 192)]
    height: usize,
    /// Image width (pixels; a multiple of 32).
    #[arg(long, default_value_t = 640)]
    width: usize,
    /// Samples per batch (the reference trains with 6).
    #[arg(long, default_value_t = 6)]
    batch: usize,
    /// Width multiplier of the encoders and the egomotion net (1: the paper's nets).
    #[arg(long, default_value_t = 1.0)]
    width_multiplier: f64,
    /// Timed iterations per round (the fastest is kept; one warm-up iteration precedes them),
    /// and as many instrumented iterations for the split.
    #[arg(long, default_value_t = 2)]
    iters: usize,
    /// Rounds, each timing monoscale and then PyTorch.
    #[arg(long, default_value_t = 2)]
    rounds: usize,
    /// Training data, `synthetic:DIR` (default: a small synthetic world rendered into a
    /// temporary folder at the benchmark's size).
    #[arg(long)]
    data: Option<String>,
    /// Python interpreter with torch for the comparison ("none" skips it).
    #[arg(long, default_value = "python3")]
    python: String,
    /// The PyTorch twin script.
    #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/../../bench/torch_train_step.py"))]
    torch_script: PathBuf,
    /// torch.set_num_threads for the PyTorch run.
    #[arg(long, default_value_t = 2)]
    torch_threads: usize,
}

/// Runs `monoscale bench train`.
pub fn run(args: &TrainBenchArgs) -> anyhow::Result<()> {
    if args.batch == 0 || args.iters == 0 || args.rounds == 0 {
        bail!("--batch, --iters and --rounds must be at least 1");
    }
    let spec: DeviceSpec = args.device.parse()?;
    let device = spec.device()?;
    let config = bench_config(args)?;
    // The world lives as long as the loader reads it.
    let (source, _world) = data_source(args)?;
    let mut batches = Batches::open(&source, &config, args.batch)?;
    let mut step = Step::new(&config, &device)?;
    let mut ours = Timings::default();
    let mut torch: Result<Option<Value>, String> = Ok(None);
    for _ in 0..args.rounds {
        step.round(&mut batches, args.iters, &mut ours)?;
        if let Ok(best) = &torch {
            torch = match run_torch(args) {
                Ok(report) => {
                    check_params(&report, step.params)?;
                    Ok(Some(faster_report(best.clone(), report)?))
                }
                Err(why) => Err(why),
            };
        }
    }
    let torch = torch.and_then(|t| t.ok_or_else(|| "no round ran".to_string()));
    let report = report(args, &spec, &step, &ours, &torch)?;
    if args.json {
        println!("{report}");
    } else {
        print_table(&report);
    }
    Ok(())
}

/// The kitti preset (the paper's settings) at the benchmark's size, batch and widths, without
/// depth-weighted reconstruction and with the paper's plain plane fit: the PyTorch twin's step
/// has no such weighting and no robust refits.
fn bench_config(args: &TrainBenchArgs) -> anyhow::Result<TrainConfig> {
    let mut config = TrainConfig::preset("kitti")?;
    config.loss.depth_weighted_reconstruction = false;
    config.loss.plane_fit_cauchy_scale = Some(0.0);
    config.model.height = args.height;
    config.model.width = args.width;
    config.model.encoder_width_multiplier = args.width_multiplier;
    config.model.egomotion_width_multiplier = args.width_multiplier;
    config.data.batch_size = args.batch;
    config
        .validate()
        .map_err(|e| anyhow::anyhow!("benchmark settings: {e}"))?;
    Ok(config)
}

/// The data source, and the temporary folder holding a rendered world when none was given.
fn data_source(args: &TrainBenchArgs) -> anyhow::Result<(DataSource, Option<tempfile::TempDir>)> {
    if let Some(text) = &args.data {
        return Ok((DataSource::parse(text)?, None));
    }
    let dir = tempfile::Builder::new()
        .prefix("monoscale-bench-train-")
        .tempdir()
        .context("temporary folder for the synthetic world")?;
    let (height, width) = (u32::try_from(args.height)?, u32::try_from(args.width)?);
    // Three batches of full samples (each needs a frame either side).
    let options = DatasetOptions {
        out_dir: dir.path().to_path_buf(),
        world: WorldConfig {
            width,
            height,
            frames: 3 * args.batch + 2,
            ..WorldConfig::default()
        },
        sequences: 1,
        seed: 0,
        force: false,
    };
    write_dataset(&options, &|| {}).context("rendering the synthetic world")?;
    Ok((DataSource::Synthetic(dir.path().to_path_buf()), Some(dir)))
}

/// Full loader batches, epoch after epoch, with the time spent waiting for each.
struct Batches {
    loader: Loader,
    epoch: u64,
    iter: EpochIter,
    size: usize,
}

impl Batches {
    /// A training loader over `source`'s training split, as stage 3 builds it.
    fn open(source: &DataSource, config: &TrainConfig, size: usize) -> anyhow::Result<Self> {
        let opened = source.open(
            config.model.height,
            config.model.width,
            None,
            config.data.skip_bad_frames,
        )?;
        let loader = Loader::new(
            opened.train,
            LoaderConfig {
                batch_size: size,
                workers: config.data.workers,
                prefetch_batches: config.data.prefetch_batches,
                seed: config.seed,
                shuffle: config.data.shuffle,
                augment: config.data.augment,
                flow_mode: FlowMode::ForwardAndInverse,
                flow: config.data.flow,
                skip_bad_frames: config.data.skip_bad_frames,
                stereo: false,
                max_frame_stride: config.data.max_frame_stride,
            },
        )?;
        if loader.len() < size {
            bail!(
                "the training split has {} samples, fewer than one batch of {size}",
                loader.len()
            );
        }
        let iter = loader.epoch(0);
        Ok(Self {
            loader,
            epoch: 0,
            iter,
            size,
        })
    }

    /// The next batch of exactly `size` samples (a short one at an epoch's end is skipped;
    /// its time counts as waiting) and the seconds spent waiting for it.
    fn next(&mut self) -> anyhow::Result<(Batch, f64)> {
        let started = Instant::now();
        loop {
            match self.iter.next() {
                Some(batch) => {
                    let batch = batch?;
                    if batch.len == self.size {
                        return Ok((batch, started.elapsed().as_secs_f64()));
                    }
                }
                None => {
                    self.epoch += 1;
                    self.iter = self.loader.epoch(self.epoch);
                }
            }
        }
    }
}

/// The phases of monoscale's step.
#[derive(Debug, Clone, Copy)]
enum Phase {
    Nets,
    WarpLosses,
    PlaneFit,
    Backward,
    Optimizer,
}

/// Seconds per phase of one instrumented iteration.
#[derive(Debug, Clone, Copy, Default)]
struct Split([f64; 5]);

impl Split {
    fn total(&self) -> f64 {
        self.0.iter().sum()
    }
}

/// Wall-clock laps charged to phases.
struct Laps {
    split: Split,
    mark: Instant,
}

impl Laps {
    fn start() -> Self {
        Self {
            split: Split::default(),
            mark: Instant::now(),
        }
    }

    /// Charges the time since the last lap to `phase`.
    fn lap(&mut self, phase: Phase) {
        let now = Instant::now();
        self.split.0[phase as usize] += (now - self.mark).as_secs_f64();
        self.mark = now;
    }
}

impl PhaseClock for Laps {
    fn phase_done(&mut self, phase: StepPhase) {
        self.lap(match phase {
            StepPhase::Nets | StepPhase::PlaneNet => Phase::Nets,
            StepPhase::WarpLosses | StepPhase::ScaleLosses => Phase::WarpLosses,
            StepPhase::PlaneFit => Phase::PlaneFit,
        });
    }
}

/// What monoscale measured over all rounds.
#[derive(Debug, Default)]
struct Timings {
    /// Fastest full step, seconds.
    step_s: Option<f64>,
    /// The instrumented iteration with the smallest total.
    split: Option<Split>,
    /// Loader waits of the timed steps, seconds.
    waits_s: Vec<f64>,
    /// Times of the timed steps, seconds.
    steps_s: Vec<f64>,
    /// Batch-to-tensor copies of the timed steps, seconds.
    copies_s: Vec<f64>,
}

/// Trainable parameters of the nets, as the PyTorch twin must report them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct ParamCounts {
    depth: usize,
    egomotion: usize,
    plane: usize,
}

/// The nets, their Adam and the settings of one stage-3 iteration.
struct Step {
    nets: Option<(DepthNet, EgomotionNet)>,
    plane: PlaneNet,
    depth_optim: ModuleOptimizer,
    ego_optim: ModuleOptimizer,
    config: TrainConfig,
    device: Device,
    params: ParamCounts,
}

impl Step {
    /// Fresh depth and egomotion nets on `device` with gradients, and a frozen plane net.
    fn new(config: &TrainConfig, device: &Device) -> anyhow::Result<Self> {
        let train_device = device.clone().autodiff();
        train_device.seed(config.seed);
        let depth = config.depth_net().init(&train_device)?;
        let ego = config.egomotion_net().init(&train_device)?;
        let plane = config.plane_net().init(&train_device)?.valid();
        let params = ParamCounts {
            depth: trainable_param_count(&depth),
            egomotion: trainable_param_count(&ego),
            plane: trainable_param_count(&plane),
        };
        let adam = FusedAdamConfig::new()
            .with_beta_1(config.optim.beta_1)
            .with_beta_2(config.optim.beta_2)
            .with_epsilon(config.optim.epsilon);
        Ok(Self {
            nets: Some((depth, ego)),
            plane,
            depth_optim: adam.init(),
            ego_optim: adam.init(),
            config: config.clone(),
            device: train_device,
            params,
        })
    }

    /// One round: a warm-up step, then `iters` times a timed step and an instrumented one.
    fn round(
        &mut self,
        batches: &mut Batches,
        iters: usize,
        timings: &mut Timings,
    ) -> anyhow::Result<()> {
        let (batch, _) = batches.next()?;
        self.full(&TrainBatch::from_batch(&batch, &self.device))?;
        for _ in 0..iters {
            let (batch, wait_s) = batches.next()?;
            let copied = Instant::now();
            let batch = TrainBatch::from_batch(&batch, &self.device);
            timings.copies_s.push(copied.elapsed().as_secs_f64());
            let started = Instant::now();
            self.full(&batch)?;
            let step_s = started.elapsed().as_secs_f64();
            timings.step_s = Some(timings.step_s.map_or(step_s, |s| s.min(step_s)));
            timings.steps_s.push(step_s);
            timings.waits_s.push(wait_s);
            // Right after, so that both passes meet the same load on a shared machine.
            let (batch, _) = batches.next()?;
            let split = self.instrumented(&TrainBatch::from_batch(&batch, &self.device))?;
            if timings.split.is_none_or(|s| split.total() < s.total()) {
                timings.split = Some(split);
            }
        }
        Ok(())
    }

    fn learning_rates(&self) -> (f64, f64) {
        let factor = self.config.lr_factor(Stage::Scaled, EPOCH);
        (
            self.config.optim.lr_depth * factor,
            self.config.optim.lr_egomotion * factor,
        )
    }

    /// The un-instrumented iteration, as the trainer runs it: objective, the loss read back
    /// (the trainer's finiteness check), backward, Adam.
    fn full(&mut self, batch: &TrainBatch) -> anyhow::Result<()> {
        self.step(batch, None)
    }

    /// The same iteration with a lap after each phase (the objective's phases, then
    /// backward and Adam).
    fn instrumented(&mut self, batch: &TrainBatch) -> anyhow::Result<Split> {
        let mut laps = Laps::start();
        self.step(batch, Some(&mut laps))?;
        Ok(laps.split)
    }

    /// One iteration; with `laps`, the time of each phase is charged to it.
    fn step(&mut self, batch: &TrainBatch, mut laps: Option<&mut Laps>) -> anyhow::Result<()> {
        let (depth, ego) = self.nets.take().context("nets lost by a failed step")?;
        let out = depth_pose_objective_timed(
            &depth,
            &ego,
            Some(&self.plane),
            batch,
            &self.config.loss,
            ScaleLosses::PAPER,
            EPOCH,
            laps.as_deref_mut().map(|l| l as &mut dyn PhaseClock),
        )?;
        let total = out.terms.total;
        check_finite(total.clone().into_scalar())?;
        let mut lap = |phase| {
            if let Some(l) = laps.as_deref_mut() {
                l.lap(phase);
            }
        };
        lap(Phase::WarpLosses); // the total read back
        let mut grads = total.backward();
        lap(Phase::Backward);
        let depth_grads = GradientsParams::from_module(&mut grads, &depth);
        let ego_grads = GradientsParams::from_module(&mut grads, &ego);
        let (lr_depth, lr_ego) = self.learning_rates();
        let depth = self.depth_optim.step(lr_depth, depth, depth_grads);
        let ego = self.ego_optim.step(lr_ego, ego, ego_grads);
        ego.pose.weight.val().into_data(); // waits for the update
        lap(Phase::Optimizer);
        self.nets = Some((depth, ego));
        Ok(())
    }
}

fn check_finite(loss: f32) -> anyhow::Result<()> {
    if loss.is_finite() {
        Ok(())
    } else {
        bail!("the training step produced a non-finite loss {loss}")
    }
}

/// Runs the PyTorch twin; `Err` carries why it was skipped.
fn run_torch(args: &TrainBenchArgs) -> Result<Value, String> {
    crate::bench::run_python_twin(
        &args.python,
        &args.torch_script,
        &[
            ("--threads", args.torch_threads.to_string()),
            ("--height", args.height.to_string()),
            ("--width", args.width.to_string()),
            ("--batch", args.batch.to_string()),
            ("--width-multiplier", args.width_multiplier.to_string()),
            ("--iters", args.iters.to_string()),
        ],
        &[],
    )
}

/// Refuses the comparison when the twin's nets are not monoscale's.
fn check_params(report: &Value, ours: ParamCounts) -> anyhow::Result<()> {
    let count = |key: &str| report[key].as_u64().map_or(0, |n| n as usize);
    let theirs = ParamCounts {
        depth: count("depth_params"),
        egomotion: count("egomotion_params"),
        plane: count("plane_params"),
    };
    if theirs != ours {
        bail!(
            "the PyTorch twin is not the same architecture: parameters {theirs:?}, monoscale {ours:?}"
        );
    }
    Ok(())
}

/// The twin's latest report with the fastest `train_step_s` of all rounds.
fn faster_report(best: Option<Value>, mut latest: Value) -> anyhow::Result<Value> {
    let time = |report: &Value| {
        report["train_step_s"]
            .as_f64()
            .with_context(|| format!("torch_train_step.py printed no `train_step_s`: {report}"))
    };
    let mut fastest = time(&latest)?;
    if let Some(best) = best {
        fastest = fastest.min(time(&best)?);
    }
    latest["train_step_s"] = json!(fastest);
    Ok(latest)
}

fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len().max(1) as f64
}

/// The JSON report.
fn report(
    args: &TrainBenchArgs,
    spec: &DeviceSpec,
    step: &Step,
    ours: &Timings,
    torch: &Result<Value, String>,
) -> anyhow::Result<Value> {
    let step_s = ours.step_s.context("no timed step ran")?;
    let split = ours.split.context("no instrumented step ran")?;
    let [nets, warp_losses, plane_fit, backward, optimizer] = split.0;
    let loader_wait = mean(&ours.waits_s);
    let waited: f64 = ours.waits_s.iter().sum();
    let worked: f64 = ours.steps_s.iter().sum();
    let torch_step_s = torch.as_ref().ok().and_then(|t| t["train_step_s"].as_f64());
    let source = args.data.clone().unwrap_or_else(|| {
        format!(
            "a synthetic world rendered into a temporary folder (1 sequence, {} frames)",
            3 * args.batch + 2
        )
    });
    Ok(json!({
        "bench": "train",
        "iteration": "stage 3: loader batch; depth on 3 frames, egomotion on 4 pairs, SE(3) exp, \
                      warp, SSIM + L1 with per-pixel minimum and auto-mask, inverse \
                      reconstruction, smoothness, depth and pose consistency, frozen plane net \
                      and plane fit, depth- and translation-scaling losses, backward, Adam \
                      (depth, egomotion)",
        "device": spec.to_string(),
        "cpu_model": cpu_model(),
        "threads": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        "torch_threads": args.torch_threads,
        "load_average": load_average(),
        "size": [args.height, args.width],
        "batch": args.batch,
        "width_multiplier": args.width_multiplier,
        "data": source,
        "rounds": args.rounds,
        "iters": args.iters,
        "statistic": "train_step_s: minimum over the timed steps (after one warm-up per round) \
                      of all rounds, excluding the loader wait and the batch copy; split_s: the \
                      instrumented step with the smallest total; loader_wait: mean wait per \
                      timed step",
        "train_step_s": step_s,
        "torch_train_step_s": torch_step_s,
        "train_step_ratio_vs_torch": torch_step_s.map(|t| t / step_s),
        "split_s": {
            "nets": nets,
            "warp_losses": warp_losses,
            "plane_fit": plane_fit,
            "backward": backward,
            "optimizer": optimizer,
            "loader_wait": loader_wait,
        },
        "instrumented_step_s": split.total(),
        "batch_to_tensors_s": mean(&ours.copies_s),
        "loader_wait_fraction": waited / (waited + worked).max(1e-12),
        "depth_params": step.params.depth,
        "egomotion_params": step.params.egomotion,
        "plane_params": step.params.plane,
        "torch": torch.as_ref().ok(),
        "torch_skipped": torch.as_ref().err(),
    }))
}

fn print_table(report: &Value) {
    let f = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
    println!(
        "monoscale bench train on {} ({}, {} threads), {}x{}, batch {}",
        report["device"],
        report["cpu_model"].as_str().unwrap_or("?"),
        report["threads"],
        report["size"][0],
        report["size"][1],
        report["batch"]
    );
    let step = f(&report["train_step_s"]);
    match report["torch_train_step_s"].as_f64() {
        Some(t) => println!(
            "{:<28} {step:>9.3} s   torch {t:>9.3} s   ratio {:>5.2}",
            "stage-3 training step",
            t / step
        ),
        None => println!("{:<28} {step:>9.3} s", "stage-3 training step"),
    }
    let split = &report["split_s"];
    for key in [
        "nets",
        "warp_losses",
        "plane_fit",
        "backward",
        "optimizer",
        "loader_wait",
    ] {
        println!("  {key:<26} {:>9.3} s", f(&split[key]));
    }
    println!(
        "  loader wait fraction       {:>9.1} %",
        100.0 * f(&report["loader_wait_fraction"])
    );
    if let Some(why) = report["torch_skipped"].as_str() {
        println!("PyTorch comparison skipped: {why}");
    }
}
