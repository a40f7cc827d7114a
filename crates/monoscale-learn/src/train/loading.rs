//! The loaders of a stage: the data opened at the training size, checked for what stage 3's
//! scale source reads, and batched (augmented for training, plain for validation).

use monoscale_data::loader::{FlowMode, Loader, LoaderConfig};
use monoscale_data::sample::{Frame, Sequence};

use super::{DataSource, OpenedSource, ScaleLosses, Stage, TrainConfig, TrainError};

/// The training and validation loaders of a stage. Stage 3's `scale` terms say what else the
/// data must have, which is checked here for every frame: ground-truth poses for pose
/// supervision, a stereo partner image for stereo.
pub(super) fn loaders(
    data: &DataSource,
    config: &TrainConfig,
    stage: Stage,
    camera_height_m: Option<f64>,
    scale: ScaleLosses,
) -> Result<(Loader, Option<Loader>), TrainError> {
    let scale = if stage == Stage::Scaled {
        scale
    } else {
        ScaleLosses::NONE
    };
    let opened = data.open(
        config.model.height,
        config.model.width,
        camera_height_m,
        config.data.skip_bad_frames,
    )?;
    if opened.train.is_empty() {
        return Err(TrainError::BadValue {
            what: "--data",
            value: format!("{data:?}"),
            expected: "at least one training sequence",
        });
    }
    check_scale_data(&opened, scale)?;
    let (batch_size, flow_mode, max_frame_stride) = match stage {
        Stage::Plane => (config.data.plane_batch_size, FlowMode::None, 1),
        _ => (
            config.data.batch_size,
            FlowMode::ForwardAndInverse,
            config.data.max_frame_stride,
        ),
    };
    let base = LoaderConfig {
        batch_size,
        workers: config.data.workers,
        prefetch_batches: config.data.prefetch_batches,
        seed: config.seed,
        shuffle: config.data.shuffle,
        augment: config.data.augment,
        flow_mode,
        flow: config.data.flow,
        skip_bad_frames: config.data.skip_bad_frames,
        stereo: scale.stereo,
        max_frame_stride,
    };
    let train = Loader::new(opened.train, base)?;
    let validation = if opened.validation.is_empty() {
        None
    } else {
        let plain = LoaderConfig {
            shuffle: false,
            augment: monoscale_data::augment::AugmentParams::none(),
            max_frame_stride: 1,
            ..base
        };
        Some(Loader::new(opened.validation, plain)?)
    };
    Ok((train, validation))
}

/// Something every frame must have for a stage-3 scale term, and how to tell.
struct FrameNeed {
    /// The term (named in the error).
    what: &'static str,
    /// What the data should carry.
    expected: &'static str,
    /// Whether `frame` of `seq` has it.
    has: fn(&Sequence, &Frame) -> bool,
}

/// Checks that every frame has what stage 3's `scale` terms read: a ground-truth pose for
/// pose supervision, a stereo partner image for stereo; the error names the first frame
/// without it.
fn check_scale_data(opened: &OpenedSource, scale: ScaleLosses) -> Result<(), TrainError> {
    let poses = FrameNeed {
        what: "pose supervision",
        expected: "a ground-truth pose for every frame (KITTI odometry poses/NN.txt, the \
                   synthetic world's poses)",
        has: |_, f| f.t_world_cam.is_some(),
    };
    let partners = FrameNeed {
        what: "stereo",
        expected: "a stereo partner image for every frame (KITTI odometry image_2 and image_3 \
                   with calib.txt, a synthetic world written with --stereo)",
        has: |seq, f| seq.stereo_offset_m.is_some() && f.stereo_path.is_some(),
    };
    let needs = [(scale.pose_supervision, poses), (scale.stereo, partners)];
    for (_, need) in needs.iter().filter(|(needed, _)| *needed) {
        let mut sequences = opened.train.iter().chain(&opened.validation);
        if let Some(frame) =
            sequences.find_map(|seq| seq.frames.iter().find(|f| !(need.has)(seq, f)))
        {
            return Err(TrainError::BadValue {
                what: need.what,
                value: format!("{} has none", frame.path.display()),
                expected: need.expected,
            });
        }
    }
    Ok(())
}
