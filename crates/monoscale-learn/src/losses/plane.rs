//! Training signal for the plane (ground-mask) network: the plane-consistency term and its
//! regulariser, and the fixed lower-centre region assumed to be road.
//!
//! Interpretation (docs/architecture.md gives the region and the weights `lambda_plane = 25`,
//! `lambda_reg = 0.05`, not the formulas): a reference plane is fitted to the depth net's
//! points inside [`plane_region_prior`] (rows `6H/7..H`, columns `0.45W..0.55W`, directly in
//! front of the car, which is road in nearly every driving frame) and detached. The mask `M`
//! (plane net output, sigmoid) then pays `lambda_plane · M · r` for every pixel whose point is
//! off that plane, `r = |n̂ · p - h| / h` being the point's distance to the plane relative to the
//! height (scale-free, since the depth net need not be metric yet), and
//! `lambda_reg · (-log M)` everywhere, which keeps the trivial all-zero mask from winning.
//! The per-pixel optimum is `M* = min(1, lambda_reg / (lambda_plane r))`: the mask stays on
//! where `r < lambda_reg / lambda_plane = 0.2 %` and decays as `1 / r` off the plane.
//!
//! The reference implementation has the same structure (an unweighted fit over the region, its
//! mean height, `M · |n̂ · p - h|`, binary cross-entropy against 1 as the regulariser) but an
//! absolute residual in its 30 m depth unit, so there the mask stays on within about
//! `0.05 / 25 · 30 m = 6 cm` of the plane at whatever scale the stage-1 depth net has; here the
//! band is 0.2 % of the fitted height (3.4 mm at 1.70 m) at any scale. The plane fit weighs
//! points by `M³` and normalises by the total weight, so what matters for scale recovery is
//! that road pixels get a much larger mask than the rest, which both forms give.

use burn::tensor::{Device, Tensor, TensorData};

use crate::geometry::backproject;
use crate::scale::GroundPlane;

/// Floor on the mask inside the regulariser's logarithm.
const MIN_MASK: f32 = 1e-6;
/// Floor on the reference plane's height (metres) the residual is divided by.
const MIN_HEIGHT_M: f32 = 1e-3;

/// The plane-net training region as a `[1, 1, height, width]` 0/1 mask: rows
/// `⌊6H/7⌋..H`, columns `⌊0.45W⌋..⌊0.55W⌋` (at least one row and one column).
pub fn plane_region_prior(height: usize, width: usize, device: &Device) -> Tensor<4> {
    let row_start = (6 * height / 7).min(height.saturating_sub(1));
    let col_start = (45 * width / 100).min(width.saturating_sub(1));
    let col_end = (55 * width / 100).max(col_start + 1).min(width);
    let data: Vec<f32> = (0..height * width)
        .map(|i| {
            let (r, c) = (i / width, i % width);
            if r >= row_start && (col_start..col_end).contains(&c) {
                1.0
            } else {
                0.0
            }
        })
        .collect();
    Tensor::from_data(TensorData::new(data, [1, 1, height, width]), device)
}

/// Plane consistency: `mean_pixels(M · |n̂ · p - h| / h)` against a detached reference plane
/// (see the module doc), averaged over the batch elements whose reference plane is valid.
///
/// # Shapes
/// `plane_mask`, `depth_m` `[B, 1, H, W]`, `inv_k` `[B, 3, 3]`; returns `[1]`.
pub fn plane_consistency(
    plane_mask: Tensor<4>,
    depth_m: Tensor<4>,
    inv_k: Tensor<3>,
    reference: &GroundPlane,
) -> Tensor<1> {
    let [b, _, h, w] = depth_m.dims();
    let points = backproject(depth_m, inv_k); // [B, 3, N]
    let normal = reference.normal.clone().detach().reshape([b, 3, 1]);
    let height = reference
        .height_m
        .clone()
        .detach()
        .clamp_min(MIN_HEIGHT_M)
        .reshape([b, 1, 1]);
    let residual = ((points * normal).sum_dim(1) - height.clone()).abs() / height; // [B, 1, N]
    let per_image = (plane_mask.reshape([b, 1, h * w]) * residual)
        .mean_dim(2)
        .reshape([b]);
    super::masked_mean(per_image, reference.valid.clone())
}

/// Plane regulariser: `mean(-log M)`, the cross-entropy of the mask against "plane
/// everywhere", which counters the consistency term's pull toward an empty mask.
///
/// # Shapes
/// `plane_mask` `[B, 1, H, W]` in (0, 1]; returns `[1]`.
pub fn plane_regulariser(plane_mask: Tensor<4>) -> Tensor<1> {
    plane_mask.clamp_min(MIN_MASK).log().neg().mean()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn region_matches_the_design_at_192x640() {
        let device = Device::flex();
        let prior = plane_region_prior(192, 640, &device);
        let total: f32 = prior.clone().sum().into_scalar();
        assert_eq!(total, ((192 - 164) * (352 - 288)) as f32);
        let row: Vec<f32> = prior
            .narrow(2, 191, 1)
            .reshape([640])
            .into_data()
            .try_into_vec()
            .unwrap();
        assert_eq!(row[287], 0.0);
        assert_eq!(row[288], 1.0);
        assert_eq!(row[351], 1.0);
        assert_eq!(row[352], 0.0);
    }

    #[test]
    fn regulariser_is_zero_for_a_full_mask_and_finite_for_an_empty_one() {
        let device = Device::flex();
        let full: f32 = plane_regulariser(Tensor::ones([1, 1, 3, 3], &device)).into_scalar();
        assert_eq!(full, 0.0);
        let empty: f32 = plane_regulariser(Tensor::zeros([1, 1, 3, 3], &device)).into_scalar();
        assert!(empty.is_finite() && empty > 10.0);
    }
}
