//! The scale-recovery mechanism in isolation: a learnable log-scale
//! multiplies the true depth and translation of a synthetic-world frame (64 x 192); only the
//! scale losses train it, with Adam (lr 0.05 halved every 60 steps, 300 steps), through the
//! real plane fit over the true ground mask.
//!
//! Observed (seed 1, `cargo test --release --test scale_toy -- --nocapture`):
//! - One global scale, `L_DS + L_TS` (epoch-1 weights): from 0.5 the scale is 0.829, 1.002,
//!   0.997 after 10, 50, 100 steps and 1.0004 after 300; from 2: 1.225, 1.017, 1.002, 0.9998.
//! - One global scale, `L_cam` alone: the same trajectory to the printed digits (0.9997 and
//!   0.9998 at the end). With a single parameter, Adam's step depends on the sign of the
//!   gradient only, and both losses push toward `s = 1`; the global toy cannot tell them apart.
//! - A free scale per depth pixel (and one for the translation), from 0.5, `L_cam` alone: only
//!   the 176 road pixels that the subsampled plane fit reads move (every other pixel and the
//!   translation keep 0.5 exactly). The fitted height reaches 1.7002 m, but the road pixels'
//!   scales spread over [0.31, 2.01] with mean 0.66: `L_cam` is met by tilting the fitted
//!   plane, not by making the road metric, and gives the rest of the image and the egomotion
//!   no signal (the paper's point).
//! - The same per-pixel toy with `L_DS + L_TS`: every depth scale ends at 1.0000 (to 4 digits)
//!   and the translation scale at 1.0059.

mod common;

use burn::module::{Module, Param};
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor};
use common::*;
use monoscale_learn::losses::{
    LossConfig, LossTerm, camera_height_loss, depth_scaling_loss, translation_scaling_loss,
};
use monoscale_learn::scale::{PLANE_DOWNSAMPLE, fit_ground_plane};

/// One learnable log-scale shared by depth and translation.
#[derive(Module, Debug)]
struct GlobalScale {
    log_scale: Param<Tensor<1>>,
}

/// A log-scale per depth pixel and a separate one for the translation.
#[derive(Module, Debug)]
struct PerPixelScale {
    log_depth_scale: Param<Tensor<4>>,
    log_translation_scale: Param<Tensor<1>>,
}

/// Which losses train the toy.
#[derive(Clone, Copy, Debug)]
enum Losses {
    /// The paper's `L_DS + L_TS` with the epoch-1 weights of [`LossConfig`].
    ScalingPair,
    /// The naive camera-height loss alone.
    CameraHeight,
}

const STEPS: usize = 300;

/// The true translation of `T_source_target` for the next frame (metres), `[1, 3]`.
fn true_translation(device: &Device) -> Tensor<2> {
    let t = t_source_target(TARGET + 1).translation.vector;
    Tensor::<2>::from_floats([[t.x as f32, t.y as f32, t.z as f32]], device)
}

/// Adam's learning rate at `step`: 0.05, halved every 60 steps.
fn learning_rate(step: usize) -> f64 {
    0.05 * 0.5f64.powi((step / 60) as i32)
}

/// The fixed inputs of both toys: the target frame's true depth `[1, 1, H, W]`, ground mask
/// `[1, 1, H, W]` and `K⁻¹` `[1, 3, 3]`, and the true translation `[1, 3]`.
struct ToyScene {
    depth_true: Tensor<4>,
    mask: Tensor<4>,
    inv_k: Tensor<3>,
    t_true: Tensor<2>,
}

impl ToyScene {
    fn new(device: &Device) -> Self {
        let view = target();
        Self {
            depth_true: image_tensor(&view.depth_filled(), 1, device),
            mask: image_tensor(&view.ground, 1, device),
            inv_k: k_tensors(1, device).1,
            t_true: true_translation(device),
        }
    }

    /// The toy's loss for the true depth and translation scaled by `depth_scale` and
    /// `translation_scale`, through the plane fit over the true ground mask.
    fn loss(
        &self,
        losses: Losses,
        depth_scale: Tensor<4>,
        translation_scale: Tensor<2>,
    ) -> Tensor<1> {
        let depth = self.depth_true.clone() * depth_scale;
        let translation = self.t_true.clone() * translation_scale;
        let plane = fit_ground_plane(
            self.mask.clone(),
            depth.clone(),
            self.inv_k.clone(),
            &[CAMERA_HEIGHT_M as f32],
            0.0,
        );
        let config = LossConfig::new();
        match losses {
            Losses::ScalingPair => {
                depth_scaling_loss(depth, &plane)
                    .mul_scalar(config.weight(LossTerm::DepthScaling, 1))
                    + translation_scaling_loss(translation, &plane)
                        .mul_scalar(config.weight(LossTerm::TranslationScaling, 1))
            }
            Losses::CameraHeight => camera_height_loss(&plane),
        }
    }
}

/// Trains the global toy from `initial_scale`; returns the scale after every step.
fn train_global(losses: Losses, initial_scale: f32) -> Vec<f32> {
    let device = Device::flex().autodiff();
    let scene = ToyScene::new(&device);
    let mut model = GlobalScale {
        log_scale: Param::from_tensor(Tensor::from_floats([initial_scale.ln()], &device)),
    };
    let mut optim = AdamConfig::new().with_epsilon(1e-8).init();
    let mut history = Vec::with_capacity(STEPS);
    for step in 0..STEPS {
        let scale = model.log_scale.val().exp(); // [1]
        let loss = scene.loss(
            losses,
            scale.clone().reshape([1, 1, 1, 1]),
            scale.reshape([1, 1]),
        );
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = optim.step(learning_rate(step), model, grads);
        history.push(model.log_scale.val().exp().into_scalar::<f32>());
    }
    history
}

fn report(name: &str, history: &[f32]) {
    let at = |i: usize| history[i.min(history.len() - 1)];
    eprintln!(
        "{name}: scale after 10/50/100/200/300 steps: {:.4} {:.4} {:.4} {:.4} {:.4}",
        at(9),
        at(49),
        at(99),
        at(199),
        at(299)
    );
}

/// Largest distance from 1 accepted for the global toy's final scale (observed: 4e-4).
const GLOBAL_SCALE_TOLERANCE: f32 = 2e-3;

/// Trains the global toy with `losses` from 0.5 and from 2; both must end at scale 1.
fn assert_global_scale_recovered(losses: Losses, name: &str) {
    for initial in [0.5f32, 2.0] {
        let history = train_global(losses, initial);
        report(&format!("{name} from {initial}"), &history);
        let last = history[STEPS - 1];
        assert!(
            (last - 1.0).abs() < GLOBAL_SCALE_TOLERANCE,
            "{name} from {initial}: final scale {last}"
        );
    }
}

#[test]
fn scaling_losses_recover_scale_one_from_one_half_and_from_two() {
    assert_global_scale_recovered(Losses::ScalingPair, "L_DS + L_TS");
}

#[test]
fn camera_height_loss_alone_also_recovers_a_single_global_scale() {
    // With one scale shared by every pixel and the translation, the gradient of L_cam (which
    // reaches the scale only through the road pixels' depths) still moves everything.
    assert_global_scale_recovered(Losses::CameraHeight, "L_cam");
}

/// Trains the per-pixel toy from scale 0.5; returns `(depth scale [H*W], translation scale,
/// fitted camera height)` at the end.
fn train_per_pixel(losses: Losses) -> (Vec<f32>, f32, f32) {
    let device = Device::flex().autodiff();
    let scene = ToyScene::new(&device);
    let half = 0.5f32.ln();
    let mut model = PerPixelScale {
        log_depth_scale: Param::from_tensor(Tensor::full([1, 1, H, W], half, &device)),
        log_translation_scale: Param::from_tensor(Tensor::from_floats([half], &device)),
    };
    let mut optim = AdamConfig::new().with_epsilon(1e-8).init();
    for step in 0..STEPS {
        let loss = scene.loss(
            losses,
            model.log_depth_scale.val().exp(),
            model.log_translation_scale.val().exp().reshape([1, 1]),
        );
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = optim.step(learning_rate(step), model, grads);
    }
    let depth = scene.depth_true * model.log_depth_scale.val().exp();
    let height = fit_ground_plane(
        scene.mask,
        depth,
        scene.inv_k,
        &[CAMERA_HEIGHT_M as f32],
        0.0,
    )
    .height_m;
    (
        to_vec(model.log_depth_scale.val().exp()),
        model.log_translation_scale.val().exp().into_scalar(),
        height.into_scalar(),
    )
}

#[test]
fn camera_height_loss_moves_only_the_fitted_road_pixels_when_each_depth_is_free() {
    let view = target();
    let (scales, t_scale, height) = train_per_pixel(Losses::CameraHeight);
    let fitted = |i: usize| {
        view.ground[i] > 0.5
            && (i / W).is_multiple_of(PLANE_DOWNSAMPLE)
            && (i % W).is_multiple_of(PLANE_DOWNSAMPLE)
    };
    let moved: Vec<f32> = (0..H * W)
        .filter(|&i| fitted(i))
        .map(|i| scales[i])
        .collect();
    let others_untouched = (0..H * W)
        .filter(|&i| !fitted(i))
        .all(|i| (scales[i] - 0.5).abs() < 1e-6);
    let mean_moved = moved.iter().sum::<f32>() / moved.len() as f32;
    let (min_moved, max_moved) = moved
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), s| (a.min(*s), b.max(*s)));
    eprintln!(
        "per-pixel toy, L_cam alone: fitted road pixels' scale mean {mean_moved:.4}, range \
         [{min_moved:.4}, {max_moved:.4}] ({} pixels); every other pixel and the translation \
         stay at 0.5 (translation {t_scale:.4}); fitted h {height:.4} m",
        moved.len()
    );
    assert!(
        others_untouched,
        "L_cam moved a pixel outside the fitted road samples"
    );
    assert!((t_scale - 0.5).abs() < 1e-6, "translation scale {t_scale}");
    assert!(
        (height - CAMERA_HEIGHT_M as f32).abs() < 2e-3,
        "fitted height {height}"
    );
    // L_cam is met without making the road metric: the fitted plane tilts instead.
    assert!(mean_moved < 0.9, "road pixels' mean scale {mean_moved}");
}

#[test]
fn scaling_losses_move_every_pixel_and_the_translation_when_each_depth_is_free() {
    let (scales, t_scale, height) = train_per_pixel(Losses::ScalingPair);
    let (min, max) = scales
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), s| (a.min(*s), b.max(*s)));
    eprintln!(
        "per-pixel toy, L_DS + L_TS: depth scales in [{min:.4}, {max:.4}], translation {t_scale:.4}, fitted h {height:.4} m"
    );
    // Observed: every depth scale 1.0000 to 4 digits, the translation 1.0059.
    assert!(min > 0.999 && max < 1.001, "depth scales in [{min}, {max}]");
    assert!((t_scale - 1.0).abs() < 1e-2, "translation scale {t_scale}");
}
