//! The three nets end to end: output shapes and value ranges at 192x640 and at a tiny size,
//! depth inside [min, max] even when the sigmoid saturates, the encoder's parameter count
//! against torchvision's, input checks, and one training step that changes the weights.

use burn::module::Param;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Distribution, Tensor};
use monoscale_learn::nets::{
    DepthDecoderConfig, DepthNetConfig, EgomotionNetConfig, PlaneNetConfig, ResNet18EncoderConfig,
    trainable_param_count,
};

fn encoder(width: f64, h: usize, w: usize) -> ResNet18EncoderConfig {
    ResNet18EncoderConfig::new()
        .with_width_multiplier(width)
        .with_image_height(h)
        .with_image_width(w)
}

fn image(batch: usize, h: usize, w: usize, device: &Device) -> Tensor<4> {
    Tensor::random([batch, 3, h, w], Distribution::Uniform(0.0, 1.0), device)
}

/// The current values of a parameter tensor.
fn values<const D: usize>(param: &Param<Tensor<D>>) -> Vec<f32> {
    param.val().into_data().try_to_vec::<f32>().unwrap()
}

fn min_max(t: Tensor<4>) -> (f32, f32) {
    let v: Vec<f32> = t.into_data().try_to_vec::<f32>().unwrap();
    assert!(v.iter().all(|x| x.is_finite()));
    let min = v.iter().copied().fold(f32::INFINITY, f32::min);
    let max = v.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    (min, max)
}

/// Shapes and ranges of all three nets at one size.
fn check_all_nets(width: f64, h: usize, w: usize, batch: usize) {
    let device = Device::flex();
    let depth_cfg = DepthNetConfig::new().with_encoder(encoder(width, h, w));
    let depth_net = depth_cfg.init(&device).unwrap();
    let img = image(batch, h, w, &device);
    let out = depth_net.forward(img.clone()).unwrap();
    assert_eq!(out.depth_m.dims(), [batch, 1, h, w]);
    assert_eq!(out.disparity.dims(), [batch, 1, h, w]);
    let (dmin, dmax) = min_max(out.depth_m.clone());
    assert!(dmin >= 1.8 && dmax <= 80.0, "depth in [{dmin}, {dmax}]");
    assert!(dmax > dmin, "depth map is not constant");
    let (pmin, pmax) = min_max(out.disparity.clone());
    assert!(pmin >= 1.0 / 80.0 - 1e-7 && pmax <= 1.0 / 1.8 + 1e-7);
    // depth * disparity = 1 wherever the clamp did not act.
    let (lo, hi) = min_max(out.depth_m * out.disparity);
    assert!((lo - 1.0).abs() < 1e-4 && (hi - 1.0).abs() < 1e-4);

    let plane_net = PlaneNetConfig::new()
        .with_encoder(encoder(width, h, w))
        .init(&device)
        .unwrap();
    let mask = plane_net.forward(img.clone()).unwrap();
    assert_eq!(mask.dims(), [batch, 1, h, w]);
    let (mmin, mmax) = min_max(mask);
    assert!(mmin >= 0.0 && mmax <= 1.0 && mmax > mmin);

    let ego = EgomotionNetConfig::new()
        .with_width_multiplier(width)
        .with_image_height(h)
        .with_image_width(w)
        .init(&device)
        .unwrap();
    let flow = Tensor::random([batch, 2, h, w], Distribution::Normal(0.0, 3.0), &device);
    let pose = ego
        .forward(img.clone(), image(batch, h, w, &device), flow)
        .unwrap();
    assert_eq!(pose.dims(), [batch, 6]);
    let v: Vec<f32> = pose.into_data().try_to_vec::<f32>().unwrap();
    assert!(v.iter().all(|x| x.is_finite()));
    assert!(v.iter().any(|x| *x != 0.0));
}

#[test]
fn shapes_and_ranges_at_a_tiny_size() {
    check_all_nets(0.125, 64, 96, 2);
}

#[test]
fn shapes_and_ranges_at_192x640() {
    check_all_nets(1.0, 192, 640, 1);
}

#[test]
fn depth_stays_inside_its_range_when_the_sigmoid_saturates() {
    let device = Device::flex();
    let cfg = DepthNetConfig::new()
        .with_encoder(encoder(0.125, 64, 64))
        .with_decoder(
            DepthDecoderConfig::new()
                .with_min_depth_m(0.5)
                .with_max_depth_m(200.0),
        );
    for (logit, expected) in [(1e4f32, 0.5f32), (-1e4, 200.0)] {
        let mut net = cfg.init(&device).unwrap();
        // Zero weights and a huge bias drive the sigmoid to exactly 1 (or 0).
        let head = &mut net.decoder.head.conv;
        head.weight = Param::from_tensor(head.weight.val().zeros_like());
        head.bias = Some(Param::from_tensor(Tensor::from_floats([logit], &device)));
        let out = net.forward(image(1, 64, 64, &device)).unwrap();
        let (lo, hi) = min_max(out.depth_m);
        assert!(lo >= 0.5 && hi <= 200.0, "[{lo}, {hi}]");
        assert!((lo - expected).abs() < 1e-3 * expected && (hi - expected).abs() < 1e-3 * expected);
    }
}

#[test]
fn encoder_has_torchvision_resnet18_parameter_count() {
    let enc = ResNet18EncoderConfig::new().init(&Device::flex()).unwrap();
    // torchvision resnet18: 11,689,512 parameters, of which fc holds 512 * 1000 + 1000.
    assert_eq!(trainable_param_count(&enc), 11_689_512 - 513_000);
    assert_eq!(trainable_param_count(&enc), 11_176_512);
}

#[test]
fn wrong_input_sizes_are_errors_naming_the_input() {
    let device = Device::flex();
    let net = DepthNetConfig::new()
        .with_encoder(encoder(0.125, 64, 64))
        .init(&device)
        .unwrap();
    let err = net
        .forward(image(1, 64, 96, &device))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("image") && err.contains("[1, 3, 64, 64]"),
        "{err}"
    );
    let ego = EgomotionNetConfig::new()
        .with_width_multiplier(0.25)
        .with_image_height(64)
        .with_image_width(64)
        .init(&device)
        .unwrap();
    let img = image(1, 64, 64, &device);
    let bad_flow = Tensor::zeros([1, 3, 64, 64], &device);
    let err = ego
        .forward(img.clone(), img.clone(), bad_flow)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("flow") && err.contains("[1, 2, 64, 64]"),
        "{err}"
    );
    let err = ego
        .forward(
            img.clone(),
            image(2, 64, 64, &device),
            Tensor::zeros([1, 2, 64, 64], &device),
        )
        .unwrap_err()
        .to_string();
    assert!(err.contains("source"), "{err}");
}

#[test]
fn egomotion_output_scales_multiply_translation_and_rotation() {
    let device = Device::flex();
    let mut ego = EgomotionNetConfig::new()
        .with_width_multiplier(0.25)
        .with_image_height(64)
        .with_image_width(96)
        .init(&device)
        .unwrap();
    let (t, s) = (image(1, 64, 96, &device), image(1, 64, 96, &device));
    let flow = Tensor::random([1, 2, 64, 96], Distribution::Normal(0.0, 2.0), &device);
    let small: Vec<f32> = ego
        .forward(t.clone(), s.clone(), flow.clone())
        .unwrap()
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    ego.translation_scale = 1.0;
    ego.rotation_scale = 1.0;
    let raw: Vec<f32> = ego
        .forward(t, s, flow)
        .unwrap()
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    for (i, (a, b)) in small.iter().zip(&raw).enumerate() {
        // Translation first (0.3 m per unit), then rotation (0.01 rad per unit).
        let factor = if i < 3 { 1.0 / 0.3 } else { 100.0 };
        assert!(
            (a * factor - b).abs() <= 1e-4 * b.abs().max(1.0),
            "{i}: {a} {b}"
        );
    }
}

#[test]
fn one_adam_step_changes_the_weights_and_keeps_them_finite() {
    let device = Device::flex().autodiff();
    let (h, w) = (64, 64);
    let net = DepthNetConfig::new()
        .with_encoder(encoder(0.125, h, w))
        .init(&device)
        .unwrap();
    let ego = EgomotionNetConfig::new()
        .with_width_multiplier(0.25)
        .with_image_height(h)
        .with_image_width(w)
        .init(&device)
        .unwrap();
    let frames = image(3, h, w, &device);
    let before_depth = values(&net.decoder.head.conv.weight);
    let before_pose = values(&ego.pose.weight);
    let before_stem = values(&net.encoder.conv1.weight);

    let out = net.forward(frames.clone()).unwrap();
    let t = frames.clone().narrow(0, 1, 1);
    let s = frames.narrow(0, 0, 1);
    let pose = ego
        .forward(t, s, Tensor::zeros([1, 2, h, w], &device))
        .unwrap();
    let loss = out.disparity.mean() + pose.square().mean();
    let grads = loss.backward();
    let depth_grads = GradientsParams::from_grads(grads, &net);
    let mut optim = AdamConfig::new().with_epsilon(1e-8).init();
    let net = optim.step(1e-3, net, depth_grads);
    let pose_loss = ego
        .forward(
            image(1, h, w, &device),
            image(1, h, w, &device),
            Tensor::zeros([1, 2, h, w], &device),
        )
        .unwrap()
        .square()
        .mean();
    let pose_grads = GradientsParams::from_grads(pose_loss.backward(), &ego);
    let mut ego_optim = AdamConfig::new().with_epsilon(1e-8).init();
    let ego = ego_optim.step(1e-3, ego, pose_grads);

    let after_depth = values(&net.decoder.head.conv.weight);
    let after_pose = values(&ego.pose.weight);
    assert!(after_depth.iter().chain(&after_pose).all(|x| x.is_finite()));
    assert_ne!(before_depth, after_depth);
    assert_ne!(before_pose, after_pose);
    // The encoder stem learns too: gradients flow through the whole decoder and its skips.
    let after_stem = values(&net.encoder.conv1.weight);
    assert!(after_stem.iter().all(|x| x.is_finite()));
    assert_ne!(before_stem, after_stem);
}
