//! The 3x3 box mean of contiguous NCHW `f32` planes over reflection padding, and its
//! gradient. Both run separably: a 3-tap sum along each row, then along each column.
//!
//! Reflection mirrors about the edge pixel (index `-1` reads `1`, index `n` reads `n - 2`, as
//! burn's and PyTorch's `reflect` padding), so every side needs at least 2 pixels.

use crate::scratch::Scratch;
use crate::window::reflect;
use crate::zeros::filled_in_chunks;

/// Planes (batch × channels) and each plane's height and width (both at least 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BoxShape {
    /// Independent planes (batch × channels).
    pub planes: usize,
    /// Plane height and width.
    pub size: [usize; 2],
}

impl BoxShape {
    fn plane(&self) -> usize {
        self.size[0] * self.size[1]
    }
}

/// `1 / 9`: the mean of a 3x3 window.
const NINTH: f32 = 1.0 / 9.0;

/// `out[y, x]` is the mean of `x[y + a, x + b]` over `a, b ∈ {-1, 0, 1}`, reflected at the
/// edges, for every plane; `x` and the result are `[planes, h, w]`.
pub fn box_mean_forward(shape: BoxShape, x: &[f32]) -> Vec<f32> {
    let [h, w] = shape.size;
    let plane = shape.plane();
    filled_in_chunks(shape.planes * plane, plane, |p, out| {
        let x = &x[p * plane..][..plane];
        let mut scratch = Scratch::take();
        let row_sums = scratch.slice(plane); // every value written below
        for (sums, row) in row_sums.chunks_exact_mut(w).zip(x.chunks_exact(w)) {
            row_sum3(row, sums);
        }
        for (y, out) in out.chunks_exact_mut(w).enumerate() {
            let row = |r: usize| &row_sums[r * w..][..w];
            // Rows y - 1 and y + 1 are rows y and y + 2 of the map padded by 1.
            let (up, down) = (reflect(y, 1, h), reflect(y + 2, 1, h));
            add3_scaled(row(up), row(y), row(down), NINTH, out);
        }
    })
}

/// The gradient with respect to `x` of [`box_mean_forward`]: each output's gradient, over 9,
/// added to the 9 pixels its window read (a pixel the window reads twice, or four times at a
/// corner's diagonal, through the mirrors gets it that many times).
pub fn box_mean_backward(shape: BoxShape, grad: &[f32]) -> Vec<f32> {
    let [h, w] = shape.size;
    let plane = shape.plane();
    filled_in_chunks(shape.planes * plane, plane, |p, grad_x| {
        let grad = &grad[p * plane..][..plane];
        // The column pass's transpose: output row y's gradient goes to rows y - 1, y, y + 1.
        let mut scratch = Scratch::take();
        let column_grads = scratch.slice(plane);
        column_grads.fill(0.0);
        for (y, grad_row) in grad.chunks_exact(w).enumerate() {
            for r in [reflect(y, 1, h), y, reflect(y + 2, 1, h)] {
                add_assign(grad_row, &mut column_grads[r * w..][..w]);
            }
        }
        // The row pass's transpose (it writes every value), then the 1/9.
        for (grad_x, column_grads) in grad_x.chunks_exact_mut(w).zip(column_grads.chunks_exact(w)) {
            row_sum3_transposed(column_grads, grad_x);
            scale(NINTH, grad_x);
        }
    })
}

/// `sums[x] = row[x - 1] + row[x] + row[x + 1]`, reflected at both ends (`row.len() ≥ 2`).
fn row_sum3(row: &[f32], sums: &mut [f32]) {
    let w = row.len();
    sums[0] = row[1] + row[0] + row[1];
    add3_scaled(
        &row[..w - 2],
        &row[1..w - 1],
        &row[2..],
        1.0,
        &mut sums[1..w - 1],
    );
    sums[w - 1] = row[w - 2] + row[w - 1] + row[w - 2];
}

/// The transpose of [`row_sum3`]: `out[c] = Σ grad[x]` over the `x` whose sum read `c`.
fn row_sum3_transposed(grad: &[f32], out: &mut [f32]) {
    let w = grad.len();
    out.copy_from_slice(grad); // c = x
    add_assign(&grad[..w - 1], &mut out[1..]); // c = x + 1
    add_assign(&grad[1..], &mut out[..w - 1]); // c = x - 1
    out[1] += grad[0]; // x = 0 read 1 as its mirrored left neighbour
    out[w - 2] += grad[w - 1]; // x = w - 1 read w - 2 as its mirrored right neighbour
}

simd_kernel! {
    /// `out[i] = (a[i] + b[i] + c[i]) · scale`.
    fn add3_scaled(a: &[f32], b: &[f32], c: &[f32], scale: f32, out: &mut [f32]) {
        for (((o, a), b), c) in out.iter_mut().zip(a).zip(b).zip(c) {
            *o = (a + b + c) * scale;
        }
    }
}

simd_kernel! {
    /// `out[i] += x[i]`.
    fn add_assign(x: &[f32], out: &mut [f32]) {
        for (o, x) in out.iter_mut().zip(x) {
            *o += x;
        }
    }
}

simd_kernel! {
    /// `out[i] *= factor`.
    fn scale(factor: f32, out: &mut [f32]) {
        for o in out.iter_mut() {
            *o *= factor;
        }
    }
}
