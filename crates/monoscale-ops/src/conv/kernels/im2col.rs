//! im2col and its transpose: the columns a band's matrix product reads (one row per input
//! channel and kernel tap, gathered from the input rows, or split into column phases first
//! for strided layers), and the scatter that adds columns back onto the input rows.

use super::geometry::{
    Border, ConvGeometry, input_row, reflect_column, split_col_row, valid_columns,
};

/// Writes the im2col columns of output rows `rows` into `col` (`K × rows·W_out`, row-major).
pub(super) fn im2col(
    geo: &ConvGeometry,
    image: &[f32],
    rows: std::ops::Range<usize>,
    col: &mut [f32],
) {
    if splits_columns(geo) {
        return im2col_strided(geo, image, rows, col);
    }
    let [_, out_w] = geo.output().expect("valid geometry");
    let n = rows.len() * out_w;
    for (row, dst) in col.chunks_exact_mut(n).enumerate() {
        let (channel, ky, kx) = split_col_row(geo, row);
        let plane = &image[channel * geo.input[0] * geo.input[1]..][..geo.input[0] * geo.input[1]];
        for (oy, dst_row) in rows.clone().zip(dst.chunks_exact_mut(out_w)) {
            match input_row(geo, oy, ky) {
                Some(iy) => {
                    let src = &plane[iy * geo.input[1]..][..geo.input[1]];
                    gather_row(geo, kx, src, dst_row);
                }
                None => dst_row.fill(0.0),
            }
        }
    }
}

/// Reads per input value of the gather (`k_h·k_w / (s_h·s_w)`) from which [`im2col`] splits
/// strided rows into column phases: the 7x7 and 5x5 stride-2 layers, not 3x3 stride 2
/// (docs/performance.md, "Kernel thresholds").
pub(super) const MIN_READS_TO_SPLIT: usize = 4;

/// True when [`im2col`] goes through [`im2col_strided`].
pub(super) fn splits_columns(geo: &ConvGeometry) -> bool {
    let reads = geo.kernel[0] * geo.kernel[1] / (geo.stride[0] * geo.stride[1]).max(1);
    geo.stride[1] > 1 && geo.border == Border::Zeros && reads >= MIN_READS_TO_SPLIT
}

simd_kernel! {
    /// [`im2col`] for a horizontal stride `s > 1` (zero border): the band's input rows are first
    /// split into `s` column phases (columns `q, q + s, q + 2s, …` side by side), so that every
    /// im2col row is a contiguous copy from one phase instead of a strided gather. Splitting
    /// touches each input value of the band once; the gather it replaces reads each about
    /// `k_h·k_w / s` times.
    pub(super) fn im2col_strided(
        geo: &ConvGeometry,
        image: &[f32],
        rows: std::ops::Range<usize>,
        col: &mut [f32],
    ) {
        let [_, out_w] = geo.output().expect("valid geometry");
        let [h, w] = geo.input;
        let (stride, pad) = (geo.stride[1], geo.padding[1]);
        let phase_len = w.div_ceil(stride);
        let touched = geo.input_rows_of(rows.clone());
        let row_len = stride * phase_len; // one input row, phase after phase
        let mut phases = vec![0.0f32; geo.c_in * touched.len() * row_len];
        for channel in 0..geo.c_in {
            for (i, iy) in touched.clone().enumerate() {
                let src = &image[(channel * h + iy) * w..][..w];
                let dst = &mut phases[(channel * touched.len() + i) * row_len..][..row_len];
                split_phases(src, stride, dst);
            }
        }
        let n = rows.len() * out_w;
        for (row, dst) in col.chunks_exact_mut(n).enumerate() {
            let (channel, ky, kx) = split_col_row(geo, row);
            let (first, last) = valid_columns(geo, kx);
            // Input column of output column ox: ox·s + kx − pad, i.e. phase q at index ox + shift.
            let offset = kx as isize - pad as isize;
            let q = offset.rem_euclid(stride as isize) as usize;
            let shift = (offset - q as isize) / stride as isize;
            for (oy, dst_row) in rows.clone().zip(dst.chunks_exact_mut(out_w)) {
                let Some(iy) = input_row(geo, oy, ky) else {
                    dst_row.fill(0.0);
                    continue;
                };
                dst_row[..first].fill(0.0);
                dst_row[last..].fill(0.0);
                if first < last {
                    let phase_row = (channel * touched.len() + iy - touched.start) * row_len;
                    let start = phase_row + q * phase_len + (first as isize + shift) as usize;
                    dst_row[first..last].copy_from_slice(&phases[start..start + (last - first)]);
                }
            }
        }
    }
}

/// Splits the row `src` into its `stride` column phases, one after the other in `dst`
/// (phase `q`: columns `q, q + s, q + 2s, …`, each `⌈W / s⌉` long, zero past the row). Stride 2
/// (every strided layer of the nets) as pairs, which vectorises; others element by element.
/// Inlined into [`im2col_strided`]'s [`simd_kernel!`] clones.
#[inline(always)]
pub(super) fn split_phases(src: &[f32], stride: usize, dst: &mut [f32]) {
    let phase_len = src.len().div_ceil(stride);
    if stride == 2 {
        let (even, odd) = dst.split_at_mut(phase_len);
        let pairs = src.chunks_exact(2);
        if let [last] = pairs.remainder() {
            even[phase_len - 1] = *last;
            odd[phase_len - 1] = 0.0;
        }
        for ((e, o), pair) in even.iter_mut().zip(odd.iter_mut()).zip(pairs) {
            *e = pair[0];
            *o = pair[1];
        }
        return;
    }
    for (q, phase) in dst.chunks_exact_mut(phase_len).enumerate() {
        phase.fill(0.0);
        for (value, x) in phase.iter_mut().zip((q..src.len()).step_by(stride)) {
            *value = src[x];
        }
    }
}

/// The streamed bands' loop ([`ConvGeometry::streams`]): for each output row `i` of the band
/// and each im2col row `row` (one input channel through one kernel tap) that does not read
/// zero padding, gathers that row for that output row and hands it to `visit(i, row, values)`.
/// Inlined so that `visit` is compiled inside its caller's [`simd_kernel!`] clones.
#[inline(always)]
pub(super) fn for_each_gathered_row(
    geo: &ConvGeometry,
    image: &[f32],
    rows: std::ops::Range<usize>,
    mut visit: impl FnMut(usize, usize, &[f32]),
) {
    let [_, out_w] = geo.output().expect("valid geometry");
    let mut gathered = vec![0.0f32; out_w];
    for (i, oy) in rows.enumerate() {
        for row in 0..geo.col_rows() {
            let Some(src) = source_row(geo, image, oy, row) else {
                continue; // a zero padding row adds nothing
            };
            gather_row(geo, split_col_row(geo, row).2, src, &mut gathered);
            visit(i, row, &gathered);
        }
    }
}

/// The input row that im2col row `row` reads for output row `oy`, or `None` for zero padding.
#[inline]
pub(super) fn source_row<'a>(
    geo: &ConvGeometry,
    image: &'a [f32],
    oy: usize,
    row: usize,
) -> Option<&'a [f32]> {
    let (channel, ky, _) = split_col_row(geo, row);
    let iy = input_row(geo, oy, ky)?;
    let width = geo.input[1];
    Some(&image[(channel * geo.input[0] + iy) * width..][..width])
}

simd_kernel! {
    /// One output row of im2col: input row `src` read through kernel column `kx`.
    pub(super) fn gather_row(geo: &ConvGeometry, kx: usize, src: &[f32], dst: &mut [f32]) {
        let (first, last) = valid_columns(geo, kx);
        let (stride, pad) = (geo.stride[1], geo.padding[1]);
        match geo.border {
            Border::Zeros => {
                dst[..first].fill(0.0);
                dst[last..].fill(0.0);
            }
            Border::Reflect => {
                for ox in (0..first).chain(last..dst.len()) {
                    dst[ox] = src[reflect_column(geo, ox, kx)];
                }
            }
        }
        if first == last {
            return;
        }
        let start = first * stride + kx - pad;
        if stride == 1 {
            dst[first..last].copy_from_slice(&src[start..start + (last - first)]);
        } else {
            // Indexed with the source pre-sliced to its exact extent, so the bounds checks go
            // and the loop becomes strided vector loads (`step_by` does not vectorise).
            let dst = &mut dst[first..last];
            let src = &src[start..=start + (dst.len() - 1) * stride];
            for (i, d) in dst.iter_mut().enumerate() {
                *d = src[i * stride];
            }
        }
    }
}
