use burn::tensor::module::interpolate;
use burn::tensor::ops::{InterpolateMode, InterpolateOptions};
use burn::tensor::{Device, Distribution, Tensor};
use std::time::Instant;
fn main() {
    let device = Device::flex().autodiff();
    let mut total = 0.0;
    for (c, h, w) in [
        (256, 6, 20),
        (128, 12, 40),
        (64, 24, 80),
        (64, 48, 160),
        (32, 96, 320),
    ] {
        let x = Tensor::<4>::random([3, c, h, w], Distribution::Uniform(-1.0, 1.0), &device)
            .require_grad();
        let mut best = f64::INFINITY;
        for _ in 0..5 {
            let t = Instant::now();
            let y = interpolate(
                x.clone(),
                InterpolateOptions::new(InterpolateMode::Nearest).with_output_size([2 * h, 2 * w]),
            );
            let g = y.sum().backward();
            x.grad(&g).unwrap().into_data();
            best = best.min(t.elapsed().as_secs_f64());
        }
        let mut base = f64::INFINITY;
        for _ in 0..5 {
            let t = Instant::now();
            let y = monoscale_learn::upsample::upsample_nearest_x2(x.clone(), None);
            let g = y.sum().backward();
            x.grad(&g).unwrap().into_data();
            base = base.min(t.elapsed().as_secs_f64());
        }
        println!(
            "upsample fwd+bwd b3 {c}x{h}x{w}: {:.2} ms (own {:.2})",
            best * 1e3,
            base * 1e3
        );
        total += best - base;
    }
    println!("total extra {:.1} ms", total * 1e3);
}
