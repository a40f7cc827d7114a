//! The egomotion net's inference, layer by layer: for each of its seven blocks the
//! convolution and the group norm + ReLU timed alone (batch 1, the standardised filters
//! computed once, as a loaded model infers), then the whole forward pass. It shows where the
//! time goes when the net is tuned; `bench/torch_egomotion_layers.py` prints the same table
//! for PyTorch (docs/performance.md, "The egomotion net, layer by layer").
//!
//! ```sh
//! cargo run --release -p monoscale-learn --example egomotion_layers [HEIGHT WIDTH]
//! ```
//!
//! Each figure is the fastest of 20 runs after a warm-up. Run it with
//! `GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647` to get the
//! allocator settings the `monoscale` binary makes (without them every large tensor is a
//! fresh `mmap`, and the times include its page faults).

use std::time::Instant;

use burn::tensor::{Distribution, Tensor};
use monoscale_learn::device::DeviceSpec;
use monoscale_learn::nets::{EgomotionNetConfig, stack_egomotion_input};
use monoscale_ops::activation::Activation;
use monoscale_ops::{conv, norm};

/// Timed runs per figure, after one warm-up.
const RUNS: usize = 20;

/// Seconds of the fastest of [`RUNS`] calls of `f`, after one warm-up call.
fn fastest(mut f: impl FnMut()) -> f64 {
    f();
    (0..RUNS)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("HEIGHT and WIDTH must be whole numbers of pixels: {e}"))?;
    let (height, width) = match args[..] {
        [] => (192, 640),
        [h, w] => (h, w),
        _ => return Err("usage: egomotion_layers [HEIGHT WIDTH]".into()),
    };
    let device = "cpu".parse::<DeviceSpec>()?.device()?;
    let net = EgomotionNetConfig::new()
        .with_image_height(height)
        .with_image_width(width)
        .init(&device)?;
    let weights = net.standardized_weights();
    let filters: Vec<Tensor<4>> = net
        .blocks
        .iter()
        .map(|block| block.standardized_weight())
        .collect();
    let image = Tensor::<4>::random(
        [1, 3, height, width],
        Distribution::Uniform(0.0, 1.0),
        &device,
    );
    let flow = Tensor::<4>::random(
        [1, 2, height, width],
        Distribution::Normal(0.0, 1.0),
        &device,
    );
    let cpus = std::thread::available_parallelism().map_or(1, usize::from);
    println!(
        "instruction set {}, {cpus} CPUs, {height}x{width}",
        monoscale_ops::instruction_set()
    );
    let stack = fastest(|| {
        stack_egomotion_input(image.clone(), image.clone(), flow.clone()).into_data();
    });
    println!("input stack and normalisation: {:.3} ms", stack * 1e3);
    let mut x = stack_egomotion_input(image.clone(), image.clone(), flow.clone());
    for (i, (block, filter)) in net.blocks.iter().zip(&filters).enumerate() {
        let convolve = |x: Tensor<4>| {
            conv::forward_with(&block.conv, x, filter.clone(), None, Activation::Identity)
        };
        let conv_s = fastest(|| {
            convolve(x.clone()).into_data();
        });
        let y = convolve(x.clone());
        let norm_s = fastest(|| {
            norm::group_norm(&block.norm, y.clone(), Activation::Relu).into_data();
        });
        let [_, c_in, h_in, w_in] = x.dims();
        let [_, c_out, h_out, w_out] = y.dims();
        let [_, _, kh, kw] = filter.dims();
        let flops = 2.0 * (c_out * c_in * kh * kw * h_out * w_out) as f64;
        println!(
            "block {i}: {c_in}x{h_in}x{w_in} -> {c_out}x{h_out}x{w_out} ({kh}x{kw}): \
             conv {:.3} ms ({:.0} GFLOP/s), group norm + ReLU {:.3} ms",
            conv_s * 1e3,
            flops / conv_s / 1e9,
            norm_s * 1e3
        );
        x = norm::group_norm(&block.norm, y, Activation::Relu);
    }
    let forward = || net.forward_with(Some(&weights), image.clone(), image.clone(), flow.clone());
    forward()?; // the shapes fit
    let whole = fastest(|| {
        if let Ok(pose) = forward() {
            pose.into_data();
        }
    });
    println!("whole forward pass: {:.3} ms", whole * 1e3);
    Ok(())
}
