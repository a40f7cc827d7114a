//! Inference with the nets of a training run alone: metric depth per frame, the ground mask,
//! the plane-fit scale factor, and the egomotion between consecutive frames
//! (docs/architecture.md, "Inference").

use std::path::Path;

use burn::tensor::{Device, Tensor, TensorData};
use monoscale_data::image_buf::ImageF32;
use monoscale_geom::Intrinsics;

use crate::checkpoint::checkpoint_paths;
use crate::geometry::se3_exp;
use crate::nets::{DepthNet, EgomotionNet, PlaneNet};
use crate::scale::fit_ground_plane;
use crate::train::{RunDir, RunInfo, TrainConfig, TrainError, intrinsics_tensors};

/// The nets of a run, in eval mode on a plain (non-autodiff) device.
pub struct RunModel {
    /// The run's settings.
    pub config: TrainConfig,
    /// What the run is.
    pub info: RunInfo,
    depth: DepthNet,
    egomotion: Option<EgomotionNet>,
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
        let depth = crate::train::load_net::<DepthNet>(&dir, &config.depth_net(), device)?;
        let has = |name: &str| dir.join(format!("{name}.bpk")).is_file();
        let egomotion = if has("egomotion") {
            Some(crate::train::load_net::<EgomotionNet>(
                &dir,
                &config.egomotion_net(),
                device,
            )?)
        } else {
            None
        };
        let plane = if checkpoint_paths::<PlaneNet>(&dir).1.is_file() {
            Some(crate::train::load_net::<PlaneNet>(
                &dir,
                &config.plane_net(),
                device,
            )?)
        } else {
            None
        };
        Ok(Self {
            config,
            info,
            depth,
            egomotion,
            plane,
            device: device.clone(),
        })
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
                );
                let valid = fit.valid_flags();
                let scale: Vec<f32> = to_vec(fit.scale.reshape([b, 1, 1, 1]));
                let scale = scale
                    .into_iter()
                    .zip(valid)
                    .map(|(s, ok)| ok.then_some(f64::from(s)))
                    .collect();
                (Some(to_vec(mask)), scale)
            }
            None => (None, vec![None; b]),
        };
        let depth = to_vec(depth);
        let n = h * w;
        Ok((0..b)
            .map(|i| FramePrediction {
                depth_m: depth[i * n..(i + 1) * n].to_vec(),
                plane_mask: mask.as_ref().map(|m| m[i * n..(i + 1) * n].to_vec()),
                scale_factor: scale[i],
            })
            .collect())
    }

    /// `T_source_target` (4x4, row-major) for each `(target, source, flow target->source)`;
    /// `None` when the run has no egomotion net.
    pub fn predict_motion(
        &self,
        targets: &[&ImageF32],
        sources: &[&ImageF32],
        flows: &[(&[f32], &[f32])],
    ) -> Result<Option<Vec<[f64; 16]>>, TrainError> {
        let Some(egomotion) = &self.egomotion else {
            return Ok(None);
        };
        let (h, w) = self.size();
        let b = targets.len();
        let t = stack_images(targets, h, w, &self.device)?;
        let s = stack_images(sources, h, w, &self.device)?;
        let mut flow = Vec::with_capacity(b * 2 * h * w);
        for (u, v) in flows {
            flow.extend_from_slice(u);
            flow.extend_from_slice(v);
        }
        let flow = Tensor::<4>::from_data(TensorData::new(flow, [b, 2, h, w]), &self.device);
        let pose = egomotion.forward(t, s, flow)?;
        let matrices: Vec<f32> = se3_exp(pose).into_data().try_into_vec().unwrap_or_default();
        Ok(Some(
            matrices
                .chunks_exact(16)
                .map(|m| std::array::from_fn(|i| f64::from(m[i])))
                .collect(),
        ))
    }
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

fn to_vec(t: Tensor<4>) -> Vec<f32> {
    t.into_data().try_into_vec().unwrap_or_default()
}
