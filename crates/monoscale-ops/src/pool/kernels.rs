//! 2-D max pooling on contiguous NCHW `f32` slices: the forward pass (with or without the
//! position of each maximum) and the gradient, which routes each output gradient to the input
//! position its maximum came from.
//!
//! Conventions follow PyTorch and burn: padding positions never win (they act as −∞), the
//! first maximum in window order (row-major) wins ties (a window of −∞ only: its first
//! in-image position), and a NaN in a window is the result (the last NaN's position the one
//! the gradient goes to).

use rayon::prelude::*;

use crate::scratch::Scratch;
use crate::zeros::{filled_in_chunks, zeros};

use crate::window::inside_outputs;

/// Shape of one max pooling: planes (batch × channels), input size, window, stride and
/// padding, each `[vertical, horizontal]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PoolGeometry {
    /// Independent planes (batch × channels).
    pub planes: usize,
    /// Input height and width (pixels).
    pub input: [usize; 2],
    /// Window height and width.
    pub kernel: [usize; 2],
    /// Vertical and horizontal stride (≥ 1).
    pub stride: [usize; 2],
    /// Padding on both sides of each axis (at most half the window, as in burn).
    pub padding: [usize; 2],
}

impl PoolGeometry {
    /// Output height and width, or `None` when the geometry is degenerate (a zero size,
    /// window or stride, padding over half the window, or a window larger than the padded
    /// input).
    pub fn output(&self) -> Option<[usize; 2]> {
        let side = |i: usize| {
            let (k, s, p, n) = (
                self.kernel[i],
                self.stride[i],
                self.padding[i],
                self.input[i],
            );
            (k > 0 && s > 0 && n > 0 && 2 * p <= k && n + 2 * p >= k)
                .then(|| (n + 2 * p - k) / s + 1)
        };
        Some([side(0)?, side(1)?])
    }

    fn plane_len(&self) -> usize {
        self.input[0] * self.input[1]
    }

    fn output_plane_len(&self) -> usize {
        self.output().map_or(0, |[h, w]| h * w)
    }
}

/// Max pooling of every plane: `[planes, H, W]` to `[planes, H_out, W_out]`. The geometry must
/// be valid and `x` sized to it.
pub fn max_pool_forward(geo: &PoolGeometry, x: &[f32]) -> Vec<f32> {
    let plane = geo.plane_len();
    filled_in_chunks(
        geo.planes * geo.output_plane_len(),
        geo.output_plane_len(),
        |p, out| pool_plane(geo, &x[p * plane..][..plane], out, None),
    )
}

/// [`max_pool_forward`] and, per output, the index of its maximum within its input plane
/// (`iy·W + ix`), which the gradient needs.
pub fn max_pool_forward_with_indices(geo: &PoolGeometry, x: &[f32]) -> (Vec<f32>, Vec<u32>) {
    let out_len = geo.planes * geo.output_plane_len();
    let (mut out, mut indices) = (zeros(out_len), zeros(out_len));
    let per_plane = geo.output_plane_len().max(1);
    out.par_chunks_mut(per_plane)
        .zip(indices.par_chunks_mut(per_plane))
        .zip(x.par_chunks(geo.plane_len().max(1)))
        .for_each(|((out, indices), plane)| pool_plane(geo, plane, out, Some(indices)));
    (out, indices)
}

/// Gradient of the input: each output's gradient added at its maximum's position
/// (`indices` from [`max_pool_forward_with_indices`]); windows overlap, so positions can
/// collect several.
pub fn max_pool_backward(geo: &PoolGeometry, indices: &[u32], grad_out: &[f32]) -> Vec<f32> {
    let mut grad = zeros(geo.planes * geo.plane_len());
    let per_plane = geo.output_plane_len().max(1);
    grad.par_chunks_mut(geo.plane_len().max(1))
        .zip(indices.par_chunks(per_plane))
        .zip(grad_out.par_chunks(per_plane))
        .for_each(|((grad, indices), grad_out)| {
            for (&index, &g) in indices.iter().zip(grad_out) {
                grad[index as usize] += g;
            }
        });
    grad
}

/// One plane: every output row is the running maximum over the window's rows and columns,
/// updated one kernel tap at a time across the whole row (so the loop vectorises).
fn pool_plane(geo: &PoolGeometry, plane: &[f32], out: &mut [f32], mut indices: Option<&mut [u32]>) {
    let [_, out_w] = geo.output().expect("valid geometry");
    let [h, w] = geo.input;
    let mut phases = Scratch::take();
    for (oy, out_row) in out.chunks_exact_mut(out_w).enumerate() {
        out_row.fill(f32::NEG_INFINITY);
        let mut index_row = indices
            .as_deref_mut()
            .map(|i| &mut i[oy * out_w..][..out_w]);
        if let Some(index_row) = index_row.as_deref_mut() {
            // Each window's first in-image position, so that a window of −∞ only (which no
            // tap replaces) routes its gradient inside the window.
            let first_row = (oy * geo.stride[0])
                .saturating_sub(geo.padding[0])
                .min(h - 1);
            for (ox, index) in index_row.iter_mut().enumerate() {
                let first_column = (ox * geo.stride[1])
                    .saturating_sub(geo.padding[1])
                    .min(w - 1);
                *index = (first_row * w + first_column) as u32;
            }
        }
        for ky in 0..geo.kernel[0] {
            let Some(iy) = (oy * geo.stride[0] + ky)
                .checked_sub(geo.padding[0])
                .filter(|&iy| iy < h)
            else {
                continue;
            };
            let src = &plane[iy * w..][..w];
            // Without indices, a stride-2 row is split into its even and odd columns once,
            // so that every tap reads contiguously (strided reads do not vectorise).
            let split = index_row.is_none() && geo.stride[1] == 2;
            if split {
                split_columns(src, phases.slice(2 * w.div_ceil(2)));
            }
            for kx in 0..geo.kernel[1] {
                let (first, last) = valid_columns(geo, kx);
                if first == last {
                    continue;
                }
                let start = first * geo.stride[1] + kx - geo.padding[1];
                let tap = if split {
                    let half = w.div_ceil(2);
                    let phase = &phases.slice(2 * half)[(start % 2) * half..][..half];
                    Tap {
                        src: phase,
                        start: start / 2,
                        stride: 1,
                        row_offset: 0,
                    }
                } else {
                    Tap {
                        src,
                        start,
                        stride: geo.stride[1],
                        row_offset: iy * w,
                    }
                };
                match index_row.as_deref_mut() {
                    None => max_tap(tap, &mut out_row[first..last]),
                    Some(index_row) => {
                        max_tap_indexed(tap, &mut out_row[first..last], &mut index_row[first..last])
                    }
                }
            }
        }
    }
}

/// The output columns `[first, last)` whose input column through window column `kx` lies
/// inside the image.
/// `src`'s even columns, then its odd ones, into `dst` (`2·⌈len/2⌉` values; an odd length
/// leaves the last odd slot unread).
fn split_columns(src: &[f32], dst: &mut [f32]) {
    let half = dst.len() / 2;
    let (even, odd) = dst.split_at_mut(half);
    let pairs = src.chunks_exact(2);
    if let [last] = pairs.remainder() {
        even[half - 1] = *last;
    }
    for ((e, o), pair) in even.iter_mut().zip(odd.iter_mut()).zip(pairs) {
        *e = pair[0];
        *o = pair[1];
    }
}

fn valid_columns(geo: &PoolGeometry, kx: usize) -> (usize, usize) {
    let [_, out_w] = geo.output().expect("valid geometry");
    inside_outputs(out_w, geo.input[1], geo.stride[1], geo.padding[1], kx)
}

/// The input values one window tap reads for a run of outputs: `src[start + i·stride]`, at
/// plane index `row_offset + start + i·stride`.
#[derive(Clone, Copy)]
struct Tap<'a> {
    src: &'a [f32],
    start: usize,
    stride: usize,
    row_offset: usize,
}

/// `true` when `value` replaces the running maximum `best`: larger, or a NaN (which then
/// stays, as nothing compares larger than it).
#[inline(always)]
fn replaces(value: f32, best: f32) -> bool {
    value > best || value.is_nan()
}

/// `out[i] = max(out[i], tap[i])` with the NaN and tie rules of the module, with the common
/// strides as constants so the strided reads vectorise.
fn max_tap(tap: Tap<'_>, out: &mut [f32]) {
    match tap.stride {
        1 => max_tap_strided::<1>(tap, out),
        2 => max_tap_strided::<2>(tap, out),
        _ => max_tap_strided::<0>(tap, out),
    }
}

/// [`max_tap`], also recording the plane index of each new maximum.
fn max_tap_indexed(tap: Tap<'_>, out: &mut [f32], indices: &mut [u32]) {
    match tap.stride {
        1 => max_tap_indexed_strided::<1>(tap, out, indices),
        2 => max_tap_indexed_strided::<2>(tap, out, indices),
        _ => max_tap_indexed_strided::<0>(tap, out, indices),
    }
}

simd_kernel! {
    /// [`max_tap`] for stride `S` (`0`: the tap's own stride).
    fn max_tap_strided<'a, const S: usize>(tap: Tap<'a>, out: &mut [f32]) {
        let stride = if S == 0 { tap.stride } else { S };
        let src = &tap.src[tap.start..=tap.start + (out.len() - 1) * stride];
        for (i, best) in out.iter_mut().enumerate() {
            let value = src[i * stride];
            // A select, not a conditional store, so the loop vectorises.
            *best = if replaces(value, *best) { value } else { *best };
        }
    }
}

simd_kernel! {
    /// [`max_tap_indexed`] for stride `S` (`0`: the tap's own stride).
    fn max_tap_indexed_strided<'a, const S: usize>(
        tap: Tap<'a>,
        out: &mut [f32],
        indices: &mut [u32],
    ) {
        let stride = if S == 0 { tap.stride } else { S };
        let src = &tap.src[tap.start..=tap.start + (out.len() - 1) * stride];
        let first_index = (tap.row_offset + tap.start) as u32;
        for (i, (best, index)) in out.iter_mut().zip(indices.iter_mut()).enumerate() {
            let value = src[i * stride];
            let replace = replaces(value, *best);
            *best = if replace { value } else { *best };
            *index = if replace {
                first_index + (i * stride) as u32
            } else {
                *index
            };
        }
    }
}
