use burn::tensor::{Device, Distribution, Tensor};
use monoscale_learn::conv::{Activation, Border, ConvSpec, conv2d_fused};
use std::time::Instant;
fn main() {
    let device = Device::flex();
    // (c_in, c_out, k, stride, out_h, out_w, reflect, elu, count)
    let layers: &[(usize, usize, usize, usize, usize, usize, bool, usize)] = &[
        (3, 64, 7, 2, 96, 320, false, 1),
        (64, 64, 3, 1, 48, 160, false, 4),
        (64, 128, 3, 2, 24, 80, false, 1),
        (64, 128, 1, 2, 24, 80, false, 1),
        (128, 128, 3, 1, 24, 80, false, 3),
        (128, 256, 3, 2, 12, 40, false, 1),
        (128, 256, 1, 2, 12, 40, false, 1),
        (256, 256, 3, 1, 12, 40, false, 3),
        (256, 512, 3, 2, 6, 20, false, 1),
        (256, 512, 1, 2, 6, 20, false, 1),
        (512, 512, 3, 1, 6, 20, false, 3),
        (512, 256, 3, 1, 6, 20, true, 1),
        (256, 256, 3, 1, 12, 40, true, 1),
        (256, 128, 3, 1, 12, 40, true, 1),
        (128, 128, 3, 1, 24, 80, true, 1),
        (128, 64, 3, 1, 24, 80, true, 1),
        (64, 64, 3, 1, 48, 160, true, 2),
        (64, 64, 3, 1, 96, 320, true, 1),
        (64, 32, 3, 1, 96, 320, true, 1),
        (32, 32, 3, 1, 192, 640, true, 1),
        (32, 1, 3, 1, 192, 640, true, 1),
    ];
    let mut total = 0.0;
    let only: Option<usize> = std::env::var("ONLY").ok().map(|v| v.parse().unwrap());
    for (li, &(ci, co, k, s, oh, ow, refl, n)) in layers.iter().enumerate() {
        if only.is_some_and(|o| o != li) {
            continue;
        }
        let (ih, iw) = (oh * s, ow * s);
        let x = Tensor::<4>::random([1, ci, ih, iw], Distribution::Uniform(-1.0, 1.0), &device);
        let w = Tensor::<4>::random([co, ci, k, k], Distribution::Uniform(-0.1, 0.1), &device);
        let b = Tensor::<1>::random([co], Distribution::Uniform(-0.1, 0.1), &device);
        let spec = ConvSpec {
            stride: [s, s],
            padding: [k / 2, k / 2],
            border: if refl { Border::Reflect } else { Border::Zeros },
            activation: if refl {
                Activation::Elu { alpha: 1.0 }
            } else {
                Activation::Relu
            },
        };
        let mut best = f64::INFINITY;
        for _ in 0..std::env::var("REPS").map_or(15, |v| v.parse().unwrap()) {
            let t = Instant::now();
            conv2d_fused(x.clone(), w.clone(), Some(b.clone()), spec.clone()).into_data();
            best = best.min(t.elapsed().as_secs_f64());
        }
        let macs = (ci * k * k * co * oh * ow) as f64;
        println!(
            "{ci:4}->{co:4} k{k} s{s} {oh:3}x{ow:3} x{n}: {:7.2} ms  {:6.1} GFLOP/s",
            best * 1e3,
            2.0 * macs / best / 1e9
        );
        total += best * n as f64;
    }
    println!("total {:.1} ms", total * 1e3);
}
