//! The reference (f64) weighted least-squares ground-plane fit of docs/architecture.md, "Scale
//! recovery": `n = (Pᵀ W P)⁻¹ Pᵀ W 1`, `n̂ = n / |n|`, `h = Σ w (p · n̂) / Σ w`, and its robust
//! form (iteratively reweighted, "The robust plane fit"). The tensor versions in
//! monoscale-learn are tested against these.

use nalgebra::{Matrix3, Point2, Point3, Vector3};

use crate::{GeomError, Intrinsics};

/// The power of the plane network's mask that weighs each point in the paper's scale
/// recovery (`w = M³`): pixels the net is unsure of count for little.
pub const MASK_WEIGHT_POWER: i32 = 3;
/// Total weight below which no plane is fitted (the mask is empty).
const MIN_TOTAL_WEIGHT: f64 = 1e-9;
/// Smallest-to-largest eigenvalue ratio of `Pᵀ W P` below which the points are collinear or
/// coincident and the plane is not determined.
const MIN_CONDITION: f64 = 1e-12;
/// Refits of the robust plane fit after the plain one ([`fit_plane_robust`]): on the demo's
/// test sequence, with `c = 0.05`, the factor after the tenth differs from the fifth's by
/// 0.002 on the exact depth and 0.011 on the predicted depth (docs/training.md, "The robust
/// plane fit: an experiment").
pub const ROBUST_ITERATIONS: usize = 5;

/// A fitted plane `n̂ · p = h` in camera coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneFit {
    /// Unit normal pointing from the camera toward the plane (about `+y` for the road).
    pub normal: Vector3<f64>,
    /// Distance from the camera centre to the plane, metres (the camera height for the road).
    pub height_m: f64,
}

/// Fits `n̂ · p = h` to `points` with non-negative `weights` (the plane network's mask).
///
/// Errors: length mismatch, a negative or non-finite weight, a total weight of about zero,
/// or points that do not span a plane. A plane through the camera centre cannot be fitted
/// in this parametrisation, which is harmless for a camera above the road.
pub fn fit_plane_weighted(points: &[Point3<f64>], weights: &[f64]) -> Result<PlaneFit, GeomError> {
    if points.len() != weights.len() {
        return Err(GeomError::Invalid(format!(
            "plane fit: {} points but {} weights",
            points.len(),
            weights.len()
        )));
    }
    if let Some(w) = weights.iter().find(|w| !w.is_finite() || **w < 0.0) {
        return Err(GeomError::Invalid(format!(
            "plane fit: weight {w} is not a finite non-negative number"
        )));
    }
    let total: f64 = weights.iter().sum();
    if total < MIN_TOTAL_WEIGHT {
        return Err(GeomError::Degenerate(format!(
            "plane fit: total weight {total:.3e} is about zero"
        )));
    }
    let mut normal_matrix = Matrix3::zeros();
    let mut rhs = Vector3::zeros();
    for (p, &w) in points.iter().zip(weights) {
        normal_matrix += p.coords * p.coords.transpose() * w;
        rhs += p.coords * w;
    }
    let eigen = normal_matrix.symmetric_eigenvalues();
    let (lo, hi) = (eigen.min(), eigen.max());
    if hi <= 0.0 || lo / hi < MIN_CONDITION {
        return Err(GeomError::Degenerate(format!(
            "plane fit: points do not span a plane (eigenvalues {lo:.3e}..{hi:.3e})"
        )));
    }
    let n = normal_matrix
        .try_inverse()
        .ok_or_else(|| GeomError::Degenerate("plane fit: singular system".to_string()))?
        * rhs;
    let norm = n.norm();
    if !norm.is_finite() || norm < f64::EPSILON {
        return Err(GeomError::Degenerate(format!(
            "plane fit: normal of length {norm:.3e}"
        )));
    }
    let normal = n / norm;
    let height_m = points
        .iter()
        .zip(weights)
        .map(|(p, &w)| w * p.coords.dot(&normal))
        .sum::<f64>()
        / total;
    Ok(PlaneFit { normal, height_m })
}

/// The Cauchy weight `1 / (1 + (r / c)²)` of a point whose distance from the plane, relative
/// to the plane's height, is `r = (n̂ · p − h) / h`: 1 on the plane, ½ at `r = c`; no point is
/// ever dropped outright, so the fit stays smooth in the points. [`fit_plane_robust`] multiplies
/// each point's weight by it, and a plane's evidence (how far its points lie from it) is judged
/// with the same weights.
///
/// `cauchy_scale` is `c`. With `c <= 0`, a non-finite `c`, or a plane that is not in front of
/// the camera (`h <= 0` or not finite) the weight is 1 (the plain fit's), so it is always a
/// finite number in (0, 1] for a finite point.
pub fn cauchy_weight(fit: &PlaneFit, point: &Point3<f64>, cauchy_scale: f64) -> f64 {
    let judged = cauchy_scale.is_finite()
        && cauchy_scale > 0.0
        && fit.height_m.is_finite()
        && fit.height_m > 0.0;
    if !judged {
        return 1.0;
    }
    let relative = (fit.normal.dot(&point.coords) - fit.height_m) / fit.height_m;
    1.0 / (1.0 + (relative / cauchy_scale).powi(2))
}

/// The robust plane fit (docs/architecture.md, "Scale recovery"; beyond the paper): the plain
/// [`fit_plane_weighted`], then [`ROBUST_ITERATIONS`] refits in which each point's weight is
/// multiplied by the Cauchy weight `1 / (1 + (r / c)²)` of its relative distance
/// `r = (n̂ · p − ĥ) / ĥ` from the previous plane. Points of the mask that are not on the road
/// (a raised sidewalk, a kerb, a car's lower edge) then count for little: with `c = 0.05` a
/// sidewalk 9 % of the camera height above the road weighs a quarter of a road point.
///
/// `cauchy_scale` is `c`; `c <= 0` (or not finite) gives the plain fit, the paper's. Errors as
/// [`fit_plane_weighted`]; a plane through or behind the camera (`ĥ <= 0`) is returned as the
/// plain fit found it, without reweighting.
pub fn fit_plane_robust(
    points: &[Point3<f64>],
    weights: &[f64],
    cauchy_scale: f64,
) -> Result<PlaneFit, GeomError> {
    let mut fit = fit_plane_weighted(points, weights)?;
    if !(cauchy_scale.is_finite() && cauchy_scale > 0.0) {
        return Ok(fit);
    }
    for _ in 0..ROBUST_ITERATIONS {
        if !(fit.height_m.is_finite() && fit.height_m > 0.0) {
            break;
        }
        let reweighted: Vec<f64> = points
            .iter()
            .zip(weights)
            .map(|(p, &w)| w * cauchy_weight(&fit, p, cauchy_scale))
            .collect();
        fit = fit_plane_weighted(points, &reweighted)?;
    }
    Ok(fit)
}

/// The points a depth map's plane fit uses, with their weights: every pixel with a positive,
/// finite depth and a positive weight (a ground mask, or the plane network's output),
/// back-projected through `intrinsics`. A zero, negative or NaN weight leaves its pixel out.
///
/// `depth_m` and `weights` are row-major, `width` pixels per row; `Err` names the sizes when
/// they do not describe one image.
pub fn weighted_points(
    depth_m: &[f32],
    weights: &[f64],
    width: usize,
    intrinsics: &Intrinsics,
) -> Result<(Vec<Point3<f64>>, Vec<f64>), GeomError> {
    if depth_m.len() != weights.len() || width == 0 || !depth_m.len().is_multiple_of(width) {
        return Err(GeomError::Invalid(format!(
            "plane fit: {} depths, {} weights and width {width} do not describe one image",
            depth_m.len(),
            weights.len()
        )));
    }
    Ok(depth_m
        .iter()
        .zip(weights)
        .enumerate()
        .filter(|(_, (d, w))| d.is_finite() && **d > 0.0 && **w > 0.0)
        .map(|(i, (&d, &w))| {
            let pixel = Point2::new((i % width) as f64, (i / width) as f64);
            (intrinsics.backproject(&pixel, f64::from(d)), w)
        })
        .unzip())
}

/// Fits the road plane to a depth map: the [`weighted_points`] of `depth_m` and `weights`,
/// then [`fit_plane_robust`] with `cauchy_scale` (0: the paper's plain weighted least
/// squares) gives the normal and the camera height ĥ. This is the f64 reference of the scale
/// recovery, `s = h_known / ĥ`.
///
/// Errors as [`weighted_points`] and [`fit_plane_weighted`].
pub fn fit_plane_to_depth(
    depth_m: &[f32],
    weights: &[f64],
    width: usize,
    intrinsics: &Intrinsics,
    cauchy_scale: f64,
) -> Result<PlaneFit, GeomError> {
    let (points, point_weights) = weighted_points(depth_m, weights, width, intrinsics)?;
    fit_plane_robust(&points, &point_weights, cauchy_scale)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn road_points(height: f64, pitch: f64) -> Vec<Point3<f64>> {
        // Points on the plane n·p = h with n = (0, cos pitch, sin pitch).
        let n = Vector3::new(0.0, pitch.cos(), pitch.sin());
        let (e1, e2) = (Vector3::x(), n.cross(&Vector3::x()));
        let mut pts = Vec::new();
        for i in -5..=5 {
            for j in 1..=20 {
                pts.push(Point3::from(
                    n * height + e1 * f64::from(i) + e2 * f64::from(j),
                ));
            }
        }
        pts
    }

    #[test]
    fn recovers_normal_and_height() {
        let pts = road_points(1.7, 0.05);
        let fit = fit_plane_weighted(&pts, &vec![1.0; pts.len()]).unwrap();
        assert_relative_eq!(fit.height_m, 1.7, epsilon = 1e-10);
        assert_relative_eq!(
            fit.normal,
            Vector3::new(0.0, 0.05f64.cos(), 0.05f64.sin()),
            epsilon = 1e-10
        );
    }

    #[test]
    fn zero_weight_outliers_are_ignored() {
        let mut pts = road_points(1.5, 0.0);
        let mut w = vec![1.0; pts.len()];
        pts.push(Point3::new(0.0, -3.0, 10.0));
        w.push(0.0);
        let fit = fit_plane_weighted(&pts, &w).unwrap();
        assert_relative_eq!(fit.height_m, 1.5, epsilon = 1e-10);
    }

    #[test]
    fn empty_mask_and_collinear_points_are_degenerate() {
        let pts = road_points(1.7, 0.0);
        assert!(matches!(
            fit_plane_weighted(&pts, &vec![0.0; pts.len()]),
            Err(GeomError::Degenerate(_))
        ));
        let line: Vec<_> = (1..10)
            .map(|i| Point3::new(0.0, 1.7, f64::from(i)))
            .collect();
        assert!(matches!(
            fit_plane_weighted(&line, &[1.0; 9]),
            Err(GeomError::Degenerate(_))
        ));
        assert!(matches!(
            fit_plane_weighted(&line, &[1.0]),
            Err(GeomError::Invalid(_))
        ));
    }

    #[test]
    fn depth_map_of_a_level_road_gives_the_camera_height() {
        // A 40x16 image whose lower half sees the plane y = 1.7 (depth z = fy * h / (v - cy));
        // the upper half is sky (depth 0) and must be ignored, as must zero-weight pixels.
        let k = Intrinsics::new(30.0, 30.0, 20.0, 7.5).unwrap();
        let (w, h) = (40usize, 16usize);
        let mut depth = vec![0.0f32; w * h];
        let mut weights = vec![0.0f64; w * h];
        for v in 8..h {
            for u in 0..w {
                depth[v * w + u] = (30.0 * 1.7 / (v as f64 - 7.5)) as f32;
                weights[v * w + u] = if u == 0 { 0.0 } else { 1.0 };
            }
        }
        depth[8 * w] = 500.0; // weight 0: an outlier that must not count
        let fit = fit_plane_to_depth(&depth, &weights, w, &k, 0.0).unwrap();
        assert_relative_eq!(fit.height_m, 1.7, max_relative = 1e-5);
        assert_relative_eq!(fit.normal.y, 1.0, epsilon = 1e-5);
        assert!(fit_plane_to_depth(&depth, &weights[1..], w, &k, 0.0).is_err());
    }

    #[test]
    fn weighted_points_keep_positive_depths_and_weights_only() {
        // A 3x2 image: one pixel each of no depth, infinite depth, a zero, negative and NaN
        // weight, and one good pixel, (2, 1) at 4 m with weight 0.5.
        let k = Intrinsics::new(10.0, 10.0, 1.0, 0.5).unwrap();
        let depth = [0.0, f32::INFINITY, 2.0, 2.0, 2.0, 4.0];
        let weights = [1.0, 1.0, 0.0, -1.0, f64::NAN, 0.5];
        let (points, kept) = weighted_points(&depth, &weights, 3, &k).unwrap();
        assert_eq!(kept, [0.5]);
        assert_eq!(points, [k.backproject(&Point2::new(2.0, 1.0), 4.0)]);
        for (weights, width) in [(&weights[1..], 3), (&weights[..], 4), (&weights[..], 0)] {
            let err = weighted_points(&depth, weights, width, &k).unwrap_err();
            assert!(err.to_string().contains("6 depths"), "{err}");
        }
    }

    /// A level road 1.7 m below the camera and, in the same mask, sidewalks raised 0.15 m on
    /// both sides: a third of the points ([`road_points`] lays the level road along -z).
    fn road_and_sidewalk() -> (Vec<Point3<f64>>, Vec<f64>) {
        let mut pts = road_points(1.7, 0.0);
        for j in 1..=20 {
            for i in (-8..=-6).chain(6..=8) {
                pts.push(Point3::new(f64::from(i), 1.55, -f64::from(j)));
            }
        }
        let w = vec![1.0; pts.len()];
        (pts, w)
    }

    #[test]
    fn the_robust_fit_finds_the_road_beside_a_raised_sidewalk() {
        let (pts, w) = road_and_sidewalk();
        let plain = fit_plane_weighted(&pts, &w).unwrap();
        assert!(
            (plain.height_m - 1.7).abs() > 0.01,
            "the sidewalk must move the plain fit: {}",
            plain.height_m
        );
        let robust = fit_plane_robust(&pts, &w, 0.05).unwrap();
        assert!(
            (robust.height_m - 1.7).abs() < 0.5 * (plain.height_m - 1.7).abs(),
            "robust {} against plain {}",
            robust.height_m,
            plain.height_m
        );
        assert!(robust.normal.angle(&Vector3::y()) < plain.normal.angle(&Vector3::y()));
    }

    #[test]
    fn the_robust_fit_keeps_an_exact_plane_and_turns_off_at_zero_scale() {
        let pts = road_points(1.7, 0.05);
        let fit = fit_plane_robust(&pts, &vec![1.0; pts.len()], 0.05).unwrap();
        assert_relative_eq!(fit.height_m, 1.7, epsilon = 1e-10);
        let (pts, w) = road_and_sidewalk();
        let plain = fit_plane_weighted(&pts, &w).unwrap();
        for off in [0.0, -1.0, f64::NAN] {
            assert_eq!(
                fit_plane_robust(&pts, &w, off).unwrap(),
                plain,
                "scale {off}"
            );
        }
    }

    #[test]
    fn the_cauchy_weight_halves_at_the_scale_and_is_one_where_it_cannot_be_judged() {
        let level = PlaneFit {
            normal: Vector3::y(),
            height_m: 2.0,
        };
        // 0.1 m above a plane 2 m below the camera: r = -0.05, half weight at c = 0.05.
        let raised = Point3::new(1.0, 1.9, 10.0);
        assert_relative_eq!(cauchy_weight(&level, &raised, 0.05), 0.5, epsilon = 1e-12);
        assert_relative_eq!(
            cauchy_weight(&level, &Point3::new(-3.0, 2.0, 5.0), 0.05),
            1.0,
            epsilon = 1e-12
        );
        for scale in [0.0, -0.05, f64::NAN, f64::INFINITY] {
            assert_eq!(cauchy_weight(&level, &raised, scale), 1.0, "scale {scale}");
        }
        for height_m in [0.0, -1.0, f64::NAN] {
            let behind = PlaneFit { height_m, ..level };
            assert_eq!(
                cauchy_weight(&behind, &raised, 0.05),
                1.0,
                "height {height_m}"
            );
        }
    }
}
