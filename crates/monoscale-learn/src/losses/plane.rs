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
//!
//! Beyond the paper, [`colour_excess`] can add an appearance cost to `r` (see its doc).

use std::ops::Range;

use burn::tensor::{Device, Tensor, TensorData, TensorReadError};
use monoscale_geom::nalgebra::{Matrix3, Vector3};

use crate::geometry::backproject;
use crate::scale::GroundPlane;

/// Floor on the mask inside the regulariser's logarithm.
const MIN_MASK: f32 = 1e-6;
/// Floor on the reference plane's height (metres) the residual is divided by.
const MIN_HEIGHT_M: f32 = 1e-3;

/// The plane-net training region's rows and columns: rows `⌊6H/7⌋..H`, columns
/// `⌊0.45W⌋..⌊0.55W⌋` (at least one row and one column).
fn plane_region_bounds(height: usize, width: usize) -> (Range<usize>, Range<usize>) {
    let row_start = (6 * height / 7).min(height.saturating_sub(1));
    let col_start = (45 * width / 100).min(width.saturating_sub(1));
    let col_end = (55 * width / 100).max(col_start + 1).min(width);
    (row_start..height, col_start..col_end)
}

/// The plane-net training region as a `[1, 1, height, width]` 0/1 mask
/// ([`plane_region_bounds`]).
pub fn plane_region_prior(height: usize, width: usize, device: &Device) -> Tensor<4> {
    let (rows, cols) = plane_region_bounds(height, width);
    let data: Vec<f32> = (0..height * width)
        .map(|i| {
            let (r, c) = (i / width, i % width);
            if rows.contains(&r) && cols.contains(&c) {
                1.0
            } else {
                0.0
            }
        })
        .collect();
    Tensor::from_data(TensorData::new(data, [1, 1, height, width]), device)
}

/// Colour distances up to this many standard deviations of the training region's colours
/// cost nothing in [`colour_excess`]: the road's own texture scatters that far.
pub const COLOUR_FREE_SIGMAS: f64 = 2.0;
/// Spread (in image intensity, images in [0, 1]) added to each colour channel's spread in the
/// training region, so that a region of one flat colour still gives finite distances.
const MIN_COLOUR_STD: f64 = 0.02;

/// Each pixel's colour distance from the training region, beyond what the road's own texture
/// explains: the Mahalanobis distance of its RGB from the region's mean colour under the
/// region's colour covariance (plus `MIN_COLOUR_STD²` on the diagonal), less
/// [`COLOUR_FREE_SIGMAS`], floored at 0. A constant of the images (no gradient).
///
/// Beyond the paper: stage 2 adds it, weighted by `loss.plane_appearance`, to the plane
/// distance the mask pays for, so a surface near the road's height in the depth but unlike
/// the road in colour (a raised sidewalk the depth does not resolve) leaves the mask
/// (docs/architecture.md, "Stage 2's appearance term"; the measurements: docs/training.md,
/// "Stage 2's appearance term: an experiment"). An image whose region
/// holds a non-finite value, or that is not RGB, gets no appearance cost.
///
/// # Shapes
/// `images` `[B, 3, H, W]`; returns `[B, 1, H, W]`.
pub fn colour_excess(images: Tensor<4>) -> Result<Tensor<4>, TensorReadError> {
    let device = images.device();
    let [b, channels, h, w] = images.dims();
    if channels != 3 {
        return Ok(Tensor::zeros([b, 1, h, w], &device));
    }
    let values: Vec<f32> = images.try_into_vec_as::<f32>()?;
    let (rows, cols) = plane_region_bounds(h, w);
    let plane = h * w;
    let colour = |image: &[f32], pixel: usize| {
        Vector3::new(
            f64::from(image[pixel]),
            f64::from(image[plane + pixel]),
            f64::from(image[2 * plane + pixel]),
        )
    };
    let mut excess = vec![0.0f32; b * plane];
    for (image, out) in values
        .chunks_exact(3 * plane)
        .zip(excess.chunks_exact_mut(plane))
    {
        let region: Vec<Vector3<f64>> = rows
            .clone()
            .flat_map(|r| cols.clone().map(move |c| r * w + c))
            .map(|pixel| colour(image, pixel))
            .collect();
        let count = region.len() as f64;
        let mean = region.iter().sum::<Vector3<f64>>() / count;
        let covariance = region
            .iter()
            .map(|c| (c - mean) * (c - mean).transpose())
            .sum::<Matrix3<f64>>()
            / count
            + Matrix3::identity() * MIN_COLOUR_STD.powi(2);
        let Some(cholesky) = covariance.cholesky() else {
            continue; // only a non-finite colour in the region makes it singular: no cost here
        };
        for (pixel, slot) in out.iter_mut().enumerate() {
            let offset = colour(image, pixel) - mean;
            let distance = offset.dot(&cholesky.solve(&offset)).max(0.0).sqrt();
            if distance.is_finite() {
                *slot = (distance - COLOUR_FREE_SIGMAS).max(0.0) as f32;
            }
        }
    }
    Ok(Tensor::from_data(
        TensorData::new(excess, [b, 1, h, w]),
        &device,
    ))
}

/// Plane consistency: `mean_pixels(M · (|n̂ · p - h| / h + a))` against a detached reference
/// plane (see the module doc), averaged over the batch elements whose reference plane is
/// valid. `appearance` is an extra per-pixel cost `a` (the weighted [`colour_excess`]; `None`
/// for the paper's term).
///
/// # Shapes
/// `plane_mask`, `depth_m`, `appearance` `[B, 1, H, W]`, `inv_k` `[B, 3, 3]`; returns `[1]`.
pub fn plane_consistency(
    plane_mask: Tensor<4>,
    depth_m: Tensor<4>,
    inv_k: Tensor<3>,
    reference: &GroundPlane,
    appearance: Option<Tensor<4>>,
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
    let mut residual = ((points * normal).sum_dim(1) - height.clone()).abs() / height; // [B, 1, N]
    if let Some(appearance) = appearance {
        residual = residual + appearance.detach().reshape([b, 1, h * w]);
    }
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

    /// A 14x20 image (its training region: rows 12-13, columns 9-10) of dark grey with a
    /// little grey texture, `bright` painted over columns 0-4, `region_value` (if any) over
    /// one region pixel's red channel.
    fn street_image(bright: [f32; 3], region_value: Option<f32>) -> Tensor<4> {
        let (h, w) = (14, 20);
        let mut data = vec![0.0f32; 3 * h * w];
        for pixel in 0..h * w {
            let texture = 0.01 * ((pixel * 7) % 5) as f32;
            for ch in 0..3 {
                data[ch * h * w + pixel] = match pixel % w < 5 {
                    true => bright[ch],
                    false => 0.25 + texture,
                };
            }
        }
        if let Some(value) = region_value {
            data[12 * w + 9] = value;
        }
        Tensor::from_data(TensorData::new(data, [1, 3, h, w]), &Device::flex())
    }

    #[test]
    fn colour_excess_is_zero_on_the_regions_colour_and_grows_away_from_it() {
        let excess: Vec<f32> = colour_excess(street_image([0.5, 0.5, 0.45], None))
            .unwrap()
            .try_into_vec_as::<f32>()
            .unwrap();
        let w = 20;
        assert!(excess.iter().all(|e| e.is_finite() && *e >= 0.0));
        assert!(
            (0..excess.len())
                .filter(|p| p % w >= 5)
                .all(|p| excess[p] == 0.0),
            "the region's own colours cost nothing"
        );
        // A paving twice as bright as the asphalt is many spreads away.
        assert!(excess[0] > 5.0, "bright paving: {}", excess[0]);
        // Nearer in colour costs less.
        let nearer = colour_excess(street_image([0.32, 0.32, 0.3], None))
            .unwrap()
            .try_into_vec_as::<f32>()
            .unwrap();
        assert!(
            nearer[0] > 0.0 && nearer[0] < excess[0],
            "{} vs {}",
            nearer[0],
            excess[0]
        );
    }

    #[test]
    fn colour_excess_of_a_non_finite_region_is_zero() {
        let excess: Vec<f32> = colour_excess(street_image([0.5, 0.5, 0.45], Some(f32::NAN)))
            .unwrap()
            .try_into_vec_as::<f32>()
            .unwrap();
        assert!(excess.iter().all(|e| *e == 0.0));
    }

    #[test]
    fn appearance_adds_to_the_plane_distance_where_the_mask_is_on() {
        let device = Device::flex();
        // The difference the appearance makes does not depend on the depth: any will do.
        let (h, w) = (14, 20);
        let depth = Tensor::ones([1, 1, h, w], &device);
        let inv_k = Tensor::<2>::eye(3, &device).reshape([1, 3, 3]);
        let one = || Tensor::from_data(TensorData::new(vec![1.0f32], [1]), &device);
        let reference = GroundPlane {
            normal: Tensor::from_data(TensorData::new(vec![0.0f32, 1.0, 0.0], [1, 3]), &device),
            height_m: one(),
            scale: one(),
            known_height_m: one(),
            valid: one(),
        };
        let mask = Tensor::ones([1, 1, h, w], &device);
        let appearance = colour_excess(street_image([0.5, 0.5, 0.45], None)).unwrap();
        let base: f32 =
            plane_consistency(mask.clone(), depth.clone(), inv_k.clone(), &reference, None)
                .into_scalar();
        let with: f32 = plane_consistency(
            mask,
            depth,
            inv_k,
            &reference,
            Some(appearance.clone().mul_scalar(0.2)),
        )
        .into_scalar();
        let added: f32 = appearance.mean().into_scalar();
        assert!(((with - base) - 0.2 * added).abs() < 1e-4 * added.max(1.0));
        assert!(added > 0.0);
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
