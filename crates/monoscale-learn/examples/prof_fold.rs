use burn::tensor::{Device, Distribution, Tensor};
use std::time::Instant;
fn main() {
    let device = Device::flex();
    // encoder conv weight shapes
    let mut shapes = vec![[64usize, 3, 7, 7]];
    for (ci, co) in [(64, 64), (64, 128), (128, 256), (256, 512)] {
        shapes.push([co, ci, 3, 3]);
        shapes.push([co, co, 3, 3]);
        shapes.push([co, co, 3, 3]);
        shapes.push([co, co, 3, 3]);
        if ci != co {
            shapes.push([co, ci, 1, 1]);
        }
    }
    let ws: Vec<Tensor<4>> = shapes
        .iter()
        .map(|s| Tensor::random(*s, Distribution::Uniform(-1.0, 1.0), &device))
        .collect();
    let ss: Vec<Tensor<1>> = shapes
        .iter()
        .map(|s| Tensor::random([s[0]], Distribution::Uniform(0.5, 1.0), &device))
        .collect();
    for _ in 0..5 {
        let t = Instant::now();
        for (w, s) in ws.iter().zip(&ss) {
            let c = w.dims()[0];
            let y = w.clone() * s.clone().reshape([c, 1, 1, 1]);
            y.into_data();
        }
        println!(
            "fold all encoder weights: {:.2} ms",
            t.elapsed().as_secs_f64() * 1e3
        );
    }
}
