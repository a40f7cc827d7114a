//! No NaN or Inf from any loss term, or from its gradient, on degenerate inputs: an all-sky
//! frame at maximum depth, zero plane weights, identical frames, and a zero pose.

mod common;

use burn::tensor::{Device, Tensor};
use common::*;
use monoscale_learn::geometry::{
    reproject, sample, se3_exp, stereo_transform, transform_inverse, translation_of,
};
use monoscale_learn::losses::{
    LossConfig, LossTerm, LossTerms, auto_mask, camera_height_loss, depth_consistency,
    depth_scaling_loss, edge_aware_smoothness, min_over_sources, photometric_error,
    plane_consistency, plane_region_prior, plane_regulariser, pose_consistency, pose_supervision,
    reconstruction_loss, stereo_consistency, translation_scaling_loss,
};
use monoscale_learn::scale::fit_ground_plane;

/// The source frame of the inputs.
const SOURCE: usize = 2;

struct Inputs {
    target: Vec<f32>,
    source: Vec<f32>,
    depth_target: Vec<f32>,
    depth_source: Vec<f32>,
    plane_mask: Vec<f32>,
    pose: [f32; 6],
}

fn scene_inputs() -> Inputs {
    let target = target();
    let source = &frames()[SOURCE];
    let xi = monoscale_geom::se3_log(&t_source_target(SOURCE));
    Inputs {
        target: target.image.clone(),
        source: source.image.clone(),
        depth_target: target.depth_filled(),
        depth_source: source.depth_filled(),
        plane_mask: target.ground.clone(),
        pose: std::array::from_fn(|i| xi[i] as f32),
    }
}

/// Computes every term with gradients and checks that each value and each gradient is finite.
fn assert_all_terms_finite(inputs: &Inputs) {
    let device = Device::flex().autodiff();
    let config = LossConfig::new()
        .with_camera_height(1.0)
        .with_pose_supervision(1.0)
        .with_stereo(1.0);
    let (k, inv_k) = k_tensors(1, &device);
    let target = image_tensor(&inputs.target, 3, &device);
    let source = image_tensor(&inputs.source, 3, &device);
    let depth_t = image_tensor(&inputs.depth_target, 1, &device).require_grad();
    let depth_s = image_tensor(&inputs.depth_source, 1, &device).require_grad();
    let mask = image_tensor(&inputs.plane_mask, 1, &device).require_grad();
    let pose_vec = Tensor::<2>::from_floats([inputs.pose], &device).require_grad();
    let t_fwd = se3_exp(pose_vec.clone());
    let t_inv = transform_inverse(t_fwd.clone()).detach();

    let r = reproject(depth_t.clone(), t_fwd.clone(), k.clone(), inv_k.clone());
    let warped = sample(source.clone(), &r);
    let pe = photometric_error(target.clone(), warped, config.ssim_weight);
    let (min_pe, any_valid) = min_over_sources(vec![pe], vec![r.valid.clone()]);
    let identity = photometric_error(target.clone(), source.clone(), config.ssim_weight);
    let keep = auto_mask(min_pe.clone(), identity) * any_valid;
    let sampled_depth = sample(depth_s.clone(), &r);
    let plane = fit_ground_plane(
        mask.clone(),
        depth_t.clone(),
        inv_k.clone(),
        &[CAMERA_HEIGHT_M as f32],
        0.0,
    );
    let prior_plane = fit_ground_plane(
        plane_region_prior(H, W, &device),
        depth_t.clone().detach(),
        inv_k.clone(),
        &[CAMERA_HEIGHT_M as f32],
        0.0,
    );
    let terms = vec![
        (LossTerm::Reconstruction, reconstruction_loss(min_pe, keep)),
        (
            LossTerm::Smoothness,
            edge_aware_smoothness(depth_t.clone().recip(), target.clone()),
        ),
        (
            LossTerm::DepthConsistency,
            depth_consistency(r.depth_in_source_m.clone(), sampled_depth, r.valid.clone()),
        ),
        (
            LossTerm::PoseConsistency,
            pose_consistency(t_fwd.clone(), t_inv),
        ),
        (
            LossTerm::DepthScaling,
            depth_scaling_loss(depth_t.clone(), &plane),
        ),
        (
            LossTerm::TranslationScaling,
            translation_scaling_loss(translation_of(t_fwd.clone()), &plane),
        ),
        (LossTerm::CameraHeight, camera_height_loss(&plane)),
        (
            LossTerm::PlaneConsistency,
            plane_consistency(
                mask.clone(),
                depth_t.clone(),
                inv_k.clone(),
                &prior_plane,
                None,
            ),
        ),
        (LossTerm::PlaneRegulariser, plane_regulariser(mask.clone())),
        (
            LossTerm::PoseSupervision,
            pose_supervision(t_fwd, pose_tensor(&t_source_target(SOURCE), 1, &device)),
        ),
        (
            LossTerm::Stereo,
            stereo_consistency(
                target,
                source,
                depth_t.clone(),
                k,
                inv_k,
                &[0.54],
                config.ssim_weight,
            ),
        ),
    ];
    let losses = LossTerms::new(&config, 1, terms, &device);
    for (name, value, _) in losses.to_log() {
        assert!(value.is_finite(), "{name} = {value}");
    }
    let grads = losses.total.backward();
    for (name, g) in [
        ("depth_target", depth_t.grad(&grads).map(to_vec)),
        ("depth_source", depth_s.grad(&grads).map(to_vec)),
        ("plane_mask", mask.grad(&grads).map(to_vec)),
        ("pose", pose_vec.grad(&grads).map(to_vec)),
    ] {
        let g = g.unwrap_or_else(|| panic!("{name} has no gradient"));
        assert!(
            g.iter().all(|x| x.is_finite()),
            "gradient of {name} is not finite"
        );
    }
}

#[test]
fn all_sky_frame_at_maximum_depth_is_finite() {
    let mut inputs = scene_inputs();
    inputs.depth_target = vec![FAR_DEPTH_M; H * W];
    inputs.depth_source = vec![FAR_DEPTH_M; H * W];
    inputs.target = vec![0.8; 3 * H * W];
    inputs.source = vec![0.8; 3 * H * W];
    assert_all_terms_finite(&inputs);
}

#[test]
fn zero_plane_weights_are_finite_and_report_no_plane() {
    let mut inputs = scene_inputs();
    inputs.plane_mask = vec![0.0; H * W];
    assert_all_terms_finite(&inputs);
    let device = Device::flex();
    let (_, inv_k) = k_tensors(1, &device);
    let plane = fit_ground_plane(
        image_tensor(&inputs.plane_mask, 1, &device),
        image_tensor(&inputs.depth_target, 1, &device),
        inv_k,
        &[CAMERA_HEIGHT_M as f32],
        0.0,
    );
    assert_eq!(plane.valid_flags(), vec![false]);
    let ds: f32 =
        depth_scaling_loss(image_tensor(&inputs.depth_target, 1, &device), &plane).into_scalar();
    assert_eq!(ds, 0.0, "no plane, no scaling signal");
}

#[test]
fn identical_frames_are_finite() {
    let mut inputs = scene_inputs();
    inputs.source = inputs.target.clone();
    inputs.depth_source = inputs.depth_target.clone();
    assert_all_terms_finite(&inputs);
}

#[test]
fn zero_pose_is_finite() {
    let mut inputs = scene_inputs();
    inputs.pose = [0.0; 6];
    assert_all_terms_finite(&inputs);
    // And the stereo transform of a zero baseline is the identity.
    let device = Device::flex();
    let eye: f32 = (stereo_transform(&[0.0], &device)
        - Tensor::<2>::eye(4, &device).unsqueeze::<3>())
    .abs()
    .max()
    .into_scalar();
    assert_eq!(eye, 0.0);
}
