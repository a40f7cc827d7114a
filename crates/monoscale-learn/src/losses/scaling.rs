//! The scale-recovery losses: the naive camera-height loss `L_cam` and the paper's
//! depth-scaling and translation-scaling losses, whose targets are the current predictions
//! multiplied by the detached scale factor `s = h_known / ĥ` of the plane fit.

use burn::tensor::Tensor;

use super::masked_mean;
use crate::scale::GroundPlane;

/// Naive camera-height loss `L_cam = |ĥ - h_known|` (metres), averaged over the batch elements
/// with a valid plane. `ĥ` keeps its gradient, which flows only through the depths of the
/// pixels the plane mask weights (the ground), not through the rest of the depth map or the
/// translation.
///
/// # Shapes
/// Returns `[1]`.
pub fn camera_height_loss(plane: &GroundPlane) -> Tensor<1> {
    let error = (plane.height_m.clone() - plane.known_height_m.clone()).abs(); // [B]
    masked_mean(error, plane.valid.clone())
}

/// Floor on the depth-scaling target `s · D` (metres) that the relative error divides by.
const MIN_TARGET_DEPTH_M: f32 = 1e-3;

/// Depth-scaling loss `L_DS = mean |D - sg(s · D)| / sg(s · D)` (relative, over every pixel),
/// averaged over the batch elements with a valid plane; `sg` stops the gradient, so the depth
/// net is pulled toward the metric scale the plane fit implies. The error is relative, as in the
/// reference implementation, so the term does not grow with the depth range of a scene.
///
/// # Shapes
/// `depth_m` `[B, 1, H, W]`; returns `[1]`.
pub fn depth_scaling_loss(depth_m: Tensor<4>, plane: &GroundPlane) -> Tensor<1> {
    let [b, _, _, _] = depth_m.dims();
    let target = depth_m.clone().detach() * plane.scale.clone().detach().reshape([b, 1, 1, 1]);
    let relative = (depth_m - target.clone()).abs() / target.clamp_min(MIN_TARGET_DEPTH_M);
    let per_image = relative.mean_dim(1).mean_dim(2).mean_dim(3);
    masked_mean(per_image.reshape([b]), plane.valid.clone())
}

/// Smoothing length (metres) of the translation-scaling distance: `sqrt(|d|² + ε²) - ε` keeps
/// the gradient finite where the translation already has the target's length (`d = 0`).
const TRANSLATION_DISTANCE_EPS_M: f32 = 1e-4;

/// Translation-scaling loss `L_TS = mean ‖t - sg(s · t)‖` (metres, the Euclidean distance of
/// each translation to its rescaled self), averaged over the batch elements with a valid
/// plane: the egomotion net's translation is pulled toward the metric scale of the target
/// frame's plane fit.
///
/// The distance is Euclidean so that the pull runs along `t` itself: `‖t - s t‖ = |1 - s| ‖t‖`
/// has the gradient `sign(1 - s) · t / ‖t‖`, which changes the length and keeps the direction.
/// A per-component `|t_i - s t_i|` would push every component by the same amount whatever
/// its size, turning the small lateral and vertical parts of a forward motion as fast as it
/// stretches the forward one (docs/training.md, "The translation-scaling loss's direction").
///
/// # Shapes
/// `translation_m` `[B, 3]` (of `T_source_target`); returns `[1]`.
pub fn translation_scaling_loss(translation_m: Tensor<2>, plane: &GroundPlane) -> Tensor<1> {
    let [b, _] = translation_m.dims();
    let target = translation_m.clone().detach() * plane.scale.clone().detach().reshape([b, 1]);
    let squared = (translation_m - target)
        .powi_scalar(2)
        .sum_dim(1)
        .reshape([b]); // [B]
    let eps = TRANSLATION_DISTANCE_EPS_M;
    let per_pose = (squared + eps * eps).sqrt() - eps; // [B]
    masked_mean(per_pose, plane.valid.clone())
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Device;

    fn plane(scale: [f32; 2], valid: [f32; 2], device: &Device) -> GroundPlane {
        GroundPlane {
            normal: Tensor::from_floats([[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]], device),
            height_m: Tensor::from_floats([1.7, 1.7], device),
            scale: Tensor::from_floats(scale, device),
            known_height_m: Tensor::from_floats([1.7, 1.7], device),
            valid: Tensor::from_floats(valid, device),
        }
    }

    #[test]
    fn scaling_losses_measure_the_distance_to_the_rescaled_prediction() {
        let device = Device::flex();
        let depth = Tensor::<4>::full([2, 1, 2, 3], 10.0, &device);
        // s = 0.5: |D - 0.5 D| / (0.5 D) = 1; the second element has no plane and is skipped.
        let p = plane([0.5, 3.0], [1.0, 0.0], &device);
        let ds: f32 = depth_scaling_loss(depth, &p).into_scalar();
        assert!((ds - 1.0).abs() < 1e-6, "{ds}");
        let t = Tensor::<2>::from_floats([[0.2, 0.0, -1.0], [5.0, 5.0, 5.0]], &device);
        // ‖t - 0.5 t‖ = 0.5 ‖(0.2, 0, -1)‖ = 0.5 · 1.04^½, smoothed: sqrt(d² + ε²) - ε.
        let ts: f32 = translation_scaling_loss(t, &p).into_scalar();
        let eps = TRANSLATION_DISTANCE_EPS_M;
        let expected = (0.25 * 1.04 + eps * eps).sqrt() - eps;
        assert!((ts - expected).abs() < 1e-6, "{ts} against {expected}");
    }

    #[test]
    fn the_targets_carry_no_gradient() {
        let device = Device::flex().autodiff();
        let depth = Tensor::<4>::full([2, 1, 2, 3], 10.0, &device).require_grad();
        let scale = Tensor::<1>::from_floats([0.5, 0.5], &device).require_grad();
        let mut p = plane([0.5, 0.5], [1.0, 1.0], &device);
        p.scale = scale.clone();
        let grads = depth_scaling_loss(depth.clone(), &p).backward();
        assert!(scale.grad(&grads).is_none(), "the scale factor is detached");
        // d/dD mean(|D - 5| / 5) = 1 / (5 * 12) for every pixel (the target is a constant).
        let g: Vec<f32> = depth
            .grad(&grads)
            .unwrap()
            .into_data()
            .try_into_vec()
            .unwrap();
        assert!(g.iter().all(|x| (x - 1.0 / 60.0).abs() < 1e-6), "{g:?}");
    }

    /// The translation-scaling pull changes a translation's length along its own direction:
    /// for `s > 1` the gradient is `-t / ‖t‖` (halved by the mean over two poses), however
    /// small the lateral and vertical parts are; at `s = 1` it is zero, not NaN.
    #[test]
    fn translation_scaling_keeps_the_direction_and_stays_finite_at_the_target() {
        let device = Device::flex().autodiff();
        let rows = [[0.05, -0.02, 1.0], [0.3, 0.01, -0.8]];
        let gradient = |scale: f32| -> Vec<f32> {
            let t = Tensor::<2>::from_floats(rows, &device).require_grad();
            let p = plane([scale, scale], [1.0, 1.0], &device);
            let grads = translation_scaling_loss(t.clone(), &p).backward();
            t.grad(&grads).unwrap().into_data().try_into_vec().unwrap()
        };
        for (row, grad) in rows.iter().zip(gradient(1.2).chunks(3)) {
            let norm = row.iter().map(|x: &f32| x * x).sum::<f32>().sqrt();
            for (x, dx) in row.iter().zip(grad) {
                assert!((dx + 0.5 * x / norm).abs() < 1e-4, "{grad:?} for {row:?}");
            }
        }
        let at_target = gradient(1.0);
        assert!(at_target.iter().all(|x| x.abs() < 1e-6), "{at_target:?}");
    }
}
