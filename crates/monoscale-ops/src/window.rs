//! Sliding-window geometry shared by the convolution, pooling and box-mean kernels.

/// The outputs `[first, last)` of a window sliding with `stride` over a side of `len` padded
/// by `pad` on each end (`out_len` outputs) whose tap `tap` (0-based within the window) reads
/// inside the side: output `o` reads `o·stride + tap − pad`, which must lie in `[0, len)`.
/// The others read padding.
pub(crate) fn inside_outputs(
    out_len: usize,
    len: usize,
    stride: usize,
    pad: usize,
    tap: usize,
) -> (usize, usize) {
    let first = pad.saturating_sub(tap).div_ceil(stride);
    let last = if len + pad > tap {
        ((len + pad - tap - 1) / stride + 1).min(out_len)
    } else {
        0
    };
    (first.min(last), last)
}

/// Index into a side of `len` of position `padded` in the reflection-padded side (`pad` extra
/// on each end, `pad < len`): −1 → 1, len → len − 2.
#[inline]
pub(crate) fn reflect(padded: usize, pad: usize, len: usize) -> usize {
    if padded < pad {
        pad - padded
    } else if padded - pad < len {
        padded - pad
    } else {
        2 * (len - 1) - (padded - pad)
    }
}
