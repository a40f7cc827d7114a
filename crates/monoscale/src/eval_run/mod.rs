//! `monoscale eval run`: a training run's nets alone on a sequence of the synthetic world or of
//! a KITTI odometry dataset, scored against its ground truth: depth with no scaling, with the
//! camera-height scale factor and with median scaling (where the data has exact depth: the
//! synthetic world); the plane mask's IoU with the exact road (synthetic); the scale factor's
//! mean and spread, and where its error comes from (synthetic); the egomotion net's odometry
//! with and without scale alignment (where the data has poses), over segments sized for the
//! data (KITTI's 100–800 m, or a fifth of that for the synthetic world's short drives).

mod data;
mod factor_sources;
mod motion;

use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use clap::Args;
use monoscale_data::depth::read_depth_png;
use monoscale_data::image_buf::ImageF32;
use monoscale_eval::{
    DepthMap, DepthOptions, DepthReport, DepthScaling, ScaleFactorRow, evaluate_depth_maps,
    scale_factor_stats,
};
use monoscale_geom::{DnetParams, RansacParams, dnet_camera_height, ransac_camera_height};
use monoscale_learn::device::DeviceSpec;
use monoscale_learn::infer::RunModel;
use serde::Serialize;

use factor_sources::{FactorSourcesAccumulator, FrameInputs};

pub use data::ScoringData;
pub use factor_sources::FactorSources;
pub use motion::{MotionEvaluation, SEGMENT_LENGTHS_M, score_trajectory};

/// `max_frames` for scoring every frame of the sequence.
pub const ALL_FRAMES: usize = 0;
/// Frames per forward pass.
const BATCH: usize = 8;
/// A mask value above this counts as ground for the IoU.
const MASK_THRESHOLD: f32 = 0.5;

/// Arguments of `monoscale eval run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The training run folder.
    #[arg(long)]
    run: PathBuf,
    /// A synthetic world written by `monoscale synth` at the run's image size, or a KITTI
    /// odometry root (`sequences/NN`, `poses/NN.txt`).
    #[arg(long)]
    data: PathBuf,
    /// The plane net to use when the run has none (a stage-1 run takes its stage-2 run's).
    #[arg(long)]
    plane: Option<PathBuf>,
    /// The sequence number (default: the synthetic world's first test sequence; KITTI needs
    /// one).
    #[arg(long)]
    sequence: Option<u32>,
    /// Score at most this many frames (0: all).
    #[arg(long, default_value_t = 0)]
    frames: usize,
    /// The device: cpu, cuda:N or wgpu.
    #[arg(long, default_value = "cpu")]
    device: String,
}

/// What `eval run` prints (JSON).
#[derive(Debug, Serialize)]
pub struct RunEvaluation {
    /// The run folder.
    pub run: PathBuf,
    /// The sequence scored.
    pub sequence: u32,
    /// Frames scored.
    pub frames: usize,
    /// Depth as predicted, metres (data with exact depth).
    pub depth_none: Option<DepthReport>,
    /// Depth times each frame's camera-height scale factor (runs with a plane net).
    pub depth_camera_height: Option<DepthReport>,
    /// Depth rescaled by DNet's test-time rule (level normals below the camera, median
    /// height), over the frames where it found ground: the baseline for an unscaled model.
    pub depth_dnet: Option<DepthReport>,
    /// Depth rescaled by a RANSAC road plane over the lower-centre region, over the frames
    /// where it found one.
    pub depth_ransac: Option<DepthReport>,
    /// Depth median-scaled per frame (the up-to-scale quality).
    pub depth_median: Option<DepthReport>,
    /// Mean over frames of `median(exact) / median(predicted)`: 1 for metric depth.
    pub gt_over_pred_median: Option<f64>,
    /// Frames whose plane fit found a plane (the scale factor is averaged over these).
    pub scale_valid_frames: usize,
    /// Intersection over union of `mask > 0.5` with the exact road, pooled over frames (data
    /// with road masks).
    pub plane_iou: Option<f64>,
    /// Mean of the per-frame scale factors `s = h_known / ĥ`.
    pub scale_mean: Option<f64>,
    /// Standard deviation of the per-frame scale factors.
    pub scale_std: Option<f64>,
    /// Where the scale factor's error comes from: the mask or the depth's shape (data with
    /// exact depth and road masks, runs with a plane net).
    pub factor_sources: Option<FactorSources>,
    /// The scale factor of every frame whose plane fit found a plane.
    #[serde(skip)]
    pub frame_scales: Vec<ScaleFactorRow>,
    /// The egomotion net's odometry over the scored frames (runs with an egomotion net, data
    /// with poses).
    pub odometry: Option<MotionEvaluation>,
}

/// Runs `monoscale eval run` and prints its JSON.
pub fn run(args: RunArgs) -> anyhow::Result<()> {
    let device = args.device.parse::<DeviceSpec>()?.device()?;
    let model = load_model(&args.run, args.plane.as_deref(), &device)?;
    let data = ScoringData::open(&args.data)?;
    let evaluation = evaluate_model(&model, &args.run, &data, args.sequence, args.frames)?;
    println!("{}", serde_json::to_string_pretty(&evaluation)?);
    Ok(())
}

/// The nets of `run`, with the plane net of `plane` when the run has none.
pub fn load_model(
    run: &Path,
    plane: Option<&Path>,
    device: &burn::tensor::Device,
) -> anyhow::Result<RunModel> {
    let model = RunModel::load(run, device)
        .with_context(|| format!("loading the nets of {}", run.display()))?;
    Ok(match plane {
        Some(plane) if model.plane_net().is_none() => model.with_plane_of(plane)?,
        _ => model,
    })
}

/// Scores the nets of `model` (labelled `run` in the result) on `sequence` of `data` (see
/// [`ScoringData::open_sequence`]), at most `max_frames` frames ([`ALL_FRAMES`]: all).
pub fn evaluate_model(
    model: &RunModel,
    run: &Path,
    data: &ScoringData,
    sequence: Option<u32>,
    max_frames: usize,
) -> anyhow::Result<RunEvaluation> {
    let (h, w) = model.size();
    let opened = data.open_sequence((h, w), sequence)?;
    let root = data.path();
    let (number, seq) = (opened.number, &opened.sequence);
    let count = match max_frames {
        0 => seq.frames.len(),
        n => n.min(seq.frames.len()),
    };
    let with_depth = seq.frames[..count]
        .iter()
        .filter(|f| f.depth_path.is_some())
        .count();
    if with_depth != 0 && with_depth != count {
        bail!(
            "{}: sequence {number:02} has exact depth for {with_depth} of {count} frames: all \
             or none",
            root.display()
        );
    }
    let ground_dir = root.join("ground").join(format!("{number:02}"));
    let with_ground = ground_dir.is_dir();
    let (mut pairs, mut factors) = (Vec::with_capacity(count), Vec::new());
    let (mut dnet, mut ransac) = (Vec::with_capacity(count), Vec::with_capacity(count));
    let mut frame_scales = Vec::new();
    let (mut intersection, mut union) = (0usize, 0usize);
    let mut sources = FactorSourcesAccumulator::new(
        seq.intrinsics,
        seq.camera_height_m,
        DepthOptions::default().max_depth_m,
        f64::from(model.config.loss.plane_fit_cauchy()),
    );
    for start in (0..count).step_by(BATCH) {
        let positions: Vec<usize> = (start..(start + BATCH).min(count)).collect();
        let images: Vec<ImageF32> = positions
            .iter()
            .map(|&p| Ok(ImageF32::from_rgb8(&seq.load_frame(p)?)))
            .collect::<anyhow::Result<_>>()?;
        let refs: Vec<&ImageF32> = images.iter().collect();
        let predictions = model.predict(&refs, &seq.intrinsics, seq.camera_height_m)?;
        for (&p, prediction) in positions.iter().zip(predictions) {
            let frame = &seq.frames[p];
            let known = seq.camera_height_m;
            let exact = frame
                .depth_path
                .as_ref()
                .map(|path| read_depth_png(path))
                .transpose()?;
            dnet.push(
                dnet_camera_height(
                    &prediction.depth_m,
                    w,
                    &seq.intrinsics,
                    &DnetParams::default(),
                )
                .ok()
                .map(|h| known / h),
            );
            ransac.push(
                ransac_camera_height(
                    &prediction.depth_m,
                    w,
                    &seq.intrinsics,
                    &RansacParams::default(),
                )
                .ok()
                .map(|fit| known / fit.height_m),
            );
            if let Some(s) = prediction.scale_factor {
                factors.push(s);
                frame_scales.push(ScaleFactorRow {
                    sequence: format!("{number:02}"),
                    frame: frame.index,
                    scale_factor: s,
                });
            }
            if let Some(mask) = prediction.plane_mask.as_ref().filter(|_| with_ground) {
                let ground_path = ground_dir.join(format!("{:06}.png", frame.index));
                let ground = ground_mask(&ground_path)?;
                if ground.len() != mask.len() {
                    bail!(
                        "{}: a road mask of {} pixels for {h}x{w} nets",
                        ground_path.display(),
                        ground.len()
                    );
                }
                for (m, g) in mask.iter().zip(&ground) {
                    let (m, g) = (*m > MASK_THRESHOLD, *g);
                    intersection += usize::from(m && g);
                    union += usize::from(m || g);
                }
                if let Some(exact) = &exact {
                    let inputs = FrameInputs {
                        predicted_depth_m: &prediction.depth_m,
                        predicted_mask: mask,
                        exact_depth_m: &exact.depth_m,
                        road: &ground,
                        width: w,
                    };
                    let name = format!("sequence {number:02} frame {}", frame.index);
                    sources.add(&inputs, &name)?;
                }
            }
            if let Some(exact) = exact {
                let gt = DepthMap::new(exact.width, exact.height, exact.depth_m)?;
                pairs.push((gt, DepthMap::new(w, h, prediction.depth_m)?));
            }
        }
    }
    let depth_options = |scaling| DepthOptions {
        scaling,
        garg_crop: false,
        ..DepthOptions::default()
    };
    let scored = |scaling| -> anyhow::Result<Option<DepthReport>> {
        match pairs.is_empty() {
            true => Ok(None),
            false => Ok(Some(evaluate_depth_maps(&pairs, &depth_options(scaling))?)),
        }
    };
    let depth_none = scored(DepthScaling::None)?;
    let depth_median = scored(DepthScaling::Median)?;
    // Camera-height scaling needs a factor for every frame.
    let depth_camera_height = if !pairs.is_empty() && factors.len() == pairs.len() {
        Some(evaluate_depth_maps(
            &pairs,
            &depth_options(DepthScaling::Given(factors.clone())),
        )?)
    } else {
        None
    };
    let depth_dnet = rescaled_depth(&pairs, &dnet)?;
    let depth_ransac = rescaled_depth(&pairs, &ransac)?;
    let stats = scale_factor_stats(&frame_scales).ok();
    let (scale_mean, scale_std) = (stats.as_ref().map(|s| s.mean), stats.map(|s| s.std));
    let gt_poses = root.join("poses").join(format!("{number:02}.txt"));
    let odometry = match gt_poses.is_file() {
        true => motion::evaluate_motion(model, seq, count, &gt_poses, &dnet, &opened.segments_m)?,
        false => None,
    };
    Ok(RunEvaluation {
        run: run.to_path_buf(),
        sequence: number,
        frames: count,
        gt_over_pred_median: depth_median.as_ref().map(|d| d.scale_factor_mean),
        scale_valid_frames: factors.len(),
        depth_none,
        depth_camera_height,
        depth_dnet,
        depth_ransac,
        depth_median,
        plane_iou: (union > 0).then(|| intersection as f64 / union as f64),
        scale_mean,
        scale_std,
        factor_sources: sources.finish(),
        frame_scales,
        odometry,
    })
}

/// Depth scores with each frame's factor, over the frames that have one (`None` when none
/// has).
fn rescaled_depth(
    pairs: &[(DepthMap, DepthMap)],
    factors: &[Option<f64>],
) -> anyhow::Result<Option<DepthReport>> {
    let (kept, kept_factors): (Vec<(DepthMap, DepthMap)>, Vec<f64>) = pairs
        .iter()
        .zip(factors)
        .filter_map(|(pair, f)| {
            f.filter(|f| f.is_finite() && *f > 0.0)
                .map(|f| (pair.clone(), f))
        })
        .unzip();
    if kept.is_empty() {
        return Ok(None);
    }
    let options = DepthOptions {
        scaling: DepthScaling::Given(kept_factors),
        garg_crop: false,
        ..DepthOptions::default()
    };
    Ok(Some(evaluate_depth_maps(&kept, &options)?))
}

/// The exact road mask of one frame (255 = road).
pub fn ground_mask(path: &Path) -> anyhow::Result<Vec<bool>> {
    let image = image::open(path)
        .with_context(|| format!("reading the road mask {}", path.display()))?
        .to_luma8();
    Ok(image.pixels().map(|p| p.0[0] > 127).collect())
}
