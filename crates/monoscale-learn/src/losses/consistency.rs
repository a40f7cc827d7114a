//! Geometric consistency between the predictions of two views: depth consistency (the
//! transformed target depth against the source depth) and pose consistency (the forward pose
//! against the inverse one).

use burn::tensor::Tensor;

use super::masked_mean;
use crate::geometry::translation_of;

/// Floor on `D'_s + D_s^interp` (metres) in the normalised depth difference.
const MIN_DEPTH_SUM_M: f32 = 1e-3;

/// Depth consistency: the normalised difference `|D'_s - D_s^interp| / (D'_s + D_s^interp)`
/// averaged over the valid pixels, where `D'_s` is the depth of each target pixel's point in
/// the source frame ([`crate::geometry::Reprojection::depth_in_source_m`]) and `D_s^interp`
/// the predicted source depth sampled at its projection ([`crate::geometry::sample`]).
///
/// # Shapes
/// All `[B, 1, H, W]`; returns `[1]` (0 when no pixel is valid).
pub fn depth_consistency(
    depth_in_source_m: Tensor<4>,
    sampled_source_depth_m: Tensor<4>,
    valid: Tensor<4>,
) -> Tensor<1> {
    masked_mean(
        depth_difference(depth_in_source_m, sampled_source_depth_m),
        valid,
    )
}

/// The normalised depth difference `|D'_s - D_s^interp| / (D'_s + D_s^interp)` per pixel, in
/// [0, 1] (the sum floored at 1 mm): the map [`depth_consistency`] averages.
///
/// # Shapes
/// Both `[B, 1, H, W]`; returns `[B, 1, H, W]`.
pub fn depth_difference(
    depth_in_source_m: Tensor<4>,
    sampled_source_depth_m: Tensor<4>,
) -> Tensor<4> {
    let difference = (depth_in_source_m.clone() - sampled_source_depth_m.clone()).abs();
    let sum = (depth_in_source_m + sampled_source_depth_m).clamp_min(MIN_DEPTH_SUM_M);
    (difference / sum).clamp(0.0, 1.0)
}

/// The weight `1 - depth_difference` that Bian et al. (2019, SC-SfMLearner; the reference
/// implementation's `with_depth_mask`) put on each pixel's photometric error: a pixel whose
/// two depth predictions disagree (an occlusion, a moving object) counts less. Not detached,
/// as in the reference: the depth-consistency term keeps the disagreement from growing to
/// hide photometric error.
///
/// # Shapes
/// `[B, 1, H, W]` (a [`depth_difference`] map); returns `[B, 1, H, W]` in [0, 1].
pub fn consistency_weight(depth_difference: Tensor<4>) -> Tensor<4> {
    depth_difference.neg().add_scalar(1.0)
}

/// Pose consistency: the forward pose `T_source_target` (net called with (target, source)) and
/// the inverse pose `T_target_source` (net called with (source, target)) should compose to the
/// identity; the term is the mean absolute translation (metres) of `T_fwd · T_inv`, over the
/// three components and the batch. (The reference implementation compares the two 6-vectors
/// directly, `mean |ξ_fwd + ξ_inv|`, rotation included; composing the transforms is exact for
/// large motions too, and the rotation is checked by the reconstruction terms.)
///
/// # Shapes
/// Both `[B, 4, 4]`; returns `[1]`.
pub fn pose_consistency(t_source_target: Tensor<3>, t_target_source: Tensor<3>) -> Tensor<1> {
    translation_of(t_source_target.matmul(t_target_source))
        .abs()
        .mean()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{se3_exp, transform_inverse};
    use burn::tensor::Device;

    #[test]
    fn exact_inverse_poses_are_consistent_and_others_are_not() {
        let device = Device::flex();
        let xi = Tensor::<2>::from_floats([[0.1, 0.0, 1.2, 0.01, -0.02, 0.0]], &device);
        let fwd = se3_exp(xi);
        let exact: f32 =
            pose_consistency(fwd.clone(), transform_inverse(fwd.clone())).into_scalar();
        assert!(exact < 1e-6, "{exact}");
        let off: f32 = pose_consistency(fwd.clone(), fwd).into_scalar();
        assert!(off > 0.5, "{off}");
    }

    #[test]
    fn consistency_weight_is_one_where_depths_agree_and_falls_with_disagreement() {
        let device = Device::flex();
        let projected =
            Tensor::<1>::from_floats([5.0, 3.0, 1.0, 2.0], &device).reshape([1, 1, 2, 2]);
        let sampled = Tensor::<1>::from_floats([5.0, 1.0, 3.0, 6.0], &device).reshape([1, 1, 2, 2]);
        let weight: Vec<f32> = consistency_weight(depth_difference(projected, sampled))
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        // |a - b| / (a + b): 0, 0.5, 0.5, 0.5; weights 1 - that.
        for (got, want) in weight.iter().zip([1.0, 0.5, 0.5, 0.5]) {
            assert!((got - want).abs() < 1e-6, "{weight:?}");
        }
    }
}
