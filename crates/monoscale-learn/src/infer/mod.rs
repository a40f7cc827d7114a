//! Inference with the nets of a training run alone: metric depth per frame, the ground mask,
//! the plane-fit scale factor, and the egomotion between consecutive frames
//! (docs/architecture.md, "Inference"); and how far each frame's factor can be trusted.

mod confidence;

pub use confidence::{
    MAX_RELATIVE_RESIDUAL, MAX_TILT_DEG, MIN_GROUND_FRACTION, ScaleConfidence, scale_confidence,
};

use std::path::Path;

use burn::tensor::{Device, Tensor, TensorData};
use monoscale_data::image_buf::ImageF32;
use monoscale_data::loader::{PairSample, load_pair};
use monoscale_data::sample::{PairIndex, Sequence};
use monoscale_geom::nalgebra::Vector6;
use monoscale_geom::{Intrinsics, Pose, se3_exp};

use crate::checkpoint::{Checkpointed, checkpoint_paths};
use crate::nets::{DepthNet, EgomotionNet, PlaneNet, StandardizedWeights};
use crate::scale::fit_ground_plane;
use crate::train::{RunDir, RunInfo, TrainConfig, TrainError, intrinsics_tensors};

/// The net `N` of the checkpoint folder `dir`, or `None` when the folder has none (a stage-1
/// run has no plane net, a stage-2 run no egomotion net).
fn load_if_present<N: Checkpointed>(
    dir: &Path,
    config: &N::Config,
    device: &Device,
) -> Result<Option<N>, TrainError> {
    if checkpoint_paths::<N>(dir).1.is_file() {
        Ok(Some(crate::train::load_net::<N>(dir, config, device)?))
    } else {
        Ok(None)
    }
}

/// The net with its standardised filters, taken once for inference.
fn with_standardized_weights(net: EgomotionNet) -> (EgomotionNet, StandardizedWeights) {
    let weights = net.standardized_weights();
    (net, weights)
}

/// Frame pairs per egomotion forward pass when composing a trajectory.
const MOTION_BATCH: usize = 8;

/// The nets of a run, in eval mode on a plain (non-autodiff) device.
pub struct RunModel {
    /// The run's settings.
    pub config: TrainConfig,
    /// What the run is.
    pub info: RunInfo,
    depth: DepthNet,
    /// The egomotion net with its filters standardised once (its weights never change here).
    egomotion: Option<(EgomotionNet, StandardizedWeights)>,
    plane: Option<PlaneNet>,
    device: Device,
}

/// What the nets say about one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FramePrediction {
    /// Depth (camera-frame z) in metres, row-major `H x W`.
    pub depth_m: Vec<f32>,
    /// The plane net's ground mask in (0, 1), row-major `H x W` (runs with a plane net).
    pub plane_mask: Option<Vec<f32>>,
    /// `s = h_known / ĥ` of the plane fit with the mask; `None` without a plane net or when no
    /// plane was found.
    pub scale_factor: Option<f64>,
}

impl RunModel {
    /// Loads the run at `root` (its `best` nets, else its newest checkpoint) onto `device`.
    pub fn load(root: &Path, device: &Device) -> Result<Self, TrainError> {
        let run = RunDir::new(root);
        let (info, config) = run.open()?;
        let dir = run.weights_dir()?;
        if dir != run.best_dir() {
            log::warn!(
                "{}: no best nets yet (no epoch finished); using the newest checkpoint {}",
                root.display(),
                dir.display()
            );
        }
        let depth = crate::train::load_net::<DepthNet>(&dir, &config.depth_net(), device)?;
        let egomotion = load_if_present::<EgomotionNet>(&dir, &config.egomotion_net(), device)?
            .map(with_standardized_weights);
        let plane = load_if_present::<PlaneNet>(&dir, &config.plane_net(), device)?;
        Ok(Self {
            config,
            info,
            depth,
            egomotion,
            plane,
            device: device.clone(),
        })
    }

    /// Freshly initialised depth, egomotion and plane nets of `config`, as a scaled run would
    /// hold them: for benchmarks, whose timings do not depend on the weights.
    pub fn untrained(config: TrainConfig, device: &Device) -> Result<Self, TrainError> {
        config.validate().map_err(|message| TrainError::BadValue {
            what: "config",
            value: message,
            expected: "a valid training config",
        })?;
        Ok(Self {
            depth: config.depth_net().init(device)?,
            egomotion: Some(with_standardized_weights(
                config.egomotion_net().init(device)?,
            )),
            plane: Some(config.plane_net().init(device)?),
            info: RunInfo {
                format: crate::train::RUN_FORMAT,
                stage: crate::train::Stage::Scaled,
                init: None,
                plane: None,
                scale_losses: crate::train::ScaleLosses::PAPER,
                camera_height_m: None,
                data: "untrained".into(),
            },
            config,
            device: device.clone(),
        })
    }

    /// Takes the plane net of the run at `root` (a `plane` or `scaled` run of the same image
    /// size) in place of this run's own: an unscaled stage-1 model gets its scale factor from
    /// the stage-2 plane net trained on it.
    pub fn with_plane_of(mut self, root: &Path) -> Result<Self, TrainError> {
        let run = RunDir::new(root);
        let (_, config) = run.open()?;
        if (config.model.height, config.model.width) != self.size() {
            return Err(TrainError::BadRun {
                path: root.to_path_buf(),
                message: format!(
                    "its nets take {}x{} images, this model's {}x{}",
                    config.model.width,
                    config.model.height,
                    self.config.model.width,
                    self.config.model.height
                ),
            });
        }
        let dir = run.weights_dir()?;
        if !checkpoint_paths::<PlaneNet>(&dir).1.is_file() {
            return Err(TrainError::BadRun {
                path: root.to_path_buf(),
                message: "has no plane net".into(),
            });
        }
        self.plane = Some(crate::train::load_net::<PlaneNet>(
            &dir,
            &config.plane_net(),
            &self.device,
        )?);
        Ok(self)
    }

    /// The depth net.
    pub fn depth_net(&self) -> &DepthNet {
        &self.depth
    }

    /// The plane net, if the run has one (or took one with [`RunModel::with_plane_of`]).
    pub fn plane_net(&self) -> Option<&PlaneNet> {
        self.plane.as_ref()
    }

    /// The egomotion net, if the run has one.
    pub fn egomotion_net(&self) -> Option<&EgomotionNet> {
        self.egomotion.as_ref().map(|(net, _)| net)
    }

    /// The image size the nets take, `(height, width)`.
    pub fn size(&self) -> (usize, usize) {
        (self.config.model.height, self.config.model.width)
    }

    /// Depth, mask and scale factor for each frame (all at [`RunModel::size`]).
    pub fn predict(
        &self,
        frames: &[&ImageF32],
        intrinsics: &Intrinsics,
        camera_height_m: f64,
    ) -> Result<Vec<FramePrediction>, TrainError> {
        let (h, w) = self.size();
        let b = frames.len();
        if b == 0 {
            return Ok(Vec::new());
        }
        let images = stack_images(frames, h, w, &self.device)?; // [B, 3, H, W]
        let depth = self.depth.forward(images.clone())?.depth_m; // [B, 1, H, W]
        let (_, inv_k) = intrinsics_tensors(&vec![*intrinsics; b], &self.device);
        let (mask, scale) = match &self.plane {
            Some(plane) => {
                let mask = plane.forward(images)?;
                let fit = fit_ground_plane(
                    mask.clone(),
                    depth.clone(),
                    inv_k,
                    &vec![camera_height_m as f32; b],
                    self.config.loss.plane_fit_cauchy(),
                );
                let valid = fit.valid_flags();
                let scale: Vec<f32> = to_vec(fit.scale.reshape([b, 1, 1, 1]))?;
                let scale = scale
                    .into_iter()
                    .zip(valid)
                    .map(|(s, ok)| ok.then_some(f64::from(s)))
                    .collect();
                (Some(to_vec(mask)?), scale)
            }
            None => (None, vec![None; b]),
        };
        let depth = to_vec(depth)?;
        let n = h * w;
        Ok((0..b)
            .map(|i| FramePrediction {
                depth_m: depth[i * n..(i + 1) * n].to_vec(),
                plane_mask: mask.as_ref().map(|m| m[i * n..(i + 1) * n].to_vec()),
                scale_factor: scale[i],
            })
            .collect())
    }

    /// `T_source_target` for each `(target, source, flow target -> source)`, through the SE(3)
    /// exponential of the egomotion net's pose vector; `None` when the run has no egomotion
    /// net.
    pub fn predict_motion(
        &self,
        targets: &[&ImageF32],
        sources: &[&ImageF32],
        flows: &[(&[f32], &[f32])],
    ) -> Result<Option<Vec<Pose>>, TrainError> {
        let Some((egomotion, weights)) = &self.egomotion else {
            return Ok(None);
        };
        let (h, w) = self.size();
        let b = targets.len();
        if sources.len() != b || flows.len() != b {
            return Err(TrainError::BadValue {
                what: "motion inputs",
                value: format!(
                    "{b} targets, {} sources, {} flows",
                    sources.len(),
                    flows.len()
                ),
                expected: "one source and one flow per target",
            });
        }
        if b == 0 {
            return Ok(Some(Vec::new()));
        }
        let t = stack_images(targets, h, w, &self.device)?;
        let s = stack_images(sources, h, w, &self.device)?;
        let mut flow = Vec::with_capacity(b * 2 * h * w);
        for (u, v) in flows {
            if u.len() != h * w || v.len() != h * w {
                return Err(TrainError::BadValue {
                    what: "flow size",
                    value: format!("{} and {} values", u.len(), v.len()),
                    expected: "one (u, v) per pixel at the run's training size",
                });
            }
            flow.extend_from_slice(u);
            flow.extend_from_slice(v);
        }
        let flow = Tensor::<4>::from_data(TensorData::new(flow, [b, 2, h, w]), &self.device);
        let vectors = read_values(
            egomotion
                .forward_with(Some(weights), t, s, flow)?
                .into_data(),
        )?;
        Ok(Some(
            vectors
                .chunks_exact(6)
                .map(|xi| se3_exp(&Vector6::from_iterator(xi.iter().map(|&x| f64::from(x)))))
                .collect(),
        ))
    }
}

impl RunModel {
    /// `T_first_cam` of the frames at `positions` of `seq` (ascending; the first is the
    /// origin), composed from the egomotion net's motion between each frame and the next,
    /// with their Farneback flow at the run's settings; `None` without an egomotion net.
    pub fn compose_trajectory(
        &self,
        seq: &Sequence,
        positions: &[usize],
    ) -> Result<Option<Vec<Pose>>, TrainError> {
        let motions = self.predict_sequence_motion(seq, positions)?;
        Ok(motions.map(|m| match positions {
            [] => Vec::new(),
            _ => compose_motions(&m),
        }))
    }

    /// `T_second_first` between each frame at `positions` of `seq` and the next (one fewer
    /// than `positions`), from the egomotion net with their Farneback flow at the run's
    /// settings; `None` without an egomotion net. The motions alone, before composing, let a
    /// caller rescale them or swap in other rotations (the paper's Table IV).
    pub fn predict_sequence_motion(
        &self,
        seq: &Sequence,
        positions: &[usize],
    ) -> Result<Option<Vec<Pose>>, TrainError> {
        if self.egomotion.is_none() {
            return Ok(None);
        }
        let pairs: Vec<PairIndex> = positions
            .windows(2)
            .map(|w| PairIndex {
                first: w[0],
                second: w[1],
            })
            .collect();
        let mut motions = Vec::with_capacity(pairs.len());
        for chunk in pairs.chunks(MOTION_BATCH) {
            let samples = chunk
                .iter()
                .map(|&pair| load_pair(seq, pair, Some(&self.config.data.flow)))
                .collect::<Result<Vec<_>, _>>()?;
            motions.extend(self.predict_pair_motion(&samples)?.unwrap_or_default());
        }
        Ok(Some(motions))
    }
}

impl RunModel {
    /// `T_second_first` of each loaded pair (with its flow), the earlier frame the target and
    /// the later the source; `None` without an egomotion net.
    pub fn predict_pair_motion(
        &self,
        samples: &[PairSample],
    ) -> Result<Option<Vec<Pose>>, TrainError> {
        let firsts: Vec<&ImageF32> = samples.iter().map(|s| &s.first).collect();
        let seconds: Vec<&ImageF32> = samples.iter().map(|s| &s.second).collect();
        let flows = samples
            .iter()
            .map(|s| {
                s.flow
                    .as_ref()
                    .map(|f| (f.u.as_slice(), f.v.as_slice()))
                    .ok_or(TrainError::BadValue {
                        what: "frame pair",
                        value: "loaded without its flow".into(),
                        expected: "a pair loaded with its flow",
                    })
            })
            .collect::<Result<Vec<_>, _>>()?;
        self.predict_motion(&firsts, &seconds, &flows)
    }
}

/// `T_first_cam` of each frame from `T_second_first` between consecutive frames: the first
/// frame is the origin, so there is one pose more than motions.
pub fn compose_motions(motions: &[Pose]) -> Vec<Pose> {
    let mut t_first_cam = Pose::identity();
    let mut poses = Vec::with_capacity(motions.len() + 1);
    poses.push(t_first_cam);
    for t_second_first in motions {
        t_first_cam *= t_second_first.inverse();
        poses.push(t_first_cam);
    }
    poses
}

/// Frames as one `[B, 3, H, W]` tensor; a frame of another size is an error.
fn stack_images(
    frames: &[&ImageF32],
    h: usize,
    w: usize,
    device: &Device,
) -> Result<Tensor<4>, TrainError> {
    let mut data = Vec::with_capacity(frames.len() * 3 * h * w);
    for f in frames {
        if (f.channels, f.height, f.width) != (3, h, w) {
            return Err(TrainError::BadValue {
                what: "frame size",
                value: format!("{}x{}x{}", f.channels, f.height, f.width),
                expected: "3 channels at the run's training size",
            });
        }
        data.extend_from_slice(&f.data);
    }
    Ok(Tensor::from_data(
        TensorData::new(data, [frames.len(), 3, h, w]),
        device,
    ))
}

fn to_vec(t: Tensor<4>) -> Result<Vec<f32>, TrainError> {
    read_values(t.into_data())
}

/// A tensor's values as `f32`; a tensor of another element type is an error, never an empty
/// or garbage result.
fn read_values(data: TensorData) -> Result<Vec<f32>, TrainError> {
    data.try_into_vec::<f32>()
        .map_err(|e| TrainError::unreadable("net output", e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use monoscale_geom::nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn a_net_output_of_another_element_type_is_an_error_that_names_it() {
        let values = read_values(TensorData::new(vec![1.5f32, -2.0], [2])).unwrap();
        assert_eq!(values, [1.5, -2.0]);
        let err = read_values(TensorData::new(vec![1i64, 2], [2])).unwrap_err();
        assert!(matches!(
            err,
            TrainError::Unreadable {
                what: "net output",
                ..
            }
        ));
        let message = err.to_string();
        assert!(
            message.starts_with("net output could not be read as f32 values"),
            "{message}"
        );
    }

    #[test]
    fn motions_compose_into_poses_from_the_first_frame() {
        // Driving 1 m forward (+z) a frame and turning 0.1 rad about y once: the
        // first frame's origin is 1 m behind the second camera.
        let back = Pose::from_parts(
            Translation3::new(0.0, 0.0, -1.0),
            UnitQuaternion::identity(),
        );
        let turn = UnitQuaternion::from_euler_angles(0.0, 0.1, 0.0);
        let motions = [
            back,
            Pose::from_parts(Translation3::new(0.0, 0.0, -1.0), turn),
        ];
        let poses = compose_motions(&motions);
        assert_eq!(poses.len(), 3);
        assert!((poses[0].translation.vector).norm() < 1e-12);
        assert!((poses[1].translation.vector.z - 1.0).abs() < 1e-12);
        let expected = back.inverse() * motions[1].inverse();
        assert!((poses[2].translation.vector - expected.translation.vector).norm() < 1e-12);
        assert!((poses[2].rotation.angle() - 0.1).abs() < 1e-12);
    }
}
