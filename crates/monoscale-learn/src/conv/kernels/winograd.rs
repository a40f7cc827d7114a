//! Winograd's minimal filtering F(2x2, 3x3) (Lavin & Gray 2016) for 3x3 stride-1
//! convolutions: each 2x2 output tile comes from a 4x4 input tile through
//! `Y = Aᵀ [(G g Gᵀ) ⊙ (Bᵀ d B)] A`, so the channel sums become 16 matrix products of
//! `C_out × C_in` transformed filters by `C_in × tiles` transformed inputs: 16 multiplies per
//! tile and channel pair instead of 36 (2.25x fewer). The transforms are exact in real
//! arithmetic and use only additions and halvings; in f32 their cancellations make the result
//! somewhat less accurate than the direct sum (within 1e-4 relative of the f64 direct
//! convolution in the tests, like the other kernels).
//!
//! Work is split into bands of tile rows, like the im2col kernels, with the transformed band
//! kept near the size of the L2 cache.

use super::{
    Activation, Band, Border, ConvGeometry, Mat, SharedMut, for_each_band_chunk, map_band_chunks,
    matmul, reflect, resize, split_into_bands, sum_vectors,
};

/// Points of the 4x4 transformed tile (ξ = 4i + j).
const POINTS: usize = 16;

/// Target size of one band's transformed input in `f32`s (1 MiB).
const TILE_BUDGET: usize = 256 * 1024;

/// Input channels below which the transforms cost more than the products save (the
/// 3-channel stem is 7x7 anyway; the 8-channel egomotion input is 7x7).
const MIN_INPUT_CHANNELS: usize = 16;

/// Output pixels per input channel from which Winograd beats im2col. Measured one after the
/// other on the depth net's 3x3 layers at 192x640, batch 1, 2 cores (three runs each):
/// 1.1–1.6x faster at 96x320 and 192x640 (32–64 channels), 1.0–1.2x for 128 channels at
/// 24x80, even for 64 channels at 48x160; 0.45–0.5x for 256 channels at 12x40 (1.9 pixels
/// per channel) and 0.2–0.25x for 512 channels at 6x20.
const PIXELS_PER_INPUT_CHANNEL: usize = 4;

/// True for the convolutions this kernel computes faster than im2col: 3x3, stride 1, at least
/// [`MIN_INPUT_CHANNELS`] inputs, more than a handful of outputs (the heads stream), and at
/// least [`PIXELS_PER_INPUT_CHANNEL`] output pixels per input channel, so the 16x larger
/// transformed filters are amortised over enough tiles.
pub(super) fn applies(geo: &ConvGeometry) -> bool {
    let out_pixels = geo.output().map_or(0, |[h, w]| h * w);
    geo.kernel == [3, 3]
        && geo.stride == [1, 1]
        && geo.c_in >= MIN_INPUT_CHANNELS
        && !geo.streams()
        && out_pixels >= PIXELS_PER_INPUT_CHANNEL * geo.c_in
}

/// The forward convolution (same contract as `conv2d_forward`) through F(2x2, 3x3).
pub(super) fn forward(
    geo: &ConvGeometry,
    x: &[f32],
    weight: &[f32],
    bias: Option<&[f32]>,
    activation: Activation,
) -> Vec<f32> {
    let [out_h, out_w] = geo.output().expect("valid geometry");
    let tiles = [out_h.div_ceil(2), out_w.div_ceil(2)];
    let filters = transform_filters(geo, weight); // [16][C_out][C_in]
    let bands = tile_bands(geo, tiles);
    let plane = out_h * out_w;
    let mut out = vec![0.0f32; geo.batch * geo.output_len()];
    let out_ptr = SharedMut(out.as_mut_ptr());
    let input_len = geo.input_len();
    for_each_band_chunk(bands, |bands| {
        let (mut inputs, mut products, mut rows) = (Vec::new(), Vec::new(), Vec::new());
        for band in bands {
            let p = band.rows.len() * tiles[1];
            let image = &x[band.image * input_len..][..input_len];
            let inputs = resize(&mut inputs, POINTS * geo.c_in * p);
            transform_inputs(geo, image, band.rows.clone(), tiles[1], inputs, &mut rows);
            let products = resize(&mut products, POINTS * geo.c_out * p);
            for point in 0..POINTS {
                // SAFETY: the three buffers hold `C_out × p`, `C_out × C_in` and `C_in × p`
                // values at these offsets; `products` is this thread's own.
                unsafe {
                    matmul(
                        Mat::new(products[point * geo.c_out * p..].as_mut_ptr(), p, 1),
                        false,
                        [geo.c_out, p, geo.c_in],
                        Mat::new(
                            filters[point * geo.c_out * geo.c_in..].as_ptr().cast_mut(),
                            geo.c_in,
                            1,
                        ),
                        Mat::new(inputs[point * geo.c_in * p..].as_ptr().cast_mut(), p, 1),
                    );
                }
            }
            let first_row = 2 * band.rows.start;
            let end_row = (2 * band.rows.end).min(out_h);
            for channel in 0..geo.c_out {
                let start = (band.image * geo.c_out + channel) * plane + first_row * out_w;
                // SAFETY: output rows [first_row, end_row) of this image are written by this
                // band only, in every channel.
                let out_rows = unsafe {
                    std::slice::from_raw_parts_mut(
                        out_ptr.get().add(start),
                        (end_row - first_row) * out_w,
                    )
                };
                transform_outputs(products, channel, geo.c_out, p, tiles[1], out_w, out_rows);
                activation.apply(out_rows, bias.map_or(0.0, |bias| bias[channel]));
            }
        }
    });
    out
}

/// Bands of tile rows (`Band::rows` counts tile rows) whose transformed input stays within
/// [`TILE_BUDGET`].
fn tile_bands(geo: &ConvGeometry, tiles: [usize; 2]) -> Vec<Band> {
    let rows_per_band = (TILE_BUDGET / (POINTS * geo.c_in * tiles[1]).max(1)).clamp(1, tiles[0]);
    split_into_bands(geo.batch, tiles[0], rows_per_band)
}

/// The weight gradient (same contract as `conv2d_weight_grad`) through the same transforms.
/// With `y = Aᵀ[(G g Gᵀ) ⊙ (Bᵀ d B)]A` per tile, the gradient of `⟨δy, y⟩` with respect to a
/// filter `g` is `Gᵀ [(A δy Aᵀ) ⊙ (Bᵀ d B)] G`; summed over tiles, the sum stays inside:
/// 16 matrix products `Σ_tiles (A δy Aᵀ)_ξ[o] · (Bᵀ d B)_ξ[c]` accumulated per thread, then
/// one `Gᵀ · G` per filter at the end.
pub(super) fn weight_grad(geo: &ConvGeometry, x: &[f32], grad_out: &[f32]) -> Vec<f32> {
    let [out_h, out_w] = geo.output().expect("valid geometry");
    let tiles = [out_h.div_ceil(2), out_w.div_ceil(2)];
    let input_len = geo.input_len();
    let grad_len = geo.output_len();
    let (c_out, c_in) = (geo.c_out, geo.c_in);
    let partials = map_band_chunks(tile_bands(geo, tiles), |bands| {
        let mut sums = vec![0.0f32; POINTS * c_out * c_in];
        let (mut inputs, mut grads, mut rows) = (Vec::new(), Vec::new(), Vec::new());
        for band in bands {
            let p = band.rows.len() * tiles[1];
            let image = &x[band.image * input_len..][..input_len];
            let inputs = resize(&mut inputs, POINTS * c_in * p);
            transform_inputs(geo, image, band.rows.clone(), tiles[1], inputs, &mut rows);
            let grad = &grad_out[band.image * grad_len..][..grad_len];
            let grads = resize(&mut grads, POINTS * c_out * p);
            transform_grads(geo, grad, band.rows.clone(), tiles[1], grads);
            for point in 0..POINTS {
                // SAFETY: `sums` holds `C_out × C_in`, `grads` `C_out × p` and `inputs`
                // `C_in × p` (read transposed) values at these offsets; all are this thread's.
                unsafe {
                    matmul(
                        Mat::new(sums[point * c_out * c_in..].as_mut_ptr(), c_in, 1),
                        true,
                        [c_out, c_in, p],
                        Mat::new(grads[point * c_out * p..].as_ptr().cast_mut(), p, 1),
                        Mat::new(inputs[point * c_in * p..].as_ptr().cast_mut(), 1, p),
                    );
                }
            }
        }
        sums
    });
    let sums = sum_vectors(partials, POINTS * c_out * c_in);
    // Gᵀ M G per filter, Gᵀ = [[1, ½, ½, 0], [0, ½, −½, 0], [0, ½, ½, 1]].
    let reduce =
        |[m0, m1, m2, m3]: [f32; 4]| [m0 + 0.5 * (m1 + m2), 0.5 * (m1 - m2), 0.5 * (m1 + m2) + m3];
    let mut grad_w = vec![0.0f32; c_out * c_in * 9];
    for o in 0..c_out {
        for c in 0..c_in {
            let m = |i: usize, j: usize| sums[((4 * i + j) * c_out + o) * c_in + c];
            let rows: [[f32; 3]; 4] =
                std::array::from_fn(|i| reduce([m(i, 0), m(i, 1), m(i, 2), m(i, 3)]));
            for col in 0..3 {
                let column = reduce([rows[0][col], rows[1][col], rows[2][col], rows[3][col]]);
                for (row, value) in column.into_iter().enumerate() {
                    grad_w[(o * c_in + c) * 9 + row * 3 + col] = value;
                }
            }
        }
    }
    grad_w
}

simd_kernel! {
    /// `A δy Aᵀ` for every 2x2 tile of the output gradient in tile rows `tile_rows` and every
    /// output channel, `A = [[1, 0], [1, 1], [1, −1], [0, −1]]`, into `grads[ξ][o][p]`; positions
    /// past the output (tiles overhanging an odd side) count as zero.
    fn transform_grads(
        geo: &ConvGeometry,
        grad: &[f32],
        tile_rows: std::ops::Range<usize>,
        tiles_w: usize,
        grads: &mut [f32],
    ) {
        let [out_h, out_w] = geo.output().expect("valid geometry");
        let p = tile_rows.len() * tiles_w;
        let span = 2 * tiles_w;
        let mut rows = vec![0.0f32; 2 * span];
        for (band_row, ty) in tile_rows.enumerate() {
            for channel in 0..geo.c_out {
                let plane = &grad[channel * out_h * out_w..][..out_h * out_w];
                for (a, row) in rows.chunks_exact_mut(span).enumerate() {
                    row.fill(0.0);
                    let y = 2 * ty + a;
                    if y < out_h {
                        row[..out_w].copy_from_slice(&plane[y * out_w..][..out_w]);
                    }
                }
                let (y0, y1) = rows.split_at(span);
                let first_tile = band_row * tiles_w;
                for i in 0..4 {
                    // A on the rows: y0, y0 + y1, y0 − y1, −y1; then Aᵀ on the columns.
                    let row = |col: usize| match i {
                        0 => y0[col],
                        1 => y0[col] + y1[col],
                        2 => y0[col] - y1[col],
                        _ => -y1[col],
                    };
                    let start = |j: usize| ((4 * i + j) * geo.c_out + channel) * p + first_tile;
                    let [s0, s1, s2, s3] = [0, 1, 2, 3].map(start);
                    for tx in 0..tiles_w {
                        let (a, b) = (row(2 * tx), row(2 * tx + 1));
                        grads[s0 + tx] = a;
                        grads[s1 + tx] = a + b;
                        grads[s2 + tx] = a - b;
                        grads[s3 + tx] = -b;
                    }
                }
            }
        }
    }
}

/// `G g Gᵀ` for every filter, `G = [[1, 0, 0], [½, ½, ½], [½, −½, ½], [0, 0, 1]]`, laid out
/// as 16 matrices `[C_out × C_in]`.
fn transform_filters(geo: &ConvGeometry, weight: &[f32]) -> Vec<f32> {
    let (c_out, c_in) = (geo.c_out, geo.c_in);
    let mut filters = vec![0.0f32; POINTS * c_out * c_in];
    let expand = |[a, b, c]: [f32; 3]| [a, 0.5 * (a + b + c), 0.5 * (a - b + c), c];
    for o in 0..c_out {
        for i in 0..c_in {
            let g = &weight[(o * c_in + i) * 9..][..9];
            // Columns of G·g: G applied to each column of g.
            let columns: [[f32; 4]; 3] =
                std::array::from_fn(|col| expand([g[col], g[3 + col], g[6 + col]]));
            for row in 0..4 {
                let u = expand([columns[0][row], columns[1][row], columns[2][row]]);
                for (col, value) in u.into_iter().enumerate() {
                    filters[((4 * row + col) * c_out + o) * c_in + i] = value;
                }
            }
        }
    }
    filters
}

simd_kernel! {
    /// `Bᵀ d B` for every 4x4 input tile of tile rows `tile_rows` and every channel,
    /// `Bᵀ = [[1, 0, −1, 0], [0, 1, 1, 0], [0, −1, 1, 0], [0, 1, 0, −1]]`, into
    /// `inputs[ξ][c][p]` (p = tile index in the band). Written as whole-row vector operations
    /// (`Bᵀ` combines the 4 padded input rows, `B` then combines columns 2tx .. 2tx + 3) so the
    /// loops vectorise. `rows` is scratch space.
    fn transform_inputs(
        geo: &ConvGeometry,
        image: &[f32],
        tile_rows: std::ops::Range<usize>,
        tiles_w: usize,
        inputs: &mut [f32],
        rows: &mut Vec<f32>,
    ) {
        let p = tile_rows.len() * tiles_w;
        let span = 2 * tiles_w + 2; // padded columns the band's tiles read
        let rows = resize(rows, 8 * span);
        let (d, t) = rows.split_at_mut(4 * span);
        let plane_len = geo.input[0] * geo.input[1];
        for (band_row, ty) in tile_rows.enumerate() {
            for channel in 0..geo.c_in {
                let plane = &image[channel * plane_len..][..plane_len];
                for (r, row) in d.chunks_exact_mut(span).enumerate() {
                    padded_row(geo, plane, 2 * ty + r, row);
                }
                let (d0, d1, d2, d3) = (
                    &d[..span],
                    &d[span..2 * span],
                    &d[2 * span..3 * span],
                    &d[3 * span..],
                );
                // Bᵀ on the rows: t0 = d0 − d2, t1 = d1 + d2, t2 = d2 − d1, t3 = d1 − d3.
                let (t0, rest) = t.split_at_mut(span);
                let (t1, rest) = rest.split_at_mut(span);
                let (t2, t3) = rest.split_at_mut(span);
                for col in 0..span {
                    t0[col] = d0[col] - d2[col];
                    t1[col] = d1[col] + d2[col];
                    t2[col] = d2[col] - d1[col];
                    t3[col] = d1[col] - d3[col];
                }
                let first_tile = band_row * tiles_w;
                for (i, t) in t.chunks_exact(span).enumerate() {
                    // … and B on the columns 2tx .. 2tx + 3 of each tile.
                    let start = |j: usize| ((4 * i + j) * geo.c_in + channel) * p + first_tile;
                    let [s0, s1, s2, s3] = [0, 1, 2, 3].map(start);
                    for tx in 0..tiles_w {
                        let (a, b, c, e) = (t[2 * tx], t[2 * tx + 1], t[2 * tx + 2], t[2 * tx + 3]);
                        inputs[s0 + tx] = a - c;
                        inputs[s1 + tx] = b + c;
                        inputs[s2 + tx] = c - b;
                        inputs[s3 + tx] = b - e;
                    }
                }
            }
        }
    }
}

/// Row `padded_row` of the padded input plane (zeros or mirror per `geo.border`; zeros past
/// the padded image, which only tiles overhanging an odd output size read).
fn padded_row(geo: &ConvGeometry, plane: &[f32], padded_row: usize, row: &mut [f32]) {
    let [h, w] = geo.input;
    let [ph, pw] = geo.padding;
    let source = match geo.border {
        Border::Zeros => padded_row.checked_sub(ph).filter(|&iy| iy < h),
        Border::Reflect => (padded_row < h + 2 * ph).then(|| reflect(padded_row, ph, h)),
    };
    row.fill(0.0);
    let Some(iy) = source else {
        return;
    };
    let src = &plane[iy * w..][..w];
    let interior = (pw + w).min(row.len());
    row[pw.min(interior)..interior].copy_from_slice(&src[..interior.saturating_sub(pw)]);
    if geo.border == Border::Reflect {
        let border = (0..pw).chain(pw + w..(w + 2 * pw).min(row.len()));
        for j in border {
            row[j] = src[reflect(j, pw, w)];
        }
    }
}

simd_kernel! {
    /// `Aᵀ m A` for every tile of one output channel, `Aᵀ = [[1, 1, 1, 0], [0, 1, −1, −1]]`,
    /// written into the band's output rows `out` (tiles overhanging the output are cut). Whole
    /// tile rows at a time, so the loops vectorise.
    fn transform_outputs(
        products: &[f32],
        channel: usize,
        c_out: usize,
        p: usize,
        tiles_w: usize,
        out_w: usize,
        out: &mut [f32],
    ) {
        let out_rows = out.len() / out_w;
        let mut s = vec![0.0f32; 4 * tiles_w];
        for band_row in 0..p / tiles_w {
            let m = |point: usize| {
                &products[(point * c_out + channel) * p + band_row * tiles_w..][..tiles_w]
            };
            for a in 0..2 {
                let y = 2 * band_row + a;
                if y >= out_rows {
                    break;
                }
                // Aᵀ on the rows (row a of Aᵀ), for each of the 4 columns j.
                for (j, s) in s.chunks_exact_mut(tiles_w).enumerate() {
                    let (m0, m1, m2, m3) = (m(j), m(4 + j), m(8 + j), m(12 + j));
                    if a == 0 {
                        for tx in 0..tiles_w {
                            s[tx] = m0[tx] + m1[tx] + m2[tx];
                        }
                    } else {
                        for tx in 0..tiles_w {
                            s[tx] = m1[tx] - m2[tx] - m3[tx];
                        }
                    }
                }
                let (s0, rest) = s.split_at(tiles_w);
                let (s1, rest) = rest.split_at(tiles_w);
                let (s2, s3) = rest.split_at(tiles_w);
                let row = &mut out[y * out_w..][..out_w];
                let (pairs, last) = row.split_at_mut(out_w / 2 * 2);
                for (tx, pair) in pairs.chunks_exact_mut(2).enumerate() {
                    pair[0] = s0[tx] + s1[tx] + s2[tx];
                    pair[1] = s1[tx] - s2[tx] - s3[tx];
                }
                if let Some(value) = last.first_mut() {
                    let tx = out_w / 2;
                    *value = s0[tx] + s1[tx] + s2[tx];
                }
            }
        }
    }
}
