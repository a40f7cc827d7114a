//! The SE(3) exponential of the translation-first 6-vector, rigid transforms and their inverse,
//! batched as `[B, 4, 4]` tensors.
//!
//! `ξ = [v, ω]`; `exp(ξ) = [[R, V v], [0, 1]]` with `R = I + A ω^ + B ω^²`,
//! `V = I + B ω^ + C ω^²`, `A = sin θ / θ`, `B = (1 - cos θ) / θ²`, `C = (θ - sin θ) / θ³`,
//! `θ = |ω|`, exactly as `monoscale_geom::se3_exp`.

use burn::tensor::Tensor;

/// Below this angle (radians) `A`, `B`, `C` come from their Taylor series to the θ⁴ term (the
/// first omitted term is below 3e-10 there); above it the closed forms have lost less than
/// 1e-5 relative precision in f32. The closed forms are evaluated at a safe angle inside the
/// Taylor region so neither branch ever divides by about zero (no NaN in either gradient).
const SMALL_ANGLE_RAD: f32 = 0.1;

/// The skew-symmetric matrices `ω^` of `[B, 3]` vectors, `[B, 3, 3]`.
fn hat(w: Tensor<2>) -> Tensor<3> {
    let [b, _] = w.dims();
    let x = w.clone().narrow(1, 0, 1); // [B, 1]
    let y = w.clone().narrow(1, 1, 1);
    let z = w.narrow(1, 2, 1);
    let zero = x.zeros_like();
    Tensor::cat(
        vec![
            zero.clone(),
            z.clone().neg(),
            y.clone(),
            z,
            zero.clone(),
            x.clone().neg(),
            y.neg(),
            x,
            zero,
        ],
        1,
    )
    .reshape([b, 3, 3])
}

/// `(A, B, C)` of the module doc as `[B, 1, 1]` tensors, from `θ²` `[B, 1]`.
fn coefficients(theta_sq: Tensor<2>) -> (Tensor<3>, Tensor<3>, Tensor<3>) {
    let [b, _] = theta_sq.dims();
    let small = theta_sq
        .clone()
        .lower_elem(SMALL_ANGLE_RAD * SMALL_ANGLE_RAD);
    // Taylor branch.
    let t2 = theta_sq.clone();
    let t4 = t2.clone() * t2.clone();
    let a_series = t2.clone().mul_scalar(-1.0 / 6.0) + t4.clone().mul_scalar(1.0 / 120.0) + 1.0;
    let b_series = t2.clone().mul_scalar(-1.0 / 24.0) + t4.clone().mul_scalar(1.0 / 720.0) + 0.5;
    let c_series = t2.mul_scalar(-1.0 / 120.0) + t4.mul_scalar(1.0 / 5040.0) + 1.0 / 6.0;
    // Closed branch at a safe angle: θ² is replaced by 1 where the series is used.
    let safe_sq = theta_sq.mask_fill(small.clone(), 1.0);
    let theta = safe_sq.clone().sqrt();
    let sin = theta.clone().sin();
    let half_sin = theta.clone().mul_scalar(0.5).sin();
    let a_closed = sin.clone() / theta.clone();
    // 1 - cos θ = 2 sin²(θ/2), which keeps its precision for small θ.
    let b_closed = (half_sin.clone() * half_sin).mul_scalar(2.0) / safe_sq.clone();
    let c_closed = (theta.clone() - sin) / (safe_sq * theta);
    let pick = |series: Tensor<2>, closed: Tensor<2>| {
        closed.mask_where(small.clone(), series).reshape([b, 1, 1])
    };
    (
        pick(a_series, a_closed),
        pick(b_series, b_closed),
        pick(c_series, c_closed),
    )
}

/// SE(3) exponential of pose vectors `[v_x, v_y, v_z, w_x, w_y, w_z]` (docs/architecture.md "Units
/// and frames").
///
/// Agrees with `monoscale_geom::se3_exp`; safe (finite value and gradient) at zero rotation.
///
/// # Shapes
/// `pose_vec` `[B, 6]`; returns `[B, 4, 4]`.
pub fn se3_exp(pose_vec: Tensor<2>) -> Tensor<3> {
    let [b, _] = pose_vec.dims();
    let device = pose_vec.device();
    let v = pose_vec.clone().narrow(1, 0, 3); // [B, 3]
    let w = pose_vec.narrow(1, 3, 3); // [B, 3]
    let theta_sq = (w.clone() * w.clone()).sum_dim(1); // [B, 1]
    let (a, bb, c) = coefficients(theta_sq);
    let w_hat = hat(w); // [B, 3, 3]
    let w_hat_sq = w_hat.clone().matmul(w_hat.clone());
    let eye = Tensor::<2>::eye(3, &device)
        .unsqueeze::<3>()
        .expand([b, 3, 3]);
    let rotation = eye.clone() + w_hat.clone() * a + w_hat_sq.clone() * bb.clone();
    let left_jacobian = eye + w_hat * bb + w_hat_sq * c;
    let translation = left_jacobian.matmul(v.reshape([b, 3, 1])); // [B, 3, 1]
    compose_matrix(rotation, translation)
}

/// `[[R, t], [0, 0, 0, 1]]` from `R` `[B, 3, 3]` and `t` `[B, 3, 1]`.
fn compose_matrix(rotation: Tensor<3>, translation: Tensor<3>) -> Tensor<3> {
    let [b, _, _] = rotation.dims();
    let device = rotation.device();
    let top = Tensor::cat(vec![rotation, translation], 2); // [B, 3, 4]
    let bottom = Tensor::<3>::from_floats([[[0.0, 0.0, 0.0, 1.0]]], &device).expand([b, 1, 4]);
    Tensor::cat(vec![top, bottom], 1)
}

/// The inverse of rigid transforms, `[[Rᵀ, -Rᵀ t], [0, 1]]` (exact for rotations, no solve).
///
/// # Shapes
/// `t_a_b` `[B, 4, 4]`; returns `t_b_a` `[B, 4, 4]`.
pub fn transform_inverse(t_a_b: Tensor<3>) -> Tensor<3> {
    let rotation_t = t_a_b
        .clone()
        .narrow(1, 0, 3)
        .narrow(2, 0, 3)
        .swap_dims(1, 2);
    let translation = t_a_b.narrow(1, 0, 3).narrow(2, 3, 1);
    let inv_translation = rotation_t.clone().matmul(translation).neg();
    compose_matrix(rotation_t, inv_translation)
}

/// The translation parts `t` of rigid transforms.
///
/// # Shapes
/// `t_a_b` `[B, 4, 4]`; returns `[B, 3]` (metres).
pub fn translation_of(t_a_b: Tensor<3>) -> Tensor<2> {
    let [b, _, _] = t_a_b.dims();
    t_a_b.narrow(1, 0, 3).narrow(2, 3, 1).reshape([b, 3])
}

/// Applies rigid transforms to points: `p_a = R p_b + t`.
///
/// # Shapes
/// `t_a_b` `[B, 4, 4]`, `points_in_b` `[B, 3, N]`; returns `points_in_a` `[B, 3, N]`.
pub fn transform_points(t_a_b: Tensor<3>, points_in_b: Tensor<3>) -> Tensor<3> {
    let top = t_a_b.narrow(1, 0, 3); // [B, 3, 4]
    let rotation = top.clone().narrow(2, 0, 3);
    let translation = top.narrow(2, 3, 1);
    rotation.matmul(points_in_b) + translation
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, TensorData};

    #[test]
    fn inverse_composes_to_identity() {
        let device = Device::flex();
        let xi = Tensor::<2>::from_floats(
            [
                [0.3, -0.2, 1.5, 0.2, -0.4, 0.1],
                [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ],
            &device,
        );
        let t = se3_exp(xi);
        let product = t.clone().matmul(transform_inverse(t));
        let eye = Tensor::<2>::eye(4, &device)
            .unsqueeze::<3>()
            .expand([2, 4, 4]);
        let err: f32 = (product - eye).abs().max().into_scalar();
        assert!(err < 1e-6, "T T⁻¹ - I = {err}");
    }

    #[test]
    fn transform_points_applies_rotation_then_translation() {
        let device = Device::flex();
        // 90° about z maps x to y; then translate by (1, 2, 3).
        let xi_rot = Tensor::<2>::from_floats(
            [[0.0, 0.0, 0.0, 0.0, 0.0, std::f32::consts::FRAC_PI_2]],
            &device,
        );
        let rotation = se3_exp(xi_rot).narrow(1, 0, 3).narrow(2, 0, 3);
        let t = compose_matrix(
            rotation,
            Tensor::from_data(TensorData::new(vec![1.0f32, 2.0, 3.0], [1, 3, 1]), &device),
        );
        let p = Tensor::<3>::from_data(TensorData::new(vec![1.0f32, 0.0, 0.0], [1, 3, 1]), &device);
        let got: Vec<f32> = transform_points(t, p).into_data().try_into_vec().unwrap();
        for (g, w) in got.iter().zip([1.0, 3.0, 3.0]) {
            assert!((g - w).abs() < 1e-6, "{got:?}");
        }
    }
}
