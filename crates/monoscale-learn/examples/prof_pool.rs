use burn::tensor::module::{interpolate, max_pool2d};
use burn::tensor::ops::{InterpolateMode, InterpolateOptions, MaxPoolOptions};
use burn::tensor::{Device, Distribution, Tensor};
use std::time::Instant;
fn best(mut f: impl FnMut()) -> f64 {
    let mut b = f64::INFINITY;
    for _ in 0..20 {
        let t = Instant::now();
        f();
        b = b.min(t.elapsed().as_secs_f64());
    }
    b * 1e3
}
fn main() {
    let device = Device::flex();
    let x = Tensor::<4>::random([1, 64, 96, 320], Distribution::Uniform(-1.0, 1.0), &device);
    let pool = MaxPoolOptions::new([3, 3])
        .with_stride([2, 2])
        .with_padding([1, 1]);
    let spec = monoscale_learn::pool::PoolSpec {
        kernel: [3, 3],
        stride: [2, 2],
        padding: [1, 1],
    };
    println!(
        "own maxpool 64x96x320: {:.2} ms",
        best(|| {
            monoscale_learn::pool::max_pool2d(x.clone(), spec).dims();
        })
    );
    let xa = Tensor::<4>::random(
        [3, 64, 96, 320],
        Distribution::Uniform(-1.0, 1.0),
        &device.clone().autodiff(),
    )
    .require_grad();
    println!(
        "own maxpool fwd+bwd b3: {:.2} ms",
        best(|| {
            let y = monoscale_learn::pool::max_pool2d(xa.clone(), spec);
            y.sum().backward();
        })
    );
    println!(
        "burn maxpool fwd+bwd b3: {:.2} ms",
        best(|| {
            let y = max_pool2d(xa.clone(), pool.clone());
            y.sum().backward();
        })
    );
    println!(
        "maxpool 64x96x320: {:.2} ms",
        best(|| {
            max_pool2d(x.clone(), pool.clone()).dims();
        })
    );
    let mut total = 0.0;
    for (c, h, w) in [
        (256, 6, 20),
        (128, 12, 40),
        (64, 24, 80),
        (64, 48, 160),
        (32, 96, 320),
    ] {
        let x = Tensor::<4>::random([1, c, h, w], Distribution::Uniform(-1.0, 1.0), &device);
        let t = best(|| {
            interpolate(
                x.clone(),
                InterpolateOptions::new(InterpolateMode::Nearest).with_output_size([2 * h, 2 * w]),
            )
            .dims();
        });
        total += t;
        println!("upsample {c}x{h}x{w}: {t:.2} ms");
    }
    println!("upsample total {total:.2} ms");
    let a = Tensor::<4>::random([1, 64, 96, 320], Distribution::Uniform(-1.0, 1.0), &device);
    let b = Tensor::<4>::random([1, 64, 96, 320], Distribution::Uniform(-1.0, 1.0), &device);
    println!(
        "add 64x96x320: {:.2} ms",
        best(|| {
            (a.clone() + b.clone()).dims();
        })
    );
    println!(
        "relu(a+b) 64x48x160: {:.2} ms",
        best(|| {
            burn::tensor::activation::relu(a.clone().narrow(2, 0, 24) + b.clone().narrow(2, 0, 24))
                .dims();
        })
    );
}
