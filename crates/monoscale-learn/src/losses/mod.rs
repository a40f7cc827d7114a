//! The loss terms of Wagstaff & Kelly 2021 and of the comparisons it makes, one function per
//! term, plus [`LossConfig`] (every weight) and [`LossTerms`] (every term kept for logging, and
//! the weighted total).
//!
//! The paper's equation numbers are not cited here: they could not be checked against the
//! printed paper while this was written, so each term's doc gives its formula instead. Where a
//! form was checked against the reference implementation (utiasSTARS/learned_scale_recovery,
//! `losses.py`, `train_plane.py`, `models/plane_net.py`), the doc says so or says how it
//! differs: SSIM, smoothness, depth consistency and `L_DS` (relative) match; `L_TS` is the
//! Euclidean distance where the reference averages the components' absolute errors (so that
//! the pull keeps the translation's direction); the plane fit subsamples where the reference
//! interpolates; plane consistency is relative to the height where the reference's is
//! absolute.

mod coarse;
mod config;
mod consistency;
mod photometric;
mod plane;
mod scaling;
mod smoothness;
mod supervision;
mod terms;

pub use coarse::{coarse_reconstruction, halve_intrinsics};
pub use config::LossConfig;
pub use consistency::{consistency_weight, depth_consistency, depth_difference, pose_consistency};
pub use photometric::{
    INVALID_ERROR, auto_mask, auto_masked_reconstruction, min_over_sources, photometric_error,
    reconstruction_loss, ssim_dissimilarity,
};
pub use plane::{colour_excess, plane_consistency, plane_region_prior, plane_regulariser};
pub use scaling::{camera_height_loss, depth_scaling_loss, translation_scaling_loss};
pub use smoothness::edge_aware_smoothness;
pub use supervision::{pose_supervision, stereo_consistency};
pub use terms::{LossTerm, LossTerms};

use burn::tensor::Tensor;

/// Smallest mask sum a masked mean divides by: an empty mask gives 0, not NaN.
const MIN_MASK_SUM: f32 = 1e-6;

/// `Σ values · mask / max(Σ mask, 1e-6)` over every element: 0 when the mask is empty.
///
/// Values where the mask is 0 are replaced by 0 before the product, so a NaN or infinite value
/// that the mask discards (an invalid pixel, a batch element without a plane) cannot turn the
/// mean into NaN (`NaN · 0` is NaN) and gets no gradient.
///
/// # Shapes
/// `values` and `mask` of the same shape; returns `[1]`.
pub fn masked_mean<const D: usize>(values: Tensor<D>, mask: Tensor<D>) -> Tensor<1> {
    let total = mask.clone().sum().clamp_min(MIN_MASK_SUM);
    let discarded = mask.clone().equal_elem(0.0);
    (values.mask_fill(discarded, 0.0) * mask).sum() / total
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Device;

    #[test]
    fn discarded_non_finite_values_do_not_reach_the_mean_or_the_gradient() {
        let device = Device::flex().autodiff();
        let values =
            Tensor::<1>::from_floats([f32::NAN, f32::INFINITY, 3.0, 5.0], &device).require_grad();
        let mask = Tensor::<1>::from_floats([0.0, 0.0, 1.0, 0.5], &device);
        let mean = masked_mean(values.clone(), mask);
        let grads = mean.clone().backward();
        let value: f32 = mean.into_scalar();
        assert!((value - (3.0 + 2.5) / 1.5).abs() < 1e-6, "{value}");
        let g: Vec<f32> = values
            .grad(&grads)
            .unwrap()
            .into_data()
            .try_into_vec()
            .unwrap();
        assert_eq!(g, vec![0.0, 0.0, 1.0 / 1.5, 0.5 / 1.5]);
    }
}
