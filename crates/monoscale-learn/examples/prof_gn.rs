use burn::nn::GroupNormConfig;
use burn::tensor::{Device, Distribution, Tensor};
use std::time::Instant;
fn main() {
    for ad in [true, false] {
        let device = if ad {
            Device::flex().autodiff()
        } else {
            Device::flex()
        };
        let b = if ad { 4 } else { 1 };
        let shapes: &[(usize, usize, usize)] = &[
            (16, 96, 320),
            (32, 48, 160),
            (64, 24, 80),
            (128, 12, 40),
            (256, 6, 20),
            (256, 3, 10),
            (256, 2, 5),
        ];
        let mut total = 0.0;
        for &(c, h, w) in shapes {
            let gn = GroupNormConfig::new(16, c).init(&device);
            let x = Tensor::<4>::random([b, c, h, w], Distribution::Uniform(-1.0, 1.0), &device);
            let x = if ad { x.require_grad() } else { x };
            let mut best = f64::INFINITY;
            for _ in 0..5 {
                let t = Instant::now();
                let y = if std::env::var("FUSED").is_ok() { monoscale_learn::norm::group_norm(&gn, x.clone(), monoscale_learn::conv::Activation::Relu) } else { burn::tensor::activation::relu(gn.forward(x.clone())) };
                if ad {
                    let g = y.sum().backward();
                    x.grad(&g).unwrap().into_data();
                } else {
                    y.into_data();
                }
                best = best.min(t.elapsed().as_secs_f64());
            }
            println!(
                "gn+relu {c}x{h}x{w} b{b} autodiff {ad}: {:.2} ms",
                best * 1e3
            );
            total += best;
        }
        println!("total {:.1} ms", total * 1e3);
    }
}
