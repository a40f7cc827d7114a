//! A loader batch (plain arrays) as the tensors one training step reads.

use burn::tensor::{Device, Tensor, TensorData};
use monoscale_data::loader::{Batch, StereoView};
use monoscale_geom::{Intrinsics, Pose};

/// One batch on the device. Images are in [0, 1]; `*_inputs` are the colour-jittered copies
/// the nets see, the others are what the losses compare.
#[derive(Debug, Clone)]
pub struct TrainBatch {
    /// Samples in the batch.
    pub len: usize,
    /// Target frames for the losses, `[B, 3, H, W]`.
    pub targets: Tensor<4>,
    /// Previous and next frames for the losses, each `[B, 3, H, W]`.
    pub sources: [Tensor<4>; 2],
    /// Target frames as the nets see them, `[B, 3, H, W]`.
    pub target_inputs: Tensor<4>,
    /// Sources as the nets see them, each `[B, 3, H, W]`.
    pub source_inputs: [Tensor<4>; 2],
    /// Flow target -> previous / next, pixels, each `[B, 2, H, W]` (absent without flow).
    pub flows: Option<[Tensor<4>; 2]>,
    /// Flow previous / next -> target, each `[B, 2, H, W]` (absent unless loaded).
    pub inverse_flows: Option<[Tensor<4>; 2]>,
    /// Intrinsics `K` per sample, `[B, 3, 3]`.
    pub k: Tensor<3>,
    /// `K⁻¹` per sample, `[B, 3, 3]`.
    pub inv_k: Tensor<3>,
    /// Known camera height per sample, metres.
    pub camera_heights_m: Vec<f32>,
    /// Ground-truth `T_source_target` for the previous and the next source, each
    /// `[B, 4, 4]`, when every sample has one (pose supervision).
    pub motions_gt: Option<[Tensor<3>; 2]>,
    /// The targets seen by the stereo partner camera, when every sample has them.
    pub stereo: Option<StereoBatch>,
}

/// The stereo partner's view of a batch's targets.
#[derive(Debug, Clone)]
pub struct StereoBatch {
    /// The partner images, `[B, 3, H, W]` in [0, 1].
    pub images: Tensor<4>,
    /// Per sample, the partner's position along the target camera's +x axis, metres.
    pub offsets_m: Vec<f32>,
}

impl TrainBatch {
    /// Moves `batch` onto `device`.
    pub fn from_batch(batch: &Batch, device: &Device) -> Self {
        let (b, h, w) = (batch.len, batch.height, batch.width);
        let image = |data: &[f32]| image_tensor(data, [b, 3, h, w], device);
        let flow = |pair: &[Vec<f32>; 2]| {
            (!pair[0].is_empty()).then(|| {
                [
                    image_tensor(&pair[0], [b, 2, h, w], device),
                    image_tensor(&pair[1], [b, 2, h, w], device),
                ]
            })
        };
        let (k, inv_k) = intrinsics_tensors(&batch.intrinsics, device);
        Self {
            len: b,
            targets: image(&batch.targets),
            sources: [image(&batch.sources[0]), image(&batch.sources[1])],
            target_inputs: image(&batch.target_inputs),
            source_inputs: [
                image(&batch.source_inputs[0]),
                image(&batch.source_inputs[1]),
            ],
            flows: flow(&batch.flows),
            inverse_flows: flow(&batch.inverse_flows),
            k,
            inv_k,
            camera_heights_m: batch.camera_height_m.iter().map(|&h| h as f32).collect(),
            motions_gt: motion_tensors(&batch.motions_gt, device),
            stereo: stereo_batch(&batch.stereo, [b, 3, h, w], device),
        }
    }
}

/// The samples' `T_source_target` as `[B, 4, 4]` for source 0 and 1; `None` unless every
/// sample has them.
fn motion_tensors(motions: &[Option<[Pose; 2]>], device: &Device) -> Option<[Tensor<3>; 2]> {
    let all: Vec<&[Pose; 2]> = motions.iter().map(Option::as_ref).collect::<Option<_>>()?;
    if all.is_empty() {
        return None;
    }
    let source = |k: usize| {
        let data: Vec<f32> = all
            .iter()
            .flat_map(|m| {
                // Row-major: nalgebra stores column-major, so read the transpose's columns.
                let rows = m[k].to_homogeneous().transpose();
                rows.iter().map(|&v| v as f32).collect::<Vec<_>>()
            })
            .collect();
        Tensor::from_data(TensorData::new(data, [all.len(), 4, 4]), device)
    };
    Some([source(0), source(1)])
}

/// The samples' stereo views on `device`; `None` unless every sample has one.
fn stereo_batch(
    views: &[Option<StereoView>],
    shape: [usize; 4],
    device: &Device,
) -> Option<StereoBatch> {
    let views: Vec<&StereoView> = views.iter().map(Option::as_ref).collect::<Option<_>>()?;
    if views.is_empty() {
        return None;
    }
    let data: Vec<f32> = views
        .iter()
        .flat_map(|v| v.image.data.iter().copied())
        .collect();
    Some(StereoBatch {
        images: image_tensor(&data, shape, device),
        offsets_m: views.iter().map(|v| v.offset_m as f32).collect(),
    })
}

fn image_tensor(data: &[f32], shape: [usize; 4], device: &Device) -> Tensor<4> {
    Tensor::from_data(TensorData::new(data.to_vec(), shape), device)
}

/// `K` and `K⁻¹` of each sample, `[B, 3, 3]` each (`K⁻¹` in closed form; focal lengths are
/// positive, which `Intrinsics::new` guarantees).
pub fn intrinsics_tensors(intrinsics: &[Intrinsics], device: &Device) -> (Tensor<3>, Tensor<3>) {
    let b = intrinsics.len();
    let mut k = Vec::with_capacity(9 * b);
    let mut inv = Vec::with_capacity(9 * b);
    for i in intrinsics {
        let (fx, fy, cx, cy) = (i.fx as f32, i.fy as f32, i.cx as f32, i.cy as f32);
        k.extend([fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]);
        inv.extend([
            1.0 / fx,
            0.0,
            -cx / fx,
            0.0,
            1.0 / fy,
            -cy / fy,
            0.0,
            0.0,
            1.0,
        ]);
    }
    (
        Tensor::from_data(TensorData::new(k, [b, 3, 3]), device),
        Tensor::from_data(TensorData::new(inv, [b, 3, 3]), device),
    )
}
