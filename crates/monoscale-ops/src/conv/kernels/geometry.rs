//! The geometry of one convolution and its work split: output size and validity, the bands
//! of output rows that are the kernels' work items (and their size budgets), the index maps
//! from output to input rows and columns through zero or reflected borders, and the helpers
//! that spread bands over the thread pool.

use rayon::prelude::*;

use crate::window::{inside_outputs, reflect};

/// Largest im2col matrix of one forward band in `f32`s (4 MiB; [`ConvGeometry::forward_bands`]):
/// few large bands pack the weight once per band (docs/performance.md, "Kernel thresholds").
pub(super) const FORWARD_BAND_BUDGET: usize = 1024 * 1024;

/// Target size of one band's im2col buffer in `f32`s (256 KiB) for the backward kernels: a
/// fraction of a current x86 core's L2 cache, leaving room for the panels `gemm` packs
/// (docs/performance.md, "Kernel thresholds").
pub(super) const BAND_BUDGET: usize = 64 * 1024;

/// Output channels up to which bands are streamed ([`ConvGeometry::streams`]).
pub(super) const STREAMED_MAX_OUT: usize = 4;

/// Shape of one convolution: batch, channels, input size, kernel, stride and zero padding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvGeometry {
    /// Images in the batch.
    pub batch: usize,
    /// Input channels.
    pub c_in: usize,
    /// Output channels.
    pub c_out: usize,
    /// Input height and width (pixels).
    pub input: [usize; 2],
    /// Kernel height and width.
    pub kernel: [usize; 2],
    /// Vertical and horizontal stride (≥ 1).
    pub stride: [usize; 2],
    /// Padding added on both sides of each axis.
    pub padding: [usize; 2],
    /// What the padding holds.
    pub border: Border,
}

/// What the padded border of the input holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Border {
    /// Zeros (PyTorch's and burn's convolution padding).
    Zeros,
    /// The input mirrored about its edge row/column, which is not repeated (PyTorch's
    /// `ReflectionPad2d`: index −1 reads index 1). Needs padding < the input side.
    Reflect,
}

impl ConvGeometry {
    /// Output height and width, or `None` when a stride is zero, a side is empty, or the
    /// kernel does not fit the padded input.
    #[inline]
    pub fn output(&self) -> Option<[usize; 2]> {
        let side = |axis: usize| {
            let padded = self.input[axis] + 2 * self.padding[axis];
            let (kernel, stride) = (self.kernel[axis], self.stride[axis]);
            let border_ok = match self.border {
                Border::Zeros => true,
                Border::Reflect => self.padding[axis] < self.input[axis],
            };
            (stride > 0 && kernel > 0 && self.input[axis] > 0 && kernel <= padded && border_ok)
                .then(|| (padded - kernel) / stride + 1)
        };
        Some([side(0)?, side(1)?])
    }

    /// True when every size is non-zero and the output is non-empty.
    #[inline]
    pub fn is_valid(&self) -> bool {
        self.batch > 0 && self.c_in > 0 && self.c_out > 0 && self.output().is_some()
    }

    /// True when bands are computed one im2col row at a time (axpy and dot products) rather
    /// than as an im2col matrix and a matrix product: for a handful of output channels (the
    /// 32 → 1 depth and mask heads) the matrix product is a matrix-vector product that
    /// cannot amortise building and packing a `C_in·k_h·k_w`-row matrix.
    #[inline]
    pub(super) fn streams(&self) -> bool {
        self.c_out <= STREAMED_MAX_OUT
    }

    /// Rows of the im2col matrix: `C_in·k_h·k_w`.
    #[inline]
    pub(super) fn col_rows(&self) -> usize {
        self.c_in * self.kernel[0] * self.kernel[1]
    }

    #[inline]
    pub(super) fn input_len(&self) -> usize {
        self.c_in * self.input[0] * self.input[1]
    }

    #[inline]
    pub(super) fn output_len(&self) -> usize {
        let [h, w] = self.output().unwrap_or([0, 0]);
        self.c_out * h * w
    }

    /// The forward kernel's bands: each image's rows cut into `threads / gcd(batch,
    /// threads)` equal shares, so that the batch's shares split evenly over the threads (one
    /// image per thread for batch 2 on 2 threads; halves for batches 1 and 3), a share cut
    /// further only where its im2col matrix would pass [`FORWARD_BAND_BUDGET`]. Few large
    /// bands pack the weight once per band instead of once per small band (`gemm` re-packs it
    /// on every call), and equal shares keep every thread busy to the end.
    pub(super) fn forward_bands(&self) -> Vec<Band> {
        let [out_h, out_w] = self.output().unwrap_or([0, 0]);
        let by_budget = (FORWARD_BAND_BUDGET / (self.col_rows() * out_w).max(1)).max(1);
        let threads = rayon::current_num_threads().max(1);
        let shares = (threads / gcd(self.batch.max(1), threads)).clamp(1, out_h.max(1));
        let per_share = out_h.div_ceil(shares);
        let rows = per_share.div_ceil(per_share.div_ceil(by_budget));
        split_into_bands(self.batch, out_h, rows)
    }

    /// Output rows per band: as many as fit [`BAND_BUDGET`], and at least `min_rows`.
    pub(super) fn band_rows(&self, min_rows: usize) -> usize {
        let [out_h, out_w] = self.output().unwrap_or([1, 1]);
        let by_budget = BAND_BUDGET / (self.col_rows() * out_w).max(1);
        by_budget.max(min_rows).max(1).min(out_h)
    }

    /// Fewest rows per band for which bands two apart never touch the same input row (the
    /// input gradient's two-phase scatter, which runs on zero borders only): a band of `R`
    /// rows starting at output row `r` reads input rows `r·s − p .. (r + R − 1)·s − p + k`,
    /// and the band two later starts at `(r + 2R)·s − p`, past that end when `R·s ≥ k − s`.
    pub(super) fn scatter_min_rows(&self) -> usize {
        self.kernel[0].div_ceil(self.stride[0])
    }

    /// The input rows (inside the image) that output rows `rows` read.
    #[inline]
    pub(super) fn input_rows_of(&self, rows: std::ops::Range<usize>) -> std::ops::Range<usize> {
        let first = (rows.start * self.stride[0]).saturating_sub(self.padding[0]);
        let end = ((rows.end - 1) * self.stride[0] + self.kernel[0])
            .saturating_sub(self.padding[0])
            .min(self.input[0]);
        first.min(end)..end
    }

    /// Offset of a band's first output value (its first row in output channel 0) in the
    /// `[B, C_out, H_out, W_out]` output.
    #[inline]
    pub(super) fn band_start(&self, band: &Band) -> usize {
        let [_, out_w] = self.output().unwrap_or([0, 0]);
        band.image * self.output_len() + band.rows.start * out_w
    }

    /// The work items, bands of at least `min_rows` output rows of every image.
    pub(super) fn bands(&self, min_rows: usize) -> Vec<Band> {
        let [out_h, _] = self.output().unwrap_or([0, 0]);
        split_into_bands(self.batch, out_h, self.band_rows(min_rows))
    }
}

/// Greatest common divisor (`gcd(a, 0) = a`).
pub(super) fn gcd(a: usize, b: usize) -> usize {
    if b == 0 { a } else { gcd(b, a % b) }
}

/// Bands of `rows_per_band` rows (the last one shorter) covering `rows` rows of each of `batch`
/// images.
pub(super) fn split_into_bands(batch: usize, rows: usize, rows_per_band: usize) -> Vec<Band> {
    let rows_per_band = rows_per_band.max(1);
    (0..batch)
        .flat_map(|image| {
            (0..rows.div_ceil(rows_per_band)).map(move |index| Band {
                image,
                index,
                rows: index * rows_per_band..((index + 1) * rows_per_band).min(rows),
            })
        })
        .collect()
}

/// One band of output rows of one image.
#[derive(Debug, Clone)]
pub(super) struct Band {
    /// The image of the batch.
    pub(super) image: usize,
    /// Position among the image's bands (even and odd bands alternate in the scatter).
    pub(super) index: usize,
    /// Output rows.
    pub(super) rows: std::ops::Range<usize>,
}

/// `(channel, ky, kx)` of im2col row `row`.
#[inline]
pub(super) fn split_col_row(geo: &ConvGeometry, row: usize) -> (usize, usize, usize) {
    let taps = geo.kernel[0] * geo.kernel[1];
    (
        row / taps,
        (row % taps) / geo.kernel[1],
        row % geo.kernel[1],
    )
}

/// The input row that output row `oy` reads through kernel row `ky`; `None` for a zero
/// padding row.
#[inline]
pub(super) fn input_row(geo: &ConvGeometry, oy: usize, ky: usize) -> Option<usize> {
    let padded = oy * geo.stride[0] + ky; // row in the padded input
    match geo.border {
        Border::Zeros => padded
            .checked_sub(geo.padding[0])
            .filter(|&iy| iy < geo.input[0]),
        Border::Reflect => Some(reflect(padded, geo.padding[0], geo.input[0])),
    }
}

/// Input column read by output column `ox` through kernel column `kx`, for a reflected border.
#[inline]
pub(super) fn reflect_column(geo: &ConvGeometry, ox: usize, kx: usize) -> usize {
    reflect(ox * geo.stride[1] + kx, geo.padding[1], geo.input[1])
}

/// The input row that row `padded_row` of the padded input holds: `None` for a zero padding
/// row and past the padded image (which only blocks overhanging the output read).
#[inline]
pub(super) fn padded_source_row(geo: &ConvGeometry, padded_row: usize) -> Option<usize> {
    let (h, ph) = (geo.input[0], geo.padding[0]);
    match geo.border {
        Border::Zeros => padded_row.checked_sub(ph).filter(|&iy| iy < h),
        Border::Reflect => (padded_row < h + 2 * ph).then(|| reflect(padded_row, ph, h)),
    }
}

/// Fills the padding columns of a padded row whose interior (columns `p_w .. p_w + W`, as
/// far as the row reaches) is written: zeros, or the interior mirrored per `geo.border`;
/// zeros past the padded width.
pub(super) fn fill_border_columns(geo: &ConvGeometry, row: &mut [f32]) {
    let (w, pw) = (geo.input[1], geo.padding[1]);
    let interior = (pw + w).min(row.len());
    let start = pw.min(interior);
    match geo.border {
        Border::Zeros => {
            row[..start].fill(0.0);
            row[interior..].fill(0.0);
        }
        Border::Reflect => {
            debug_assert_eq!(interior, pw + w, "a reflected row holds its whole interior");
            let mirrored = interior..(w + 2 * pw).min(row.len());
            for j in (0..start).chain(mirrored.clone()) {
                row[j] = row[pw + reflect(j, pw, w)];
            }
            row[mirrored.end..].fill(0.0);
        }
    }
}

/// The output columns `[first, last)` whose input column through kernel column `kx` lies inside
/// the image (the others read zero padding).
#[inline]
pub(super) fn valid_columns(geo: &ConvGeometry, kx: usize) -> (usize, usize) {
    let [_, out_w] = geo.output().expect("valid geometry");
    inside_outputs(out_w, geo.input[1], geo.stride[1], geo.padding[1], kx)
}

/// Runs `work` on one contiguous chunk of bands per worker thread.
pub(super) fn for_each_band_chunk(bands: Vec<Band>, work: impl Fn(&[Band]) + Sync + Send) {
    map_band_chunks(bands, |chunk| work(chunk));
}

/// Splits `bands` into one contiguous chunk per worker thread (fewer when there are fewer
/// bands) and maps each chunk on the pool.
pub(super) fn map_band_chunks<T: Send>(
    bands: Vec<Band>,
    work: impl Fn(&[Band]) -> T + Sync + Send,
) -> Vec<T> {
    let chunk = bands
        .len()
        .div_ceil(rayon::current_num_threads().max(1))
        .max(1);
    bands.par_chunks(chunk).map(work).collect()
}

/// Element-wise sum of equally long vectors (zeros of `len` when there are none).
pub(super) fn sum_vectors(mut parts: Vec<Vec<f32>>, len: usize) -> Vec<f32> {
    let mut total = parts.pop().unwrap_or_else(|| vec![0.0; len]);
    for part in parts {
        for (t, p) in total.iter_mut().zip(part) {
            *t += p;
        }
    }
    total
}

/// Panics unless `geo` is valid and `got == expected`, naming the operand `what`.
#[inline]
pub(super) fn check_lengths(geo: &ConvGeometry, got: usize, expected: usize, what: &str) {
    assert!(geo.is_valid(), "invalid convolution geometry {geo:?}");
    assert_eq!(got, expected, "{what} length for {geo:?}");
}
