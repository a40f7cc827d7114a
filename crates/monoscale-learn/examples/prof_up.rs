use burn::tensor::module::interpolate;
use burn::tensor::ops::{InterpolateMode, InterpolateOptions};
use burn::tensor::{Device, Distribution, Tensor};
use std::time::Instant;
fn best(mut f: impl FnMut()) -> f64 {
    let mut b = f64::INFINITY;
    for _ in 0..8 {
        let t = Instant::now();
        f();
        b = b.min(t.elapsed().as_secs_f64());
    }
    b * 1e3
}
fn main() {
    let device = Device::flex();
    for (c, h, w, skip) in [(64, 48, 160, true), (32, 96, 320, false)] {
        let x = Tensor::<4>::random([1, c, h, w], Distribution::Uniform(-1.0, 1.0), &device);
        let s = Tensor::<4>::random(
            [1, c, 2 * h, 2 * w],
            Distribution::Uniform(-1.0, 1.0),
            &device,
        );
        let a = best(|| {
            let y = interpolate(
                x.clone(),
                InterpolateOptions::new(InterpolateMode::Nearest).with_output_size([2 * h, 2 * w]),
            );
            let y = if skip { y + s.clone() } else { y };
            y.into_data();
        });
        let b = best(|| {
            let y = x
                .clone()
                .reshape([1, c, h, 1, w, 1])
                .expand([1, c, h, 2, w, 2]);
            let y = if skip {
                y + s.clone().reshape([1, c, h, 2, w, 2])
            } else {
                y
            };
            y.reshape([1, c, 2 * h, 2 * w]).into_data();
        });
        println!("c{c} {h}x{w} skip {skip}: interpolate {a:.2} ms, broadcast {b:.2} ms");
    }
}
