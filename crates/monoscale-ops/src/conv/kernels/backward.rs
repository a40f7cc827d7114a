//! The convolution's gradients: with respect to the input (as a convolution for stride 1, by
//! scattering the columns back otherwise), the weight (a product per band, summed over the
//! threads) and the bias.

use crate::activation::Activation;
use crate::scratch::Scratch;
use crate::window::reflect;
use crate::zeros::zeros;

use super::super::dispatch::{
    InputGradKernel, WeightGradKernel, input_grad_kernel, weight_grad_kernel,
};
use super::epilogue::Epilogue;
use super::forward::conv2d_forward;
use super::gemm::{Mat, SharedMut, matmul};
use super::geometry::{
    Band, Border, ConvGeometry, check_lengths, for_each_band_chunk, input_row, map_band_chunks,
    split_col_row, sum_vectors, valid_columns,
};
use super::im2col::{for_each_gathered_row, im2col};
use super::winograd;

/// Gradient of the loss with respect to the input: the transpose of [`conv2d_forward`]
/// applied to `grad_out` (`[B, C_out, H_out, W_out]`); returns `[B, C_in, H, W]`.
///
/// A stride-1 convolution takes [`input_grad_as_convolution`] (also with one output channel:
/// a shallow matrix product per band instead of scattered rows); strided ones scatter
/// ([`input_grad_by_scatter`]). `conv::dispatch` decides.
pub fn conv2d_input_grad(geo: &ConvGeometry, weight: &[f32], grad_out: &[f32]) -> Vec<f32> {
    check_lengths(geo, weight.len(), geo.c_out * geo.col_rows(), "weight");
    check_lengths(
        geo,
        grad_out.len(),
        geo.batch * geo.output_len(),
        "output gradient",
    );
    match input_grad_kernel(geo) {
        InputGradKernel::AsConvolution => input_grad_as_convolution(geo, weight, grad_out),
        InputGradKernel::ScatterPadded => {
            // Scatter onto the padded image (an unpadded convolution of it), then fold the
            // mirrored border back: the scatter itself then never writes through a reflection.
            let [h, w] = geo.input;
            let [ph, pw] = geo.padding;
            let padded = ConvGeometry {
                input: [h + 2 * ph, w + 2 * pw],
                padding: [0, 0],
                border: Border::Zeros,
                ..*geo
            };
            fold_reflected_border(geo, &input_grad_by_scatter(&padded, weight, grad_out))
        }
        InputGradKernel::Scatter => input_grad_by_scatter(geo, weight, grad_out),
    }
}

/// The input gradient of a stride-1 convolution is itself a convolution: `grad_out` padded by
/// `k − 1` and correlated with the weight flipped in both axes and transposed
/// (`[C_in, C_out, k_h, k_w]`) gives the gradient with respect to the padded input. With a
/// zero border the padding `k − 1 − p` yields the interior directly; with a reflected border the
/// padded gradient is folded back onto the rows and columns it mirrors. This reuses the forward
/// kernel: gathers instead of scattered additions, and no two-phase band schedule.
pub(super) fn input_grad_as_convolution(
    geo: &ConvGeometry,
    weight: &[f32],
    grad_out: &[f32],
) -> Vec<f32> {
    let [kh, kw] = geo.kernel;
    let mut flipped = vec![0.0f32; weight.len()];
    for o in 0..geo.c_out {
        for c in 0..geo.c_in {
            for ky in 0..kh {
                for kx in 0..kw {
                    let from = ((o * geo.c_in + c) * kh + ky) * kw + kx;
                    let to = ((c * geo.c_out + o) * kh + (kh - 1 - ky)) * kw + (kw - 1 - kx);
                    flipped[to] = weight[from];
                }
            }
        }
    }
    let transposed = transposed_geometry(geo);
    let identity = Epilogue::new(None, Activation::Identity);
    let grad = conv2d_forward(&transposed, grad_out, &flipped, &identity);
    match geo.border {
        Border::Zeros => grad,
        Border::Reflect => fold_reflected_border(geo, &grad),
    }
}

/// The forward convolution that computes a stride-1 convolution's input gradient: over the
/// output gradient, `C_out → C_in`, padded so that it yields the input (zero border) or the
/// padded input (reflected border, folded afterwards).
pub(super) fn transposed_geometry(geo: &ConvGeometry) -> ConvGeometry {
    let [out_h, out_w] = geo.output().expect("valid geometry");
    let [kh, kw] = geo.kernel;
    let padding = match geo.border {
        Border::Zeros => [kh - 1 - geo.padding[0], kw - 1 - geo.padding[1]],
        Border::Reflect => [kh - 1, kw - 1],
    };
    ConvGeometry {
        batch: geo.batch,
        c_in: geo.c_out,
        c_out: geo.c_in,
        input: [out_h, out_w],
        kernel: geo.kernel,
        stride: [1, 1],
        padding,
        border: Border::Zeros,
    }
}

/// Sums a gradient with respect to the reflection-padded input (`[B, C, H + 2p_h, W + 2p_w]`)
/// into the gradient with respect to the input: each padded position adds onto the position it
/// mirrors.
pub(super) fn fold_reflected_border(geo: &ConvGeometry, padded: &[f32]) -> Vec<f32> {
    let [h, w] = geo.input;
    let [ph, pw] = geo.padding;
    let (padded_h, padded_w) = (h + 2 * ph, w + 2 * pw);
    let mut grad = zeros(geo.batch * geo.input_len());
    for (dst, src) in grad
        .chunks_exact_mut(h * w)
        .zip(padded.chunks_exact(padded_h * padded_w))
    {
        for (r, src_row) in src.chunks_exact(padded_w).enumerate() {
            let dst_row = &mut dst[reflect(r, ph, h) * w..][..w];
            dst_row
                .iter_mut()
                .zip(&src_row[pw..pw + w])
                .for_each(|(d, s)| *d += s);
            for j in (0..pw).chain(pw + w..padded_w) {
                dst_row[reflect(j, pw, w)] += src_row[j];
            }
        }
    }
    grad
}

/// The input gradient by scattering (zero border only): each band's columns `Wᵀ · grad_out`
/// are added back onto the input rows they came from. Neighbouring bands share `k_h − stride`
/// input rows, so even bands run first (in parallel), then odd bands: bands two apart never
/// touch the same input row ([`ConvGeometry::scatter_min_rows`]).
pub(super) fn input_grad_by_scatter(
    geo: &ConvGeometry,
    weight: &[f32],
    grad_out: &[f32],
) -> Vec<f32> {
    debug_assert_eq!(geo.border, Border::Zeros);
    let [out_h, out_w] = geo.output().expect("valid geometry");
    let plane = out_h * out_w;
    let k = geo.col_rows();
    let [h, w] = geo.input;
    let mut grad_x = zeros(geo.batch * geo.input_len());
    let grad_ptr = SharedMut(grad_x.as_mut_ptr());
    let (even, odd): (Vec<Band>, Vec<Band>) = geo
        .bands(geo.scatter_min_rows())
        .into_iter()
        .partition(|band| band.index % 2 == 0);
    for phase in [even, odd] {
        for_each_band_chunk(phase, |bands| {
            let mut col = Scratch::take();
            for band in bands {
                let n = band.rows.len() * out_w;
                let col = col.slice(k * n);
                // SAFETY: `grad_out` is read only; `col` is this thread's own buffer.
                unsafe {
                    let src = grad_out.as_ptr().add(geo.band_start(band));
                    matmul(
                        Mat::new(col.as_mut_ptr(), n, 1),
                        false,
                        [k, n, geo.c_out],
                        Mat::new(weight.as_ptr().cast_mut(), 1, k), // Wᵀ
                        Mat::new(src.cast_mut(), plane, 1),
                    );
                }
                let touched = geo.input_rows_of(band.rows.clone());
                // SAFETY: within one phase, bands of the same image touch disjoint input rows
                // (scatter_min_rows), so these per-channel row ranges are disjoint from every
                // other thread's; they lie inside image `band.image` of `grad_x`.
                let mut channels: Vec<&mut [f32]> = (0..geo.c_in)
                    .map(|channel| unsafe {
                        let start = band.image * geo.input_len() + channel * h * w;
                        std::slice::from_raw_parts_mut(
                            grad_ptr.get().add(start + touched.start * w),
                            touched.len() * w,
                        )
                    })
                    .collect();
                col2im_add(geo, col, band.rows.clone(), touched.start, &mut channels);
            }
        });
    }
    grad_x
}

/// Gradient of the loss with respect to the weight: `Σ_bands grad_out_band · col_bandᵀ`,
/// `[C_out, C_in, k_h, k_w]`. Each thread accumulates its own copy; the copies are summed.
pub fn conv2d_weight_grad(geo: &ConvGeometry, x: &[f32], grad_out: &[f32]) -> Vec<f32> {
    check_lengths(geo, x.len(), geo.input_len() * geo.batch, "input");
    check_lengths(
        geo,
        grad_out.len(),
        geo.batch * geo.output_len(),
        "output gradient",
    );
    if weight_grad_kernel(geo) == WeightGradKernel::Winograd {
        return winograd::weight_grad(geo, x, grad_out);
    }
    let [out_h, out_w] = geo.output().expect("valid geometry");
    let plane = out_h * out_w;
    let k = geo.col_rows();
    let partials = map_band_chunks(geo.bands(1), |bands| {
        let mut grad_w = vec![0.0f32; geo.c_out * k];
        let mut col = Scratch::take();
        for band in bands {
            let n = band.rows.len() * out_w;
            let image = &x[band.image * geo.input_len()..][..geo.input_len()];
            if geo.streams() {
                let grads = band_channels(geo, grad_out, band);
                weight_grad_band_streamed(geo, image, &grads, band.rows.clone(), &mut grad_w);
                continue;
            }
            let col = col.slice(k * n);
            im2col(geo, image, band.rows.clone(), col);
            // SAFETY: `grad_w` and `col` are this thread's own; `grad_out` is read only.
            unsafe {
                let src = grad_out.as_ptr().add(geo.band_start(band));
                matmul(
                    Mat::new(grad_w.as_mut_ptr(), k, 1),
                    true,
                    [geo.c_out, k, n],
                    Mat::new(src.cast_mut(), plane, 1),
                    Mat::new(col.as_ptr().cast_mut(), 1, n), // colᵀ
                );
            }
        }
        grad_w
    });
    sum_vectors(partials, geo.c_out * k)
}

/// Gradient with respect to the bias: the output gradient summed over images and pixels.
pub fn conv2d_bias_grad(geo: &ConvGeometry, grad_out: &[f32]) -> Vec<f32> {
    check_lengths(
        geo,
        grad_out.len(),
        geo.batch * geo.output_len(),
        "output gradient",
    );
    let plane = geo.output_len() / geo.c_out;
    let mut grad_b = vec![0.0f64; geo.c_out];
    for (index, channel) in grad_out.chunks_exact(plane).enumerate() {
        grad_b[index % geo.c_out] += sum(channel);
    }
    grad_b.into_iter().map(|v| v as f32).collect()
}

simd_kernel! {
    /// Sum of many `f32`s: blocks of 4096 summed in 16 vectorisable `f32` lanes (about 256 terms
    /// per lane), the block sums added in `f64`, so a 192x640 plane keeps f32 accuracy.
    pub(super) fn sum(values: &[f32]) -> f64 {
        const LANES: usize = 16;
        values
            .chunks(4096)
            .map(|block| {
                let mut partial = [0.0f32; LANES];
                let chunks = block.chunks_exact(LANES);
                let tail: f32 = chunks.remainder().iter().sum();
                for chunk in chunks {
                    for lane in 0..LANES {
                        partial[lane] += chunk[lane];
                    }
                }
                f64::from(partial.iter().sum::<f32>() + tail)
            })
            .sum()
    }
}

/// Adds the columns `col` of output rows `rows` back onto the input positions they read;
/// `channels[c]` holds input rows `first_row ..` of channel `c`.
pub(super) fn col2im_add(
    geo: &ConvGeometry,
    col: &[f32],
    rows: std::ops::Range<usize>,
    first_row: usize,
    channels: &mut [&mut [f32]],
) {
    let [_, out_w] = geo.output().expect("valid geometry");
    let n = rows.len() * out_w;
    let width = geo.input[1];
    for (row, src) in col.chunks_exact(n).enumerate() {
        let (channel, ky, kx) = split_col_row(geo, row);
        for (oy, src_row) in rows.clone().zip(src.chunks_exact(out_w)) {
            if let Some(iy) = input_row(geo, oy, ky) {
                let dst = &mut channels[channel][(iy - first_row) * width..][..width];
                scatter_row(geo, kx, src_row, dst);
            }
        }
    }
}

simd_kernel! {
    /// Adds one output row's column values `src` (read through kernel column `kx`) back onto the
    /// input row `dst` they were gathered from: the transpose of [`gather_row`] for a zero border
    /// (a reflected border is scattered on the padded image and folded, `conv2d_input_grad`).
    pub(super) fn scatter_row(geo: &ConvGeometry, kx: usize, src: &[f32], dst: &mut [f32]) {
        let (first, last) = valid_columns(geo, kx);
        let (stride, pad) = (geo.stride[1], geo.padding[1]);
        if first < last {
            let start = first * stride + kx - pad;
            let targets = dst[start..].iter_mut().step_by(stride);
            for (d, s) in targets.zip(&src[first..last]) {
                *d += *s;
            }
        }
    }
}

simd_kernel! {
    /// Weight gradient of one band for a few output channels: `grad_w[o, row] += ⟨grad[o] row,
    /// gathered row⟩` for every output row.
    pub(super) fn weight_grad_band_streamed(
        geo: &ConvGeometry,
        image: &[f32],
        grads: &[&[f32]],
        rows: std::ops::Range<usize>,
        grad_w: &mut [f32],
    ) {
        let [_, out_w] = geo.output().expect("valid geometry");
        let k = geo.col_rows();
        for_each_gathered_row(geo, image, rows, |i, row, gathered| {
            for (o, grad) in grads.iter().enumerate() {
                grad_w[o * k + row] += dot(&grad[i * out_w..][..out_w], gathered);
            }
        });
    }
}

/// The band's rows of every output channel of `grad_out` (one slice per channel).
pub(super) fn band_channels<'a>(
    geo: &ConvGeometry,
    grad_out: &'a [f32],
    band: &Band,
) -> Vec<&'a [f32]> {
    let [out_h, out_w] = geo.output().expect("valid geometry");
    let start = geo.band_start(band);
    (0..geo.c_out)
        .map(|channel| &grad_out[start + channel * out_h * out_w..][..band.rows.len() * out_w])
        .collect()
}

simd_kernel! {
    /// Dot product with 16 independent partial sums, so it vectorises.
    pub(super) fn dot(a: &[f32], b: &[f32]) -> f32 {
        const LANES: usize = 16;
        let mut partial = [0.0f32; LANES];
        let (a_chunks, b_chunks) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
        let tail: f32 = a_chunks
            .remainder()
            .iter()
            .zip(b_chunks.remainder())
            .map(|(x, y)| x * y)
            .sum();
        for (x, y) in a_chunks.zip(b_chunks) {
            for lane in 0..LANES {
                partial[lane] += x[lane] * y[lane];
            }
        }
        partial.iter().sum::<f32>() + tail
    }
}
