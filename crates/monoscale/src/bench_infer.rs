//! `monoscale bench infer`: frames per second of `monoscale infer` end to end on a rendered
//! KITTI-layout sequence (decoding the PNGs, depth, plane mask and scale factor with its
//! confidence, Farneback flow and egomotion, writing the depth PNGs, colour maps, masks,
//! `scale.csv`, both trajectory files and the plot), and of the nets alone on the same frames
//! already in memory (depth, plane net and plane fit per frame, egomotion per pair). The
//! difference is what decoding, flow and writing cost. Each figure is the fastest of
//! `--rounds` rounds (the machine may be shared).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context as _, bail};
use clap::Args;
use monoscale_data::image_buf::ImageF32;
use monoscale_data::loader::load_pair;
use monoscale_data::sample::PairIndex;
use monoscale_data::synth::{DatasetOptions, WorldConfig};
use monoscale_learn::device::DeviceSpec;
use monoscale_learn::infer::RunModel;
use monoscale_learn::train::TrainConfig;
use serde_json::json;

use crate::bench::{cpu_model, load_average};
use crate::eval_run::ScoringData;
use crate::infer::{BATCH, InferArgs, infer_to_folder};

/// Options of `monoscale bench infer`.
#[derive(Debug, Args)]
pub struct InferBenchArgs {
    /// A run whose nets to time (default: freshly initialised nets of --preset: the speed
    /// does not depend on the weights).
    #[arg(long)]
    run: Option<PathBuf>,
    /// The training preset whose nets and image size to time when no --run is given.
    #[arg(long, default_value = "kitti")]
    preset: String,
    /// Frames in the sequence (at least 2).
    #[arg(long, default_value_t = 24)]
    frames: usize,
    /// Rounds; the fastest of each figure is kept.
    #[arg(long, default_value_t = 2)]
    rounds: usize,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
    /// Compute device: cpu, cuda:N or wgpu.
    #[arg(long, default_value = "cpu")]
    device: String,
}

/// Seconds of each part of one round.
#[derive(Debug, Clone, Copy)]
struct Times {
    end_to_end_s: f64,
    depth_plane_s: f64,
    egomotion_s: f64,
    load_and_flow_s: f64,
}

impl Times {
    /// The faster of each part.
    fn min(self, other: Self) -> Self {
        Self {
            end_to_end_s: self.end_to_end_s.min(other.end_to_end_s),
            depth_plane_s: self.depth_plane_s.min(other.depth_plane_s),
            egomotion_s: self.egomotion_s.min(other.egomotion_s),
            load_and_flow_s: self.load_and_flow_s.min(other.load_and_flow_s),
        }
    }
}

/// Runs `monoscale bench infer`.
pub fn run(args: &InferBenchArgs) -> anyhow::Result<()> {
    if args.frames < 2 {
        bail!(
            "--frames {}: the trajectory needs at least 2 frames",
            args.frames
        );
    }
    let spec = args.device.parse::<DeviceSpec>()?;
    let device = spec.device()?;
    let (model, nets) = match &args.run {
        Some(run) => (
            RunModel::load(run, &device)
                .with_context(|| format!("loading the nets of {}", run.display()))?,
            run.display().to_string(),
        ),
        None => (
            RunModel::untrained(TrainConfig::preset(&args.preset)?, &device)?,
            format!("untrained nets of the {} preset", args.preset),
        ),
    };
    let (h, w) = model.size();
    let scratch = tempfile::tempdir().context("a scratch folder for the bench")?;
    let world = scratch.path().join("world");
    crate::synth::write_with_progress(&DatasetOptions {
        out_dir: world.clone(),
        world: WorldConfig {
            width: w as u32,
            height: h as u32,
            frames: args.frames,
            ..WorldConfig::default()
        },
        sequences: 1,
        seed: 0,
        force: false,
    })?;
    let input = world.join("sequences").join("00");
    let out = scratch.path().join("out");

    let mut best: Option<Times> = None;
    for _ in 0..args.rounds.max(1) {
        let start = Instant::now();
        let summary = infer_to_folder(
            &model,
            &InferArgs::plain(nets.clone().into(), input.clone(), out.clone()),
        )?;
        let end_to_end_s = start.elapsed().as_secs_f64();
        if summary.frames_written != args.frames || summary.trajectory_frames != args.frames {
            bail!(
                "infer wrote {} frames and a trajectory of {} for {} rendered",
                summary.frames_written,
                summary.trajectory_frames,
                args.frames
            );
        }
        let times = time_nets(&model, &world, (h, w), end_to_end_s)?;
        best = Some(best.map_or(times, |b| b.min(times)));
    }
    let t = best.context("at least one round")?;
    let frames = args.frames as f64;
    let nets_s = t.depth_plane_s + t.egomotion_s;
    let report = json!({
        "device": spec.to_string(),
        "cpu_model": cpu_model(),
        "cpus": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        "load_average": load_average(),
        "nets": nets,
        "size": [h, w],
        "frames": args.frames,
        "batch": BATCH,
        "rounds": args.rounds.max(1),
        "statistic": "fastest round",
        "end_to_end_s": t.end_to_end_s,
        "end_to_end_fps": frames / t.end_to_end_s,
        "nets_s": nets_s,
        "nets_fps": frames / nets_s,
        "depth_plane_fit_s": t.depth_plane_s,
        "egomotion_s": t.egomotion_s,
        "pair_decode_and_flow_s": t.load_and_flow_s,
        "end_to_end_scope": "monoscale infer on a KITTI-layout folder: PNG decode, depth, plane mask, scale factor and confidence, Farneback flow, egomotion, depth PNG + colour map + mask per frame, scale.csv, KITTI and TUM trajectories, plot",
        "nets_scope": "depth + plane net + plane fit per frame, egomotion per consecutive pair, inputs in memory",
    });
    if args.json {
        println!("{report}");
        return Ok(());
    }
    println!(
        "monoscale bench infer: {} frames at {h}x{w}, {nets}, on {spec} ({} CPUs, {})",
        args.frames,
        report["cpus"],
        cpu_model()
    );
    println!(
        "end to end    {:>8.3} s   {:>6.2} frames/s",
        t.end_to_end_s,
        frames / t.end_to_end_s
    );
    println!(
        "nets alone    {nets_s:>8.3} s   {:>6.2} frames/s   (depth+plane+fit {:.3} s, egomotion {:.3} s)",
        frames / nets_s,
        t.depth_plane_s,
        t.egomotion_s
    );
    println!("pair decode + Farneback flow {:.3} s", t.load_and_flow_s);
    Ok(())
}

/// Times the nets alone on every frame of the rendered sequence, and (apart) decoding the
/// pairs with their flow; `end_to_end_s` is the round's time of the whole `infer`.
fn time_nets(
    model: &RunModel,
    world: &std::path::Path,
    size: (usize, usize),
    end_to_end_s: f64,
) -> anyhow::Result<Times> {
    let seq = ScoringData::open(world)?
        .open_sequence(size, Some(0))?
        .sequence;
    let images: Vec<ImageF32> = (0..seq.frames.len())
        .map(|p| Ok(ImageF32::from_rgb8(&seq.load_frame(p)?)))
        .collect::<anyhow::Result<_>>()?;
    let start = Instant::now();
    let pairs = (1..seq.frames.len())
        .map(|p| {
            let pair = PairIndex {
                first: p - 1,
                second: p,
            };
            load_pair(&seq, pair, Some(&model.config.data.flow))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let load_and_flow_s = start.elapsed().as_secs_f64();

    let start = Instant::now();
    for chunk in images.chunks(BATCH) {
        let refs: Vec<&ImageF32> = chunk.iter().collect();
        model.predict(&refs, &seq.intrinsics, seq.camera_height_m)?;
    }
    let depth_plane_s = start.elapsed().as_secs_f64();

    let start = Instant::now();
    for chunk in pairs.chunks(BATCH) {
        model.predict_pair_motion(chunk)?;
    }
    let egomotion_s = start.elapsed().as_secs_f64();
    Ok(Times {
        end_to_end_s,
        depth_plane_s,
        egomotion_s,
        load_and_flow_s,
    })
}
