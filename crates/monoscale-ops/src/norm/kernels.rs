//! Batch normalisation with the batch's own statistics (training) and group normalisation,
//! optionally followed by a ReLU, on contiguous NCHW `f32` slices: the forward pass and its gradients. Per channel `c`
//! over its `N = B·H·W` values: `μ`, the biased variance `σ²`, `x̂ = (x − μ)/√(σ² + ε)`,
//! `y = act(γ·x̂ + β)`; backward, with `g` the output gradient through the activation,
//! `∂β = Σg`, `∂γ = Σg·x̂`, `∂x = γ/√(σ² + ε) · (g − Σg/N − x̂·Σg·x̂/N)` (Ioffe & Szegedy
//! 2015).
//!
//! Two passes for the statistics (mean, then squared deviations: no cancellation) and one to
//! normalise; two for the backward (the sums, then `∂x`). Sums are accumulated in `f64`
//! blocks. Channels and planes are spread over the thread pool.

use rayon::prelude::*;

use crate::zeros::{filled_in_chunks, is_small};

use crate::activation::Activation;

/// Shape of the normalised tensor, `[B, C, H·W]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NormShape {
    /// Images in the batch.
    pub batch: usize,
    /// Channels (each normalised on its own).
    pub channels: usize,
    /// Values per channel and image (`H·W`).
    pub plane: usize,
}

impl NormShape {
    fn samples(&self) -> usize {
        self.batch * self.plane
    }

    /// The planes of channel `c`, one per image.
    fn channel_planes<'a>(&self, values: &'a [f32], c: usize) -> impl Iterator<Item = &'a [f32]> {
        let (plane, channels) = (self.plane, self.channels);
        (0..self.batch).map(move |b| &values[(b * channels + c) * plane..][..plane])
    }
}

/// The batch statistics of every channel: mean and biased variance.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchStatistics {
    /// `μ` per channel.
    pub mean: Vec<f32>,
    /// `σ²` per channel (biased: divided by `N`).
    pub variance: Vec<f32>,
}

/// How one plane is normalised: `y = act((x − mean)·scale + beta)` with `scale = γ/√(σ² + ε)`
/// (written around the mean, so a large mean does not cancel digits away).
#[derive(Debug, Clone, Copy)]
struct PlaneAffine {
    mean: f32,
    scale: f32,
    beta: f32,
    relu: bool,
}

impl PlaneAffine {
    fn new(mean: f32, variance: f32, (gamma, beta): (f32, f32), epsilon: f64, relu: bool) -> Self {
        let inv_std = inverse_std(variance, epsilon);
        Self {
            mean,
            scale: (f64::from(gamma) * inv_std) as f32,
            beta,
            relu,
        }
    }
}

/// `1/√(σ² + ε)`.
fn inverse_std(variance: f32, epsilon: f64) -> f64 {
    1.0 / (f64::from(variance) + epsilon).sqrt()
}

/// The batch norm's [`PlaneAffine`] of every channel.
fn channel_affines(
    stats: &BatchStatistics,
    (gamma, beta): (&[f32], &[f32]),
    epsilon: f64,
    relu: bool,
) -> Vec<PlaneAffine> {
    (0..gamma.len())
        .map(|c| {
            PlaneAffine::new(
                stats.mean[c],
                stats.variance[c],
                (gamma[c], beta[c]),
                epsilon,
                relu,
            )
        })
        .collect()
}

/// Forward: `act(γ·x̂ + β)` and the batch statistics. `x` is `[B, C, H·W]`, `gamma` and
/// `beta` `[C]`, `epsilon > 0`; `activation` is `Identity` or `Relu`.
pub fn batch_norm_train_forward(
    shape: NormShape,
    x: &[f32],
    gamma: &[f32],
    beta: &[f32],
    epsilon: f64,
    activation: Activation,
) -> (Vec<f32>, BatchStatistics) {
    let samples = shape.samples().max(1) as f64;
    let (mean, variance): (Vec<f32>, Vec<f32>) = (0..shape.channels)
        .into_par_iter()
        .map(|c| {
            let mean = shape
                .channel_planes(x, c)
                .map(|p| sum_shifted(p, 0.0, 1))
                .sum::<f64>()
                / samples;
            let squares = shape
                .channel_planes(x, c)
                .map(|p| sum_shifted(p, mean as f32, 2))
                .sum::<f64>();
            (mean as f32, (squares / samples) as f32)
        })
        .unzip();
    let stats = BatchStatistics { mean, variance };
    let affine = channel_affines(
        &stats,
        (gamma, beta),
        epsilon,
        activation == Activation::Relu,
    );
    let plane = shape.plane.max(1);
    let out = filled_in_chunks(x.len(), plane, |p, out| {
        normalize_plane(
            &x[p * plane..][..out.len()],
            affine[p % shape.channels],
            out,
        )
    });
    (out, stats)
}

/// Gradients `(∂x, ∂γ, ∂β)` from the output gradient `grad_out` (`[B, C, H·W]`), for the
/// forward of the same `x`, `gamma`, `beta`, `epsilon` and `activation` that gave `stats`.
/// The ReLU's mask is recomputed from `x` with the forward's own arithmetic.
pub fn batch_norm_train_backward(
    shape: NormShape,
    x: &[f32],
    (gamma, beta): (&[f32], &[f32]),
    stats: &BatchStatistics,
    (epsilon, activation): (f64, Activation),
    grad_out: &[f32],
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let affine = channel_affines(
        stats,
        (gamma, beta),
        epsilon,
        activation == Activation::Relu,
    );
    // Σg and Σg·(x − μ) per channel; Σg·x̂ = Σg·(x − μ)·inv_std.
    let sums: Vec<(f64, f64)> = (0..shape.channels)
        .into_par_iter()
        .map(|c| {
            shape
                .channel_planes(x, c)
                .zip(shape.channel_planes(grad_out, c))
                .map(|(x, g)| gradient_sums(x, g, affine[c]))
                .fold((0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1))
        })
        .collect();
    let samples = shape.samples().max(1) as f64;
    let inv_std: Vec<f64> = stats
        .variance
        .iter()
        .map(|v| inverse_std(*v, epsilon))
        .collect();
    let grad_beta: Vec<f32> = sums.iter().map(|s| s.0 as f32).collect();
    let grad_gamma: Vec<f32> = sums
        .iter()
        .zip(&inv_std)
        .map(|(s, i)| (s.1 * i) as f32)
        .collect();
    // ∂x = scale·g − scale·Σg/N − (x − μ)·scale·inv_std²·Σg·(x − μ)/N, per channel as
    // `scale·g + slope·(x − μ) + offset`.
    let coefficients: Vec<(f32, f32)> = (0..shape.channels)
        .map(|c| {
            let scale = f64::from(affine[c].scale);
            let slope = -scale * inv_std[c] * inv_std[c] * sums[c].1 / samples;
            ((slope) as f32, (-scale * sums[c].0 / samples) as f32)
        })
        .collect();
    let plane = shape.plane.max(1);
    let grad_x = filled_in_chunks(x.len(), plane, |p, dx| {
        let (x, g) = (
            &x[p * plane..][..dx.len()],
            &grad_out[p * plane..][..dx.len()],
        );
        let c = p % shape.channels;
        input_gradient_plane(x, g, affine[c], coefficients[c], dx);
    });
    (grad_x, grad_gamma, grad_beta)
}

/// `Σ (v − shift)^power` (power 1 or 2) in `f64` over blocks of 4096 `f32` lane sums.
fn sum_shifted(values: &[f32], shift: f32, power: u32) -> f64 {
    values
        .chunks(4096)
        .map(|block| f64::from(block_sum(block, shift, power == 2)))
        .sum()
}

simd_kernel! {
    /// `Σ (v − shift)` or `Σ (v − shift)²` of one block in 16 `f32` lanes.
    fn block_sum(block: &[f32], shift: f32, square: bool) -> f32 {
        const LANES: usize = 16;
        let term = |v: f32| {
            let d = v - shift;
            if square { d * d } else { d }
        };
        let mut partial = [0.0f32; LANES];
        let chunks = block.chunks_exact(LANES);
        let tail: f32 = chunks.remainder().iter().map(|v| term(*v)).sum();
        for chunk in chunks {
            for lane in 0..LANES {
                partial[lane] += term(chunk[lane]);
            }
        }
        partial.iter().sum::<f32>() + tail
    }
}

simd_kernel! {
    /// `out = act((x − mean)·scale + beta)` for one plane (ReLU written so that a NaN passes).
    fn normalize_plane(x: &[f32], affine: PlaneAffine, out: &mut [f32]) {
        let PlaneAffine { mean, scale, beta, relu } = affine;
        for (o, v) in out.iter_mut().zip(x) {
            let y = (v - mean) * scale + beta;
            *o = if relu && y < 0.0 { 0.0 } else { y };
        }
    }
}

/// `(Σg, Σg·(x − mean))` over one plane, `g` the output gradient through the ReLU mask when
/// there is one (zero where the forward's output was ≤ 0).
fn gradient_sums(x: &[f32], g: &[f32], affine: PlaneAffine) -> (f64, f64) {
    x.chunks(4096)
        .zip(g.chunks(4096))
        .map(|(x, g)| {
            let (a, b) = block_gradient_sums(x, g, affine);
            (f64::from(a), f64::from(b))
        })
        .fold((0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1))
}

/// The gradient through the activation at one value: `g`, or 0 where the ReLU's output was
/// ≤ 0 (recomputed with the forward's arithmetic, so the mask is the forward's).
#[inline(always)]
fn masked(x: f32, g: f32, affine: PlaneAffine) -> f32 {
    if affine.relu && (x - affine.mean) * affine.scale + affine.beta <= 0.0 {
        0.0
    } else {
        g
    }
}

simd_kernel! {
    /// [`gradient_sums`] of one block in 16 `f32` lanes.
    fn block_gradient_sums(x: &[f32], g: &[f32], affine: PlaneAffine) -> (f32, f32) {
        const LANES: usize = 16;
        let mean = affine.mean;
        let (mut sum_g, mut sum_gx) = ([0.0f32; LANES], [0.0f32; LANES]);
        let (xs, gs) = (x.chunks_exact(LANES), g.chunks_exact(LANES));
        let mut tail = (0.0f32, 0.0f32);
        for (x, g) in xs.remainder().iter().zip(gs.remainder()) {
            let g = masked(*x, *g, affine);
            tail = (tail.0 + g, tail.1 + g * (x - mean));
        }
        for (x, g) in xs.zip(gs) {
            for lane in 0..LANES {
                let gm = masked(x[lane], g[lane], affine);
                sum_g[lane] += gm;
                sum_gx[lane] += gm * (x[lane] - mean);
            }
        }
        (sum_g.iter().sum::<f32>() + tail.0, sum_gx.iter().sum::<f32>() + tail.1)
    }
}

simd_kernel! {
    /// `∂x = scale·g + slope·(x − mean) + offset` for one plane, `g` through the ReLU mask.
    fn input_gradient_plane(
        x: &[f32],
        g: &[f32],
        affine: PlaneAffine,
        (slope, offset): (f32, f32),
        dx: &mut [f32],
    ) {
        for ((d, x), g) in dx.iter_mut().zip(x).zip(g) {
            *d = affine.scale * masked(*x, *g, affine) + slope * (x - affine.mean) + offset;
        }
    }
}

/// Group normalisation (Wu & He 2018) with a per-channel affine, optionally followed by a
/// ReLU: per image and group of `C/G` consecutive channels, the statistics of its
/// `(C/G)·H·W` values; the same formulas as the batch norm above with the group in place of
/// the batch. Returns the output and `(μ, σ²)` per image and group (`[B·G]`), which the
/// backward needs.
pub fn group_norm_forward(
    shape: NormShape,
    groups: usize,
    x: &[f32],
    (gamma, beta): (&[f32], &[f32]),
    epsilon: f64,
    activation: Activation,
) -> (Vec<f32>, BatchStatistics) {
    let block = shape.channels / groups * shape.plane; // one image's group, contiguous
    let count = block.max(1) as f64;
    let group_statistics = |values: &[f32]| {
        let mean = sum_shifted(values, 0.0, 1) / count;
        let squares = sum_shifted(values, mean as f32, 2);
        (mean as f32, (squares / count) as f32)
    };
    let (mean, variance): (Vec<f32>, Vec<f32>) = if is_small(x.len()) {
        x.chunks(block.max(1)).map(group_statistics).unzip()
    } else {
        x.par_chunks(block.max(1)).map(group_statistics).unzip()
    };
    let stats = BatchStatistics { mean, variance };
    let relu = activation == Activation::Relu;
    let plane = shape.plane.max(1);
    let out = filled_in_chunks(x.len(), plane, |p, out| {
        let affine = group_affine(shape, groups, &stats, (gamma, beta), (epsilon, relu), p);
        normalize_plane(&x[p * plane..][..out.len()], affine, out);
    });
    (out, stats)
}

/// The [`PlaneAffine`] of plane `p` (image `p / C`, channel `p % C`) of a group norm.
fn group_affine(
    shape: NormShape,
    groups: usize,
    stats: &BatchStatistics,
    (gamma, beta): (&[f32], &[f32]),
    (epsilon, relu): (f64, bool),
    p: usize,
) -> PlaneAffine {
    let c = p % shape.channels;
    let group = group_of(shape, groups, p);
    PlaneAffine::new(
        stats.mean[group],
        stats.variance[group],
        (gamma[c], beta[c]),
        epsilon,
        relu,
    )
}

/// The statistics index (image × groups + group) of plane `p` of a group norm.
fn group_of(shape: NormShape, groups: usize, p: usize) -> usize {
    (p / shape.channels) * groups + (p % shape.channels) / (shape.channels / groups)
}

/// Gradients `(∂x, ∂γ, ∂β)` of [`group_norm_forward`] from the output gradient.
pub fn group_norm_backward(
    shape: NormShape,
    groups: usize,
    x: &[f32],
    (gamma, beta): (&[f32], &[f32]),
    stats: &BatchStatistics,
    (epsilon, activation): (f64, Activation),
    grad_out: &[f32],
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let relu = activation == Activation::Relu;
    let planes = shape.batch * shape.channels;
    let affine: Vec<PlaneAffine> = (0..planes)
        .map(|p| group_affine(shape, groups, stats, (gamma, beta), (epsilon, relu), p))
        .collect();
    // Per plane: Σg and Σg·(x − μ), g through the ReLU mask.
    let plane = shape.plane.max(1);
    let sums: Vec<(f64, f64)> = x
        .par_chunks(plane)
        .zip(grad_out.par_chunks(plane))
        .enumerate()
        .map(|(p, (x, g))| gradient_sums(x, g, affine[p]))
        .collect();
    let inv_std: Vec<f64> = stats
        .variance
        .iter()
        .map(|v| inverse_std(*v, epsilon))
        .collect();
    let (mut grad_gamma, mut grad_beta) =
        (vec![0.0f64; shape.channels], vec![0.0f64; shape.channels]);
    // Per group: Σ∂x̂ = Σ γ_c·Σg and Σ∂x̂·x̂ = inv_std·Σ γ_c·Σg(x − μ).
    let mut group_sums = vec![(0.0f64, 0.0f64); shape.batch * groups];
    for (p, &(sum_g, sum_gx)) in sums.iter().enumerate() {
        let (c, group) = (p % shape.channels, group_of(shape, groups, p));
        grad_beta[c] += sum_g;
        grad_gamma[c] += sum_gx * inv_std[group];
        let gamma_c = f64::from(gamma[c]);
        group_sums[group].0 += gamma_c * sum_g;
        group_sums[group].1 += gamma_c * sum_gx * inv_std[group];
    }
    let count = (shape.channels / groups * shape.plane).max(1) as f64;
    let grad_x = filled_in_chunks(x.len(), plane, |p, dx| {
        let (x, g) = (
            &x[p * plane..][..dx.len()],
            &grad_out[p * plane..][..dx.len()],
        );
        let group = group_of(shape, groups, p);
        let inv = inv_std[group];
        // ∂x = γ_c·inv·g − inv·Σ∂x̂/n − (x − μ)·inv²·Σ∂x̂·x̂/n.
        let slope = -inv * inv * group_sums[group].1 / count;
        let offset = -inv * group_sums[group].0 / count;
        input_gradient_plane(x, g, affine[p], (slope as f32, offset as f32), dx);
    });
    let to_f32 = |v: Vec<f64>| v.into_iter().map(|v| v as f32).collect::<Vec<f32>>();
    (grad_x, to_f32(grad_gamma), to_f32(grad_beta))
}

/// Weight standardisation (Qiao et al. 2019) of `values` seen as rows of `row_len`: each row
/// centred and divided by `√(σ² + ε)` (biased variance), rows spread over the thread pool.
pub fn standardize_rows(row_len: usize, values: &[f32], epsilon: f64) -> Vec<f32> {
    let row_len = row_len.max(1);
    let count = row_len as f64;
    filled_in_chunks(values.len(), row_len, |r, out| {
        let row = &values[r * row_len..][..out.len()];
        let mean = sum_shifted(row, 0.0, 1) / count;
        let variance = sum_shifted(row, mean as f32, 2) / count;
        let affine = PlaneAffine::new(mean as f32, variance as f32, (1.0, 0.0), epsilon, false);
        normalize_plane(row, affine, out);
    })
}
