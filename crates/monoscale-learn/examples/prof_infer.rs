use burn::tensor::{Device, Distribution, Tensor};
use monoscale_learn::nets::{DepthNetConfig, EgomotionNetConfig, ResNet18EncoderConfig};
use std::time::Instant;
fn main() {
    let device = Device::flex();
    let (h, w) = (192, 640);
    let enc = ResNet18EncoderConfig::new()
        .with_image_height(h)
        .with_image_width(w);
    let depth = DepthNetConfig::new()
        .with_encoder(enc)
        .init(&device)
        .unwrap();
    let ego = EgomotionNetConfig::new()
        .with_image_height(h)
        .with_image_width(w)
        .init(&device)
        .unwrap();
    let image = Tensor::<4>::random([1, 3, h, w], Distribution::Uniform(0.0, 1.0), &device);
    let flow = Tensor::<4>::random([1, 2, h, w], Distribution::Normal(0.0, 1.0), &device);
    let n: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(10);
    let which = std::env::args().nth(2).unwrap_or("both".into());
    for _ in 0..n {
        let t = Instant::now();
        if which != "ego" {
            depth.forward(image.clone()).unwrap().depth_m.into_data();
        }
        let td = t.elapsed().as_secs_f64();
        let t = Instant::now();
        if which != "depth" {
            ego.forward(image.clone(), image.clone(), flow.clone())
                .unwrap()
                .into_data();
        }
        println!("depth {:.4} ego {:.4}", td, t.elapsed().as_secs_f64());
    }
}
