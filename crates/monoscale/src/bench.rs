//! `monoscale bench nets`: times depth + egomotion inference (batch 1) and one nets-only
//! training step (forward + backward + Adam on a 3-frame sample: depth on the 3 frames,
//! egomotion on the 2 forward and 2 inverse pairs, with a placeholder loss instead of the warp,
//! the loss terms and the plane fit; `monoscale bench train` times the full iteration) with
//! burn, then runs `bench/torch_nets.py` (the same architectures in PyTorch, CPU) in the same
//! invocation when a Python with torch is available, and the same nets exported to ONNX in
//! ONNX Runtime and OpenVINO (`bench_peers`), and prints the ratios (peer time / monoscale
//! time: > 1 means faster). The sides take turns for `--rounds` rounds and each reports the
//! minimum over all its timed runs after a warm-up (the machine may be shared; the least
//! disturbed run is the one to compare), and the peers' parameter counts must equal
//! monoscale's, or the comparison is refused.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, bail};
use burn::optim::GradientsParams;
use burn::tensor::{Device, Distribution, Tensor};
use clap::{Args, Subcommand};
use monoscale_learn::device::DeviceSpec;
use monoscale_learn::nets::{
    DepthNet, DepthNetConfig, EgomotionNet, EgomotionNetConfig, ResNet18EncoderConfig,
    load_imagenet_weights, trainable_param_count,
};
use monoscale_ops::optim::FusedAdamConfig;
use serde_json::{Value, json};

use crate::bench_isa::IsaLimit;
use crate::bench_peers::OnnxPeers;

/// What to benchmark.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// The depth and egomotion nets against PyTorch on the same machine (inference, and a
    /// nets-only training step with a placeholder loss).
    Nets(NetsBenchArgs),
    /// Frames per second of `monoscale infer` end to end at 192x640, and of the nets alone.
    Infer(crate::bench_infer::InferBenchArgs),
    /// One full stage-3 training iteration (loader batch, nets, warp, every loss term, plane
    /// fit, backward, Adam) against PyTorch doing the same iteration.
    Train(crate::bench_train::TrainBenchArgs),
}

/// Options of `monoscale bench nets`.
#[derive(Debug, Args)]
pub struct NetsBenchArgs {
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
    /// Compute device: cpu, cuda:N or wgpu (GPU devices need the matching cargo feature).
    #[arg(long, default_value = "cpu")]
    device: String,
    /// Inference image height (pixels).
    #[arg(long, default_value_t = 192)]
    height: usize,
    /// Inference image width (pixels).
    #[arg(long, default_value_t = 640)]
    width: usize,
    /// Training-step image height (pixels).
    #[arg(long, default_value_t = 192)]
    train_height: usize,
    /// Training-step image width (pixels).
    #[arg(long, default_value_t = 640)]
    train_width: usize,
    /// Timed inference repetitions (the minimum is reported; one warm-up run precedes them).
    #[arg(long, default_value_t = 5)]
    infer_iters: usize,
    /// Timed nets-only training-step repetitions (minimum; one warm-up step precedes them).
    #[arg(long, default_value_t = 3)]
    train_iters: usize,
    /// Python interpreter with torch for the comparison ("none" skips it).
    #[arg(long, default_value = "python3")]
    python: String,
    /// The PyTorch twin script.
    #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/../../bench/torch_nets.py"))]
    torch_script: PathBuf,
    /// Rounds, each timing monoscale and then PyTorch (the fastest time of each is kept).
    #[arg(long, default_value_t = 2)]
    rounds: usize,
    /// torch.set_num_threads for the PyTorch run.
    #[arg(long, default_value_t = 2)]
    torch_threads: usize,
    /// ONNX runtimes to time the same nets in, exported by monoscale (comma-separated:
    /// onnxruntime, openvino; "none" skips them). Each needs its Python package under
    /// --python; one that is absent is skipped with the reason.
    #[arg(long, default_value = "onnxruntime,openvino")]
    peers: String,
    /// The script that times the exported nets in the ONNX runtimes.
    #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/../../bench/onnx_infer.py"))]
    peer_script: PathBuf,
    /// The widest instruction set both sides may use: `widest` (each its own best) or
    /// `avx2`, which holds PyTorch to AVX2 (ATEN_CPU_CAPABILITY, ONEDNN_MAX_CPU_ISA,
    /// MKL_ENABLE_INSTRUCTIONS; its report is checked) and needs a monoscale built without
    /// AVX-512 (`cargo build --release -p monoscale --no-default-features`); the ONNX
    /// runtimes have no such switch and are skipped.
    #[arg(long, value_enum, default_value_t = IsaLimit::Widest)]
    isa: IsaLimit,
    /// Load ImageNet weights (torchvision resnet18, .pth or .safetensors) into the depth
    /// encoder before timing (checks the import; timings do not depend on the values).
    #[arg(long)]
    imagenet_weights: Option<PathBuf>,
}

/// Runs one benchmark.
pub fn run(command: BenchCommand) -> anyhow::Result<()> {
    match command {
        BenchCommand::Nets(args) => bench_nets(&args),
        BenchCommand::Train(args) => crate::bench_train::run(&args),
        BenchCommand::Infer(args) => crate::bench_infer::run(&args),
    }
}

/// The CPU's model name from `/proc/cpuinfo` ("unknown" where there is none), so that every
/// figure names the machine it was measured on.
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|info| {
            info.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, name)| name.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

/// The 1, 5 and 15 minute load averages from `/proc/loadavg` (a shared machine's timings
/// are read with them).
pub fn load_average() -> Option<[f64; 3]> {
    let text = std::fs::read_to_string("/proc/loadavg").ok()?;
    let mut fields = text.split_whitespace().map(|f| f.parse::<f64>().ok());
    Some([fields.next()??, fields.next()??, fields.next()??])
}

/// Seconds of the fastest of `iters` timed runs of `f`, after one warm-up run.
fn best_seconds(iters: usize, mut f: impl FnMut() -> anyhow::Result<()>) -> anyhow::Result<f64> {
    f()?; // warm-up
    let mut best = f64::INFINITY;
    for _ in 0..iters.max(1) {
        let start = Instant::now();
        f()?;
        best = best.min(start.elapsed().as_secs_f64());
    }
    Ok(best)
}

fn nets(h: usize, w: usize, device: &Device) -> anyhow::Result<(DepthNet, EgomotionNet)> {
    let encoder = ResNet18EncoderConfig::new()
        .with_image_height(h)
        .with_image_width(w);
    let depth = DepthNetConfig::new().with_encoder(encoder).init(device)?;
    let ego = EgomotionNetConfig::new()
        .with_image_height(h)
        .with_image_width(w)
        .init(device)?;
    Ok((depth, ego))
}

fn uniform(shape: [usize; 4], device: &Device) -> Tensor<4> {
    Tensor::random(shape, Distribution::Uniform(0.0, 1.0), device)
}

/// Trainable parameters of the nets timed, as the PyTorch twin reports them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct ParamCounts {
    depth: usize,
    egomotion: usize,
}

/// Seconds of depth and of egomotion inference, batch 1, and the nets' parameter counts.
fn time_inference(
    args: &NetsBenchArgs,
    device: &Device,
) -> anyhow::Result<(f64, f64, ParamCounts)> {
    let (h, w) = (args.height, args.width);
    let (mut depth, ego) = nets(h, w, device)?;
    if let Some(path) = &args.imagenet_weights {
        depth.encoder = load_imagenet_weights(depth.encoder, path)?;
    }
    let image = uniform([1, 3, h, w], device);
    let source = uniform([1, 3, h, w], device);
    let flow = Tensor::random([1, 2, h, w], Distribution::Normal(0.0, 1.0), device);
    let depth_s = best_seconds(args.infer_iters, || {
        let out = depth.forward(image.clone())?;
        out.depth_m.into_data(); // waits for the result
        Ok(())
    })?;
    // As a loaded model infers (`RunModel`): the filters standardised once, not per call.
    let weights = ego.standardized_weights();
    let ego_s = best_seconds(args.infer_iters, || {
        let pose = ego.forward_with(Some(&weights), image.clone(), source.clone(), flow.clone())?;
        pose.into_data();
        Ok(())
    })?;
    let params = ParamCounts {
        depth: trainable_param_count(&depth),
        egomotion: trainable_param_count(&ego),
    };
    Ok((depth_s, ego_s, params))
}

/// Seconds of one nets-only training step (forward + backward + Adam for both nets, with a
/// placeholder loss: no warp, loss terms or plane fit).
fn time_training(args: &NetsBenchArgs, device: &Device) -> anyhow::Result<f64> {
    let device = device.clone().autodiff();
    let (h, w) = (args.train_height, args.train_width);
    let (depth, ego) = nets(h, w, &device)?;
    let mut nets = Some((depth, ego));
    let frames = uniform([3, 3, h, w], &device); // source 0, target, source 1
    let target = frames.clone().narrow(0, 1, 1);
    let sources = Tensor::cat(
        vec![
            frames.clone().narrow(0, 0, 1),
            frames.clone().narrow(0, 2, 1),
        ],
        0,
    );
    let targets = Tensor::cat(vec![target.clone(), target], 0);
    let pair_t = Tensor::cat(vec![targets.clone(), sources.clone()], 0); // forward, inverse
    let pair_s = Tensor::cat(vec![sources, targets], 0);
    let pair_flow = Tensor::random([4, 2, h, w], Distribution::Normal(0.0, 1.0), &device);
    // The nets' Adam (PyTorch's defaults, one pass per parameter on Flex) and the paper's
    // learning rates.
    let mut depth_optim = FusedAdamConfig::new().init();
    let mut ego_optim = FusedAdamConfig::new().init();
    best_seconds(args.train_iters, || {
        let (depth, ego) = nets.take().context("nets lost by a failed step")?;
        let disparity = depth.forward(frames.clone())?.disparity;
        let pose = ego.forward(pair_t.clone(), pair_s.clone(), pair_flow.clone())?;
        let loss = disparity.mean() + pose.square().mean();
        let mut grads = loss.clone().backward();
        let depth_grads = GradientsParams::from_module(&mut grads, &depth);
        let ego_grads = GradientsParams::from_module(&mut grads, &ego);
        let depth = depth_optim.step(1e-4, depth, depth_grads);
        let ego = ego_optim.step(2e-4, ego, ego_grads);
        // Reading a weight waits for the update.
        ego.pose.weight.val().into_data();
        let value: f32 = loss.into_scalar();
        if !value.is_finite() {
            bail!("training step produced a non-finite loss {value}");
        }
        nets = Some((depth, ego));
        Ok(())
    })
}

/// Runs the PyTorch twin; `Err` carries why it was skipped.
fn run_torch(args: &NetsBenchArgs) -> Result<Value, String> {
    run_python_twin(
        &args.python,
        &args.torch_script,
        &[
            ("--threads", args.torch_threads.to_string()),
            ("--height", args.height.to_string()),
            ("--width", args.width.to_string()),
            ("--train-height", args.train_height.to_string()),
            ("--train-width", args.train_width.to_string()),
            ("--infer-iters", args.infer_iters.to_string()),
            ("--train-iters", args.train_iters.to_string()),
        ],
        args.isa.torch_env(),
    )
}

/// Runs a Python benchmark twin `script` with `options` and the environment variables `env`
/// and parses the JSON object on its last line of output; `Err` says why there is no
/// comparison (`--python none`, the interpreter missing, the script failing: its last line of
/// stderr).
pub fn run_python_twin(
    python: &str,
    script: &Path,
    options: &[(&str, String)],
    env: &[(&str, &str)],
) -> Result<Value, String> {
    if python == "none" {
        return Err("--python none".into());
    }
    let mut command = Command::new(python);
    command.arg(script).envs(env.iter().copied());
    for (flag, value) in options {
        command.args([flag, value.as_str()]);
    }
    let output = command.output().map_err(|e| format!("{python}: {e}"))?;
    if !output.status.success() {
        let stderr = String::from_utf8_lossy(&output.stderr);
        let last = stderr.lines().last().unwrap_or("").to_string();
        return Err(format!("{python} {}: {last}", script.display()));
    }
    let stdout = String::from_utf8_lossy(&output.stdout);
    let line = stdout.lines().last().unwrap_or("");
    let name = script
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into());
    serde_json::from_str(line).map_err(|e| format!("{name} printed `{line}`: {e}"))
}

/// The times of one side (monoscale or the PyTorch twin), seconds.
#[derive(Debug, Clone, Copy)]
struct Times {
    infer_depth_s: f64,
    infer_egomotion_s: f64,
    train_s: f64,
}

impl Times {
    /// Each time the smaller of the two.
    fn min(self, other: Self) -> Self {
        Self {
            infer_depth_s: self.infer_depth_s.min(other.infer_depth_s),
            infer_egomotion_s: self.infer_egomotion_s.min(other.infer_egomotion_s),
            train_s: self.train_s.min(other.train_s),
        }
    }

    fn infer_s(&self) -> f64 {
        self.infer_depth_s + self.infer_egomotion_s
    }
}

/// Reads the PyTorch twin's times and checks that its nets have monoscale's parameter counts
/// and that it ran within `isa`.
fn torch_times(report: &Value, ours: ParamCounts, isa: IsaLimit) -> anyhow::Result<Times> {
    isa.check_torch(report)?;
    let count = |key: &str| report[key].as_u64().map_or(0, |n| n as usize);
    let theirs = ParamCounts {
        depth: count("depth_params"),
        egomotion: count("egomotion_params"),
    };
    if theirs != ours {
        bail!(
            "the PyTorch twin is not the same architecture: parameters {theirs:?}, monoscale {ours:?}"
        );
    }
    let time = |key: &str| {
        report[key]
            .as_f64()
            .with_context(|| format!("torch_nets.py printed no `{key}`: {report}"))
    };
    Ok(Times {
        infer_depth_s: time("infer_depth_s")?,
        infer_egomotion_s: time("infer_egomotion_s")?,
        train_s: time("train_s")?,
    })
}

fn bench_nets(args: &NetsBenchArgs) -> anyhow::Result<()> {
    let spec: DeviceSpec = args.device.parse()?;
    let device = spec.device()?;
    let kernels = monoscale_ops::instruction_set();
    args.isa.check_monoscale(kernels)?;
    // The ONNX runtimes cannot be held to an instruction set.
    let peers_wanted =
        args.peers != "none" && args.python != "none" && args.isa == IsaLimit::Widest;
    // Rounds alternate monoscale and PyTorch so that both sides meet the same load on a
    // shared machine; each side keeps its fastest time per workload.
    let mut ours: Option<Times> = None;
    let mut torch: Result<Option<(Value, Times)>, String> = Ok(None);
    let mut params = None;
    let mut peers: Option<Result<OnnxPeers, String>> = None;
    for _ in 0..args.rounds.max(1) {
        let (infer_depth_s, infer_egomotion_s, counts) = time_inference(args, &device)?;
        let round = Times {
            infer_depth_s,
            infer_egomotion_s,
            train_s: time_training(args, &device)?,
        };
        ours = Some(ours.map_or(round, |best| best.min(round)));
        params = Some(counts);
        if let Ok(best) = &torch {
            torch = match run_torch(args) {
                Ok(report) => {
                    let times = torch_times(&report, counts, args.isa)?;
                    let times = best.as_ref().map_or(times, |(_, t)| t.min(times));
                    Ok(Some((report, times)))
                }
                Err(why) => Err(why),
            };
        }
        if peers_wanted {
            let state = peers.get_or_insert_with(|| {
                OnnxPeers::prepare(
                    (args.height, args.width),
                    (counts.depth, counts.egomotion),
                    &args.python,
                    &args.peer_script,
                    &args.peers,
                    (args.torch_threads, args.infer_iters),
                )
                .map_err(|e| format!("{e:#}"))
            });
            if let Ok(p) = state
                && let Err(why) = p.time_round()
            {
                peers = Some(Err(why));
            }
        }
    }
    let (ours, params) = ours.zip(params).context("no round ran")?;
    let torch = torch.and_then(|t| t.ok_or_else(|| "no round ran".to_string()));
    let (infer_depth_s, infer_ego_s, train_s) =
        (ours.infer_depth_s, ours.infer_egomotion_s, ours.train_s);
    let infer_s = ours.infer_s();
    // The twin's last report, with its fastest times.
    let torch = torch.map(|(mut report, t)| {
        report["infer_depth_s"] = json!(t.infer_depth_s);
        report["infer_egomotion_s"] = json!(t.infer_egomotion_s);
        report["infer_s"] = json!(t.infer_s());
        report["train_s"] = json!(t.train_s);
        report
    });
    let ratio = |key: &str, ours: f64| {
        torch
            .as_ref()
            .ok()
            .and_then(|t| t[key].as_f64())
            .map(|theirs| theirs / ours)
    };
    let peer_ratio = |runtime: &str| {
        let times = peers.as_ref()?.as_ref().ok()?.best().get(runtime)?;
        Some(times.infer_s() / infer_s)
    };
    let report = json!({
        "device": spec.to_string(),
        "cpu_model": cpu_model(),
        "cpus": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        "isa_limit": args.isa.name(),
        "isa": kernels,
        "infer_size": [args.height, args.width],
        "train_size": [args.train_height, args.train_width],
        "train_sample": "3 frames: depth on 3 images, egomotion on 2 forward + 2 inverse pairs",
        "infer_depth_s": infer_depth_s,
        "infer_egomotion_s": infer_ego_s,
        "infer_s": infer_s,
        "train_s": train_s,
        "train_nets_only_s": train_s,
        "train_scope": "nets only: forward + backward + Adam with a placeholder loss (mean disparity + mean squared pose); no warp, loss terms or plane fit (see `monoscale bench train`)",
        "statistic": "minimum over the timed runs after one warm-up, over all rounds",
        "rounds": args.rounds.max(1),
        "depth_params": params.depth,
        "egomotion_params": params.egomotion,
        "torch": torch.as_ref().ok(),
        "torch_skipped": torch.as_ref().err(),
        "infer_ratio_vs_torch": ratio("infer_s", infer_s),
        "peers": peers.as_ref().and_then(|p| p.as_ref().ok()).map(OnnxPeers::report),
        "peers_skipped": match (&peers, args.peers.as_str(), args.python.as_str()) {
            (_, "none", _) => Some("--peers none".to_string()),
            (_, _, "none") => Some("--python none".to_string()),
            _ if args.isa != IsaLimit::Widest => Some(format!(
                "--isa {}: ONNX Runtime and OpenVINO have no switch to hold them to it",
                args.isa.name()
            )),
            (Some(Err(why)), _, _) => Some(why.clone()),
            _ => None,
        },
        "infer_ratio_vs_onnxruntime": peer_ratio("onnxruntime"),
        "infer_ratio_vs_openvino": peer_ratio("openvino"),
        "train_ratio_vs_torch": ratio("train_s", train_s),
        "train_nets_only_ratio_vs_torch": ratio("train_s", train_s),
    });
    if args.json {
        println!("{report}");
        return Ok(());
    }
    println!(
        "monoscale bench nets on {} ({} CPUs, {} kernels, --isa {})",
        report["device"],
        report["cpus"],
        kernels,
        args.isa.name()
    );
    let row = |name: &str, ours: f64, key: &str| {
        let theirs = torch.as_ref().ok().and_then(|t| t[key].as_f64());
        match theirs {
            Some(t) => println!(
                "{name:<34} {ours:>9.4} s   torch {t:>9.4} s   ratio {:>5.2}",
                t / ours
            ),
            None => println!("{name:<34} {ours:>9.4} s"),
        }
    };
    row(
        &format!("depth inference {}x{}", args.height, args.width),
        infer_depth_s,
        "infer_depth_s",
    );
    row("egomotion inference", infer_ego_s, "infer_egomotion_s");
    row("inference total", infer_s, "infer_s");
    row(
        &format!(
            "training step, nets only {}x{}",
            args.train_height, args.train_width
        ),
        train_s,
        "train_s",
    );
    if let Err(why) = &torch {
        println!("PyTorch comparison skipped: {why}");
    }
    if let Some(Ok(p)) = &peers {
        for (name, t) in p.best() {
            println!(
                "inference total in {name} {:<10} {:>9.4} s   ratio {:>5.2}",
                t.version,
                t.infer_s(),
                t.infer_s() / infer_s
            );
        }
    }
    if let Some(why) = report["peers_skipped"].as_str() {
        println!("ONNX runtime comparison skipped: {why}");
    }
    if let Some(skipped) = report["peers"]["skipped"].as_object() {
        for (name, why) in skipped {
            println!("{name} skipped: {}", why.as_str().unwrap_or("skipped"));
        }
    }
    Ok(())
}
