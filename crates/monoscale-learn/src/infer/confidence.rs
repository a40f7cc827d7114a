//! How far one frame's scale factor can be trusted (beyond the paper, its future work): how
//! much ground the plane net sees, how flat the ground it sees is, and whether that plane is
//! where a road would be (under the camera, about level). The plane is the one the factor
//! comes from: the run's fit, plain or robust (docs/architecture.md, "The robust plane fit").

use monoscale_geom::nalgebra::Vector3;
use monoscale_geom::{
    Intrinsics, MASK_WEIGHT_POWER, cauchy_weight, fit_plane_robust, weighted_points,
};
use serde::Serialize;

/// Least share of the image (mask weight per pixel) the ground must cover.
pub const MIN_GROUND_FRACTION: f64 = 0.03;
/// Largest RMS distance of the masked points from their plane, relative to the height.
pub const MAX_RELATIVE_RESIDUAL: f64 = 0.05;
/// Largest angle between the plane's normal and the camera's down axis, degrees.
pub const MAX_TILT_DEG: f64 = 15.0;

/// The evidence behind one frame's scale factor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ScaleConfidence {
    /// Mean mask value over the image: the share of it taken for ground.
    pub ground_fraction: f64,
    /// RMS of `n̂ · p − h` over the masked points, divided by `h`, for a full-resolution f64
    /// fit with the run's weights: `M³`, times each point's Cauchy weight when the run fits
    /// robustly, so points the fit sets aside (a sidewalk) count as little here as there
    /// (the training fit subsamples by 4, so its height differs from
    /// [`Self::fitted_height_m`] by the subsampling).
    pub relative_residual: f64,
    /// Angle between the fitted normal and the camera's `+y` (down) axis, degrees.
    pub tilt_deg: f64,
    /// The fitted camera height, metres (in the depth's own scale).
    pub fitted_height_m: f64,
    /// All three within [`MIN_GROUND_FRACTION`], [`MAX_RELATIVE_RESIDUAL`], [`MAX_TILT_DEG`].
    pub trusted: bool,
}

/// The confidence of the plane fit over `mask` (in [0, 1]) and `depth_m` (metres), both
/// row-major `width` wide, seen through `intrinsics`, with the run's Cauchy scale
/// (`LossConfig::plane_fit_cauchy`; 0 is the paper's plain fit). `None` when no plane can be
/// fitted (too little ground, or points on a line): such a frame has no trustworthy factor.
pub fn scale_confidence(
    depth_m: &[f32],
    mask: &[f32],
    width: usize,
    intrinsics: &Intrinsics,
    cauchy_scale: f64,
) -> Option<ScaleConfidence> {
    if depth_m.is_empty() {
        return None;
    }
    // The run's weights, `M³`; a mask value that is not finite leaves its pixel out.
    let mask_weights: Vec<f64> = mask
        .iter()
        .map(|&m| {
            if m.is_finite() {
                f64::from(m.clamp(0.0, 1.0)).powi(MASK_WEIGHT_POWER)
            } else {
                0.0
            }
        })
        .collect();
    let (points, weights) = weighted_points(depth_m, &mask_weights, width, intrinsics).ok()?;
    let fit = fit_plane_robust(&points, &weights, cauchy_scale).ok()?;
    if !(fit.height_m.is_finite() && fit.height_m > 0.0) {
        return None;
    }
    let (total, squared) =
        points
            .iter()
            .zip(&weights)
            .fold((0.0, 0.0), |(total, squared), (p, w)| {
                let w = w * cauchy_weight(&fit, p, cauchy_scale);
                let distance = fit.normal.dot(&p.coords) - fit.height_m;
                (total + w, squared + w * distance * distance)
            });
    if total <= 0.0 {
        return None;
    }
    let relative_residual = (squared / total).sqrt() / fit.height_m;
    let cos = fit.normal.dot(&Vector3::y()).clamp(-1.0, 1.0);
    let tilt_deg = cos.acos().to_degrees();
    let ground_fraction = mask
        .iter()
        .filter(|m| m.is_finite())
        .map(|&m| f64::from(m.clamp(0.0, 1.0)))
        .sum::<f64>()
        / mask.len() as f64;
    Some(ScaleConfidence {
        ground_fraction,
        relative_residual,
        tilt_deg,
        fitted_height_m: fit.height_m,
        trusted: ground_fraction >= MIN_GROUND_FRACTION
            && relative_residual <= MAX_RELATIVE_RESIDUAL
            && tilt_deg <= MAX_TILT_DEG,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Depth of a level road `height` below a camera, and the sky (far) above the horizon.
    fn road(width: usize, height_px: usize, k: &Intrinsics, h: f64) -> Vec<f32> {
        (0..width * height_px)
            .map(|i| {
                let v = (i / width) as f64;
                let slope = (v - k.cy) / k.fy;
                if slope > 1e-3 {
                    (h / slope) as f32
                } else {
                    80.0
                }
            })
            .collect()
    }

    #[test]
    fn a_level_road_under_the_mask_is_trusted_and_a_wall_is_not() {
        let k = Intrinsics::new(100.0, 100.0, 32.0, 16.0).unwrap();
        let (w, hp) = (64, 32);
        let depth = road(w, hp, &k, 1.7);
        let lower: Vec<f32> = (0..w * hp)
            .map(|i| if i / w > 20 { 1.0 } else { 0.0 })
            .collect();
        let c = scale_confidence(&depth, &lower, w, &k, 0.0).unwrap();
        assert!((c.fitted_height_m - 1.7).abs() < 1e-6, "{c:?}");
        assert!(
            c.tilt_deg < 1e-3 && c.relative_residual < 1e-6 && c.trusted,
            "{c:?}"
        );
        // A fronto-parallel wall 10 m ahead: a plane, but not below the camera.
        let wall = vec![10.0f32; w * hp];
        let c = scale_confidence(&wall, &lower, w, &k, 0.0).unwrap();
        assert!(c.tilt_deg > 80.0 && !c.trusted, "{c:?}");
        // No ground at all: no plane.
        assert!(scale_confidence(&depth, &vec![0.0; w * hp], w, &k, 0.0).is_none());
        // A sliver of ground is not enough to trust.
        let sliver: Vec<f32> = (0..w * hp)
            .map(|i| {
                if i / w == hp - 1 && i % w < 40 {
                    1.0
                } else {
                    0.0
                }
            })
            .collect();
        let c = scale_confidence(&depth, &sliver, w, &k, 0.0);
        assert!(c.is_none_or(|c| !c.trusted), "{c:?}");
        // A mask value that is not finite leaves its pixel out, as the 0 there does (a sky
        // pixel, far off the road's plane: counted, it would tilt the fit).
        let mut holed = lower.clone();
        let expected = scale_confidence(&depth, &holed, w, &k, 0.05);
        for bad in [f32::INFINITY, f32::NEG_INFINITY, f32::NAN] {
            holed[5 * w + 3] = bad;
            assert_eq!(
                scale_confidence(&depth, &holed, w, &k, 0.05),
                expected,
                "{bad}"
            );
        }
    }

    #[test]
    fn a_robust_run_judges_the_plane_its_factor_comes_from() {
        let k = Intrinsics::new(100.0, 100.0, 32.0, 16.0).unwrap();
        let (w, hp) = (64, 32);
        // The road 1.7 m below the camera, and the left 16 columns a sidewalk 0.15 m above
        // it, all under the mask.
        let mut depth = road(w, hp, &k, 1.7);
        let sidewalk = road(w, hp, &k, 1.55);
        for i in (0..w * hp).filter(|i| i % w < 16) {
            depth[i] = sidewalk[i];
        }
        let lower: Vec<f32> = (0..w * hp)
            .map(|i| if i / w > 20 { 1.0 } else { 0.0 })
            .collect();
        let plain = scale_confidence(&depth, &lower, w, &k, 0.0).unwrap();
        let robust = scale_confidence(&depth, &lower, w, &k, 0.05).unwrap();
        // Each is the fit its factor comes from, at full resolution.
        let weights: Vec<f64> = lower.iter().map(|&m| f64::from(m)).collect();
        let fit_with =
            |scale| monoscale_geom::fit_plane_to_depth(&depth, &weights, w, &k, scale).unwrap();
        let robust_fit = fit_with(0.05);
        for (confidence, fit) in [(plain, fit_with(0.0)), (robust, robust_fit)] {
            assert!(
                (confidence.fitted_height_m - fit.height_m).abs() < 1e-9,
                "{confidence:?} {fit:?}"
            );
        }
        // The robust plane lies nearer the road, and nearer level.
        assert!(
            (robust.fitted_height_m - 1.7).abs() < (plain.fitted_height_m - 1.7).abs(),
            "robust {robust:?} plain {plain:?}"
        );
        assert!(
            robust.tilt_deg < plain.tilt_deg,
            "robust {robust:?} plain {plain:?}"
        );
        // Its residual weighs the sidewalk it sets aside by the Cauchy weights: less than the
        // mask weights alone give about the same plane.
        let fit = robust_fit;
        let (points, point_weights) = weighted_points(&depth, &weights, w, &k).unwrap();
        let (mut total, mut squared) = (0.0, 0.0);
        for (p, &m) in points.iter().zip(&point_weights) {
            total += m;
            squared += m * (fit.normal.dot(&p.coords) - fit.height_m).powi(2);
        }
        let mask_weighted = (squared / total).sqrt() / fit.height_m;
        assert!(
            robust.relative_residual < mask_weighted,
            "robust {robust:?}, mask-weighted residual {mask_weighted}"
        );
    }
}
