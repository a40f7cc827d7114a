use burn::nn::BatchNormConfig;
use burn::tensor::{Device, Distribution, Tensor};
use std::time::Instant;
fn main() {
    let device = Device::flex().autodiff();
    let shapes: &[(usize, usize, usize, usize)] = &[
        (64, 96, 320, 1),
        (64, 48, 160, 5),
        (128, 24, 80, 5),
        (256, 12, 40, 5),
        (512, 6, 20, 5),
    ];
    let mut total = 0.0;
    for &(c, h, w, n) in shapes {
        let bn = BatchNormConfig::new(c).init(&device);
        let x = Tensor::<4>::random([3, c, h, w], Distribution::Uniform(-1.0, 1.0), &device)
            .require_grad();
        let mut best = f64::INFINITY;
        for _ in 0..5 {
            let t = Instant::now();
            let y = bn.forward(x.clone());
            let g = y.sum().backward();
            x.grad(&g).unwrap().into_data();
            best = best.min(t.elapsed().as_secs_f64());
        }
        let mut base = f64::INFINITY;
        for _ in 0..5 {
            let t = Instant::now();
            let y = monoscale_learn::norm::batch_norm(
                &bn,
                x.clone(),
                monoscale_learn::conv::Activation::Identity,
            );
            let g = y.sum().backward();
            x.grad(&g).unwrap().into_data();
            base = base.min(t.elapsed().as_secs_f64());
        }
        println!(
            "bn {c}x{h}x{w} b3: fwd+bwd {:.2} ms (fused {:.2} ms) x{n}",
            best * 1e3,
            base * 1e3
        );
        total += (best - base) * n as f64;
    }
    println!("encoder BN total ~{:.1} ms", total * 1e3);
}
