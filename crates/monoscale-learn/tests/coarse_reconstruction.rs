//! The reconstruction at coarser image scales on synthetic-world frames with their exact depth
//! and poses: the truth scores lowest, and the loss's gradient points back to it from depth
//! errors of a factor 1.6.

mod common;

use burn::tensor::{Device, Tensor};
use common::*;
use monoscale_learn::losses::coarse_reconstruction;

/// Coarser scales scored: 1/2, 1/4 and 1/8 (the demo's `photometric_scales = 4`).
const COARSE_SCALES: usize = 3;

/// The coarse reconstruction of the target from both sources with the true poses and the true
/// depth times `e^log_scale`, `log_scale` a `[1]` tensor (so that its gradient can be read).
fn coarse_loss(log_scale: Tensor<1>, device: &Device) -> Tensor<1> {
    let depth = image_tensor(&target().depth_filled(), 1, device);
    let disparity = depth.recip() * log_scale.neg().exp().reshape([1, 1, 1, 1]);
    let (k, inv_k) = k_tensors(1, device);
    let sources = [0, 2].map(|s| image_tensor(&frames()[s].image, 3, device));
    let poses = [0, 2].map(|s| pose_tensor(&t_source_target(s), 1, device));
    coarse_reconstruction(
        disparity,
        image_tensor(&target().image, 3, device),
        &sources,
        &poses,
        k,
        inv_k,
        0.85,
        COARSE_SCALES,
    )
}

#[test]
fn coarse_scales_score_the_true_depth_lowest() {
    let device = Device::flex();
    let steps = [-0.6, -0.4, -0.2, 0.0, 0.2, 0.4, 0.6];
    let values: Vec<f32> = steps
        .iter()
        .map(|&s| coarse_loss(Tensor::from_floats([s], &device), &device).into_scalar())
        .collect();
    eprintln!("coarse reconstruction by log depth scale {steps:?}: {values:.4?}");
    let centre = 3;
    for i in 0..centre {
        assert!(values[i] > values[i + 1], "{values:?}");
    }
    for i in centre..steps.len() - 1 {
        assert!(values[i + 1] > values[i], "{values:?}");
    }
    assert!(
        values[0].min(values[6]) > 1.5 * values[centre],
        "{values:?}"
    );
}

#[test]
fn the_coarse_gradient_points_back_to_the_true_depth() {
    let device = Device::flex().autodiff();
    for log_scale in [-0.5f32, -0.25, 0.25, 0.5] {
        let x = Tensor::<1>::from_floats([log_scale], &device).require_grad();
        let loss = coarse_loss(x.clone(), &device);
        let grads = loss.backward();
        let g: f32 = x.grad(&grads).expect("a gradient").into_scalar();
        eprintln!(
            "depth x {:.2}: d loss / d log scale = {g:.5}",
            log_scale.exp()
        );
        assert!(g.is_finite(), "{g}");
        // Descent moves the scale toward 0 (the truth): the gradient has the sign of the error.
        assert!(
            g * log_scale > 0.0,
            "at log scale {log_scale}: gradient {g}"
        );
    }
}
