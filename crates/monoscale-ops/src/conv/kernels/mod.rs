//! 2-D convolution on contiguous NCHW `f32` slices: the forward pass, the input gradient and
//! the weight gradient, each as a matrix product over im2col columns built one band of output
//! rows at a time.
//!
//! Why bands: a whole image's im2col matrix is `C_in·k_h·k_w × H_out·W_out` (141 MB for a
//! 32-channel 3x3 layer at 192x640), so building it and multiplying it are two trips through
//! main memory. A band of output rows keeps its columns (about 256 KiB, [`BAND_BUDGET`]) in the
//! core's L2 cache between im2col and the matrix product, and bands are independent work
//! items for the thread pool. The matrix products are `gemm`'s (AVX-512/AVX2 kernels chosen at
//! run time), run single-threaded inside each band.
//!
//! The weight is `[C_out, C_in, k_h, k_w]`, seen as a `C_out × K` matrix with
//! `K = C_in·k_h·k_w`; column row `(c·k_h + ky)·k_w + kx` holds input channel `c` shifted by
//! kernel tap `(ky, kx)`, so `out = W · col` is the convolution (cross-correlation, as in
//! PyTorch and burn).
//!
//! Files by job: [`geometry`] (shapes, bands, index maps), [`epilogue`] (what is applied to
//! each channel sum), [`forward`], [`backward`], [`im2col`], [`gemm`] (the one unsafe
//! wrapper of the matrix product), and the two kernels of their own, [`direct`] and
//! [`winograd`]. Which kernel runs a layer is decided in `conv::dispatch`.

mod backward;
#[cfg(target_arch = "x86_64")]
pub(super) mod direct;
mod epilogue;
mod forward;
mod gemm;
mod geometry;
mod im2col;
#[cfg(test)]
mod tests;
pub(super) mod winograd;

pub(super) use backward::{conv2d_bias_grad, conv2d_input_grad, conv2d_weight_grad};
pub(super) use epilogue::Epilogue;
pub(super) use forward::{conv2d_forward, conv2d_forward_upsampled, splits_channels};
pub use geometry::Border;
pub(super) use geometry::ConvGeometry;
