use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Distribution, Tensor};
use monoscale_learn::nets::{DepthNetConfig, ResNet18EncoderConfig};
use std::time::Instant;
fn main() {
    let device = Device::flex().autodiff();
    let enc = ResNet18EncoderConfig::new()
        .with_image_height(64)
        .with_image_width(64);
    let mut depth = DepthNetConfig::new()
        .with_encoder(enc)
        .init(&device)
        .unwrap();
    let mut optim = if std::env::var("FUSED").is_ok() {
        monoscale_learn::optim::FusedAdamConfig::new().init()
    } else {
        AdamConfig::new().with_epsilon(1e-8).init()
    };
    let image = Tensor::<4>::random([1, 3, 64, 64], Distribution::Uniform(0.0, 1.0), &device);
    for _ in 0..4 {
        let loss = depth.forward(image.clone()).unwrap().disparity.mean();
        let mut grads = loss.backward();
        let g = GradientsParams::from_module(&mut grads, &depth);
        let t = Instant::now();
        depth = optim.step(1e-4, depth, g);
        depth.encoder.conv1.weight.val().into_data();
        println!(
            "adam step on 13.6M params: {:.1} ms",
            t.elapsed().as_secs_f64() * 1e3
        );
    }
}
