//! Nearest-neighbour 2x upsampling of contiguous NCHW `f32` planes, optionally with a skip
//! connection added in the same pass, and its gradient (each input pixel's 2x2 block of
//! output gradients summed).

use rayon::prelude::*;

use crate::zeros::{filled_in_chunks, zeros};

/// Planes (batch × channels) and the input plane's height and width.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UpsampleShape {
    /// Independent planes (batch × channels).
    pub planes: usize,
    /// Input height and width; the output is twice each.
    pub input: [usize; 2],
}

impl UpsampleShape {
    fn input_plane(&self) -> usize {
        self.input[0] * self.input[1]
    }

    fn output_plane(&self) -> usize {
        4 * self.input_plane()
    }
}

/// `out[2i + a, 2j + b] = x[i, j] (+ skip[2i + a, 2j + b])` for every plane; `x` is
/// `[planes, h, w]`, `skip` (when given) and the result `[planes, 2h, 2w]`.
pub fn upsample_forward(shape: UpsampleShape, x: &[f32], skip: Option<&[f32]>) -> Vec<f32> {
    let w = shape.input[1];
    // One input row makes two output rows of 2w.
    filled_in_chunks(shape.planes * shape.output_plane(), 4 * w, |r, out| {
        let x = &x[r * w..][..w];
        let (top, bottom) = out.split_at_mut(2 * w);
        match skip {
            Some(skip) => {
                let skip = &skip[r * 4 * w..][..4 * w];
                let (skip_top, skip_bottom) = skip.split_at(2 * w);
                duplicate_add(x, skip_top, top);
                duplicate_add(x, skip_bottom, bottom);
            }
            None => {
                duplicate(x, top);
                bottom.copy_from_slice(top);
            }
        }
    })
}

/// The gradient with respect to `x` of [`upsample_forward`]: `grad_x[i, j]` is the sum of
/// `grad[2i + a, 2j + b]` over the 2x2 block (the skip's gradient is `grad` itself).
pub fn upsample_backward(shape: UpsampleShape, grad: &[f32]) -> Vec<f32> {
    let w = shape.input[1];
    let mut grad_x = zeros(shape.planes * shape.input_plane());
    grad_x
        .par_chunks_mut(w.max(1))
        .zip(grad.par_chunks(4 * w.max(1)))
        .for_each(|(grad_x, grad)| {
            let (top, bottom) = grad.split_at(2 * w);
            sum_blocks(top, bottom, grad_x);
        });
    grad_x
}

simd_kernel! {
    /// `out[2j] = out[2j + 1] = x[j]`.
    pub(crate) fn duplicate(x: &[f32], out: &mut [f32]) {
        for (pair, v) in out.chunks_exact_mut(2).zip(x) {
            pair[0] = *v;
            pair[1] = *v;
        }
    }
}

simd_kernel! {
    /// `out[2j + b] = x[j] + skip[2j + b]`.
    pub(crate) fn duplicate_add(x: &[f32], skip: &[f32], out: &mut [f32]) {
        for ((pair, s), v) in out.chunks_exact_mut(2).zip(skip.chunks_exact(2)).zip(x) {
            pair[0] = *v + s[0];
            pair[1] = *v + s[1];
        }
    }
}

simd_kernel! {
    /// `out[j] = top[2j] + top[2j + 1] + bottom[2j] + bottom[2j + 1]`.
    fn sum_blocks(top: &[f32], bottom: &[f32], out: &mut [f32]) {
        for ((o, t), b) in out.iter_mut().zip(top.chunks_exact(2)).zip(bottom.chunks_exact(2)) {
            *o = (t[0] + t[1]) + (b[0] + b[1]);
        }
    }
}
