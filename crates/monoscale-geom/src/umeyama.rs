//! Trajectory alignment: least-squares scale, and Umeyama's closed form for SE(3) and Sim(3)
//! (S. Umeyama, "Least-squares estimation of transformation parameters between two point
//! patterns", IEEE TPAMI 1991, Eqs. (40)-(42)).

use nalgebra::{Matrix3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::{GeomError, Pose};

/// Point sets whose spread (mean squared distance to the centroid) is below this are treated
/// as a single point: no rotation or scale can be recovered from them.
const MIN_SPREAD_M2: f64 = 1e-12;

/// A similarity transform `x -> s R x + t` (`scale = 1` for a rigid one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sim3 {
    /// The rotation `R`.
    pub rotation: UnitQuaternion<f64>,
    /// The translation `t`, metres.
    pub translation: Vector3<f64>,
    /// The scale `s` (dimensionless).
    pub scale: f64,
}

impl Sim3 {
    /// The identity transform.
    pub fn identity() -> Self {
        Self {
            rotation: UnitQuaternion::identity(),
            translation: Vector3::zeros(),
            scale: 1.0,
        }
    }

    /// A pure scaling about the origin.
    pub fn from_scale(scale: f64) -> Self {
        Self {
            scale,
            ..Self::identity()
        }
    }

    /// Applies the transform to a point.
    pub fn transform_point(&self, p: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.rotation * p.coords * self.scale + self.translation)
    }

    /// Applies the transform to a pose `T_world_cam`: the camera centre moves as a point and the
    /// orientation is rotated; the scale touches the translation only.
    pub fn transform_pose(&self, pose: &Pose) -> Pose {
        let centre = self.transform_point(&Point3::from(pose.translation.vector));
        Pose::from_parts(
            Translation3::from(centre.coords),
            self.rotation * pose.rotation,
        )
    }
}

/// Umeyama alignment: the `Sim3` that maps `source[i]` onto `target[i]` in the least-squares
/// sense. With `with_scale = false` the scale is fixed at 1 (an SE(3), "6-DoF"); with
/// `with_scale = true` it is estimated too ("7-DoF").
///
/// Errors: different lengths, fewer than 3 points, or a source with no spread.
pub fn umeyama(
    source: &[Point3<f64>],
    target: &[Point3<f64>],
    with_scale: bool,
) -> Result<Sim3, GeomError> {
    check_pairs(source, target, 3)?;
    let n = source.len() as f64;
    let mean = |pts: &[Point3<f64>]| pts.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n;
    let (mu_s, mu_t) = (mean(source), mean(target));
    let mut covariance = Matrix3::zeros();
    let mut spread = 0.0;
    for (s, t) in source.iter().zip(target) {
        let ds = s.coords - mu_s;
        covariance += (t.coords - mu_t) * ds.transpose();
        spread += ds.norm_squared();
    }
    covariance /= n;
    spread /= n;
    if spread < MIN_SPREAD_M2 {
        return Err(GeomError::Degenerate(format!(
            "alignment source points have no spread ({spread:.3e} m^2)"
        )));
    }
    let svd = covariance.svd(true, true);
    let (u, v_t) = (svd.u.expect("requested"), svd.v_t.expect("requested"));
    let mut sign = Vector3::new(1.0, 1.0, 1.0);
    if u.determinant() * v_t.determinant() < 0.0 {
        sign.z = -1.0;
    }
    let rotation_matrix = u * Matrix3::from_diagonal(&sign) * v_t;
    let scale = if with_scale {
        svd.singular_values.dot(&sign) / spread
    } else {
        1.0
    };
    let rotation = UnitQuaternion::from_matrix(&rotation_matrix);
    let translation = mu_t - rotation * mu_s * scale;
    Ok(Sim3 {
        rotation,
        translation,
        scale,
    })
}

/// Least-squares scale about the origin: `s = Σ sᵢ·tᵢ / Σ sᵢ·sᵢ`, the `scale` alignment of
/// docs/architecture.md (no rotation or translation is estimated).
///
/// Errors: different lengths, no points, or all source points at the origin.
pub fn align_scale_only(source: &[Point3<f64>], target: &[Point3<f64>]) -> Result<f64, GeomError> {
    check_pairs(source, target, 1)?;
    let (mut num, mut den) = (0.0, 0.0);
    for (s, t) in source.iter().zip(target) {
        num += s.coords.dot(&t.coords);
        den += s.coords.norm_squared();
    }
    if den < MIN_SPREAD_M2 {
        return Err(GeomError::Degenerate(
            "scale alignment: every estimated position is at the origin".to_string(),
        ));
    }
    Ok(num / den)
}

fn check_pairs(
    source: &[Point3<f64>],
    target: &[Point3<f64>],
    min: usize,
) -> Result<(), GeomError> {
    if source.len() != target.len() {
        return Err(GeomError::Invalid(format!(
            "alignment needs matched points, got {} and {}",
            source.len(),
            target.len()
        )));
    }
    if source.len() < min {
        return Err(GeomError::Degenerate(format!(
            "alignment needs at least {min} points, got {}",
            source.len()
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use rand::{RngExt, SeedableRng, rngs::StdRng};

    fn random_points(rng: &mut StdRng, n: usize) -> Vec<Point3<f64>> {
        (0..n)
            .map(|_| {
                Point3::new(
                    rng.random_range(-50.0..50.0),
                    rng.random_range(-5.0..5.0),
                    rng.random_range(0.0..300.0),
                )
            })
            .collect()
    }

    #[test]
    fn recovers_a_random_sim3() {
        let mut rng = StdRng::seed_from_u64(3);
        for _ in 0..20 {
            let truth = Sim3 {
                rotation: UnitQuaternion::from_scaled_axis(Vector3::new(
                    rng.random_range(-1.5..1.5),
                    rng.random_range(-1.5..1.5),
                    rng.random_range(-1.5..1.5),
                )),
                translation: Vector3::new(
                    rng.random_range(-10.0..10.0),
                    rng.random_range(-10.0..10.0),
                    rng.random_range(-10.0..10.0),
                ),
                scale: rng.random_range(0.1..10.0),
            };
            let source = random_points(&mut rng, 50);
            let target: Vec<_> = source.iter().map(|p| truth.transform_point(p)).collect();
            let found = umeyama(&source, &target, true).unwrap();
            assert_relative_eq!(found.scale, truth.scale, epsilon = 1e-9);
            assert_relative_eq!(found.translation, truth.translation, epsilon = 1e-7);
            assert!(found.rotation.angle_to(&truth.rotation) < 1e-9);
        }
    }

    #[test]
    fn rigid_alignment_keeps_unit_scale() {
        let mut rng = StdRng::seed_from_u64(4);
        let source = random_points(&mut rng, 30);
        let truth = Sim3 {
            rotation: UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.7, 0.0)),
            translation: Vector3::new(1.0, 2.0, 3.0),
            scale: 1.0,
        };
        let target: Vec<_> = source.iter().map(|p| truth.transform_point(p)).collect();
        let found = umeyama(&source, &target, false).unwrap();
        assert_eq!(found.scale, 1.0);
        assert_relative_eq!(found.translation, truth.translation, epsilon = 1e-8);
    }

    #[test]
    fn reflection_is_never_returned() {
        // A mirrored target must still give a proper rotation (det = +1).
        let source = vec![
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
            Point3::new(0.0, 0.0, 1.0),
            Point3::new(1.0, 1.0, 1.0),
        ];
        let target: Vec<_> = source.iter().map(|p| Point3::new(-p.x, p.y, p.z)).collect();
        let found = umeyama(&source, &target, true).unwrap();
        assert_relative_eq!(
            found.rotation.to_rotation_matrix().matrix().determinant(),
            1.0,
            epsilon = 1e-12
        );
    }

    #[test]
    fn scale_only_recovers_half() {
        let mut rng = StdRng::seed_from_u64(5);
        let source = random_points(&mut rng, 10);
        let target: Vec<_> = source
            .iter()
            .map(|p| Point3::from(p.coords * 0.5))
            .collect();
        assert_relative_eq!(
            align_scale_only(&source, &target).unwrap(),
            0.5,
            epsilon = 1e-12
        );
    }

    #[test]
    fn degenerate_inputs_are_errors_not_nan() {
        let same = vec![Point3::new(1.0, 2.0, 3.0); 5];
        assert!(matches!(
            umeyama(&same, &same, true),
            Err(GeomError::Degenerate(_))
        ));
        let zeros = vec![Point3::origin(); 4];
        assert!(matches!(
            align_scale_only(&zeros, &same[..4]),
            Err(GeomError::Degenerate(_))
        ));
        assert!(matches!(
            umeyama(&same[..2], &same[..3], true),
            Err(GeomError::Invalid(_))
        ));
    }
}
