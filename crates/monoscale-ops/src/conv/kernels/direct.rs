//! Direct forward convolution for layers whose im2col matrix costs more to build than its
//! product takes: few output channels per input value. im2col writes `k_h·k_w` copies of
//! every input value for a product that does only `C_out` multiplies with each; here the
//! band's input rows are padded and split into stride phases once, and register blocks of
//! output channels × output pixels accumulate over all `C_in·k_h·k_w` taps, each tap one
//! contiguous load per vector of pixels and one fused multiply-add per channel and vector.
//!
//! The register blocks exist in AVX-512 (16 pixels per vector, 32 registers) and AVX2 + FMA
//! (8 pixels, 16 registers), [`DirectIsa`]; [`RegisterBlock`] lists them. A layer's output
//! channels are cut into blocks of one pixel width ([`channel_blocks`]): wide blocks for the
//! 5x5/7x7 and stride-2 layers with 8–64 outputs (the egomotion net's 8 → 16, 16 → 32 and
//! 32 → 64 layers, the 3 → 64 stem), and long ones for the 32 → 1 heads, one output channel
//! at a time × 8 vectors.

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

/// One register block's shape (output channels × pixel vectors) and the intrinsics that
/// compute it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum RegisterBlock {
    /// AVX-512's wide block: 8 channels × 32 pixels, 16 of the 32 registers accumulators.
    Avx512Wide,
    /// AVX2's wide block: 6 channels × 16 pixels, 12 accumulators, 2 pixel vectors and a
    /// broadcast weight in 15 of the 16 registers. With 8 accumulators (4 channels) the FMA
    /// units wait on their own latency; 4 × 24 pixels needed a 17th register and spilled an
    /// accumulator every tap (docs/performance.md, "AVX2, forced on the AVX-512 machine").
    Avx2Wide,
    /// AVX2's tail block, 4 channels × 16 pixels: the last channels of a layer whose output
    /// channels 6 does not divide (16 = 6 + 6 + 4), so no block computes padding.
    Avx2Tail,
    /// The long block in either instruction set: 1 channel × 8 vectors (8 accumulators along
    /// one row), for the heads' few output channels.
    Long(DirectIsa),
}

impl RegisterBlock {
    /// Output channels per block.
    const fn channels(self) -> usize {
        match self {
            Self::Avx512Wide => 8,
            Self::Avx2Wide => 6,
            Self::Avx2Tail => 4,
            Self::Long(_) => 1,
        }
    }

    /// Pixels per block (one row's).
    const fn pixels(self) -> usize {
        match self {
            Self::Avx512Wide => 32,
            Self::Avx2Wide | Self::Avx2Tail => 16,
            Self::Long(isa) => 8 * lanes(isa),
        }
    }

    /// `sums[o·row_stride + x] = Σ_t weights[t·C + o] · padded[offsets[t] + x]` for the block's
    /// `C` channels `o` and pixels `x`.
    ///
    /// # Safety
    /// The CPU has the block's instruction set; `offsets[t] + pixels ≤ padded.len()` for
    /// every `t`; `weights` holds `C` values per offset; `sums` holds
    /// `(C − 1)·row_stride + pixels` values.
    unsafe fn sums(
        self,
        padded: &[f32],
        offsets: &[usize],
        weights: &[f32],
        sums: &mut [f32],
        row_stride: usize,
    ) {
        // SAFETY: the caller's contract is each function's.
        unsafe {
            match self {
                Self::Avx512Wide => {
                    avx512::block_sums::<8, 2>(padded, offsets, weights, sums, row_stride)
                }
                Self::Avx2Wide => {
                    avx2::block_sums::<6, 2>(padded, offsets, weights, sums, row_stride)
                }
                Self::Avx2Tail => {
                    avx2::block_sums::<4, 2>(padded, offsets, weights, sums, row_stride)
                }
                Self::Long(DirectIsa::Avx512) => {
                    avx512::block_sums::<1, 8>(padded, offsets, weights, sums, row_stride)
                }
                Self::Long(DirectIsa::Avx2) => {
                    avx2::block_sums::<1, 8>(padded, offsets, weights, sums, row_stride)
                }
            }
        }
    }
}

/// A layer's output channels as register blocks `(first channel, block)`, in order, all of
/// one pixel width; only the last block may reach past `C_out` (its extra channels computed
/// with zero weights and dropped). AVX2 layers take as many 6-channel blocks as leave a
/// multiple of 4 for tail blocks (16 → 6 + 6 + 4, 32 → 4 × 6 + 2 × 4, 64 → 10 × 6 + 4);
/// an odd count, which no such split fits, pads its last 6-channel block.
fn channel_blocks(isa: DirectIsa, c_out: usize) -> Vec<(usize, RegisterBlock)> {
    let repeat = |block: RegisterBlock, from: usize, to: usize| {
        (from..to)
            .step_by(block.channels())
            .map(move |first| (first, block))
    };
    if c_out <= MAX_LONG_CHANNELS {
        return repeat(RegisterBlock::Long(isa), 0, c_out).collect();
    }
    match isa {
        DirectIsa::Avx512 => repeat(RegisterBlock::Avx512Wide, 0, c_out).collect(),
        DirectIsa::Avx2 => {
            let (wide, tail) = (RegisterBlock::Avx2Wide, RegisterBlock::Avx2Tail);
            // Three tail blocks hold as many channels as two wide ones, so at most two.
            let tails = (0..3)
                .find(|k| {
                    let rest = c_out.checked_sub(k * tail.channels());
                    rest.is_some_and(|r| r % wide.channels() == 0)
                })
                .unwrap_or(0);
            let split = c_out - tails * tail.channels();
            repeat(wide, 0, split)
                .chain(repeat(tail, split, c_out))
                .collect()
        }
    }
}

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

/// Most output channels that take the long blocks, [`RegisterBlock::Long`] (the 32 → 1 heads).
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
    forward_blocked(&channel_blocks(isa, geo.c_out), geo, x, weight, epilogue)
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

/// [`forward`] with the output channels in register blocks `blocks` ([`channel_blocks`]).
fn forward_blocked(
    blocks: &[(usize, RegisterBlock)],
    geo: &ConvGeometry,
    x: &[f32],
    weight: &[f32],
    epilogue: &Epilogue,
) -> Vec<f32> {
    let [out_h, _] = geo.output().expect("valid geometry");
    let packed = pack_weights(geo, weight, blocks);
    let len = geo.batch * geo.output_len();
    let mut out = Vec::with_capacity(len);
    let out_ptr = SharedMut(out.as_mut_ptr());
    let input_len = geo.input_len();
    let pixels = blocks.first().map_or(1, |(_, block)| block.pixels());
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
            accumulate_band(blocks, geo, band, layout, padded, &packed, target);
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

/// The weight as `[block][C_in][k_h][k_w][block's channels]` (channels past `C_out` zero),
/// so that each tap's weights of a block are one contiguous run; the block from channel `f`
/// starts at `f · C_in·k_h·k_w`.
fn pack_weights(geo: &ConvGeometry, weight: &[f32], blocks: &[(usize, RegisterBlock)]) -> Vec<f32> {
    let taps = geo.col_rows();
    let end = blocks
        .last()
        .map_or(0, |&(first, block)| first + block.channels());
    let mut packed = vec![0.0f32; end * taps];
    for &(first, block) in blocks {
        let channels = block.channels();
        let dst = &mut packed[first * taps..][..taps * channels];
        for (lane, filter) in weight
            .chunks_exact(taps)
            .skip(first)
            .take(channels)
            .enumerate()
        {
            for (tap, value) in filter.iter().enumerate() {
                dst[tap * channels + lane] = *value;
            }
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

/// The channel sums of one band, one register block at a time, each put through the
/// epilogue while in cache and written to the band's output rows (all channels, all
/// columns).
fn accumulate_band(
    blocks: &[(usize, RegisterBlock)],
    geo: &ConvGeometry,
    band: &Band,
    layout: RowLayout,
    padded: &[f32],
    packed: &[f32],
    target: BandTarget,
) {
    let [_, out_w] = geo.output().expect("valid geometry");
    let taps = geo.col_rows();
    let pixels = blocks.first().map_or(1, |(_, block)| block.pixels());
    let most_channels = blocks.iter().map(|(_, b)| b.channels()).max().unwrap_or(1);
    let offsets = tap_offsets(geo, layout);
    // Every read stays inside `padded`: the last row's widest tap of the last pixel block.
    let last_row = (band.rows.end - 1) * geo.stride[0] - layout.first_row;
    let last_read = last_row * layout.row_len() + (out_w - 1) / pixels * pixels;
    let widest = offsets.iter().max().copied().unwrap_or(0);
    assert!(
        last_read + widest + pixels <= padded.len(),
        "direct conv reads past its rows"
    );
    // One output row of a block's channels, each `row_stride` long (whole pixel blocks), put
    // through the epilogue once per channel and row.
    let row_stride = out_w.next_multiple_of(pixels);
    let mut sums = vec![0.0f32; most_channels * row_stride];
    for oy in band.rows.clone() {
        let row = (oy * geo.stride[0] - layout.first_row) * layout.row_len();
        for &(first, block) in blocks {
            let channels = block.channels();
            let weights = &packed[first * taps..][..taps * channels];
            let sums = &mut sums[..channels * row_stride];
            for x0 in (0..out_w).step_by(pixels) {
                // SAFETY: `forward_in` checked that the CPU has the blocks' instruction set,
                // the reads stay inside `padded` (asserted above), `weights` holds the
                // block's channels per offset, and `sums` holds its channels' rows of
                // `row_stride` from `x0`, of which `pixels` are written.
                unsafe {
                    block.sums(
                        &padded[row + x0..],
                        &offsets,
                        weights,
                        &mut sums[x0..],
                        row_stride,
                    )
                }
            }
            target.write_rows(geo, [band.image, oy], first, row_stride, sums);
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

#[cfg(test)]
mod tests {
    use super::{DirectIsa, MAX_LONG_CHANNELS, RegisterBlock, channel_blocks};

    /// The blocks cover `0..C_out` in order, one pixel width per layer, and only the last
    /// reaches past `C_out`; AVX2 pads nothing where a split into 6s and 4s exists.
    #[test]
    fn channel_blocks_cover_the_output_channels_once() {
        for isa in [DirectIsa::Avx512, DirectIsa::Avx2] {
            for c_out in 1..=64 {
                let blocks = channel_blocks(isa, c_out);
                let mut next = 0;
                for (k, &(first, block)) in blocks.iter().enumerate() {
                    assert_eq!(first, next, "{isa:?}, {c_out} channels: a gap or overlap");
                    assert_eq!(block.pixels(), blocks[0].1.pixels());
                    next = first + block.channels();
                    assert!(
                        next <= c_out || k + 1 == blocks.len(),
                        "{isa:?}, {c_out} channels: a block before the last overhangs"
                    );
                }
                assert!(next >= c_out);
                let padding = next - c_out;
                if isa == DirectIsa::Avx2 && c_out > MAX_LONG_CHANNELS && c_out % 2 == 0 {
                    assert_eq!(padding, 0, "{c_out} channels split into 6s and 4s");
                }
                assert!(padding < blocks.last().map_or(1, |(_, b)| b.channels()));
            }
        }
        let widths = |c_out| -> Vec<usize> {
            let blocks = channel_blocks(DirectIsa::Avx2, c_out);
            blocks.iter().map(|(_, b)| b.channels()).collect()
        };
        assert_eq!(widths(16), [6, 6, 4]);
        assert_eq!(widths(32), [6, 6, 6, 6, 4, 4]);
        assert_eq!(widths(9), [6, 6]);
        assert_eq!(
            channel_blocks(DirectIsa::Avx2, 3)[2].1,
            RegisterBlock::Long(DirectIsa::Avx2)
        );
    }
}
