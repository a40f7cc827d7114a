//! SE(3) on nalgebra: the exponential and logarithm of the translation-first 6-vector.
//!
//! A pose is an [`Isometry3`] (rotation `R`, translation `t`), matrix form `[[R, t], [0, 1]]`,
//! inverse `[[Rᵀ, -Rᵀ t], [0, 1]]`. Its tangent vector is `ξ = [v, ω]` with `v` the translational
//! and `ω` the rotational part (axis times angle, radians). `exp(ξ) = [[exp(ω^), V(ω) v], [0, 1]]`
//! with `V(ω) = I + (1 - cos θ)/θ² ω^ + (θ - sin θ)/θ³ ω^²`, `θ = |ω|`.

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3, Vector6};

/// A rigid transform `T_a_b` (maps points in frame `b` into frame `a`), metres and radians.
pub type Pose = Isometry3<f64>;

/// Below this angle (radians) the closed forms, which cancel catastrophically near zero, give
/// way to their Taylor series to the θ⁴ term; the first omitted term is then below 1e-18.
const SMALL_ANGLE_RAD: f64 = 1e-3;

fn hat(w: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

/// The left Jacobian `V(ω)` of SO(3), which maps the translational tangent to the translation.
fn left_jacobian(w: &Vector3<f64>) -> Matrix3<f64> {
    let theta = w.norm();
    let w_hat = hat(w);
    let (a, b) = if theta < SMALL_ANGLE_RAD {
        let t2 = theta * theta;
        (
            0.5 - t2 / 24.0 + t2 * t2 / 720.0,
            1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0,
        )
    } else {
        let t2 = theta * theta;
        (
            (1.0 - theta.cos()) / t2,
            (theta - theta.sin()) / (t2 * theta),
        )
    };
    Matrix3::identity() + w_hat * a + w_hat * w_hat * b
}

/// The inverse of [`left_jacobian`], in closed form.
fn left_jacobian_inverse(w: &Vector3<f64>) -> Matrix3<f64> {
    let theta = w.norm();
    let w_hat = hat(w);
    // c = (1 - θ sin θ / (2 (1 - cos θ))) / θ², with series 1/12 + θ²/720 + θ⁴/30240 near zero.
    let c = if theta < SMALL_ANGLE_RAD {
        let t2 = theta * theta;
        1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0
    } else {
        let half = 0.5 * theta;
        (1.0 - half / half.tan()) / (theta * theta)
    };
    Matrix3::identity() - w_hat * 0.5 + w_hat * w_hat * c
}

/// SE(3) exponential of `ξ = [v_x, v_y, v_z, w_x, w_y, w_z]` (docs/architecture.md "Units and
/// frames").
///
/// Safe at and near zero rotation (Taylor series below 1e-3 rad).
pub fn se3_exp(xi: &Vector6<f64>) -> Pose {
    let v = Vector3::new(xi[0], xi[1], xi[2]);
    let w = Vector3::new(xi[3], xi[4], xi[5]);
    let rotation = UnitQuaternion::from_scaled_axis(w);
    let translation = left_jacobian(&w) * v;
    Isometry3::from_parts(Translation3::from(translation), rotation)
}

/// SE(3) logarithm, the inverse of [`se3_exp`] for rotation angles in `[0, π)`.
///
/// At exactly π the rotation axis sign is arbitrary; the result still satisfies `exp(log(T)) = T`.
pub fn se3_log(pose: &Pose) -> Vector6<f64> {
    let w = pose.rotation.scaled_axis();
    let v = left_jacobian_inverse(&w) * pose.translation.vector;
    Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
}

/// `T_a_b` as it appears in horizontally mirrored images: both camera frames see `x ↦ −x`, so
/// the transform becomes `M T M` with `M = diag(−1, 1, 1)`, rotation `M R M` (still a proper
/// rotation: yaw and roll change sign, pitch stays) and translation `M t`. A training sample
/// flipped for augmentation needs its ground-truth motion mirrored with it.
pub fn mirrored_horizontally(pose: &Pose) -> Pose {
    let mirror = Matrix3::from_diagonal(&Vector3::new(-1.0, 1.0, 1.0));
    let rotation = mirror * pose.rotation.to_rotation_matrix().into_inner() * mirror;
    let rotation =
        UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(rotation));
    Isometry3::from_parts(
        Translation3::from(mirror * pose.translation.vector),
        rotation,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use rand::{RngExt, SeedableRng, rngs::StdRng};

    fn random_xi(rng: &mut StdRng, max_angle: f64) -> Vector6<f64> {
        let axis = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        )
        .normalize();
        let w = axis * rng.random_range(0.0..max_angle);
        Vector6::new(
            rng.random_range(-5.0..5.0),
            rng.random_range(-5.0..5.0),
            rng.random_range(-5.0..5.0),
            w.x,
            w.y,
            w.z,
        )
    }

    /// A mirrored motion moves mirrored points: `M (T p) = T' (M p)` for random poses and
    /// points; mirroring twice gives the pose back.
    #[test]
    fn mirroring_commutes_with_moving_points() {
        let mut rng = StdRng::seed_from_u64(3);
        let mirror = |p: Vector3<f64>| Vector3::new(-p.x, p.y, p.z);
        for _ in 0..100 {
            let pose = se3_exp(&random_xi(&mut rng, 3.0));
            let mirrored = mirrored_horizontally(&pose);
            let p = Vector3::new(
                rng.random_range(-5.0..5.0),
                rng.random_range(-5.0..5.0),
                rng.random_range(-5.0..5.0),
            );
            let moved_then_mirrored = mirror(pose.transform_vector(&p) + pose.translation.vector);
            let mirrored_then_moved =
                mirrored.transform_vector(&mirror(p)) + mirrored.translation.vector;
            assert_relative_eq!(moved_then_mirrored, mirrored_then_moved, epsilon = 1e-9);
            let back = mirrored_horizontally(&mirrored);
            assert_relative_eq!(back.to_homogeneous(), pose.to_homogeneous(), epsilon = 1e-9);
        }
    }

    #[test]
    fn log_of_exp_is_identity_over_random_vectors() {
        let mut rng = StdRng::seed_from_u64(7);
        for _ in 0..500 {
            let xi = random_xi(&mut rng, 3.0);
            let back = se3_log(&se3_exp(&xi));
            assert_relative_eq!(back, xi, epsilon = 1e-9);
        }
    }

    #[test]
    fn log_of_exp_is_identity_near_zero_rotation() {
        for angle in [0.0, 1e-12, 1e-8, 1e-6, 1e-4, 9.9e-4, 1.01e-3, 1e-2] {
            let xi = Vector6::new(0.3, -1.2, 2.0, angle, -0.5 * angle, 0.25 * angle);
            let back = se3_log(&se3_exp(&xi));
            assert_relative_eq!(back, xi, epsilon = 1e-12);
        }
    }

    #[test]
    fn exp_matches_the_matrix_exponential_series() {
        // exp of the 4x4 twist matrix by its power series is an independent reference.
        let xi = Vector6::new(0.4, -0.3, 1.1, 0.2, -0.7, 0.35);
        let mut twist = nalgebra::Matrix4::<f64>::zeros();
        twist
            .fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&hat(&Vector3::new(xi[3], xi[4], xi[5])));
        twist[(0, 3)] = xi[0];
        twist[(1, 3)] = xi[1];
        twist[(2, 3)] = xi[2];
        let mut term = nalgebra::Matrix4::<f64>::identity();
        let mut sum = term;
        for k in 1..40 {
            term = term * twist / k as f64;
            sum += term;
        }
        assert_relative_eq!(se3_exp(&xi).to_homogeneous(), sum, epsilon = 1e-12);
    }

    #[test]
    fn pure_translation_maps_to_itself() {
        let xi = Vector6::new(1.0, 2.0, 3.0, 0.0, 0.0, 0.0);
        let pose = se3_exp(&xi);
        assert_relative_eq!(pose.translation.vector, Vector3::new(1.0, 2.0, 3.0));
        assert_relative_eq!(pose.rotation.angle(), 0.0);
    }

    #[test]
    fn rotation_angle_is_the_exponent_norm() {
        let xi = Vector6::new(0.0, 0.0, 0.0, 0.0, 0.3, 0.0);
        assert_relative_eq!(se3_exp(&xi).rotation.angle(), 0.3, epsilon = 1e-12);
    }
}
