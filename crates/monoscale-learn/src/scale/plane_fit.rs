//! The weighted least-squares plane fit on tensors: `n = (Pᵀ W P)⁻¹ Pᵀ W 1`, `n̂ = n / |n|`,
//! `h = Σ w (p · n̂) / Σ w`, `s = h_known / h` (detached), batched and differentiable.
//!
//! The 3×3 system is solved in closed form (adjugate over determinant) after dividing by `Σ w`,
//! so its entries are weighted second moments in m² whatever the image size. A batch element
//! whose weights sum to about zero, whose points do not span a plane, or whose fitted height is
//! not positive is reported invalid (`valid = 0`, `s = 1`) and computed from safe stand-in values,
//! so neither the value nor the gradient is ever NaN.
//!
//! With a Cauchy scale `c > 0` the fit is the robust one of docs/architecture.md ("The robust
//! plane fit", beyond the paper): [`ROBUST_ITERATIONS`] refits, each point's weight times
//! `1 / (1 + (r / c)²)` of its relative distance `r = (n̂ · p − ĥ) / ĥ` from the previous plane.
//! The reweighting is detached: the gradient flows through the last fit's points and weights.

use burn::tensor::module::avg_pool2d;
use burn::tensor::ops::AvgPoolOptions;
use burn::tensor::{Device, Tensor};
use monoscale_geom::{MASK_WEIGHT_POWER, ROBUST_ITERATIONS};

use crate::geometry::pixel_grid;

/// Mask and depth are subsampled by this factor before the fit (every 4th pixel in each
/// direction, starting at pixel 0), as in the reference implementation. Subsampling, unlike
/// averaging, keeps each point exactly on the surface it was measured on.
pub const PLANE_DOWNSAMPLE: usize = 4;
/// Total weight below which a batch element has no plane (the mask is empty).
const MIN_TOTAL_WEIGHT: f32 = 1e-6;
/// Smallest `det(M) / (tr(M) / 3)³` of the normalised moment matrix `M` for which the points
/// are taken to span a plane (a scale-free test: 1 for an isotropic cloud, 0 for a line).
const MIN_RELATIVE_DET: f32 = 1e-7;
/// Smallest fitted height (metres) accepted as a ground plane.
const MIN_HEIGHT_M: f32 = 1e-3;
/// Floor on `|n|` before normalising (n has magnitude 1/h, so this is never hit by a valid fit).
const MIN_NORMAL_NORM: f32 = 1e-12;

/// A batch of fitted ground planes `n̂ · p = h` in camera coordinates.
#[derive(Debug, Clone)]
pub struct GroundPlane {
    /// Unit normals pointing from the camera toward the plane, `[B, 3]`.
    pub normal: Tensor<2>,
    /// Camera heights above the plane (metres), `[B]`, differentiable (the naive `L_cam` uses it).
    pub height_m: Tensor<1>,
    /// Scale factors `s = h_known / h`, `[B]`, detached; 1 where no plane was found.
    pub scale: Tensor<1>,
    /// The known camera heights `h_known` the factors refer to (metres), `[B]`; 1 m stands in
    /// for an unusable height, whose element is then invalid.
    pub known_height_m: Tensor<1>,
    /// 1 where a plane was found, else 0, `[B]`.
    pub valid: Tensor<1>,
}

impl GroundPlane {
    /// Per-element validity as booleans (reads the tensor back to the host).
    pub fn valid_flags(&self) -> Vec<bool> {
        let v: Vec<f32> = self
            .valid
            .clone()
            .into_data()
            .try_into_vec()
            .expect("valid is an f32 tensor");
        v.into_iter().map(|x| x > 0.5).collect()
    }
}

/// Fits the ground plane to predicted depth weighted by the plane network's mask
/// (docs/architecture.md "Scale recovery"): weights `w = mask³`; mask and depth subsampled by
/// [`PLANE_DOWNSAMPLE`]; points back-projected at their full-resolution pixel coordinates.
/// `cauchy_scale` as [`fit_plane_to_points`] (0: the paper's plain weighted least squares).
///
/// # Shapes
/// `plane_mask` and `depth_m` `[B, 1, H, W]`, `inv_k` `[B, 3, 3]` (full-resolution intrinsics),
/// `camera_heights_m` one known height per batch element (a batch may mix cameras).
///
/// # Panics
/// If `camera_heights_m` does not hold `B` heights.
pub fn fit_ground_plane(
    plane_mask: Tensor<4>,
    depth_m: Tensor<4>,
    inv_k: Tensor<3>,
    camera_heights_m: &[f32],
    cauchy_scale: f32,
) -> GroundPlane {
    let [b, _, _, _] = depth_m.dims();
    let subsample = AvgPoolOptions::new([1, 1]).with_stride([PLANE_DOWNSAMPLE, PLANE_DOWNSAMPLE]);
    let mask = avg_pool2d(plane_mask, subsample.clone()); // [B, 1, h, w]
    let depth = avg_pool2d(depth_m, subsample); // [B, 1, h, w]
    let [_, _, h, w] = depth.dims();
    let device = depth.device();
    let pixels = subsampled_pixels(h, w, &device).expand([b, 3, h * w]); // [B, 3, n]
    let points = inv_k.matmul(pixels) * depth.reshape([b, 1, h * w]); // [B, 3, n]
    let weights = mask.powi_scalar(MASK_WEIGHT_POWER).reshape([b, h * w]); // [B, n]
    fit_plane_to_points(points, weights, camera_heights_m, cauchy_scale)
}

/// Full-resolution homogeneous coordinates of the subsampled pixels, `[1, 3, h * w]`.
fn subsampled_pixels(h: usize, w: usize, device: &Device) -> Tensor<3> {
    let step = PLANE_DOWNSAMPLE as f32;
    let scale = Tensor::<3>::from_floats([[[step], [step], [1.0]]], device);
    pixel_grid(h, w, device) * scale
}

/// The plane fit of the module doc on explicit points: the weighted least-squares fit, then,
/// for a Cauchy scale `cauchy_scale > 0` (finite), the robust refits (as
/// `monoscale_geom::fit_plane_robust`, which it is tested against). An element without a
/// plane is not reweighted.
///
/// A known height that is not positive and finite (callers validate it; monoscale-data does
/// when it reads a sample) marks its element invalid, `s = 1`, so that it cannot put a NaN or
/// infinite scale into the scaling losses.
///
/// # Shapes
/// `points` `[B, 3, N]` (camera frame, metres), `weights` `[B, N]` (non-negative),
/// `camera_heights_m` one known height per batch element.
///
/// # Panics
/// If `camera_heights_m` does not hold `B` heights.
pub fn fit_plane_to_points(
    points: Tensor<3>,
    weights: Tensor<2>,
    camera_heights_m: &[f32],
    cauchy_scale: f32,
) -> GroundPlane {
    let mut fit = weighted_fit(points.clone(), weights.clone(), camera_heights_m);
    if !(cauchy_scale.is_finite() && cauchy_scale > 0.0) {
        return fit;
    }
    let fixed_points = points.clone().detach();
    for _ in 0..ROBUST_ITERATIONS {
        let reweight = cauchy_weights(fixed_points.clone(), &fit, cauchy_scale);
        fit = weighted_fit(points.clone(), weights.clone() * reweight, camera_heights_m);
    }
    fit
}

/// The detached Cauchy weights `1 / (1 + (r / c)²)`, `[B, N]`, of `points` `[B, 3, N]` against
/// `fit`, with `r = (n̂ · p − ĥ) / ĥ`; 1 for every point of an element without a plane.
fn cauchy_weights(points: Tensor<3>, fit: &GroundPlane, cauchy_scale: f32) -> Tensor<2> {
    let [b, _, n] = points.dims();
    let normal = fit.normal.clone().detach().reshape([b, 3, 1]);
    let height = fit
        .height_m
        .clone()
        .detach()
        .reshape([b, 1, 1])
        .clamp_min(MIN_HEIGHT_M);
    let relative = ((points * normal).sum_dim(1) - height.clone()) / height; // [B, 1, N]
    let weights = relative
        .div_scalar(cauchy_scale)
        .powi_scalar(2)
        .add_scalar(1.0)
        .recip();
    let no_plane = fit.valid.clone().reshape([b, 1, 1]).lower_elem(0.5);
    weights
        .mask_fill(no_plane.expand([b, 1, n]), 1.0)
        .reshape([b, n])
}

/// The weighted least-squares fit of the module doc (the paper's), with its validity checks.
fn weighted_fit(points: Tensor<3>, weights: Tensor<2>, camera_heights_m: &[f32]) -> GroundPlane {
    let [b, _, n] = points.dims();
    assert_eq!(
        camera_heights_m.len(),
        b,
        "one known camera height per batch element"
    );
    let device = points.device();
    let w = weights.reshape([b, 1, n]); // [B, 1, N]
    let total = w.clone().sum_dim(2); // [B, 1, 1]
    let has_weight = total.clone().greater_elem(MIN_TOTAL_WEIGHT); // [B, 1, 1]
    let total_safe = total.mask_fill(has_weight.clone().bool_not(), 1.0);
    // Normalised moments: M = Pᵀ W P / Σw, r = Pᵀ W 1 / Σw.
    let weighted = points.clone() * w.clone(); // [B, 3, N]
    let moments = weighted.clone().matmul(points.clone().swap_dims(1, 2)) / total_safe.clone();
    let rhs = weighted.sum_dim(2) / total_safe.clone(); // [B, 3, 1]
    let (adjugate, det) = adjugate_and_det(moments.clone());
    let trace = moments.clone().narrow(1, 0, 1).narrow(2, 0, 1)
        + moments.clone().narrow(1, 1, 1).narrow(2, 1, 1)
        + moments.narrow(1, 2, 1).narrow(2, 2, 1); // [B, 1, 1]
    let spans_plane = det
        .clone()
        .greater(
            trace
                .mul_scalar(1.0 / 3.0)
                .powi_scalar(3)
                .mul_scalar(MIN_RELATIVE_DET),
        )
        .bool_and(has_weight);
    let not_spanning = spans_plane.clone().bool_not();
    // Stand-ins for invalid elements: M = I and r = (0, 1, 0) give n = (0, 1, 0).
    let det_safe = det.mask_fill(not_spanning.clone(), 1.0);
    let eye = Tensor::<2>::eye(3, &device)
        .unsqueeze::<3>()
        .expand([b, 3, 3]);
    let adjugate = adjugate.mask_where(not_spanning.clone().expand([b, 3, 3]), eye);
    let down = Tensor::<3>::from_floats([[[0.0], [1.0], [0.0]]], &device).expand([b, 3, 1]);
    let rhs = rhs.mask_where(not_spanning.expand([b, 3, 1]), down);
    let normal = adjugate.matmul(rhs) / det_safe; // [B, 3, 1]
    let norm = (normal.clone() * normal.clone())
        .sum_dim(1)
        .clamp_min(MIN_NORMAL_NORM * MIN_NORMAL_NORM)
        .sqrt(); // [B, 1, 1]
    let unit = normal / norm; // [B, 3, 1]
    let signed_distance = (points * unit.clone()).sum_dim(1); // [B, 1, N]
    let height = (signed_distance * w).sum_dim(2) / total_safe; // [B, 1, 1]
    // An unusable known height gets the stand-in 1 m and accepts no fitted height at all
    // (nothing exceeds infinity), so its element is invalid and nothing non-finite enters.
    let usable = |h: f32| h.is_finite() && h > 0.0;
    let per_element = |f: &dyn Fn(f32) -> f32| {
        let values: Vec<f32> = camera_heights_m.iter().map(|&h| f(h)).collect();
        Tensor::<1>::from_floats(values.as_slice(), &device).reshape([b, 1, 1])
    };
    let known = per_element(&|h| if usable(h) { h } else { 1.0 });
    let min_height = per_element(&|h| {
        if usable(h) {
            MIN_HEIGHT_M
        } else {
            f32::INFINITY
        }
    });
    let valid = spans_plane.bool_and(height.clone().greater(min_height)); // [B, 1, 1]
    let invalid = valid.clone().bool_not();
    // The stand-in height keeps the division finite; the mask then makes "no plane" exactly 1.
    let height_safe = height
        .clone()
        .detach()
        .mask_where(invalid.clone(), known.clone());
    let scale = (known.clone() / height_safe).mask_fill(invalid, 1.0);
    GroundPlane {
        normal: unit.reshape([b, 3]),
        height_m: height.reshape([b]),
        scale: scale.reshape([b]),
        known_height_m: known.reshape([b]),
        valid: valid.float().reshape([b]),
    }
}

/// Adjugate `[B, 3, 3]` and determinant `[B, 1, 1]` of `[B, 3, 3]` matrices, so that
/// `M⁻¹ = adj(M) / det(M)` where `det(M) ≠ 0`.
fn adjugate_and_det(m: Tensor<3>) -> (Tensor<3>, Tensor<3>) {
    let [b, _, _] = m.dims();
    let e = |r: usize, c: usize| m.clone().narrow(1, r, 1).narrow(2, c, 1).reshape([b, 1]);
    let (a, bb, c) = (e(0, 0), e(0, 1), e(0, 2));
    let (d, ee, f) = (e(1, 0), e(1, 1), e(1, 2));
    let (g, h, i) = (e(2, 0), e(2, 1), e(2, 2));
    let cof = |p: &Tensor<2>, q: &Tensor<2>, r: &Tensor<2>, s: &Tensor<2>| {
        p.clone() * q.clone() - r.clone() * s.clone()
    };
    // Row-major adjugate (the transposed cofactor matrix).
    let adj = Tensor::cat(
        vec![
            cof(&ee, &i, &f, &h),
            cof(&c, &h, &bb, &i),
            cof(&bb, &f, &c, &ee),
            cof(&f, &g, &d, &i),
            cof(&a, &i, &c, &g),
            cof(&c, &d, &a, &f),
            cof(&d, &h, &ee, &g),
            cof(&bb, &g, &a, &h),
            cof(&a, &ee, &bb, &d),
        ],
        1,
    ); // [B, 9]
    let det = a * adj.clone().narrow(1, 0, 1)
        + bb * adj.clone().narrow(1, 3, 1)
        + c * adj.clone().narrow(1, 6, 1); // [B, 1]
    (adj.reshape([b, 3, 3]), det.reshape([b, 1, 1]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::TensorData;

    #[test]
    fn adjugate_over_det_inverts() {
        let device = Device::flex();
        let m = Tensor::<3>::from_data(
            TensorData::new(
                vec![4.0f32, 1.0, 0.5, 1.0, 3.0, -0.2, 0.5, -0.2, 2.0],
                [1, 3, 3],
            ),
            &device,
        );
        let (adj, det) = adjugate_and_det(m.clone());
        let product = m.matmul(adj / det);
        let eye = Tensor::<2>::eye(3, &device).unsqueeze::<3>();
        let err: f32 = (product - eye).abs().max().into_scalar();
        assert!(err < 1e-6, "M M⁻¹ - I = {err}");
    }

    #[test]
    fn zero_weights_give_no_plane_and_finite_values() {
        let device = Device::flex();
        let points = Tensor::<3>::random(
            [2, 3, 50],
            burn::tensor::Distribution::Uniform(1.0, 5.0),
            &device,
        );
        let fit = fit_plane_to_points(points, Tensor::zeros([2, 50], &device), &[1.7, 1.7], 0.0);
        assert_eq!(fit.valid_flags(), vec![false, false]);
        let scale: Vec<f32> = fit.scale.into_data().try_into_vec().unwrap();
        assert_eq!(scale, vec![1.0, 1.0]);
        for t in [fit.normal.reshape([6]), fit.height_m] {
            let v: Vec<f32> = t.into_data().try_into_vec().unwrap();
            assert!(v.iter().all(|x| x.is_finite()), "{v:?}");
        }
    }

    #[test]
    fn an_unusable_known_height_gives_no_plane_and_scale_one() {
        let device = Device::flex();
        // Points on the plane y = 1.7 that fit well with a usable known height.
        let (x, z): (Vec<f32>, Vec<f32>) = (0..30)
            .map(|i| ((i % 6) as f32 - 2.5, 3.0 + (i / 6) as f32))
            .unzip();
        let mut data = x;
        data.extend(vec![1.7f32; 30]);
        data.extend(z);
        let points = Tensor::<3>::from_data(TensorData::new(data, [1, 3, 30]), &device);
        let weights = Tensor::<2>::ones([1, 30], &device);
        let good = fit_plane_to_points(points.clone(), weights.clone(), &[1.7], 0.0);
        assert_eq!(good.valid_flags(), vec![true]);
        for known in [0.0, -1.7, f32::NAN, f32::INFINITY] {
            let fit = fit_plane_to_points(points.clone(), weights.clone(), &[known], 0.05);
            assert_eq!(fit.valid_flags(), vec![false], "known height {known}");
            let scale: Vec<f32> = fit.scale.into_data().try_into_vec().unwrap();
            assert_eq!(scale, vec![1.0], "known height {known}");
        }
    }

    #[test]
    fn each_batch_element_uses_its_own_known_height() {
        let device = Device::flex();
        // The same points on y = 1.7 twice, known heights 3.4 m and 1.7 m, then a bad one.
        let (x, z): (Vec<f32>, Vec<f32>) = (0..30)
            .map(|i| ((i % 6) as f32 - 2.5, 3.0 + (i / 6) as f32))
            .unzip();
        let mut one = x;
        one.extend(vec![1.7f32; 30]);
        one.extend(z);
        let data: Vec<f32> = one.iter().cycle().take(3 * 90).copied().collect();
        let points = Tensor::<3>::from_data(TensorData::new(data, [3, 3, 30]), &device);
        let fit = fit_plane_to_points(
            points,
            Tensor::ones([3, 30], &device),
            &[3.4, 1.7, -1.0],
            0.0,
        );
        assert_eq!(fit.valid_flags(), vec![true, true, false]);
        let scale: Vec<f32> = fit.scale.into_data().try_into_vec().unwrap();
        assert!((scale[0] - 2.0).abs() < 1e-4, "{scale:?}");
        assert!((scale[1] - 1.0).abs() < 1e-4, "{scale:?}");
        assert_eq!(scale[2], 1.0);
    }

    #[test]
    fn collinear_points_give_no_plane() {
        let device = Device::flex();
        let z: Vec<f32> = (1..=20).map(|i| i as f32).collect();
        let mut data = vec![0.0f32; 20];
        data.extend(vec![1.7f32; 20]);
        data.extend(z);
        let points = Tensor::<3>::from_data(TensorData::new(data, [1, 3, 20]), &device);
        let fit = fit_plane_to_points(points, Tensor::ones([1, 20], &device), &[1.7], 0.05);
        assert_eq!(fit.valid_flags(), vec![false]);
    }
}
