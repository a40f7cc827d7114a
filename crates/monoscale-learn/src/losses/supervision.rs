//! The paper's comparison signals: pose supervision with ground-truth relative poses, and
//! stereo left-right photometric consistency with the known baseline.

use burn::tensor::Tensor;

use super::{masked_mean, photometric_error};
use crate::geometry::{stereo_transform, warp};

/// Pose supervision: the mean absolute difference between the top three rows (rotation
/// entries and translation in metres) of the predicted and ground-truth `T_source_target`.
/// (The reference implementation uses the squared difference of the 6-vectors, times 100, for
/// the forward and the inverse pose; this L1 on the matrices needs no logarithm of the truth
/// and weighs rotation and translation errors alike.)
///
/// # Shapes
/// Both `[B, 4, 4]`; returns `[1]`.
pub fn pose_supervision(t_source_target: Tensor<3>, t_source_target_gt: Tensor<3>) -> Tensor<1> {
    (t_source_target.narrow(1, 0, 3) - t_source_target_gt.narrow(1, 0, 3))
        .abs()
        .mean()
}

/// Stereo consistency: the partner camera's image warped into this camera's view through
/// this camera's depth and the known `T_partner_camera` ([`stereo_transform`], one offset per
/// sample), scored by [`photometric_error`] over the valid pixels. Metric by construction,
/// since the offsets are in metres.
///
/// # Shapes
/// `image`, `partner` `[B, C, H, W]`, `depth_m` `[B, 1, H, W]`, `k`, `inv_k` `[B, 3, 3]`,
/// `offsets_m` `B` values; returns `[1]`.
pub fn stereo_consistency(
    image: Tensor<4>,
    partner: Tensor<4>,
    depth_m: Tensor<4>,
    k: Tensor<3>,
    inv_k: Tensor<3>,
    offsets_m: &[f32],
    ssim_weight: f32,
) -> Tensor<1> {
    let t_partner_camera = stereo_transform(offsets_m, &image.device());
    let (warped, valid) = warp(partner, depth_m, t_partner_camera, k, inv_k);
    masked_mean(photometric_error(image, warped, ssim_weight), valid)
}
