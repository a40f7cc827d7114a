//! Test-time rescaling baselines for an up-to-scale depth map: the camera height its road
//! implies, found without a plane network, so that `s = h_known / ĥ` can rescale a model
//! trained without the paper's scale losses (the paper compares against these).
//!
//! - [`dnet_camera_height`]: DNet's dense geometrical constraint: a surface normal per pixel
//!   from its neighbours' points; pixels whose normal is within a few degrees of the camera's
//!   down axis and whose point is below the camera are ground; ĥ is the median of their
//!   `n · p`.
//! - [`ransac_camera_height`]: a RANSAC plane over a fixed lower-centre region of the image
//!   (where the road is in nearly every driving frame), refitted by least squares to its
//!   inliers.

use nalgebra::{Point2, Point3, Vector3};
use rand::{RngExt as _, SeedableRng as _};
use rand_chacha::ChaCha8Rng;

use crate::{GeomError, Intrinsics, PlaneFit, fit_plane_weighted, median};

/// DNet's ground test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DnetParams {
    /// Largest angle between a pixel's normal and the camera's `+y` axis, radians (DNet: 5°).
    pub max_tilt_rad: f64,
}

impl Default for DnetParams {
    fn default() -> Self {
        Self {
            max_tilt_rad: 5f64.to_radians(),
        }
    }
}

/// RANSAC's region and thresholds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacParams {
    /// Rows used, as fractions of the height: the plane net's training region, `6/7..1`.
    pub rows: (f64, f64),
    /// Columns used, as fractions of the width: `0.45..0.55`.
    pub columns: (f64, f64),
    /// Candidate planes drawn.
    pub iterations: usize,
    /// A point is an inlier within this distance of the candidate plane, relative to the
    /// candidate's height (the depth has no known scale).
    pub inlier_threshold: f64,
    /// Seed of the sampling (the result is repeatable).
    pub seed: u64,
}

impl Default for RansacParams {
    fn default() -> Self {
        Self {
            rows: (6.0 / 7.0, 1.0),
            columns: (0.45, 0.55),
            iterations: 200,
            inlier_threshold: 0.02,
            seed: 0,
        }
    }
}

/// The camera height the road of `depth_m` (row-major, `width` wide, metres at its own scale)
/// implies by DNet's rule. Errors: a bad size, or no pixel passing the ground test.
pub fn dnet_camera_height(
    depth_m: &[f32],
    width: usize,
    intrinsics: &Intrinsics,
    params: &DnetParams,
) -> Result<f64, GeomError> {
    let height = image_height(depth_m, width)?;
    let point = |u: usize, v: usize| -> Option<Point3<f64>> {
        let d = f64::from(depth_m[v * width + u]);
        (d.is_finite() && d > 0.0)
            .then(|| intrinsics.backproject(&Point2::new(u as f64, v as f64), d))
    };
    let cos_max = params.max_tilt_rad.cos();
    let mut heights = Vec::new();
    for v in 1..height.saturating_sub(1) {
        for u in 1..width.saturating_sub(1) {
            let (Some(p), Some(l), Some(r), Some(t), Some(b)) = (
                point(u, v),
                point(u - 1, v),
                point(u + 1, v),
                point(u, v - 1),
                point(u, v + 1),
            ) else {
                continue;
            };
            let n = (r - l).cross(&(b - t));
            let norm = n.norm();
            if !(norm.is_finite() && norm > 0.0) {
                continue;
            }
            // Orient toward the ground (+y); a pixel below the camera has p.y > 0.
            let n = if n.y < 0.0 { -n / norm } else { n / norm };
            if n.dot(&Vector3::y()) >= cos_max && p.y > 0.0 {
                heights.push(n.dot(&p.coords));
            }
        }
    }
    median(&mut heights).ok_or_else(|| {
        GeomError::Degenerate("DNet rescaling: no pixel has a level normal below the camera".into())
    })
}

/// The road plane in the lower-centre region of `depth_m` by RANSAC (three-point candidates,
/// inliers within a relative distance, least-squares refit on the best candidate's inliers).
/// Errors: a bad size, fewer than three points in the region, or no candidate plane.
pub fn ransac_camera_height(
    depth_m: &[f32],
    width: usize,
    intrinsics: &Intrinsics,
    params: &RansacParams,
) -> Result<PlaneFit, GeomError> {
    let height = image_height(depth_m, width)?;
    let span = |(a, b): (f64, f64), n: usize| {
        ((a * n as f64).floor() as usize).min(n)..((b * n as f64).ceil() as usize).min(n)
    };
    let mut points = Vec::new();
    for v in span(params.rows, height) {
        for u in span(params.columns, width) {
            let d = f64::from(depth_m[v * width + u]);
            if d.is_finite() && d > 0.0 {
                points.push(intrinsics.backproject(&Point2::new(u as f64, v as f64), d));
            }
        }
    }
    if points.len() < 3 {
        return Err(GeomError::Degenerate(format!(
            "RANSAC rescaling: {} points with depth in the region, 3 needed",
            points.len()
        )));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let mut best: Option<(usize, Vector3<f64>, f64)> = None;
    for _ in 0..params.iterations {
        let [a, b, c] = [0; 3].map(|_| points[rng.random_range(0..points.len())]);
        let n = (b - a).cross(&(c - a));
        let norm = n.norm();
        if !(norm.is_finite() && norm > 0.0) {
            continue;
        }
        let n = n / norm;
        let h = n.dot(&a.coords);
        let (n, h) = if h < 0.0 { (-n, -h) } else { (n, h) };
        if !(h.is_finite() && h > 0.0) {
            continue;
        }
        let inliers = points
            .iter()
            .filter(|p| (n.dot(&p.coords) - h).abs() <= params.inlier_threshold * h)
            .count();
        if best.is_none_or(|(count, _, _)| inliers > count) {
            best = Some((inliers, n, h));
        }
    }
    let (_, n, h) = best.ok_or_else(|| {
        GeomError::Degenerate("RANSAC rescaling: every candidate plane was degenerate".into())
    })?;
    let weights: Vec<f64> = points
        .iter()
        .map(|p| {
            f64::from(u8::from(
                (n.dot(&p.coords) - h).abs() <= params.inlier_threshold * h,
            ))
        })
        .collect();
    fit_plane_weighted(&points, &weights)
}

fn image_height(depth_m: &[f32], width: usize) -> Result<usize, GeomError> {
    if width == 0 || depth_m.is_empty() || !depth_m.len().is_multiple_of(width) {
        return Err(GeomError::Invalid(format!(
            "rescaling: {} depths do not make rows of {width}",
            depth_m.len()
        )));
    }
    Ok(depth_m.len() / width)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A level road `h` below the camera, a wall 12 m ahead above the horizon, at `scale`.
    fn scene(width: usize, height: usize, k: &Intrinsics, h: f64, scale: f64) -> Vec<f32> {
        (0..width * height)
            .map(|i| {
                let slope = ((i / width) as f64 - k.cy) / k.fy;
                let road = if slope > 1e-6 {
                    h / slope
                } else {
                    f64::INFINITY
                };
                (road.min(12.0) * scale) as f32
            })
            .collect()
    }

    #[test]
    fn both_baselines_find_the_height_of_a_road_at_any_scale() {
        let k = Intrinsics::new(180.0, 180.0, 160.0, 48.0).unwrap();
        for scale in [1.0, 0.3] {
            let depth = scene(320, 96, &k, 1.7, scale);
            let h = dnet_camera_height(&depth, 320, &k, &DnetParams::default()).unwrap();
            assert!(
                (h - 1.7 * scale).abs() < 1e-3 * scale,
                "DNet {h} at scale {scale}"
            );
            let fit = ransac_camera_height(&depth, 320, &k, &RansacParams::default()).unwrap();
            assert!((fit.height_m - 1.7 * scale).abs() < 1e-6, "RANSAC {fit:?}");
            assert!(fit.normal.y > 0.999, "{fit:?}");
        }
    }

    #[test]
    fn ransac_ignores_an_obstacle_in_the_region_and_bad_input_is_an_error() {
        let k = Intrinsics::new(180.0, 180.0, 160.0, 48.0).unwrap();
        let mut depth = scene(320, 96, &k, 1.7, 1.0);
        // A box 4 m ahead covering a third of the region's columns.
        for v in 83..96 {
            for u in 144..155 {
                depth[v * 320 + u] = 4.0;
            }
        }
        let fit = ransac_camera_height(&depth, 320, &k, &RansacParams::default()).unwrap();
        assert!((fit.height_m - 1.7).abs() < 1e-6, "{fit:?}");
        let sky = vec![f32::INFINITY; 320 * 96];
        assert!(ransac_camera_height(&sky, 320, &k, &RansacParams::default()).is_err());
        assert!(dnet_camera_height(&sky, 320, &k, &DnetParams::default()).is_err());
        assert!(dnet_camera_height(&depth, 7, &k, &DnetParams::default()).is_err());
    }
}
