//! How far one frame's scale factor can be trusted (beyond the paper, its future work): how
//! much ground the plane net sees, how flat the ground it sees is, and whether that plane is
//! where a road would be (under the camera, about level).

use monoscale_geom::nalgebra::{Point2, Vector3};
use monoscale_geom::{Intrinsics, MASK_WEIGHT_POWER, fit_plane_weighted};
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
    /// fit with the training fit's weights `M³` (the training fit subsamples by 4, so its
    /// height differs from [`Self::fitted_height_m`] by the subsampling).
    pub relative_residual: f64,
    /// Angle between the fitted normal and the camera's `+y` (down) axis, degrees.
    pub tilt_deg: f64,
    /// The fitted camera height, metres (in the depth's own scale).
    pub fitted_height_m: f64,
    /// All three within [`MIN_GROUND_FRACTION`], [`MAX_RELATIVE_RESIDUAL`], [`MAX_TILT_DEG`].
    pub trusted: bool,
}

/// The confidence of the plane fit over `mask` (in [0, 1]) and `depth_m` (metres), both
/// row-major `width` wide, seen through `intrinsics`. `None` when no plane can be fitted
/// (too little ground, or points on a line): such a frame has no trustworthy factor.
pub fn scale_confidence(
    depth_m: &[f32],
    mask: &[f32],
    width: usize,
    intrinsics: &Intrinsics,
) -> Option<ScaleConfidence> {
    if width == 0 || depth_m.len() != mask.len() || depth_m.is_empty() {
        return None;
    }
    let mut points = Vec::with_capacity(depth_m.len());
    let mut weights = Vec::with_capacity(depth_m.len());
    for (i, (&d, &m)) in depth_m.iter().zip(mask).enumerate() {
        if !(d.is_finite() && d > 0.0 && m.is_finite()) {
            continue;
        }
        let pixel = Point2::new((i % width) as f64, (i / width) as f64);
        points.push(intrinsics.backproject(&pixel, f64::from(d)));
        weights.push(f64::from(m.clamp(0.0, 1.0)).powi(MASK_WEIGHT_POWER));
    }
    let fit = fit_plane_weighted(&points, &weights).ok()?;
    if !(fit.height_m.is_finite() && fit.height_m > 0.0) {
        return None;
    }
    let total: f64 = weights.iter().sum();
    let squared: f64 = points
        .iter()
        .zip(&weights)
        .map(|(p, w)| w * (fit.normal.dot(&p.coords) - fit.height_m).powi(2))
        .sum();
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
        let c = scale_confidence(&depth, &lower, w, &k).unwrap();
        assert!((c.fitted_height_m - 1.7).abs() < 1e-6, "{c:?}");
        assert!(
            c.tilt_deg < 1e-3 && c.relative_residual < 1e-6 && c.trusted,
            "{c:?}"
        );
        // A fronto-parallel wall 10 m ahead: a plane, but not below the camera.
        let wall = vec![10.0f32; w * hp];
        let c = scale_confidence(&wall, &lower, w, &k).unwrap();
        assert!(c.tilt_deg > 80.0 && !c.trusted, "{c:?}");
        // No ground at all: no plane.
        assert!(scale_confidence(&depth, &vec![0.0; w * hp], w, &k).is_none());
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
        let c = scale_confidence(&depth, &sliver, w, &k);
        assert!(c.is_none_or(|c| !c.trusted), "{c:?}");
    }
}
