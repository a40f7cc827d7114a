//! Winograd's minimal filtering F(m x m, 3x3) (Lavin & Gray 2016) for 3x3 stride-1
//! convolutions: each m x m output tile comes from an `α x α` input tile (`α = m + 2`)
//! through `Y = Aᵀ [(G g Gᵀ) ⊙ (Bᵀ d B)] A`, so the channel sums become `α²` matrix products
//! of `C_out × C_in` transformed filters by `C_in × tiles` transformed inputs.
//!
//! Two tilings ([`Tiling`]): F(4x4, 3x3) (36 multiplies per 16 outputs instead of 144, 4x
//! fewer) for the forward pass, and F(2x2, 3x3) (16 per 4, 2.25x fewer) for the weight
//! gradient, whose transforms are only additions and halvings. The transforms are exact in
//! real arithmetic; in f32 their cancellations make the result less accurate than the direct
//! sum, F(4x4) more so (its points ±2 scale terms by up to 8; an infinite input also turns
//! whole tiles into NaN where the direct sum gives ±∞ near it only). The tests hold F(2x2) and
//! the small F(4x4) cases within 1e-4 relative of the f64 direct convolution like the other
//! kernels, and F(4x4) on a 576-term channel sum within the worst-case error bound of a
//! direct f32 sum of the same terms.
//!
//! Work is split into bands of tile rows, like the im2col kernels, with the transformed band
//! kept near the size of the L2 cache.

use rayon::prelude::*;

use crate::scratch::Scratch;
use crate::zeros::zeros;

use super::epilogue::Epilogue;
use super::forward::{ConvInput, ImageRows};
use super::gemm::{Mat, SharedMut, matmul};
use super::geometry::{
    Band, ConvGeometry, fill_border_columns, for_each_band_chunk, map_band_chunks,
    padded_source_row, sum_vectors,
};

/// Target size of one band's transformed input in `f32`s (1 MiB).
const TILE_BUDGET: usize = 256 * 1024;

/// Input channels below which the transforms cost more than the products save (the
/// 3-channel stem is 7x7 anyway; the 8-channel egomotion input is 7x7).
const MIN_INPUT_CHANNELS: usize = 16;

/// Output pixels per input channel from which Winograd beats im2col: below it (the deep
/// low-resolution layers) the transformed filters are not amortised over enough tiles
/// (docs/performance.md, "Kernel thresholds").
const PIXELS_PER_INPUT_CHANNEL: usize = 4;

/// True for the convolutions these kernels compute faster than im2col: 3x3, stride 1, at
/// least [`MIN_INPUT_CHANNELS`] inputs, more than a handful of outputs (the heads stream), and
/// at least [`PIXELS_PER_INPUT_CHANNEL`] output pixels per input channel, so the larger
/// transformed filters are amortised over enough tiles.
pub(in crate::conv) fn applies(geo: &ConvGeometry) -> bool {
    let out_pixels = geo.output().map_or(0, |[h, w]| h * w);
    geo.kernel == [3, 3]
        && geo.stride == [1, 1]
        && geo.c_in >= MIN_INPUT_CHANNELS
        && !geo.streams()
        && out_pixels >= PIXELS_PER_INPUT_CHANNEL * geo.c_in
}

/// The input transform of a minimal filtering algorithm F(M x M, 3x3) with input tiles of
/// side `A = M + 2`, as a 1-D transform; the 2-D transform applies it to the rows, then to
/// the columns.
trait InputTransform<const M: usize, const A: usize> {
    /// `Bᵀ d`: one line of `A` input values to the transformed domain.
    fn input(d: [f32; A]) -> [f32; A];
}

/// The filter and output transforms that complete an [`InputTransform`] into a forward
/// convolution.
trait Tiling<const M: usize, const A: usize>: InputTransform<M, A> {
    /// `G g`: one line of 3 filter taps to the transformed domain.
    fn filter(g: [f32; 3]) -> [f32; A];
    /// `Aᵀ m`: one line of `A` products back to `M` outputs.
    fn output(m: [f32; A]) -> [f32; M];
}

/// F(2x2, 3x3)'s input transform, `Bᵀ = [[1, 0, −1, 0], [0, 1, 1, 0], [0, −1, 1, 0],
/// [0, 1, 0, −1]]` (the weight gradient has its own output-side transforms).
struct F2x2;

impl InputTransform<2, 4> for F2x2 {
    #[inline(always)]
    fn input([d0, d1, d2, d3]: [f32; 4]) -> [f32; 4] {
        [d0 - d2, d1 + d2, d2 - d1, d1 - d3]
    }
}

/// F(4x4, 3x3) on the points 0, ±1, ±2 and ∞:
/// `Bᵀ = [[4, 0, −5, 0, 1, 0], [0, −4, −4, 1, 1, 0], [0, 4, −4, −1, 1, 0],
/// [0, −2, −1, 2, 1, 0], [0, 2, −1, −2, 1, 0], [0, 4, 0, −5, 0, 1]]`,
/// `G = [[¼, 0, 0], [−⅙, −⅙, −⅙], [−⅙, ⅙, −⅙], [1/24, 1/12, ⅙], [1/24, −1/12, ⅙], [0, 0, 1]]`,
/// `Aᵀ = [[1, 1, 1, 1, 1, 0], [0, 1, −1, 2, −2, 0], [0, 1, 1, 4, 4, 0], [0, 1, −1, 8, −8, 1]]`,
/// each evaluated through shared sums and differences.
struct F4x4;

impl InputTransform<4, 6> for F4x4 {
    #[inline(always)]
    fn input([d0, d1, d2, d3, d4, d5]: [f32; 6]) -> [f32; 6] {
        let (a, b) = (d4 - 4.0 * d2, d3 - 4.0 * d1);
        let (c, e) = (d4 - d2, 2.0 * (d3 - d1));
        [
            4.0 * d0 - 5.0 * d2 + d4,
            a + b,
            a - b,
            c + e,
            c - e,
            4.0 * d1 - 5.0 * d3 + d5,
        ]
    }
}

impl Tiling<4, 6> for F4x4 {
    #[inline(always)]
    fn filter([g0, g1, g2]: [f32; 3]) -> [f32; 6] {
        let (even, odd) = (g0 + g2, g1);
        let (quarter, half) = (0.25 * g0 + g2, 0.5 * g1);
        [
            0.25 * g0,
            -(even + odd) / 6.0,
            -(even - odd) / 6.0,
            (quarter + half) / 6.0,
            (quarter - half) / 6.0,
            g2,
        ]
    }

    #[inline(always)]
    fn output([m0, m1, m2, m3, m4, m5]: [f32; 6]) -> [f32; 4] {
        let (s1, d1) = (m1 + m2, m1 - m2);
        let (s2, d2) = (m3 + m4, m3 - m4);
        [
            m0 + s1 + s2,
            d1 + 2.0 * d2,
            s1 + 4.0 * s2,
            d1 + 8.0 * d2 + m5,
        ]
    }
}

/// The forward convolution (same contract as `conv2d_forward`, the input as `x` gives it)
/// through F(4x4, 3x3).
pub(super) fn forward(
    geo: &ConvGeometry,
    x: ConvInput,
    weight: &[f32],
    epilogue: &Epilogue,
) -> Vec<f32> {
    forward_tiled::<4, 6, F4x4>(geo, x, weight, epilogue)
}

/// [`forward`] through any [`Tiling`].
fn forward_tiled<const M: usize, const A: usize, T: Tiling<M, A>>(
    geo: &ConvGeometry,
    x: ConvInput,
    weight: &[f32],
    epilogue: &Epilogue,
) -> Vec<f32> {
    let points = A * A;
    let [out_h, out_w] = geo.output().expect("valid geometry");
    let tiles = [out_h.div_ceil(M), out_w.div_ceil(M)];
    let filters = transform_filters::<M, A, T>(geo, weight); // [A²][C_out][C_in]
    let bands = tile_bands(geo, tiles, points);
    let plane = out_h * out_w;
    let mut out = zeros(geo.batch * geo.output_len());
    let out_ptr = SharedMut(out.as_mut_ptr());
    for_each_band_chunk(bands, |bands| {
        let (mut inputs, mut products, mut scratch) =
            (Scratch::take(), Scratch::take(), Scratch::take());
        for band in bands {
            let p = band.rows.len() * tiles[1];
            let image = x.image(geo, band.image);
            let inputs = inputs.slice(points * geo.c_in * p);
            let rows = band.rows.clone();
            transform_inputs::<M, A, T>(geo, image, rows, tiles[1], inputs, &mut scratch);
            let products = products.slice(points * geo.c_out * p);
            for point in 0..points {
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
            let first_row = M * band.rows.start;
            let end_row = (M * band.rows.end).min(out_h);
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
                let grid = TileGrid {
                    c_out: geo.c_out,
                    p,
                    tiles_w: tiles[1],
                };
                transform_outputs::<M, A, T>(
                    products,
                    channel,
                    grid,
                    out_w,
                    out_rows,
                    &mut scratch,
                );
                epilogue.apply(out_rows, channel, start);
            }
        }
    });
    out
}

/// Bands of tile rows (`Band::rows` counts tile rows) whose transformed input (`points`
/// values per tile and channel) stays within [`TILE_BUDGET`], cut so that the threads get
/// equal numbers of tile rows: each image's rows are first shared out among
/// `⌈threads / batch⌉` threads (at most one share per row), then every share is cut into the
/// same number of bands, so the thread pool's equal chunks of bands are equal shares. Cutting
/// by the budget alone can leave a thread idle for a third of the layer (6 tile rows in bands
/// of 2 on 2 threads: F(4x4) on 128 channels at 24x80).
fn tile_bands(geo: &ConvGeometry, tiles: [usize; 2], points: usize) -> Vec<Band> {
    let rows = tiles[0];
    let budget_rows = (TILE_BUDGET / (points * geo.c_in * tiles[1]).max(1)).max(1);
    let shares = rayon::current_num_threads()
        .div_ceil(geo.batch.max(1))
        .clamp(1, rows.max(1));
    let bands_per_share = rows.div_ceil(shares).div_ceil(budget_rows);
    let mut bands = Vec::new();
    for image in 0..geo.batch {
        let image_bands = even_split(0..rows, shares)
            .flat_map(|share| even_split(share, bands_per_share))
            .filter(|rows| !rows.is_empty());
        for (index, rows) in image_bands.enumerate() {
            bands.push(Band { image, index, rows });
        }
    }
    bands
}

/// `range` cut into `parts` consecutive ranges whose lengths differ by at most one.
fn even_split(
    range: std::ops::Range<usize>,
    parts: usize,
) -> impl Iterator<Item = std::ops::Range<usize>> {
    let (len, parts) = (range.len(), parts.max(1));
    (0..parts).map(move |i| range.start + i * len / parts..range.start + (i + 1) * len / parts)
}

/// Points of F(2x2, 3x3)'s transformed tile, for the weight gradient.
const POINTS: usize = 16;

/// The weight gradient (same contract as `conv2d_weight_grad`) through F(2x2, 3x3).
/// With `y = Aᵀ[(G g Gᵀ) ⊙ (Bᵀ d B)]A` per tile, the gradient of `⟨δy, y⟩` with respect to a
/// filter `g` is `Gᵀ [(A δy Aᵀ) ⊙ (Bᵀ d B)] G`; summed over tiles, the sum stays inside:
/// 16 matrix products `Σ_tiles (A δy Aᵀ)_ξ[o] · (Bᵀ d B)_ξ[c]` accumulated per thread, then
/// one `Gᵀ · G` per filter at the end.
pub(super) fn weight_grad(geo: &ConvGeometry, x: &[f32], grad_out: &[f32]) -> Vec<f32> {
    let [out_h, out_w] = geo.output().expect("valid geometry");
    let tiles = [out_h.div_ceil(2), out_w.div_ceil(2)];
    let grad_len = geo.output_len();
    let (c_out, c_in) = (geo.c_out, geo.c_in);
    let partials = map_band_chunks(tile_bands(geo, tiles, POINTS), |bands| {
        let mut sums = vec![0.0f32; POINTS * c_out * c_in];
        let (mut inputs, mut grads, mut rows) = (Scratch::take(), Scratch::take(), Scratch::take());
        for band in bands {
            let p = band.rows.len() * tiles[1];
            let image = ConvInput::Plain(x).image(geo, band.image);
            let inputs = inputs.slice(POINTS * c_in * p);
            transform_inputs::<2, 4, F2x2>(
                geo,
                image,
                band.rows.clone(),
                tiles[1],
                inputs,
                &mut rows,
            );
            let grad = &grad_out[band.image * grad_len..][..grad_len];
            let grads = grads.slice(POINTS * c_out * p);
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

/// `G g Gᵀ` for every filter, laid out as `A²` matrices `[C_out × C_in]` (point `ξ = A·i + j`
/// first). Output channels are spread over the thread pool; at inference this runs on every
/// call, and at 128 channels a single-threaded scalar version took a third of an F(4x4)
/// layer's time.
fn transform_filters<const M: usize, const A: usize, T: Tiling<M, A>>(
    geo: &ConvGeometry,
    weight: &[f32],
) -> Vec<f32> {
    let (c_out, c_in) = (geo.c_out, geo.c_in);
    let mut filters = zeros(A * A * c_out * c_in);
    let filters_ptr = SharedMut(filters.as_mut_ptr());
    weight
        .par_chunks(9 * c_in)
        .enumerate()
        .for_each_init(Scratch::take, |scratch, (o, taps)| {
            let transformed = scratch.slice((A * A + 9) * c_in);
            let (transformed, by_tap) = transformed.split_at_mut(A * A * c_in);
            transform_filters_of::<M, A, T>(taps, by_tap, transformed);
            for (point, values) in transformed.chunks_exact(c_in).enumerate() {
                // SAFETY: row `o` of each point's `C_out × C_in` matrix is written by this
                // output channel only.
                let row = unsafe {
                    std::slice::from_raw_parts_mut(
                        filters_ptr.get().add((point * c_out + o) * c_in),
                        c_in,
                    )
                };
                row.copy_from_slice(values);
            }
        });
    filters
}

simd_kernel! {
    /// `G g Gᵀ` for the `C_in` filters of one output channel (`taps`, `[C_in][3][3]`) into
    /// `out[ξ][c]`, vectorised across the input channels: the taps are first regrouped by tap
    /// into `by_tap[9][C_in]`.
    fn transform_filters_of<const M: usize, const A: usize, T: Tiling<M, A>>(
        taps: &[f32],
        by_tap: &mut [f32],
        out: &mut [f32],
    ) {
        let c_in = taps.len() / 9;
        for (c, g) in taps.chunks_exact(9).enumerate() {
            for (k, value) in g.iter().enumerate() {
                by_tap[k * c_in + c] = *value;
            }
        }
        let tap = |k: usize| &by_tap[k * c_in..][..c_in];
        let g: [&[f32]; 9] = std::array::from_fn(tap);
        for c in 0..c_in {
            // G·g (A x 3): G applied to each column of the filter, then to each row of that.
            let columns: [[f32; A]; 3] =
                std::array::from_fn(|col| T::filter([g[col][c], g[3 + col][c], g[6 + col][c]]));
            for row in 0..A {
                let u = T::filter([columns[0][row], columns[1][row], columns[2][row]]);
                for (col, value) in u.into_iter().enumerate() {
                    out[(A * row + col) * c_in + c] = value;
                }
            }
        }
    }
}

simd_kernel! {
    /// `Bᵀ d B` for every `A x A` input tile of tile rows `tile_rows` (tile `(ty, tx)` reads
    /// padded rows and columns from `M·ty` and `M·tx`) and every channel, into
    /// `inputs[ξ][c][p]` (`p` = tile index in the band). Written as whole-row vector
    /// operations (`Bᵀ` combines the `A` padded input rows column by column, `B` then combines
    /// each tile's `A` columns) so the loops vectorise. `scratch` is scratch space.
    fn transform_inputs<const M: usize, const A: usize, T: InputTransform<M, A>>(
        geo: &ConvGeometry,
        image: ImageRows,
        tile_rows: std::ops::Range<usize>,
        tiles_w: usize,
        inputs: &mut [f32],
        scratch: &mut Scratch,
    ) {
        let p = tile_rows.len() * tiles_w;
        let point_len = geo.c_in * p;
        // Padded columns the band's tiles read (M·tiles_w + 2), rounded up to whole phases.
        let phase_len = tiles_w + 1;
        let span = M * phase_len;
        let scratch = scratch.slice(2 * A * span + span);
        let (d, rest) = scratch.split_at_mut(A * span);
        let (t, phases) = rest.split_at_mut(A * span);
        for (band_row, ty) in tile_rows.enumerate() {
            for channel in 0..geo.c_in {
                for (r, row) in d.chunks_exact_mut(span).enumerate() {
                    padded_row(geo, &image, channel, M * ty + r, row);
                }
                for col in 0..span {
                    let line = T::input(std::array::from_fn(|r| d[r * span + col]));
                    for (i, value) in line.into_iter().enumerate() {
                        t[i * span + col] = value;
                    }
                }
                let first_tile = channel * p + band_row * tiles_w;
                for (i, t) in t.chunks_exact(span).enumerate() {
                    // Row i's columns split into their M phases (phase q: columns q, q + M,
                    // …), so that tile tx's A columns are phase c % M at tx + c / M: reads
                    // contiguous across tiles instead of overlapping strided windows.
                    for (tx, columns) in t.chunks_exact(M).enumerate() {
                        for (q, value) in columns.iter().enumerate() {
                            phases[q * phase_len + tx] = *value;
                        }
                    }
                    let phase: [&[f32]; M] =
                        std::array::from_fn(|q| &phases[q * phase_len..][..phase_len]);
                    // The A points of row i as exact-length slices, so that the loop below
                    // has no bounds checks left and vectorises.
                    let points = &mut inputs[A * i * point_len..][..A * point_len];
                    let mut points = points.chunks_exact_mut(point_len);
                    let mut next = || &mut points.next().expect("A points")[first_tile..][..tiles_w];
                    let mut dst: [&mut [f32]; A] = std::array::from_fn(|_| next());
                    for tx in 0..tiles_w {
                        let line = T::input(std::array::from_fn(|c| phase[c % M][tx + c / M]));
                        for (dst, value) in dst.iter_mut().zip(line) {
                            dst[tx] = value;
                        }
                    }
                }
            }
        }
    }
}

/// Where one band's products lie: `products[ξ][o][p]`, `p` tiles in rows of `tiles_w`.
#[derive(Debug, Clone, Copy)]
struct TileGrid {
    c_out: usize,
    p: usize,
    tiles_w: usize,
}

simd_kernel! {
    /// `Aᵀ m A` for every tile of output channel `channel`, written into the band's output rows
    /// `out` (tiles overhanging the output are cut). Whole tile rows at a time (`Aᵀ` combines
    /// the `A` product rows, `A` then each tile's `A` columns) so the loops vectorise.
    fn transform_outputs<const M: usize, const A: usize, T: Tiling<M, A>>(
        products: &[f32],
        channel: usize,
        grid: TileGrid,
        out_w: usize,
        out: &mut [f32],
        scratch: &mut Scratch,
    ) {
        let TileGrid { c_out, p, tiles_w } = grid;
        let out_rows = out.len() / out_w;
        let s = scratch.slice(M * A * tiles_w); // s[a][j][tx]
        for band_row in 0..p / tiles_w {
            let m = |point: usize| {
                &products[(point * c_out + channel) * p + band_row * tiles_w..][..tiles_w]
            };
            for j in 0..A {
                let columns: [&[f32]; A] = std::array::from_fn(|i| m(A * i + j));
                // Rows (a, j) of s for a in 0..M as exact-length slices (no bounds checks in
                // the loop, so it vectorises).
                let mut rows = s.chunks_exact_mut(tiles_w).skip(j).step_by(A);
                let mut dst: [&mut [f32]; M] = std::array::from_fn(|_| rows.next().expect("M rows"));
                for tx in 0..tiles_w {
                    let line = T::output(std::array::from_fn(|i| columns[i][tx]));
                    for (dst, value) in dst.iter_mut().zip(line) {
                        dst[tx] = value;
                    }
                }
            }
            for a in 0..M {
                let y = M * band_row + a;
                if y >= out_rows {
                    break;
                }
                let s = &s[a * A * tiles_w..][..A * tiles_w];
                let columns: [&[f32]; A] = std::array::from_fn(|j| &s[j * tiles_w..][..tiles_w]);
                let tile_line = |tx: usize| T::output(std::array::from_fn(|j| columns[j][tx]));
                let row = &mut out[y * out_w..][..out_w];
                let (whole, cut) = row.split_at_mut(out_w / M * M);
                for (pixels, tx) in whole.chunks_exact_mut(M).zip(0..tiles_w) {
                    pixels.copy_from_slice(&tile_line(tx));
                }
                if !cut.is_empty() {
                    cut.copy_from_slice(&tile_line(out_w / M)[..cut.len()]);
                }
            }
        }
    }
}

/// Row `padded_row` of channel `channel`'s padded input plane (zeros or mirror per
/// `geo.border`; zeros past the padded image, which only tiles overhanging an odd output size
/// read). Only the columns around the interior are cleared or mirrored: the row is rewritten
/// on every call, and clearing all of it first cost as much as the copy.
fn padded_row(
    geo: &ConvGeometry,
    image: &ImageRows,
    channel: usize,
    padded_row: usize,
    row: &mut [f32],
) {
    let Some(iy) = padded_source_row(geo, padded_row) else {
        row.fill(0.0);
        return;
    };
    let (w, pw) = (geo.input[1], geo.padding[1]);
    let interior = (pw + w).min(row.len());
    let start = pw.min(interior);
    image.write_row(geo, channel, iy, &mut row[start..interior]);
    fill_border_columns(geo, row);
}
