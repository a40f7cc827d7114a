//! Direct forward convolution for layers whose im2col matrix costs more to build than its
//! product takes: few output channels per input value. im2col writes `k_h·k_w` copies of
//! every input value for a product that does only `C_out` multiplies with each; here the
//! band's input rows are padded and split into stride phases once, and register blocks of
//! output channels × output pixels accumulate over all `C_in·k_h·k_w` taps, each tap one
//! contiguous load per vector of pixels and one fused multiply-add per channel and vector.
//!
//! The register blocks exist in AVX-512 (16 pixels per vector, 32 registers) and AVX2 + FMA
//! (8 pixels, 16 registers), [`DirectIsa`]. Two blockings of `C` channels × `V` vectors each:
//! a wide one for the 5x5/7x7 and stride-2 layers with 8–64 outputs (the egomotion net's
//! 8 → 16, 16 → 32 and 32 → 64 layers, the 3 → 64 stem): 8 channels × 32 pixels in
//! AVX-512, 4 channels × 16 pixels in AVX2 (8 accumulators, 2 pixel vectors and a broadcast
//! weight in the 16 registers; 4 × 24 needed a 17th and spilled an accumulator every tap);
//! and a long one for the 32 → 1 heads, one output channel at a time × 8 vectors.

use super::epilogue::Epilogue;
use super::gemm::SharedMut;
use super::geometry::{
    Band, ConvGeometry, fill_border_columns, for_each_band_chunk, gcd, padded_source_row,
    split_into_bands,
};
use crate::scratch::Scratch;
use crate::simd::{avx2_fma_on_cpu, avx512_in_use};

/// The vector instruction sets the direct kernel has register blocks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(in crate::conv) enum DirectIsa {
    /// AVX-512F: 16 pixels per vector, 32 registers. Only in builds with the `avx512`
    /// feature (the default).
    Avx512,
    /// AVX2 + FMA: 8 pixels per vector, 16 registers.
    Avx2,
}

impl DirectIsa {
    /// The widest one the CPU has and the build allows (the same choice as
    /// `crate::instruction_set`); `None` where neither is there (the other kernels take these
    /// layers).
    pub(in crate::conv) fn detected() -> Option<Self> {
        if avx512_in_use() {
            Some(Self::Avx512)
        } else if avx2_fma_on_cpu() {
            Some(Self::Avx2)
        } else {
            None
        }
    }

    /// Whether this CPU runs the instruction set, whatever the build's features.
    fn on_cpu(self) -> bool {
        match self {
            Self::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            Self::Avx2 => avx2_fma_on_cpu(),
        }
    }

    /// Every one this CPU runs, widest first, whatever the build's features (the tests
    /// check each against the reference convolution).
    #[cfg(test)]
    pub(in crate::conv) fn available() -> Vec<Self> {
        [Self::Avx512, Self::Avx2]
            .into_iter()
            .filter(|isa| isa.on_cpu())
            .collect()
    }
}

/// The wide blockings (output channels, pixel vectors) for layers with 8–64 output
/// channels: 16 of AVX-512's 32 registers hold accumulators, 8 of AVX2's 16.
const WIDE_AVX512: [usize; 2] = [8, 2];
const WIDE_AVX2: [usize; 2] = [4, 2];

/// The long blocking: one output channel × 8 vectors (8 accumulators along one row), for
/// the heads' few output channels, in either instruction set.
const LONG: [usize; 2] = [1, 8];

/// Fewest output channels for the wide blockings (below, the long one takes the layer).
const MIN_WIDE_CHANNELS: usize = 8;

/// Target size of one band's padded, phase-split input rows in `f32`s (1 MiB).
const ROWS_BUDGET: usize = 256 * 1024;

/// Most output channels for which the direct kernel beats im2col + a matrix product: above
/// this the product amortises the im2col copies, and the layers have fewer output rows than
/// the threads want (docs/performance.md, "Kernel thresholds").
const MAX_OUT_CHANNELS: usize = 64;

/// Fewest taps per output value (`k_h·k_w`) for the wide blockings at stride 1: with 3x3
/// the im2col copies are cheap next to the product (and Winograd takes the 3x3 layers).
const MIN_TAPS: usize = 25;

/// Most output channels that take the [`LONG`] blocking (the 32 → 1 heads).
const MAX_LONG_CHANNELS: usize = 4;

/// True for the convolutions the direct kernel computes faster than the other kernels, on
/// CPUs with AVX-512F or AVX2 + FMA ([`DirectIsa::detected`]): large kernels (5x5 and up)
/// or stride 2 with 8–64 outputs, and any kernel with at most [`MAX_LONG_CHANNELS`] outputs.
/// (The thresholds were measured with AVX-512, docs/performance.md "Kernel thresholds".)
pub(in crate::conv) fn applies(geo: &ConvGeometry) -> bool {
    let wide = (geo.kernel[0] * geo.kernel[1] >= MIN_TAPS || geo.stride == [2, 2])
        && (MIN_WIDE_CHANNELS..=MAX_OUT_CHANNELS).contains(&geo.c_out);
    DirectIsa::detected().is_some()
        && geo.output().is_some()
        && (wide || geo.c_out <= MAX_LONG_CHANNELS)
}

/// The forward convolution (same contract as `conv2d_forward`) in the detected
/// instruction set; only called where [`applies`] holds.
pub(super) fn forward(
    geo: &ConvGeometry,
    x: &[f32],
    weight: &[f32],
    epilogue: &Epilogue,
) -> Vec<f32> {
    let isa = DirectIsa::detected().expect("the direct kernel applies only with AVX-512 or AVX2");
    forward_in(isa, geo, x, weight, epilogue)
}

/// [`forward`] in a given instruction set, which the CPU must have.
pub(in crate::conv) fn forward_in(
    isa: DirectIsa,
    geo: &ConvGeometry,
    x: &[f32],
    weight: &[f32],
    epilogue: &Epilogue,
) -> Vec<f32> {
    assert!(isa.on_cpu(), "the CPU has no {isa:?}");
    let long = geo.c_out <= MAX_LONG_CHANNELS;
    match (isa, long) {
        (_, true) => forward_blocked::<{ LONG[0] }, { LONG[1] }>(isa, geo, x, weight, epilogue),
        (DirectIsa::Avx512, false) => {
            forward_blocked::<{ WIDE_AVX512[0] }, { WIDE_AVX512[1] }>(isa, geo, x, weight, epilogue)
        }
        (DirectIsa::Avx2, false) => {
            forward_blocked::<{ WIDE_AVX2[0] }, { WIDE_AVX2[1] }>(isa, geo, x, weight, epilogue)
        }
    }
}

/// Pixels per vector register.
const fn lanes(isa: DirectIsa) -> usize {
    match isa {
        DirectIsa::Avx512 => 16,
        DirectIsa::Avx2 => 8,
    }
}

/// Where a band's padded input rows lie in its buffer: `[C_in][row][phase][phase_len]`,
/// rows counted in the padded input from `first_row`.
#[derive(Debug, Clone, Copy)]
struct RowLayout {
    first_row: usize,
    rows: usize,
    phase_len: usize,
    stride: usize,
}

impl RowLayout {
    /// The padded rows output rows `rows` read, each split into `stride` phases long enough
    /// for the last pixel block's widest tap.
    fn of(geo: &ConvGeometry, rows: &std::ops::Range<usize>, pixels: usize) -> Self {
        let [_, out_w] = geo.output().expect("valid geometry");
        let [sy, sx] = geo.stride;
        let first_row = rows.start * sy;
        let end_row = (rows.end - 1) * sy + geo.kernel[0];
        Self {
            first_row,
            rows: end_row - first_row,
            phase_len: out_w.next_multiple_of(pixels) + (geo.kernel[1] - 1) / sx,
            stride: sx,
        }
    }

    fn row_len(&self) -> usize {
        self.stride * self.phase_len
    }

    fn len(&self, c_in: usize) -> usize {
        c_in * self.rows * self.row_len()
    }

    /// Start of padded row `row` (absolute) of channel `channel`.
    fn row_start(&self, channel: usize, row: usize) -> usize {
        (channel * self.rows + row - self.first_row) * self.row_len()
    }
}

/// Output rows per band when each padded input row holds `row_len` values: the band's padded
/// rows within [`ROWS_BUDGET`], at least two bands per thread, and a number of bands the
/// threads' chunks (`for_each_band_chunk`) share equally: with 5 bands of 21 rows for 2
/// threads, one thread had 63 of the egomotion net's 96 rows and the layer ran 1.35x faster
/// on 2 threads than on 1.
fn band_rows(geo: &ConvGeometry, row_len: usize) -> usize {
    let [out_h, _] = geo.output().expect("valid geometry");
    let per_input_row = geo.c_in * row_len;
    let budget_rows = (ROWS_BUDGET / per_input_row.max(1)).saturating_sub(geo.kernel[0]);
    let by_budget = (budget_rows / geo.stride[0].max(1)).max(1);
    let threads = rayon::current_num_threads().max(1);
    let batch = geo.batch.max(1);
    let at_least = out_h.div_ceil(by_budget).max((2 * threads).div_ceil(batch));
    // Per image, a multiple of the threads over what the batch already spreads.
    let step = threads / gcd(threads, batch);
    let bands = at_least.next_multiple_of(step).min(out_h.max(1));
    out_h.div_ceil(bands).max(1)
}

/// [`forward`] with register blocks of `C` channels × `V` vectors of pixels.
fn forward_blocked<const C: usize, const V: usize>(
    isa: DirectIsa,
    geo: &ConvGeometry,
    x: &[f32],
    weight: &[f32],
    epilogue: &Epilogue,
) -> Vec<f32> {
    let [out_h, _] = geo.output().expect("valid geometry");
    let packed = pack_weights(geo, weight, C);
    let len = geo.batch * geo.output_len();
    let mut out = Vec::with_capacity(len);
    let out_ptr = SharedMut(out.as_mut_ptr());
    let input_len = geo.input_len();
    let pixels = lanes(isa) * V;
    let row_len = RowLayout::of(geo, &(0..1), pixels).row_len();
    let bands = split_into_bands(geo.batch, out_h, band_rows(geo, row_len));
    for_each_band_chunk(bands, |bands| {
        let mut rows = Scratch::take();
        for band in bands {
            let layout = RowLayout::of(geo, &band.rows, pixels);
            let padded = rows.slice(layout.len(geo.c_in));
            let image = &x[band.image * input_len..][..input_len];
            pad_rows(geo, image, layout, padded);
            let target = BandTarget {
                out: out_ptr,
                epilogue,
            };
            accumulate_band::<C, V>(isa, geo, band, layout, padded, &packed, target);
        }
    });
    // SAFETY: the bands cover every output row of every image, and each band wrote all
    // channels and columns of its rows (`accumulate_band`).
    unsafe { out.set_len(len) };
    out
}

/// Where a band's finished register blocks go: through the epilogue into the output, which
/// is written here for the first time (no zero fill first).
#[derive(Clone, Copy)]
struct BandTarget<'a> {
    out: SharedMut,
    epilogue: &'a Epilogue<'a>,
}

impl BandTarget<'_> {
    /// Writes one output row of a channel block: `sums` holds one row of `row_len` values
    /// (the row's width or more) per output channel from `first_channel`, as many as the
    /// block and `C_out` allow, for output row `oy` of image `image`. Each row goes through the
    /// epilogue and into the output.
    fn write_rows(
        &self,
        geo: &ConvGeometry,
        [image, oy]: [usize; 2],
        first_channel: usize,
        row_len: usize,
        sums: &mut [f32],
    ) {
        let [out_h, out_w] = geo.output().expect("valid geometry");
        let plane = out_h * out_w;
        for (sums, channel) in sums.chunks_exact_mut(row_len).zip(first_channel..geo.c_out) {
            let start = (image * geo.c_out + channel) * plane + oy * out_w;
            let values = &mut sums[..out_w];
            self.epilogue.apply(values, channel, start);
            // SAFETY: `start .. start + out_w` is row `oy` of channel `channel` of the output,
            // written by this band only.
            unsafe {
                let dst = self.out.get().add(start);
                std::ptr::copy_nonoverlapping(values.as_ptr(), dst, out_w);
            }
        }
    }
}

/// The weight as `[block][C_in][k_h][k_w][channels]` (channels past `C_out` zero), so that
/// each tap's `channels` weights are one contiguous load.
fn pack_weights(geo: &ConvGeometry, weight: &[f32], channels: usize) -> Vec<f32> {
    let taps = geo.col_rows();
    let blocks = geo.c_out.div_ceil(channels);
    let mut packed = vec![0.0f32; blocks * taps * channels];
    for (o, filter) in weight.chunks_exact(taps).enumerate() {
        let (block, lane) = (o / channels, o % channels);
        for (tap, value) in filter.iter().enumerate() {
            packed[(block * taps + tap) * channels + lane] = *value;
        }
    }
    packed
}

/// Fills `padded` with the band's padded input rows, split into phases: padded column `j`
/// of a row goes to phase `j % s`, index `j / s`. Past the padded image (only pixel blocks
/// overhanging the output read there) the values are zero.
fn pad_rows(geo: &ConvGeometry, image: &[f32], layout: RowLayout, padded: &mut [f32]) {
    let [h, w] = geo.input;
    let mut line = vec![0.0f32; layout.row_len()];
    for channel in 0..geo.c_in {
        let plane = &image[channel * h * w..][..h * w];
        for row in layout.first_row..layout.first_row + layout.rows {
            let dst = &mut padded[layout.row_start(channel, row)..][..layout.row_len()];
            let Some(iy) = padded_source_row(geo, row) else {
                dst.fill(0.0);
                continue;
            };
            let src = &plane[iy * w..][..w];
            if layout.stride == 1 {
                pad_line(geo, src, dst);
            } else {
                pad_line(geo, src, &mut line);
                split_into_phases(&line, layout.stride, dst);
            }
        }
    }
}

/// One input row with its column padding (zeros or mirrored per `geo.border`) and zeros
/// after, into `line`.
fn pad_line(geo: &ConvGeometry, src: &[f32], line: &mut [f32]) {
    let pw = geo.padding[1];
    let interior = (pw + src.len()).min(line.len());
    let start = pw.min(interior);
    line[start..interior].copy_from_slice(&src[..interior - start]);
    fill_border_columns(geo, line);
}

/// `line` split into `stride` phases of `dst.len() / stride` values (phase `q` holds
/// columns `q, q + stride, …`).
fn split_into_phases(line: &[f32], stride: usize, dst: &mut [f32]) {
    let phase_len = dst.len() / stride;
    if stride == 2 {
        let (even, odd) = dst.split_at_mut(phase_len);
        for ((e, o), pair) in even.iter_mut().zip(odd).zip(line.chunks_exact(2)) {
            *e = pair[0];
            *o = pair[1];
        }
        return;
    }
    for (q, phase) in dst.chunks_exact_mut(phase_len).enumerate() {
        for (t, value) in phase.iter_mut().enumerate() {
            *value = line[q + t * stride];
        }
    }
}

/// The channel sums of one band, one register block (`C` × `16·V`) at a time, each put
/// through the epilogue while in cache and written to the band's output rows (all channels,
/// all columns).
fn accumulate_band<const C: usize, const V: usize>(
    isa: DirectIsa,
    geo: &ConvGeometry,
    band: &Band,
    layout: RowLayout,
    padded: &[f32],
    packed: &[f32],
    target: BandTarget,
) {
    let [_, out_w] = geo.output().expect("valid geometry");
    let (taps, pixels) = (geo.col_rows(), lanes(isa) * V);
    let offsets = tap_offsets(geo, layout);
    // Every read stays inside `padded`: the last row's widest tap of the last pixel block.
    let last_row = (band.rows.end - 1) * geo.stride[0] - layout.first_row;
    let last_read = last_row * layout.row_len() + (out_w - 1) / pixels * pixels;
    let widest = offsets.iter().max().copied().unwrap_or(0);
    assert!(
        last_read + widest + pixels <= padded.len(),
        "direct conv reads past its rows"
    );
    // One output row of the block's `C` channels, each `row_stride` long (whole pixel
    // blocks), put through the epilogue once per channel and row.
    let row_stride = out_w.next_multiple_of(pixels);
    let mut sums = vec![0.0f32; C * row_stride];
    for oy in band.rows.clone() {
        let row = (oy * geo.stride[0] - layout.first_row) * layout.row_len();
        for block in 0..geo.c_out.div_ceil(C) {
            let weights = &packed[block * taps * C..][..taps * C];
            for x0 in (0..out_w).step_by(pixels) {
                let src = &padded[row + x0..];
                let dst = &mut sums[x0..];
                // SAFETY: the CPU has `isa` (`forward_in`), the reads stay inside `padded`
                // (asserted above), `weights` holds `C` values per offset, and `dst` holds `C`
                // rows of `row_stride` from `x0`, of which `lanes·V` are written.
                unsafe {
                    match isa {
                        DirectIsa::Avx512 => {
                            avx512::block_sums::<C, V>(src, &offsets, weights, dst, row_stride)
                        }
                        DirectIsa::Avx2 => {
                            avx2::block_sums::<C, V>(src, &offsets, weights, dst, row_stride)
                        }
                    }
                }
            }
            target.write_rows(geo, [band.image, oy], block * C, row_stride, &mut sums);
        }
    }
}

/// Where each tap `(c, ky, kx)` of an output pixel reads in a band's padded rows, relative
/// to the pixel's first row and column: the same for every pixel of the band.
fn tap_offsets(geo: &ConvGeometry, layout: RowLayout) -> Vec<usize> {
    let [kh, kw] = geo.kernel;
    let sx = layout.stride;
    let mut offsets = Vec::with_capacity(geo.col_rows());
    for channel in 0..geo.c_in {
        for ky in 0..kh {
            let row = (channel * layout.rows + ky) * layout.row_len();
            offsets.extend((0..kw).map(|kx| row + (kx % sx) * layout.phase_len + kx / sx));
        }
    }
    offsets
}

/// One register block's sums in one instruction set's intrinsics, as a module of that name
/// (the compilers' vectorisers turn the portable loop nest into gathers across taps instead
/// of keeping the accumulators in registers).
macro_rules! register_block {
    ($module:ident, $features:literal, $lanes:literal, $vector:ident,
     $zero:ident, $load:ident, $broadcast:ident, $fmadd:ident, $store:ident) => {
        mod $module {
            use std::arch::x86_64::{$broadcast, $fmadd, $load, $store, $vector, $zero};

            #[doc = concat!("`sums[o·row_stride + x] = Σ_t w[t][o] · padded[offsets[t] + x]` for ",
                        "the `C` channels `o` and `", stringify!($lanes), "·V` pixels `x` of one ",
                        "block.")]
            ///
            /// # Safety
            #[doc = concat!("The CPU has ", $features, "; `offsets[t] + ", stringify!($lanes),
                        "·V ≤ padded.len()` for every `t`; `weights` holds `C` values per offset; ",
                        "`sums` holds `(C − 1)·row_stride + ", stringify!($lanes), "·V` values.")]
            #[target_feature(enable = $features)]
            pub(super) unsafe fn block_sums<const C: usize, const V: usize>(
                padded: &[f32],
                offsets: &[usize],
                weights: &[f32],
                sums: &mut [f32],
                row_stride: usize,
            ) {
                const LANES: usize = $lanes;
                debug_assert!(weights.len() >= offsets.len() * C);
                debug_assert!(sums.len() >= (C - 1) * row_stride + V * LANES);
                let mut acc = [[$zero(); V]; C];
                for (tap, &offset) in offsets.iter().enumerate() {
                    debug_assert!(offset + LANES * V <= padded.len());
                    // SAFETY: in bounds by the contract.
                    let v: [$vector; V] = std::array::from_fn(|k| unsafe {
                        $load(padded.as_ptr().add(offset + LANES * k))
                    });
                    for (o, acc) in acc.iter_mut().enumerate() {
                        // SAFETY: in bounds by the contract.
                        let w = $broadcast(unsafe { *weights.get_unchecked(tap * C + o) });
                        for (a, v) in acc.iter_mut().zip(v) {
                            *a = $fmadd(v, w, *a);
                        }
                    }
                }
                for (o, acc) in acc.into_iter().enumerate() {
                    for (k, a) in acc.into_iter().enumerate() {
                        // SAFETY: in bounds by the contract.
                        unsafe { $store(sums.as_mut_ptr().add(o * row_stride + k * LANES), a) };
                    }
                }
            }
        }
    };
}

register_block!(
    avx512,
    "avx512f",
    16,
    __m512,
    _mm512_setzero_ps,
    _mm512_loadu_ps,
    _mm512_set1_ps,
    _mm512_fmadd_ps,
    _mm512_storeu_ps
);
register_block!(
    avx2,
    "avx2,fma",
    8,
    __m256,
    _mm256_setzero_ps,
    _mm256_loadu_ps,
    _mm256_set1_ps,
    _mm256_fmadd_ps,
    _mm256_storeu_ps
);
