//! `monoscale infer`: a training run's nets alone on your own footage: metric depth, the ground
//! mask and the scale factor with its confidence for every frame, and the trajectory composed
//! from the egomotion net (docs/architecture.md, "Inference").

mod input;
mod outputs;

use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use clap::Args;
use image::RgbImage;
use indicatif::{ProgressBar, ProgressStyle};
use monoscale_data::image_buf::ImageF32;
use monoscale_data::sample::Sequence;
use monoscale_eval::plot::{CurvePanel, plot_curves, plot_path};
use monoscale_eval::{ScaleFactorRow, scale_factor_stats};
use monoscale_geom::{
    Intrinsics, Pose, Trajectory, write_atomic, write_kitti_poses, write_tum_poses,
};
use monoscale_learn::device::DeviceSpec;
use monoscale_learn::infer::{RunModel, ScaleConfidence, scale_confidence};
use serde::Serialize;

use input::{Input, open_input};
use outputs::{Extras, FOLDERS, write_frame};

/// Frames per forward pass.
pub const BATCH: usize = 8;
/// The summary file, written last.
const SUMMARY: &str = "summary.json";
/// The file that marks a folder as an infer output, written first.
const MARKER: &str = "monoscale-infer.txt";
/// Frame rate assumed for TUM timestamps when the input has none, Hz.
const DEFAULT_RATE_HZ: f64 = 10.0;

/// Arguments of `monoscale infer`.
#[derive(Debug, Args)]
pub struct InferArgs {
    /// The training run whose nets to use (a `scaled` run gives metric output).
    #[arg(long)]
    run: PathBuf,
    /// An image, a folder of images (with camera.toml, or --camera) or a KITTI sequence
    /// folder (sequences/NN with calib.txt and image_2/).
    #[arg(long)]
    input: PathBuf,
    /// The output folder (new, empty, or an earlier `infer` output to replace).
    #[arg(long)]
    out: PathBuf,
    /// A camera.toml (fx fy cx cy at the images' size, camera_height_m, frame_rate_hz).
    #[arg(long)]
    camera: Option<PathBuf>,
    /// The known camera height in metres, overriding the input's.
    #[arg(long, allow_negative_numbers = true)]
    camera_height: Option<f64>,
    /// Also write each depth map as a float32 .npy (metres).
    #[arg(long)]
    npy: bool,
    /// Also write a coloured point cloud per frame (PLY, metres, camera frame).
    #[arg(long)]
    ply: bool,
    /// The device: cpu, cuda:N or wgpu.
    #[arg(long, default_value = "cpu")]
    device: String,
}

/// One frame's scale factor and the evidence behind it (`scale.csv`).
#[derive(Debug, Serialize)]
struct FrameScale {
    frame: usize,
    file: String,
    /// `s = h_known / ĥ` of the training-time plane fit; empty when no plane was found.
    scale_factor: Option<f64>,
    ground_fraction: Option<f64>,
    relative_residual: Option<f64>,
    tilt_deg: Option<f64>,
    trusted: bool,
}

/// What `summary.json` says.
#[derive(Debug, Serialize)]
pub struct Summary {
    run: PathBuf,
    input: PathBuf,
    /// Frames whose outputs were written.
    pub frames_written: usize,
    skipped: Vec<Skipped>,
    trusted_frames: usize,
    scale_mean_trusted: Option<f64>,
    scale_std_trusted: Option<f64>,
    /// Frames in the composed trajectory.
    pub trajectory_frames: usize,
    /// Pairs whose motion spans a skipped frame (predicted from the frames on either side).
    gaps: Vec<(usize, usize)>,
}

/// A frame that could not be used, and why.
#[derive(Debug, Serialize)]
struct Skipped {
    file: PathBuf,
    reason: String,
}

impl InferArgs {
    /// The arguments for `input` into `out` with no extras (what `bench infer` times).
    pub fn plain(run: PathBuf, input: PathBuf, out: PathBuf) -> Self {
        Self {
            run,
            input,
            out,
            camera: None,
            camera_height: None,
            npy: false,
            ply: false,
            device: "cpu".into(),
        }
    }
}

/// Runs `monoscale infer`.
pub fn run(args: InferArgs) -> anyhow::Result<()> {
    let device = args.device.parse::<DeviceSpec>()?.device()?;
    let model = RunModel::load(&args.run, &device)
        .with_context(|| format!("loading the nets of {}", args.run.display()))?;
    let summary = infer_to_folder(&model, &args)?;
    for s in &summary.skipped {
        eprintln!("skipped {}: {}", s.file.display(), s.reason);
    }
    println!(
        "{} frames written to {} ({} skipped); scale factor {} over {} trusted frames; trajectory of {} frames",
        summary.frames_written,
        args.out.display(),
        summary.skipped.len(),
        match (summary.scale_mean_trusted, summary.scale_std_trusted) {
            (Some(m), Some(s)) => format!("{m:.3} ± {s:.3}"),
            _ => "n/a".into(),
        },
        summary.trusted_frames,
        summary.trajectory_frames
    );
    Ok(())
}

/// Everything `monoscale infer` writes, from `model` (labelled `args.run`): each frame's
/// outputs, the trajectory and `summary.json`, which it returns.
pub fn infer_to_folder(model: &RunModel, args: &InferArgs) -> anyhow::Result<Summary> {
    let input = open_input(
        &args.input,
        args.camera.as_deref(),
        args.camera_height,
        model.size(),
    )?;
    prepare_output(&args.out)?;
    let extras = Extras {
        npy: args.npy,
        ply: args.ply,
        max_depth_m: model.config.model.max_depth_m as f32,
    };
    let summary = match input {
        Input::Image {
            path,
            rgb,
            intrinsics,
            camera_height_m,
        } => {
            let name = stem(&path);
            let frame = InputFrame {
                index: 0,
                name,
                rgb,
            };
            let scales = predict_frames(
                model,
                &[frame],
                &intrinsics,
                camera_height_m,
                &args.out,
                extras,
            )?;
            summarise(args, scales, Vec::new(), 0, Vec::new())?
        }
        Input::Sequence(seq, _video_frames) => infer_sequence(model, &seq, args, extras)?,
    };
    write_atomic(
        &args.out.join(SUMMARY),
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    Ok(summary)
}

/// A decoded frame and the name its outputs take.
struct InputFrame {
    index: usize,
    name: String,
    rgb: RgbImage,
}

/// Depth, mask, scale factor and outputs of every readable frame of `seq`, then the trajectory.
fn infer_sequence(
    model: &RunModel,
    seq: &Sequence,
    args: &InferArgs,
    extras: Extras,
) -> anyhow::Result<Summary> {
    let mut skipped: Vec<Skipped> = seq
        .skipped
        .iter()
        .map(|s| Skipped {
            file: s.path.clone(),
            reason: s.reason.clone(),
        })
        .collect();
    let bar = ProgressBar::new(seq.frames.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("infer [{bar:30}] {pos}/{len} frames ({elapsed} < {eta})")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    let mut names = std::collections::BTreeMap::new();
    for frame in &seq.frames {
        if let Some(other) = names.insert(stem(&frame.path), &frame.path) {
            bail!(
                "{} and {} would write the same output files (one name, two extensions): keep one",
                other.display(),
                frame.path.display()
            );
        }
    }
    let mut scales = Vec::new();
    let mut readable = Vec::new(); // positions in seq.frames that decoded
    for chunk in (0..seq.frames.len()).collect::<Vec<_>>().chunks(BATCH) {
        let mut frames = Vec::new();
        for &p in chunk {
            let frame = &seq.frames[p];
            match seq.load_frame(p) {
                Ok(rgb) => {
                    readable.push(p);
                    frames.push(InputFrame {
                        index: frame.index,
                        name: stem(&frame.path),
                        rgb,
                    });
                }
                Err(e) => skipped.push(Skipped {
                    file: frame.path.clone(),
                    reason: e.to_string(),
                }),
            }
        }
        scales.extend(predict_frames(
            model,
            &frames,
            &seq.intrinsics,
            seq.camera_height_m,
            &args.out,
            extras,
        )?);
        bar.inc(chunk.len() as u64);
    }
    bar.finish_and_clear();
    let (poses, gaps) = compose_motion(model, seq, &readable)?;
    let mut trajectory_frames = 0;
    if let Some(poses) = poses {
        trajectory_frames = poses.len();
        let mut trajectory = Trajectory::from_poses(poses.clone());
        trajectory.frame_indices = Some(readable.iter().map(|&p| seq.frames[p].index).collect());
        write_kitti_poses(&args.out.join("trajectory_kitti.txt"), &trajectory)?;
        let stamps: Option<Vec<f64>> = readable
            .iter()
            .map(|&p| seq.frames[p].timestamp_s)
            .collect();
        trajectory.timestamps_s = stamps;
        write_tum_poses(
            &args.out.join("trajectory_tum.txt"),
            &trajectory,
            DEFAULT_RATE_HZ,
        )?;
        plot_path("egomotion net", &poses, &args.out, "trajectory")?;
    }
    summarise(args, scales, skipped, trajectory_frames, gaps)
}

/// Runs the nets on `frames`, writes their outputs and returns their scale rows.
fn predict_frames(
    model: &RunModel,
    frames: &[InputFrame],
    intrinsics: &Intrinsics,
    camera_height_m: f64,
    out: &Path,
    extras: Extras,
) -> anyhow::Result<Vec<FrameScale>> {
    let (_, w) = model.size();
    let cauchy_scale = f64::from(model.config.loss.plane_fit_cauchy());
    let images: Vec<ImageF32> = frames.iter().map(|f| ImageF32::from_rgb8(&f.rgb)).collect();
    let refs: Vec<&ImageF32> = images.iter().collect();
    let predictions = model.predict(&refs, intrinsics, camera_height_m)?;
    frames
        .iter()
        .zip(predictions)
        .map(|(frame, p)| {
            write_frame(
                out,
                &frame.name,
                &frame.rgb,
                &p.depth_m,
                p.plane_mask.as_deref(),
                intrinsics,
                extras,
            )
            .with_context(|| format!("writing the outputs of frame {}", frame.name))?;
            let confidence: Option<ScaleConfidence> = p
                .plane_mask
                .as_deref()
                .and_then(|mask| scale_confidence(&p.depth_m, mask, w, intrinsics, cauchy_scale));
            Ok(FrameScale {
                frame: frame.index,
                file: frame.name.clone(),
                scale_factor: p.scale_factor,
                ground_fraction: confidence.map(|c| c.ground_fraction),
                relative_residual: confidence.map(|c| c.relative_residual),
                tilt_deg: confidence.map(|c| c.tilt_deg),
                trusted: p.scale_factor.is_some() && confidence.is_some_and(|c| c.trusted),
            })
        })
        .collect()
}

/// `T_first_cam` of the readable frames (positions in `seq`), and the pairs of frame indices
/// whose motion spans a frame that could not be read.
#[allow(clippy::type_complexity)]
fn compose_motion(
    model: &RunModel,
    seq: &Sequence,
    readable: &[usize],
) -> anyhow::Result<(Option<Vec<Pose>>, Vec<(usize, usize)>)> {
    if readable.len() < 2 {
        return Ok((None, Vec::new()));
    }
    let gaps = readable
        .windows(2)
        .filter(|w| w[1] != w[0] + 1 || seq.frames[w[0]].segment != seq.frames[w[1]].segment)
        .map(|w| (seq.frames[w[0]].index, seq.frames[w[1]].index))
        .collect();
    Ok((model.compose_trajectory(seq, readable)?, gaps))
}

fn summarise(
    args: &InferArgs,
    scales: Vec<FrameScale>,
    skipped: Vec<Skipped>,
    trajectory_frames: usize,
    gaps: Vec<(usize, usize)>,
) -> anyhow::Result<Summary> {
    let trusted: Vec<ScaleFactorRow> = scales
        .iter()
        .filter(|s| s.trusted)
        .filter_map(|s| {
            Some(ScaleFactorRow {
                sequence: "input".into(),
                frame: s.frame,
                scale_factor: s.scale_factor?,
            })
        })
        .collect();
    let stats = scale_factor_stats(&trusted).ok();
    let (mean, std) = (stats.as_ref().map(|s| s.mean), stats.map(|s| s.std));
    write_scale_csv(&args.out.join("scale.csv"), &scales)?;
    if scales.len() > 1 {
        plot_scale_evidence(&scales, &args.out)?;
    }
    Ok(Summary {
        run: args.run.clone(),
        input: args.input.clone(),
        frames_written: scales.len(),
        skipped,
        trusted_frames: trusted.len(),
        scale_mean_trusted: mean,
        scale_std_trusted: std,
        trajectory_frames,
        gaps,
    })
}

/// `scale.{png,svg}`: the scale factor over frames (all, and the trusted ones) beside the
/// evidence behind it, so that a person sees where the ground was too small, the fit poor or
/// the plane tilted.
fn plot_scale_evidence(rows: &[FrameScale], out: &Path) -> anyhow::Result<()> {
    let series = |value: &dyn Fn(&FrameScale) -> Option<f64>,
                  keep: &dyn Fn(&FrameScale) -> bool| {
        rows.iter()
            .filter(|r| keep(r))
            .filter_map(|r| value(r).map(|v| (r.frame as f64, v)))
            .collect::<Vec<_>>()
    };
    let all = |_: &FrameScale| true;
    let panel = |y_desc: &str, lines: Vec<(String, Vec<(f64, f64)>)>| CurvePanel {
        y_desc: y_desc.into(),
        lines,
    };
    let panels = vec![
        panel(
            "scale factor s = h / ĥ",
            vec![
                ("every frame".into(), series(&|r| r.scale_factor, &all)),
                (
                    "trusted".into(),
                    series(&|r| r.scale_factor, &|r| r.trusted),
                ),
            ],
        ),
        panel(
            "ground share of the image",
            vec![("mask weight".into(), series(&|r| r.ground_fraction, &all))],
        ),
        panel(
            "plane fit relative residual",
            vec![("residual".into(), series(&|r| r.relative_residual, &all))],
        ),
        panel(
            "plane tilt from level (deg)",
            vec![("tilt".into(), series(&|r| r.tilt_deg, &all))],
        ),
    ];
    plot_curves(
        "Scale factor per frame and its evidence",
        "frame",
        panels,
        out,
        "scale",
    )?;
    Ok(())
}

/// `scale.csv`: one row per frame.
fn write_scale_csv(path: &Path, rows: &[FrameScale]) -> anyhow::Result<()> {
    let mut writer = csv::Writer::from_writer(Vec::new());
    for row in rows {
        writer.serialize(row)?;
    }
    write_atomic(path, &writer.into_inner()?)?;
    Ok(())
}

/// Makes `out` an empty infer output: a new or empty folder gets the marker file; a folder
/// with the marker (an earlier infer output, finished or not) has the files infer writes
/// removed first, so nothing stale remains; any other non-empty folder is refused, nothing in
/// it touched. `summary.json` is written last, so its presence means a finished output.
fn prepare_output(out: &Path) -> anyhow::Result<()> {
    let marker = out.join(MARKER);
    let listing =
        |dir: &Path| std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()));
    if out.is_dir() && listing(out)?.next().is_some() {
        if !marker.is_file() {
            bail!(
                "{} is not empty and holds no earlier infer output ({MARKER}): give another --out",
                out.display()
            );
        }
        for entry in listing(out)? {
            let path = entry?.path();
            let name = path
                .file_name()
                .and_then(|n| n.to_str())
                .unwrap_or_default();
            let ours = FOLDERS.contains(&name)
                || name == SUMMARY
                || name.starts_with("scale")
                || name.starts_with("trajectory");
            let removed = if !ours {
                Ok(())
            } else if path.is_dir() {
                std::fs::remove_dir_all(&path)
            } else {
                std::fs::remove_file(&path)
            };
            removed.with_context(|| format!("removing the earlier output {}", path.display()))?;
        }
    }
    for folder in FOLDERS {
        let dir = out.join(folder);
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    write_atomic(
        &marker,
        b"# a monoscale infer output; infer may replace what it wrote here\n",
    )?;
    Ok(())
}

/// A frame file's stem, the name of its outputs.
fn stem(path: &Path) -> String {
    path.file_stem()
        .map_or_else(|| "frame".into(), |s| s.to_string_lossy().into_owned())
}
