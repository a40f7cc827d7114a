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

use rayon::prelude::*;

use crate::scratch::Scratch;
use crate::upsample::kernels::{UpsampleShape, duplicate, duplicate_add, upsample_forward};
use crate::zeros::zeros;

use crate::window::inside_outputs;

#[cfg(target_arch = "x86_64")]
mod direct;
mod winograd;

/// Largest im2col matrix of one forward band in `f32`s (4 MiB; [`ConvGeometry::forward_bands`]).
/// Measured one layer at a time on the nets' im2col layers at 192x640 (2 cores, AVX-512,
/// alternating with the 256 KiB bands of the backward kernels, min of 25): 1.06–1.26x faster
/// on every layer; 1 MiB mixed (0.72–1.19x).
const FORWARD_BAND_BUDGET: usize = 1024 * 1024;

/// Target size of one band's im2col buffer in `f32`s (256 KiB) for the backward kernels: a fraction of a current x86
/// core's L2 cache, leaving room for the panels `gemm` packs. Measured on the nets at 192x640
/// (2 cores, AVX-512): 128 KiB–1 MiB within 5 % of each other for training; 2 MiB and more
/// 20–40 % slower for inference.
const BAND_BUDGET: usize = 64 * 1024;

/// Output channels up to which bands are streamed ([`ConvGeometry::streams`]).
const STREAMED_MAX_OUT: usize = 4;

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

/// Activation applied to the convolution's output inside the kernel, so the output is written
/// once instead of once per element-wise op.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Activation {
    /// None.
    Identity,
    /// `max(0, y)`.
    Relu,
    /// `y` for `y > 0`, else `alpha·(exp(y) − 1)` (Clevert et al. 2016); fused only for a
    /// finite `alpha > 0` (the backward recovers the derivative from the output, which needs
    /// the two branches' outputs to have different signs).
    Elu {
        /// Saturation value for large negative inputs.
        alpha: f32,
    },
    /// `1 / (1 + exp(−y))`: the depth and plane heads.
    Sigmoid,
}

impl Activation {
    /// True when the kernels can apply it (and differentiate it from its output).
    pub fn is_fusable(self) -> bool {
        match self {
            Self::Identity | Self::Relu | Self::Sigmoid => true,
            Self::Elu { alpha } => alpha.is_finite() && alpha > 0.0,
        }
    }

    /// Turns the gradient with respect to the activated output `y` into the gradient with
    /// respect to the convolution's output, using only `y`: ReLU passes where `y > 0`; ELU's
    /// derivative is 1 for `y > 0` and `alpha·exp(x) = y + alpha` elsewhere; the sigmoid's is
    /// `y·(1 − y)`.
    pub fn backward_in_place(self, activated: &[f32], grad: &mut [f32]) {
        activation_backward(self, activated, grad);
    }
}

simd_kernel! {
    /// [`Activation::backward_in_place`]'s loop (selects, not conditional stores, so it
    /// vectorises).
    fn activation_backward(activation: Activation, activated: &[f32], grad: &mut [f32]) {
        match activation {
            Activation::Identity => {}
            Activation::Relu => grad.iter_mut().zip(activated).for_each(|(g, &y)| {
                *g = if y <= 0.0 { 0.0 } else { *g };
            }),
            Activation::Elu { alpha } => grad.iter_mut().zip(activated).for_each(|(g, &y)| {
                *g = if y <= 0.0 { *g * (y + alpha) } else { *g };
            }),
            Activation::Sigmoid => grad
                .iter_mut()
                .zip(activated)
                .for_each(|(g, &y)| *g *= y * (1.0 - y)),
        }
    }
}

/// What the forward kernels do to each channel sum before writing it:
/// `out = act(sum · scale[o] + bias[o] + residual)`, applied to a band's output while it is
/// still in cache. The scale and residual are for inference: a BatchNorm on running statistics
/// (its per-channel scale, instead of a scaled copy of the weight) and a ResNet block's
/// shortcut (added before the ReLU, instead of two more passes over the output). The
/// autodiff step differentiates the bias and activation only.
#[derive(Debug, Clone, Copy)]
pub struct Epilogue<'a> {
    /// Per-output-channel factor `[C_out]` (1 when absent).
    pub scale: Option<&'a [f32]>,
    /// Per-output-channel offset `[C_out]` (0 when absent).
    pub bias: Option<&'a [f32]>,
    /// Added before the activation, shaped like the output `[B, C_out, H_out, W_out]`.
    pub residual: Option<&'a [f32]>,
    /// Applied last.
    pub activation: Activation,
}

impl<'a> Epilogue<'a> {
    /// The bias and activation only (what training and the gradient kernels use).
    pub fn new(bias: Option<&'a [f32]>, activation: Activation) -> Self {
        Self {
            scale: None,
            bias,
            residual: None,
            activation,
        }
    }

    /// Applies the epilogue in place to `values`, the outputs of channel `channel` that start
    /// at index `start` of the whole output.
    fn apply(&self, values: &mut [f32], channel: usize, start: usize) {
        let scale = self.scale.map_or(1.0, |scale| scale[channel]);
        let offset = self.bias.map_or(0.0, |bias| bias[channel]);
        let residual = self.residual.map(|r| &r[start..][..values.len()]);
        apply_epilogue(self.activation, values, [scale, offset], residual);
    }

    /// Checks the slices' lengths against `geo` (panics with the mismatch, like
    /// [`conv2d_forward`]'s other checks).
    fn check(&self, geo: &ConvGeometry) {
        for (what, values) in [("scale", self.scale), ("bias", self.bias)] {
            if let Some(values) = values {
                check_lengths(geo, values.len(), geo.c_out, what);
            }
        }
        if let Some(residual) = self.residual {
            check_lengths(
                geo,
                residual.len(),
                geo.batch * geo.output_len(),
                "residual",
            );
        }
    }
}

simd_kernel! {
    /// [`Epilogue::apply`]'s loop: `v ← act(v · scale + offset [+ residual])`.
    fn apply_epilogue(
        activation: Activation,
        values: &mut [f32],
        [scale, offset]: [f32; 2],
        residual: Option<&[f32]>,
    ) {
        match activation {
            Activation::Identity => map_affine(values, scale, offset, residual, |y| y),
            // Written so that a NaN passes through (`f32::max` would turn it into 0).
            Activation::Relu => {
                map_affine(values, scale, offset, residual, |y| if y < 0.0 { 0.0 } else { y })
            }
            Activation::Elu { alpha } => map_affine(values, scale, offset, residual, |y| {
                if y > 0.0 {
                    y
                } else {
                    alpha * exp_m1_non_positive(y)
                }
            }),
            Activation::Sigmoid => map_affine(values, scale, offset, residual, sigmoid),
        }
    }
}

/// `1 / (1 + exp(−y))` through [`exp_m1_non_positive`] of `−|y|` (no overflow at either
/// end; a NaN stays NaN).
#[inline(always)]
fn sigmoid(y: f32) -> f32 {
    let t = exp_m1_non_positive(-y.abs()) + 1.0; // exp(−|y|) in (0, 1]
    let positive = 1.0 / (1.0 + t);
    if y >= 0.0 { positive } else { t * positive }
}

/// `v ← f(v · scale + offset [+ residual])`, inlined into [`apply_epilogue`]'s
/// target-specific versions.
#[inline(always)]
fn map_affine(
    values: &mut [f32],
    scale: f32,
    offset: f32,
    residual: Option<&[f32]>,
    f: impl Fn(f32) -> f32,
) {
    match residual {
        Some(residual) => values
            .iter_mut()
            .zip(residual)
            .for_each(|(v, r)| *v = f(*v * scale + offset + r)),
        None => values.iter_mut().for_each(|v| *v = f(*v * scale + offset)),
    }
}

impl ConvGeometry {
    /// Output height and width, or `None` when a stride is zero, a side is empty, or the
    /// kernel does not fit the padded input.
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
    pub fn is_valid(&self) -> bool {
        self.batch > 0 && self.c_in > 0 && self.c_out > 0 && self.output().is_some()
    }

    /// True when bands are computed one im2col row at a time (axpy and dot products) rather
    /// than as an im2col matrix and a matrix product: for a handful of output channels (the
    /// 32 → 1 depth and mask heads) the matrix product is a matrix-vector product that
    /// cannot amortise building and packing a `C_in·k_h·k_w`-row matrix (measured: the depth
    /// head at 192x640 took about 30 ms that way).
    fn streams(&self) -> bool {
        self.c_out <= STREAMED_MAX_OUT
    }

    /// Rows of the im2col matrix: `C_in·k_h·k_w`.
    fn col_rows(&self) -> usize {
        self.c_in * self.kernel[0] * self.kernel[1]
    }

    fn input_len(&self) -> usize {
        self.c_in * self.input[0] * self.input[1]
    }

    fn output_len(&self) -> usize {
        let [h, w] = self.output().unwrap_or([0, 0]);
        self.c_out * h * w
    }

    /// The forward kernel's bands: each image's rows cut into `threads / gcd(batch,
    /// threads)` equal shares, so that the batch's shares split evenly over the threads (one
    /// image per thread for batch 2 on 2 threads; halves for batches 1 and 3), a share cut
    /// further only where its im2col matrix would pass [`FORWARD_BAND_BUDGET`]. Few large
    /// bands pack the weight once per band instead of once per small band (`gemm` re-packs it
    /// on every call), and equal shares keep every thread busy to the end.
    fn forward_bands(&self) -> Vec<Band> {
        let [out_h, out_w] = self.output().unwrap_or([0, 0]);
        let by_budget = (FORWARD_BAND_BUDGET / (self.col_rows() * out_w).max(1)).max(1);
        let threads = rayon::current_num_threads().max(1);
        let shares = (threads / gcd(self.batch.max(1), threads)).clamp(1, out_h.max(1));
        let per_share = out_h.div_ceil(shares);
        let rows = per_share.div_ceil(per_share.div_ceil(by_budget));
        split_into_bands(self.batch, out_h, rows)
    }

    /// Output rows per band: as many as fit [`BAND_BUDGET`], and at least `min_rows`.
    fn band_rows(&self, min_rows: usize) -> usize {
        let [out_h, out_w] = self.output().unwrap_or([1, 1]);
        let by_budget = BAND_BUDGET / (self.col_rows() * out_w).max(1);
        by_budget.max(min_rows).max(1).min(out_h)
    }

    /// Fewest rows per band for which bands two apart never touch the same input row (the
    /// input gradient's two-phase scatter, which runs on zero borders only): a band of `R`
    /// rows starting at output row `r` reads input rows `r·s − p .. (r + R − 1)·s − p + k`,
    /// and the band two later starts at `(r + 2R)·s − p`, past that end when `R·s ≥ k − s`.
    fn scatter_min_rows(&self) -> usize {
        self.kernel[0].div_ceil(self.stride[0])
    }

    /// The input rows (inside the image) that output rows `rows` read.
    fn input_rows_of(&self, rows: std::ops::Range<usize>) -> std::ops::Range<usize> {
        let first = (rows.start * self.stride[0]).saturating_sub(self.padding[0]);
        let end = ((rows.end - 1) * self.stride[0] + self.kernel[0])
            .saturating_sub(self.padding[0])
            .min(self.input[0]);
        first.min(end)..end
    }

    /// Offset of a band's first output value (its first row in output channel 0) in the
    /// `[B, C_out, H_out, W_out]` output.
    fn band_start(&self, band: &Band) -> usize {
        let [_, out_w] = self.output().unwrap_or([0, 0]);
        band.image * self.output_len() + band.rows.start * out_w
    }

    /// The work items, bands of at least `min_rows` output rows of every image.
    fn bands(&self, min_rows: usize) -> Vec<Band> {
        let [out_h, _] = self.output().unwrap_or([0, 0]);
        split_into_bands(self.batch, out_h, self.band_rows(min_rows))
    }
}

/// Bands of `rows_per_band` rows (the last one shorter) covering `rows` rows of each of `batch`
/// images.
/// Greatest common divisor (`gcd(a, 0) = a`).
fn gcd(a: usize, b: usize) -> usize {
    if b == 0 { a } else { gcd(b, a % b) }
}

fn split_into_bands(batch: usize, rows: usize, rows_per_band: usize) -> Vec<Band> {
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
struct Band {
    image: usize,
    index: usize,
    rows: std::ops::Range<usize>,
}

/// `exp(y) − 1` for `y ≤ 0`, branch-free so the ELU loop vectorises (libm's `expm1f` is a
/// scalar call per element). Range reduction `y = k·ln2 + r`, `|r| ≤ ln2/2`, then a degree-7
/// Taylor polynomial of `exp(r) − 1` (truncation below 2e-8 there) and `2^k` built from the
/// exponent bits; inputs below −87 (where `exp` underflows f32) give −1. Absolute error
/// below 1.5e-7 over (−∞, 0] (tested against f64). Inlined into the [`simd_kernel!`] clones.
#[inline(always)]
fn exp_m1_non_positive(y: f32) -> f32 {
    // Not `y.max(-87.0)`: that would turn a NaN into −87 and hide it.
    let y = if y < -87.0 { -87.0 } else { y };
    // Round to nearest by adding and removing 1.5·2^23 (exact for |x| < 2^22), which
    // vectorises where `f32::round` is a libm call.
    const ROUNDER: f32 = 12_582_912.0;
    let k = (y * std::f32::consts::LOG2_E + ROUNDER) - ROUNDER;
    let r = y - k * std::f32::consts::LN_2;
    let p = r
        * (1.0
            + r * (1.0 / 2.0
                + r * (1.0 / 6.0
                    + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0 + r / 5040.0))))));
    // 2^k for k in [-126, 0]: the biased exponent k + 127 ≥ 1 is read from the low mantissa
    // bits of k + 127 + 2^23 (an exact integer-valued float), which avoids a float-to-integer
    // conversion; the shift drops that float's own exponent bits. A NaN stays NaN through p.
    const INTEGER_BIAS: f32 = 127.0 + 8_388_608.0;
    let two_k = f32::from_bits((k + INTEGER_BIAS).to_bits() << 23);
    // exp(y) − 1 = 2^k·(p + 1) − 1 = 2^k·p + (2^k − 1).
    two_k * p + (two_k - 1.0)
}

/// A forward convolution's input batch as the kernels read it.
#[derive(Debug, Clone, Copy)]
pub enum ConvInput<'a> {
    /// `[B, C_in, H, W]` values.
    Plain(&'a [f32]),
    /// The nearest 2x upsampling of `low` (`[B, C_in, H/2, W/2]`) plus `skip`
    /// (`[B, C_in, H, W]`) when given: the decoder's input, computed row by row as the
    /// kernel reads it instead of written out first.
    Upsampled {
        /// The half-resolution feature map.
        low: &'a [f32],
        /// Added to the upsampled map.
        skip: Option<&'a [f32]>,
    },
}

impl<'a> ConvInput<'a> {
    /// Image `index` of the batch.
    fn image(self, geo: &ConvGeometry, index: usize) -> ImageRows<'a> {
        let len = geo.input_len();
        match self {
            Self::Plain(x) => ImageRows::Plain(&x[index * len..][..len]),
            Self::Upsampled { low, skip } => ImageRows::Upsampled {
                low: &low[index * len / 4..][..len / 4],
                skip: skip.map(|skip| &skip[index * len..][..len]),
            },
        }
    }

    /// Values it holds: the plain input's or the half-resolution map's (plus the skip's).
    fn check(self, geo: &ConvGeometry) {
        let len = geo.batch * geo.input_len();
        match self {
            Self::Plain(x) => check_lengths(geo, x.len(), len, "input"),
            Self::Upsampled { low, skip } => {
                let [h, w] = geo.input;
                assert!(
                    h % 2 == 0 && w % 2 == 0,
                    "upsampled input of odd size {h}x{w}"
                );
                check_lengths(geo, low.len(), len / 4, "half-resolution input");
                if let Some(skip) = skip {
                    check_lengths(geo, skip.len(), len, "skip");
                }
            }
        }
    }
}

/// One image of a [`ConvInput`].
#[derive(Debug, Clone, Copy)]
enum ImageRows<'a> {
    /// `[C_in, H, W]`.
    Plain(&'a [f32]),
    /// `[C_in, H/2, W/2]` upsampled, plus `[C_in, H, W]`.
    Upsampled {
        low: &'a [f32],
        skip: Option<&'a [f32]>,
    },
}

impl ImageRows<'_> {
    /// The first `dst.len()` columns of input row `iy` of channel `channel`.
    fn write_row(&self, geo: &ConvGeometry, channel: usize, iy: usize, dst: &mut [f32]) {
        let [h, w] = geo.input;
        match *self {
            Self::Plain(image) => {
                dst.copy_from_slice(&image[(channel * h + iy) * w..][..dst.len()]);
            }
            Self::Upsampled { low, skip } => {
                // Whole rows only: the kernels' padded rows always hold the full width.
                debug_assert_eq!(dst.len(), w, "an upsampled row is read whole");
                let low_w = w / 2;
                let src = &low[(channel * h / 2 + iy / 2) * low_w..][..low_w];
                match skip {
                    Some(skip) => duplicate_add(src, &skip[(channel * h + iy) * w..][..w], dst),
                    None => duplicate(src, dst),
                }
            }
        }
    }
}

/// [`conv2d_forward`] of the nearest 2x upsampling of `low` plus `skip` (shapes as
/// [`ConvInput::Upsampled`]; `geo.input` is the upsampled size): the layers that Winograd
/// takes read the upsampled rows as they transform them, the others get the upsampled map
/// written out first.
pub fn conv2d_forward_upsampled(
    geo: &ConvGeometry,
    low: &[f32],
    skip: Option<&[f32]>,
    weight: &[f32],
    epilogue: &Epilogue,
) -> Vec<f32> {
    let input = ConvInput::Upsampled { low, skip };
    check_operands(geo, input, weight, epilogue);
    if winograd::applies(geo) {
        return winograd::forward(geo, input, weight, epilogue);
    }
    let [h, w] = geo.input;
    let shape = UpsampleShape {
        planes: geo.batch * geo.c_in,
        input: [h / 2, w / 2],
    };
    let x = upsample_forward(shape, low, skip);
    conv2d_forward(geo, &x, weight, epilogue)
}

/// Panics (naming the operand) unless the input, weight and epilogue slices have the sizes
/// `geo` gives them.
fn check_operands(geo: &ConvGeometry, input: ConvInput, weight: &[f32], epilogue: &Epilogue) {
    input.check(geo);
    check_lengths(geo, weight.len(), geo.c_out * geo.col_rows(), "weight");
    epilogue.check(geo);
}

/// Forward convolution: `out[n, o] = epilogue(Σ_{c,ky,kx} w[o, c, ky, kx] · x[n, c, ·, ·])`
/// ([`Epilogue`]: scale, bias, residual, activation).
///
/// `x` is `[B, C_in, H, W]`, `weight` `[C_out, C_in, k_h, k_w]`;
/// returns `[B, C_out, H_out, W_out]`. The geometry must be valid and the slices sized to it.
pub fn conv2d_forward(
    geo: &ConvGeometry,
    x: &[f32],
    weight: &[f32],
    epilogue: &Epilogue,
) -> Vec<f32> {
    check_operands(geo, ConvInput::Plain(x), weight, epilogue);
    #[cfg(target_arch = "x86_64")]
    if direct::applies(geo) {
        return direct::forward(geo, x, weight, epilogue);
    }
    if winograd::applies(geo) {
        return winograd::forward(geo, ConvInput::Plain(x), weight, epilogue);
    }
    if splits_channels(geo) {
        return forward_by_channels(geo, x, weight, epilogue);
    }
    let [out_h, out_w] = geo.output().expect("valid geometry");
    let plane = out_h * out_w;
    let mut out = zeros(geo.batch * geo.output_len());
    let out_ptr = SharedMut(out.as_mut_ptr());
    let k = geo.col_rows();
    for_each_band_chunk(geo.forward_bands(), |bands| {
        let mut col = Scratch::take();
        for band in bands {
            let n = band.rows.len() * out_w;
            let image = &x[band.image * geo.input_len()..][..geo.input_len()];
            let band_start = geo.band_start(band);
            if !geo.streams() {
                let col = col.slice(k * n);
                im2col(geo, image, band.rows.clone(), col);
                // SAFETY: the band's output rows of image `band.image` (in every channel) are
                // written by this band only, and the `C_out × n` block at row stride `plane`
                // stays inside `out`; `col` is this thread's own buffer.
                unsafe {
                    matmul(
                        Mat::new(out_ptr.get().add(band_start), plane, 1),
                        false,
                        [geo.c_out, n, k],
                        Mat::new(weight.as_ptr().cast_mut(), k, 1),
                        Mat::new(col.as_ptr().cast_mut(), n, 1),
                    );
                }
            }
            // SAFETY: as above; the per-channel slices are disjoint.
            let mut channels: Vec<&mut [f32]> = (0..geo.c_out)
                .map(|channel| unsafe {
                    std::slice::from_raw_parts_mut(
                        out_ptr.get().add(band_start + channel * plane),
                        n,
                    )
                })
                .collect();
            if geo.streams() {
                forward_band_streamed(geo, image, weight, band.rows.clone(), &mut channels);
            }
            for (channel, values) in channels.iter_mut().enumerate() {
                epilogue.apply(values, channel, band_start + channel * plane);
            }
        }
    });
    out
}

/// Largest whole-image im2col matrix (`f32`s, 4 MiB) for which [`forward_by_channels`] runs.
const WHOLE_IMAGE_BUDGET: usize = 1024 * 1024;

/// Output columns of a band's product below which bands stop paying: each band's product
/// re-packs the whole weight for a sliver of output.
const MIN_BAND_COLUMNS: usize = 32;

/// True when the forward splits output channels over the threads instead of output rows:
/// layers with so few output rows that their forward bands
/// ([`ConvGeometry::forward_bands`]) would multiply the weight by fewer than
/// [`MIN_BAND_COLUMNS`] columns (the egomotion net's last layers, 3x10 and 2x5 for a 192x640
/// input), and whose whole im2col matrix is small. With bands of 256 KiB the 6x20 layers
/// split 1.3–1.6x faster; with one band per thread they stay banded (1.06–1.25x faster
/// again).
fn splits_channels(geo: &ConvGeometry) -> bool {
    let [_, out_w] = geo.output().unwrap_or([0, 0]);
    let whole = geo.col_rows() * geo.output_len() / geo.c_out.max(1);
    let band_rows = geo
        .forward_bands()
        .first()
        .map_or(0, |band| band.rows.len());
    !geo.streams() && band_rows * out_w < MIN_BAND_COLUMNS && whole <= WHOLE_IMAGE_BUDGET
}

/// [`conv2d_forward`] for [`splits_channels`] layers: per image, the whole im2col matrix
/// once, then one product per block of output channels on each thread (the weight split
/// between the threads instead of re-read by every band), with the epilogue.
fn forward_by_channels(
    geo: &ConvGeometry,
    x: &[f32],
    weight: &[f32],
    epilogue: &Epilogue,
) -> Vec<f32> {
    let [out_h, out_w] = geo.output().expect("valid geometry");
    let (plane, k) = (out_h * out_w, geo.col_rows());
    let mut out = zeros(geo.batch * geo.output_len());
    let mut col = zeros(k * plane);
    // Blocks of output channels, a multiple of gemm's 16-row kernel, one or two per thread.
    let threads = rayon::current_num_threads().max(1);
    let block = geo
        .c_out
        .div_ceil(threads)
        .next_multiple_of(16)
        .min(geo.c_out)
        .max(1);
    for (image, out) in out.chunks_exact_mut(geo.output_len()).enumerate() {
        let image_start = image * geo.output_len();
        let image = &x[image * geo.input_len()..][..geo.input_len()];
        im2col(geo, image, 0..out_h, &mut col);
        out.par_chunks_mut(block * plane)
            .enumerate()
            .for_each(|(index, out)| {
                let (first, channels) = (index * block, out.len() / plane);
                // SAFETY: `out` holds `channels × plane` values, the weight rows
                // `first .. first + channels` hold `channels × k`, `col` holds `k × plane`;
                // `out` is this task's own.
                unsafe {
                    matmul(
                        Mat::new(out.as_mut_ptr(), plane, 1),
                        false,
                        [channels, plane, k],
                        Mat::new(weight[first * k..].as_ptr().cast_mut(), k, 1),
                        Mat::new(col.as_ptr().cast_mut(), plane, 1),
                    );
                }
                for (channel, values) in out.chunks_exact_mut(plane).enumerate() {
                    let channel = first + channel;
                    epilogue.apply(values, channel, image_start + channel * plane);
                }
            });
    }
    out
}

/// Gradient of the loss with respect to the input: the transpose of [`conv2d_forward`]
/// applied to `grad_out` (`[B, C_out, H_out, W_out]`); returns `[B, C_in, H, W]`.
///
/// A stride-1 convolution takes [`input_grad_as_convolution`] (also with one output channel:
/// the depth head's gradient then comes from a 9-deep matrix product per band instead of 288
/// scattered rows, 4x faster at 192x640); strided ones scatter ([`input_grad_by_scatter`]).
pub fn conv2d_input_grad(geo: &ConvGeometry, weight: &[f32], grad_out: &[f32]) -> Vec<f32> {
    check_lengths(geo, weight.len(), geo.c_out * geo.col_rows(), "weight");
    check_lengths(
        geo,
        grad_out.len(),
        geo.batch * geo.output_len(),
        "output gradient",
    );
    let fits =
        geo.border == Border::Reflect || (0..2).all(|axis| geo.padding[axis] < geo.kernel[axis]);
    if geo.stride == [1, 1] && fits {
        input_grad_as_convolution(geo, weight, grad_out)
    } else if geo.border == Border::Reflect {
        // Scatter onto the padded image (an unpadded convolution of it), then fold the
        // mirrored border back: the scatter itself then never writes through a reflection.
        let [h, w] = geo.input;
        let [ph, pw] = geo.padding;
        let padded = ConvGeometry {
            input: [h + 2 * ph, w + 2 * pw],
            padding: [0, 0],
            border: Border::Zeros,
            ..*geo
        };
        fold_reflected_border(geo, &input_grad_by_scatter(&padded, weight, grad_out))
    } else {
        input_grad_by_scatter(geo, weight, grad_out)
    }
}

/// The input gradient of a stride-1 convolution is itself a convolution: `grad_out` padded by
/// `k − 1` and correlated with the weight flipped in both axes and transposed
/// (`[C_in, C_out, k_h, k_w]`) gives the gradient with respect to the padded input. With a
/// zero border the padding `k − 1 − p` yields the interior directly; with a reflected border the
/// padded gradient is folded back onto the rows and columns it mirrors. This reuses the forward
/// kernel: gathers instead of scattered additions, and no two-phase band schedule.
fn input_grad_as_convolution(geo: &ConvGeometry, weight: &[f32], grad_out: &[f32]) -> Vec<f32> {
    let [kh, kw] = geo.kernel;
    let mut flipped = vec![0.0f32; weight.len()];
    for o in 0..geo.c_out {
        for c in 0..geo.c_in {
            for ky in 0..kh {
                for kx in 0..kw {
                    let from = ((o * geo.c_in + c) * kh + ky) * kw + kx;
                    let to = ((c * geo.c_out + o) * kh + (kh - 1 - ky)) * kw + (kw - 1 - kx);
                    flipped[to] = weight[from];
                }
            }
        }
    }
    let transposed = transposed_geometry(geo);
    let identity = Epilogue::new(None, Activation::Identity);
    let grad = conv2d_forward(&transposed, grad_out, &flipped, &identity);
    match geo.border {
        Border::Zeros => grad,
        Border::Reflect => fold_reflected_border(geo, &grad),
    }
}

/// The forward convolution that computes a stride-1 convolution's input gradient: over the
/// output gradient, `C_out → C_in`, padded so that it yields the input (zero border) or the
/// padded input (reflected border, folded afterwards).
fn transposed_geometry(geo: &ConvGeometry) -> ConvGeometry {
    let [out_h, out_w] = geo.output().expect("valid geometry");
    let [kh, kw] = geo.kernel;
    let padding = match geo.border {
        Border::Zeros => [kh - 1 - geo.padding[0], kw - 1 - geo.padding[1]],
        Border::Reflect => [kh - 1, kw - 1],
    };
    ConvGeometry {
        batch: geo.batch,
        c_in: geo.c_out,
        c_out: geo.c_in,
        input: [out_h, out_w],
        kernel: geo.kernel,
        stride: [1, 1],
        padding,
        border: Border::Zeros,
    }
}

/// Sums a gradient with respect to the reflection-padded input (`[B, C, H + 2p_h, W + 2p_w]`)
/// into the gradient with respect to the input: each padded position adds onto the position it
/// mirrors.
fn fold_reflected_border(geo: &ConvGeometry, padded: &[f32]) -> Vec<f32> {
    let [h, w] = geo.input;
    let [ph, pw] = geo.padding;
    let (padded_h, padded_w) = (h + 2 * ph, w + 2 * pw);
    let mut grad = zeros(geo.batch * geo.input_len());
    for (dst, src) in grad
        .chunks_exact_mut(h * w)
        .zip(padded.chunks_exact(padded_h * padded_w))
    {
        for (r, src_row) in src.chunks_exact(padded_w).enumerate() {
            let dst_row = &mut dst[reflect(r, ph, h) * w..][..w];
            dst_row
                .iter_mut()
                .zip(&src_row[pw..pw + w])
                .for_each(|(d, s)| *d += s);
            for j in (0..pw).chain(pw + w..padded_w) {
                dst_row[reflect(j, pw, w)] += src_row[j];
            }
        }
    }
    grad
}

/// The input gradient by scattering (zero border only): each band's columns `Wᵀ · grad_out`
/// are added back onto the input rows they came from. Neighbouring bands share `k_h − stride`
/// input rows, so even bands run first (in parallel), then odd bands: bands two apart never
/// touch the same input row ([`ConvGeometry::scatter_min_rows`]).
fn input_grad_by_scatter(geo: &ConvGeometry, weight: &[f32], grad_out: &[f32]) -> Vec<f32> {
    debug_assert_eq!(geo.border, Border::Zeros);
    let [out_h, out_w] = geo.output().expect("valid geometry");
    let plane = out_h * out_w;
    let k = geo.col_rows();
    let [h, w] = geo.input;
    let mut grad_x = zeros(geo.batch * geo.input_len());
    let grad_ptr = SharedMut(grad_x.as_mut_ptr());
    let (even, odd): (Vec<Band>, Vec<Band>) = geo
        .bands(geo.scatter_min_rows())
        .into_iter()
        .partition(|band| band.index % 2 == 0);
    for phase in [even, odd] {
        for_each_band_chunk(phase, |bands| {
            let mut col = Scratch::take();
            for band in bands {
                let n = band.rows.len() * out_w;
                let col = col.slice(k * n);
                // SAFETY: `grad_out` is read only; `col` is this thread's own buffer.
                unsafe {
                    let src = grad_out.as_ptr().add(geo.band_start(band));
                    matmul(
                        Mat::new(col.as_mut_ptr(), n, 1),
                        false,
                        [k, n, geo.c_out],
                        Mat::new(weight.as_ptr().cast_mut(), 1, k), // Wᵀ
                        Mat::new(src.cast_mut(), plane, 1),
                    );
                }
                let touched = geo.input_rows_of(band.rows.clone());
                // SAFETY: within one phase, bands of the same image touch disjoint input rows
                // (scatter_min_rows), so these per-channel row ranges are disjoint from every
                // other thread's; they lie inside image `band.image` of `grad_x`.
                let mut channels: Vec<&mut [f32]> = (0..geo.c_in)
                    .map(|channel| unsafe {
                        let start = band.image * geo.input_len() + channel * h * w;
                        std::slice::from_raw_parts_mut(
                            grad_ptr.get().add(start + touched.start * w),
                            touched.len() * w,
                        )
                    })
                    .collect();
                col2im_add(geo, col, band.rows.clone(), touched.start, &mut channels);
            }
        });
    }
    grad_x
}

/// Gradient of the loss with respect to the weight: `Σ_bands grad_out_band · col_bandᵀ`,
/// `[C_out, C_in, k_h, k_w]`. Each thread accumulates its own copy; the copies are summed.
pub fn conv2d_weight_grad(geo: &ConvGeometry, x: &[f32], grad_out: &[f32]) -> Vec<f32> {
    check_lengths(geo, x.len(), geo.input_len() * geo.batch, "input");
    check_lengths(
        geo,
        grad_out.len(),
        geo.batch * geo.output_len(),
        "output gradient",
    );
    if winograd::applies(geo) {
        return winograd::weight_grad(geo, x, grad_out);
    }
    let [out_h, out_w] = geo.output().expect("valid geometry");
    let plane = out_h * out_w;
    let k = geo.col_rows();
    let partials = map_band_chunks(geo.bands(1), |bands| {
        let mut grad_w = vec![0.0f32; geo.c_out * k];
        let mut col = Scratch::take();
        for band in bands {
            let n = band.rows.len() * out_w;
            let image = &x[band.image * geo.input_len()..][..geo.input_len()];
            if geo.streams() {
                let grads = band_channels(geo, grad_out, band);
                weight_grad_band_streamed(geo, image, &grads, band.rows.clone(), &mut grad_w);
                continue;
            }
            let col = col.slice(k * n);
            im2col(geo, image, band.rows.clone(), col);
            // SAFETY: `grad_w` and `col` are this thread's own; `grad_out` is read only.
            unsafe {
                let src = grad_out.as_ptr().add(geo.band_start(band));
                matmul(
                    Mat::new(grad_w.as_mut_ptr(), k, 1),
                    true,
                    [geo.c_out, k, n],
                    Mat::new(src.cast_mut(), plane, 1),
                    Mat::new(col.as_ptr().cast_mut(), 1, n), // colᵀ
                );
            }
        }
        grad_w
    });
    sum_vectors(partials, geo.c_out * k)
}

/// Gradient with respect to the bias: the output gradient summed over images and pixels.
pub fn conv2d_bias_grad(geo: &ConvGeometry, grad_out: &[f32]) -> Vec<f32> {
    check_lengths(
        geo,
        grad_out.len(),
        geo.batch * geo.output_len(),
        "output gradient",
    );
    let plane = geo.output_len() / geo.c_out;
    let mut grad_b = vec![0.0f64; geo.c_out];
    for (index, channel) in grad_out.chunks_exact(plane).enumerate() {
        grad_b[index % geo.c_out] += sum(channel);
    }
    grad_b.into_iter().map(|v| v as f32).collect()
}

simd_kernel! {
    /// Sum of many `f32`s: blocks of 4096 summed in 16 vectorisable `f32` lanes (about 256 terms
    /// per lane), the block sums added in `f64`, so a 192x640 plane keeps f32 accuracy.
    fn sum(values: &[f32]) -> f64 {
        const LANES: usize = 16;
        values
            .chunks(4096)
            .map(|block| {
                let mut partial = [0.0f32; LANES];
                let chunks = block.chunks_exact(LANES);
                let tail: f32 = chunks.remainder().iter().sum();
                for chunk in chunks {
                    for lane in 0..LANES {
                        partial[lane] += chunk[lane];
                    }
                }
                f64::from(partial.iter().sum::<f32>() + tail)
            })
            .sum()
    }
}

/// Writes the im2col columns of output rows `rows` into `col` (`K × rows·W_out`, row-major).
fn im2col(geo: &ConvGeometry, image: &[f32], rows: std::ops::Range<usize>, col: &mut [f32]) {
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
/// strided rows into column phases. Measured one after the other at batch 1: 12 (7x7 stride 2)
/// 10–30 % faster for the egomotion input conv and within ±12 % for the ResNet stem, 6 (5x5
/// stride 2) faster in two of three runs, 2 (3x3 stride 2) up to 1.4x slower.
const MIN_READS_TO_SPLIT: usize = 4;

/// True when [`im2col`] goes through [`im2col_strided`].
fn splits_columns(geo: &ConvGeometry) -> bool {
    let reads = geo.kernel[0] * geo.kernel[1] / (geo.stride[0] * geo.stride[1]).max(1);
    geo.stride[1] > 1 && geo.border == Border::Zeros && reads >= MIN_READS_TO_SPLIT
}

simd_kernel! {
    /// [`im2col`] for a horizontal stride `s > 1` (zero border): the band's input rows are first
    /// split into `s` column phases (columns `q, q + s, q + 2s, …` side by side), so that every
    /// im2col row is a contiguous copy from one phase instead of a strided gather. Splitting
    /// touches each input value of the band once; the gather it replaces reads each about
    /// `k_h·k_w / s` times.
    fn im2col_strided(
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
fn split_phases(src: &[f32], stride: usize, dst: &mut [f32]) {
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

/// Adds the columns `col` of output rows `rows` back onto the input positions they read;
/// `channels[c]` holds input rows `first_row ..` of channel `c`.
fn col2im_add(
    geo: &ConvGeometry,
    col: &[f32],
    rows: std::ops::Range<usize>,
    first_row: usize,
    channels: &mut [&mut [f32]],
) {
    let [_, out_w] = geo.output().expect("valid geometry");
    let n = rows.len() * out_w;
    let width = geo.input[1];
    for (row, src) in col.chunks_exact(n).enumerate() {
        let (channel, ky, kx) = split_col_row(geo, row);
        for (oy, src_row) in rows.clone().zip(src.chunks_exact(out_w)) {
            if let Some(iy) = input_row(geo, oy, ky) {
                let dst = &mut channels[channel][(iy - first_row) * width..][..width];
                scatter_row(geo, kx, src_row, dst);
            }
        }
    }
}

simd_kernel! {
    /// Adds one output row's column values `src` (read through kernel column `kx`) back onto the
    /// input row `dst` they were gathered from: the transpose of [`gather_row`] for a zero border
    /// (a reflected border is scattered on the padded image and folded, `conv2d_input_grad`).
    fn scatter_row(geo: &ConvGeometry, kx: usize, src: &[f32], dst: &mut [f32]) {
        let (first, last) = valid_columns(geo, kx);
        let (stride, pad) = (geo.stride[1], geo.padding[1]);
        if first < last {
            let start = first * stride + kx - pad;
            let targets = dst[start..].iter_mut().step_by(stride);
            for (d, s) in targets.zip(&src[first..last]) {
                *d += *s;
            }
        }
    }
}

/// The streamed bands' loop ([`ConvGeometry::streams`]): for each output row `i` of the band
/// and each im2col row `row` (one input channel through one kernel tap) that does not read
/// zero padding, gathers that row for that output row and hands it to `visit(i, row, values)`.
/// Inlined so that `visit` is compiled inside its caller's [`simd_kernel!`] clones.
#[inline(always)]
fn for_each_gathered_row(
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

simd_kernel! {
    /// Forward of one band for a few output channels: each gathered im2col row is added, times
    /// its weight, into every output channel. `out[o]` is channel `o`'s band.
    fn forward_band_streamed(
        geo: &ConvGeometry,
        image: &[f32],
        weight: &[f32],
        rows: std::ops::Range<usize>,
        out: &mut [&mut [f32]],
    ) {
        let [_, out_w] = geo.output().expect("valid geometry");
        let k = geo.col_rows();
        for_each_gathered_row(geo, image, rows, |i, row, gathered| {
            for (channel, out) in out.iter_mut().enumerate() {
                let w = weight[channel * k + row];
                let out = &mut out[i * out_w..][..out_w];
                out.iter_mut().zip(gathered).for_each(|(o, g)| *o += w * g);
            }
        });
    }
}

simd_kernel! {
    /// Weight gradient of one band for a few output channels: `grad_w[o, row] += ⟨grad[o] row,
    /// gathered row⟩` for every output row.
    fn weight_grad_band_streamed(
        geo: &ConvGeometry,
        image: &[f32],
        grads: &[&[f32]],
        rows: std::ops::Range<usize>,
        grad_w: &mut [f32],
    ) {
        let [_, out_w] = geo.output().expect("valid geometry");
        let k = geo.col_rows();
        for_each_gathered_row(geo, image, rows, |i, row, gathered| {
            for (o, grad) in grads.iter().enumerate() {
                grad_w[o * k + row] += dot(&grad[i * out_w..][..out_w], gathered);
            }
        });
    }
}

/// The input row that im2col row `row` reads for output row `oy`, or `None` for zero padding.
fn source_row<'a>(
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

/// The band's rows of every output channel of `grad_out` (one slice per channel).
fn band_channels<'a>(geo: &ConvGeometry, grad_out: &'a [f32], band: &Band) -> Vec<&'a [f32]> {
    let [out_h, out_w] = geo.output().expect("valid geometry");
    let start = geo.band_start(band);
    (0..geo.c_out)
        .map(|channel| &grad_out[start + channel * out_h * out_w..][..band.rows.len() * out_w])
        .collect()
}

simd_kernel! {
    /// Dot product with 16 independent partial sums, so it vectorises.
    fn dot(a: &[f32], b: &[f32]) -> f32 {
        const LANES: usize = 16;
        let mut partial = [0.0f32; LANES];
        let (a_chunks, b_chunks) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
        let tail: f32 = a_chunks
            .remainder()
            .iter()
            .zip(b_chunks.remainder())
            .map(|(x, y)| x * y)
            .sum();
        for (x, y) in a_chunks.zip(b_chunks) {
            for lane in 0..LANES {
                partial[lane] += x[lane] * y[lane];
            }
        }
        partial.iter().sum::<f32>() + tail
    }
}

/// `(channel, ky, kx)` of im2col row `row`.
fn split_col_row(geo: &ConvGeometry, row: usize) -> (usize, usize, usize) {
    let taps = geo.kernel[0] * geo.kernel[1];
    (
        row / taps,
        (row % taps) / geo.kernel[1],
        row % geo.kernel[1],
    )
}

/// The input row that output row `oy` reads through kernel row `ky`; `None` for a zero
/// padding row.
fn input_row(geo: &ConvGeometry, oy: usize, ky: usize) -> Option<usize> {
    let padded = oy * geo.stride[0] + ky; // row in the padded input
    match geo.border {
        Border::Zeros => padded
            .checked_sub(geo.padding[0])
            .filter(|&iy| iy < geo.input[0]),
        Border::Reflect => Some(reflect(padded, geo.padding[0], geo.input[0])),
    }
}

/// Input column read by output column `ox` through kernel column `kx`, for a reflected border.
fn reflect_column(geo: &ConvGeometry, ox: usize, kx: usize) -> usize {
    reflect(ox * geo.stride[1] + kx, geo.padding[1], geo.input[1])
}

/// The input row that row `padded_row` of the padded input holds: `None` for a zero padding
/// row and past the padded image (which only blocks overhanging the output read).
fn padded_source_row(geo: &ConvGeometry, padded_row: usize) -> Option<usize> {
    let (h, ph) = (geo.input[0], geo.padding[0]);
    match geo.border {
        Border::Zeros => padded_row.checked_sub(ph).filter(|&iy| iy < h),
        Border::Reflect => (padded_row < h + 2 * ph).then(|| reflect(padded_row, ph, h)),
    }
}

/// Fills the padding columns of a padded row whose interior (columns `p_w .. p_w + W`, as
/// far as the row reaches) is written: zeros, or the interior mirrored per `geo.border`;
/// zeros past the padded width.
fn fill_border_columns(geo: &ConvGeometry, row: &mut [f32]) {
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

/// Index into a side of `len` of position `padded` in the reflection-padded side (`pad` extra
/// on each end, `pad < len`): −1 → 1, len → len − 2.
fn reflect(padded: usize, pad: usize, len: usize) -> usize {
    if padded < pad {
        pad - padded
    } else if padded - pad < len {
        padded - pad
    } else {
        2 * (len - 1) - (padded - pad)
    }
}

/// The output columns `[first, last)` whose input column through kernel column `kx` lies inside
/// the image (the others read zero padding).
fn valid_columns(geo: &ConvGeometry, kx: usize) -> (usize, usize) {
    let [_, out_w] = geo.output().expect("valid geometry");
    inside_outputs(out_w, geo.input[1], geo.stride[1], geo.padding[1], kx)
}

simd_kernel! {
    /// One output row of im2col: input row `src` read through kernel column `kx`.
    fn gather_row(geo: &ConvGeometry, kx: usize, src: &[f32], dst: &mut [f32]) {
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

/// A raw row-major-or-strided matrix operand: base pointer, row stride, column stride.
#[derive(Clone, Copy)]
struct Mat {
    ptr: *mut f32,
    row_stride: usize,
    col_stride: usize,
}

impl Mat {
    fn new(ptr: *mut f32, row_stride: usize, col_stride: usize) -> Self {
        Self {
            ptr,
            row_stride,
            col_stride,
        }
    }
}

/// `dst (m × n) = [dst +] lhs (m × k) · rhs (k × n)`, single-threaded.
///
/// # Safety
/// Every operand must address `m × k`, `k × n` and `m × n` valid elements through its
/// strides, and `dst` must not alias `lhs` or `rhs`.
unsafe fn matmul(dst: Mat, accumulate: bool, [m, n, k]: [usize; 3], lhs: Mat, rhs: Mat) {
    let stride = |s: usize| s as isize;
    // SAFETY: forwarded from the caller.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.ptr,
            stride(dst.col_stride),
            stride(dst.row_stride),
            accumulate,
            lhs.ptr,
            stride(lhs.col_stride),
            stride(lhs.row_stride),
            rhs.ptr,
            stride(rhs.col_stride),
            stride(rhs.row_stride),
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// A pointer that worker threads write through at disjoint offsets.
#[derive(Clone, Copy)]
struct SharedMut(*mut f32);

// SAFETY: every user writes disjoint ranges (documented at each use).
unsafe impl Send for SharedMut {}
// SAFETY: as above.
unsafe impl Sync for SharedMut {}

impl SharedMut {
    fn get(self) -> *mut f32 {
        self.0
    }
}

/// Runs `work` on one contiguous chunk of bands per worker thread.
fn for_each_band_chunk(bands: Vec<Band>, work: impl Fn(&[Band]) + Sync + Send) {
    map_band_chunks(bands, |chunk| work(chunk));
}

/// Splits `bands` into one contiguous chunk per worker thread (fewer when there are fewer
/// bands) and maps each chunk on the pool.
fn map_band_chunks<T: Send>(bands: Vec<Band>, work: impl Fn(&[Band]) -> T + Sync + Send) -> Vec<T> {
    let chunk = bands
        .len()
        .div_ceil(rayon::current_num_threads().max(1))
        .max(1);
    bands.par_chunks(chunk).map(work).collect()
}

/// Element-wise sum of equally long vectors (zeros of `len` when there are none).
fn sum_vectors(mut parts: Vec<Vec<f32>>, len: usize) -> Vec<f32> {
    let mut total = parts.pop().unwrap_or_else(|| vec![0.0; len]);
    for part in parts {
        for (t, p) in total.iter_mut().zip(part) {
            *t += p;
        }
    }
    total
}

fn check_lengths(geo: &ConvGeometry, got: usize, expected: usize, what: &str) {
    assert!(geo.is_valid(), "invalid convolution geometry {geo:?}");
    assert_eq!(got, expected, "{what} length for {geo:?}");
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng, rngs::StdRng};

    /// Direct six-loop convolution in f64: the reference the banded kernels must match.
    fn naive_forward(geo: &ConvGeometry, x: &[f32], w: &[f32], b: Option<&[f32]>) -> Vec<f64> {
        let [oh, ow] = geo.output().unwrap();
        let [h, wd] = geo.input;
        let [kh, kw] = geo.kernel;
        let mut out = vec![0.0f64; geo.batch * geo.c_out * oh * ow];
        for n in 0..geo.batch {
            for o in 0..geo.c_out {
                for oy in 0..oh {
                    for ox in 0..ow {
                        let mut acc = b.map_or(0.0, |b| f64::from(b[o]));
                        for c in 0..geo.c_in {
                            for ky in 0..kh {
                                for kx in 0..kw {
                                    let iy = (oy * geo.stride[0] + ky) as isize
                                        - geo.padding[0] as isize;
                                    let ix = (ox * geo.stride[1] + kx) as isize
                                        - geo.padding[1] as isize;
                                    let (iy, ix) = match geo.border {
                                        Border::Reflect => (mirror(iy, h), mirror(ix, wd)),
                                        Border::Zeros => (iy, ix),
                                    };
                                    if iy < 0 || ix < 0 || iy >= h as isize || ix >= wd as isize {
                                        continue;
                                    }
                                    let xv = x
                                        [((n * geo.c_in + c) * h + iy as usize) * wd + ix as usize];
                                    let wv = w[((o * geo.c_in + c) * kh + ky) * kw + kx];
                                    acc += f64::from(xv) * f64::from(wv);
                                }
                            }
                        }
                        out[((n * geo.c_out + o) * oh + oy) * ow + ox] = acc;
                    }
                }
            }
        }
        out
    }

    /// Reflection of a signed index into `0..len` (written independently of `reflect`).
    fn mirror(i: isize, len: usize) -> isize {
        let last = len as isize - 1;
        if i < 0 {
            -i
        } else if i > last {
            2 * last - i
        } else {
            i
        }
    }

    fn random(rng: &mut StdRng, len: usize) -> Vec<f32> {
        (0..len).map(|_| rng.random_range(-1.0f32..1.0)).collect()
    }

    fn assert_close(ours: &[f32], reference: &[f64], what: &str, geo: &ConvGeometry) {
        assert_eq!(ours.len(), reference.len(), "{what} {geo:?}");
        for (i, (a, b)) in ours.iter().zip(reference).enumerate() {
            assert!(
                (f64::from(*a) - b).abs() <= 1e-4 * b.abs().max(1.0),
                "{what} [{i}]: {a} vs {b} for {geo:?}"
            );
        }
    }

    fn geometries() -> Vec<ConvGeometry> {
        let g = |batch, c_in, c_out, input, kernel, stride, padding| ConvGeometry {
            batch,
            c_in,
            c_out,
            input,
            kernel,
            stride,
            padding,
            border: Border::Zeros,
        };
        let reflect = |geo: ConvGeometry| ConvGeometry {
            border: Border::Reflect,
            ..geo
        };
        vec![
            g(2, 3, 4, [9, 11], [3, 3], [1, 1], [1, 1]),
            g(1, 3, 5, [13, 17], [7, 7], [2, 2], [3, 3]), // ResNet stem
            g(3, 4, 6, [8, 10], [3, 3], [2, 2], [1, 1]),
            g(2, 5, 3, [6, 7], [1, 1], [2, 2], [0, 0]), // shortcut projection
            g(1, 8, 2, [10, 12], [5, 5], [2, 2], [2, 2]),
            g(2, 2, 3, [5, 6], [3, 3], [1, 1], [0, 0]), // reflection-padded decoder conv
            g(1, 2, 2, [4, 9], [3, 2], [1, 3], [2, 0]), // uneven kernel, stride, padding
            g(1, 2, 3, [2, 2], [3, 3], [1, 1], [1, 1]), // kernel larger than the image
            reflect(g(2, 3, 4, [5, 7], [3, 3], [1, 1], [1, 1])), // the decoder's convs
            reflect(g(1, 2, 3, [2, 2], [3, 3], [1, 1], [1, 1])), // smallest reflectable side
            reflect(g(1, 3, 2, [6, 9], [5, 5], [2, 1], [2, 3])),
            // More than STREAMED_MAX_OUT output channels: im2col + matrix product.
            reflect(g(2, 4, 7, [6, 5], [3, 3], [1, 1], [1, 1])),
            g(1, 3, 6, [7, 8], [3, 2], [2, 1], [1, 0]),
            // Stride 1 and more than STREAMED_MAX_OUT: the input gradient as a convolution.
            g(2, 3, 5, [5, 6], [3, 3], [1, 1], [1, 1]),
            g(1, 2, 6, [5, 7], [2, 3], [1, 1], [0, 2]),
            reflect(g(1, 2, 5, [4, 6], [3, 5], [1, 1], [1, 2])),
            // 3x3 stride 1 with at least 16 inputs: Winograd (F(4x4, 3x3) forward, F(2x2, 3x3)
            // weight gradient), output sides that are and are not multiples of the tiles
            // (tiles overhanging the output), padding 0–2, both borders.
            g(2, 16, 6, [9, 11], [3, 3], [1, 1], [1, 1]),
            reflect(g(1, 16, 5, [8, 10], [3, 3], [1, 1], [1, 1])),
            g(1, 16, 5, [11, 10], [3, 3], [1, 1], [0, 0]),
            g(1, 16, 5, [7, 7], [3, 3], [1, 1], [2, 2]),
            // … and as the input gradient of a 16-output convolution.
            g(1, 5, 16, [8, 9], [3, 3], [1, 1], [1, 1]),
            // 5x5, 7x7 and 3x3 stride 2 with 8–64 outputs: the direct kernel (with AVX-512),
            // a partial channel block, partial and whole pixel blocks, both borders, strides 1
            // and 2.
            g(1, 3, 10, [13, 40], [7, 7], [2, 2], [3, 3]),
            reflect(g(2, 4, 8, [9, 70], [5, 5], [2, 1], [2, 2])),
            g(1, 2, 16, [6, 35], [5, 5], [1, 1], [2, 2]),
            g(2, 5, 12, [9, 70], [3, 3], [2, 2], [1, 1]),
        ]
    }

    #[test]
    fn the_test_geometries_reach_every_kernel() {
        let all = geometries();
        let winograd = all.iter().filter(|g| winograd::applies(g)).count();
        assert_eq!(winograd, 4, "forward and weight gradient through Winograd");
        let transposed = all
            .iter()
            .filter(|g| g.stride == [1, 1] && winograd::applies(&transposed_geometry(g)))
            .count();
        assert_eq!(transposed, 1, "an input gradient through Winograd");
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") {
            let direct = |wide: bool| {
                let blocking = |g: &ConvGeometry| (g.c_out > STREAMED_MAX_OUT) == wide;
                all.iter()
                    .filter(|g| direct::applies(g) && blocking(g))
                    .count()
            };
            assert_eq!(
                direct(true),
                4,
                "forward through the direct kernel's wide blocks"
            );
            assert!(
                direct(false) >= 3,
                "forward through the direct kernel's long blocks"
            );
        }
        assert!(all.iter().any(|g| g.streams()) && all.iter().any(|g| !g.streams()));
        assert!(
            all.iter().any(|g| g.stride != [1, 1] && !g.streams()),
            "scatter path"
        );
        assert!(
            all.iter().any(|g| splits_columns(g) && !g.streams()),
            "column phases"
        );
    }

    #[test]
    fn forward_matches_the_direct_convolution() {
        let mut rng = StdRng::seed_from_u64(7);
        for geo in geometries() {
            let x = random(&mut rng, geo.batch * geo.input_len());
            let w = random(&mut rng, geo.c_out * geo.col_rows());
            let b = random(&mut rng, geo.c_out);
            for bias in [None, Some(b.as_slice())] {
                let ours = conv2d_forward(&geo, &x, &w, &Epilogue::new(bias, Activation::Identity));
                assert_close(&ours, &naive_forward(&geo, &x, &w, bias), "forward", &geo);
            }
        }
    }

    #[test]
    fn channel_split_forward_matches_the_direct_convolution() {
        // Deep layers at a tiny resolution split output channels over the threads
        // (`splits_channels`): stride 1 and 2, zero and reflected borders, a batch of 2, and 40
        // outputs (not a multiple of the 16-channel blocks), with bias and ReLU.
        let base = ConvGeometry {
            batch: 2,
            c_in: 256,
            c_out: 40,
            input: [4, 5],
            kernel: [3, 3],
            stride: [1, 1],
            padding: [1, 1],
            border: Border::Zeros,
        };
        let cases = [
            base,
            ConvGeometry {
                border: Border::Reflect,
                ..base
            },
            ConvGeometry {
                input: [6, 9],
                stride: [2, 2],
                ..base
            },
        ];
        let mut rng = StdRng::seed_from_u64(9);
        for geo in cases {
            assert!(splits_channels(&geo) && !winograd::applies(&geo), "{geo:?}");
            let x = random(&mut rng, geo.batch * geo.input_len());
            let w = random(&mut rng, geo.c_out * geo.col_rows());
            let b = random(&mut rng, geo.c_out);
            let relu = |v: f64| if v < 0.0 { 0.0 } else { v };
            let reference: Vec<f64> = naive_forward(&geo, &x, &w, Some(&b))
                .into_iter()
                .map(relu)
                .collect();
            let ours = conv2d_forward(&geo, &x, &w, &Epilogue::new(Some(&b), Activation::Relu));
            assert_close(&ours, &reference, "forward", &geo);
        }
    }

    #[test]
    fn winograd_stays_within_the_error_bound_of_a_direct_f32_sum() {
        // F(4x4, 3x3)'s transforms amplify rounding (terms scaled by up to 8), so on a long
        // channel sum (576 terms: 64 inputs, like the nets' 64-channel layers) an output that
        // cancels to near zero can miss `assert_close`'s 1e-4. The criterion held here is the
        // worst-case error of a direct f32 sum of the same terms (not a proven bound for
        // F(4x4), whose transforms add their own rounding), γ_K·Σ|w·x| with
        // γ_K = K·u / (1 − K·u) (Higham, Accuracy and Stability of Numerical Algorithms,
        // §3.1); Σ|w·x| is the direct convolution of |x| by |w|.
        let geo = ConvGeometry {
            batch: 1,
            c_in: 64,
            c_out: 20,
            input: [16, 18],
            kernel: [3, 3],
            stride: [1, 1],
            padding: [1, 1],
            border: Border::Reflect,
        };
        assert!(winograd::applies(&geo));
        let mut rng = StdRng::seed_from_u64(5);
        let x = random(&mut rng, geo.input_len());
        let w = random(&mut rng, geo.c_out * geo.col_rows());
        let reference = naive_forward(&geo, &x, &w, None);
        let abs = |v: &[f32]| v.iter().map(|v| v.abs()).collect::<Vec<f32>>();
        let magnitudes = naive_forward(&geo, &abs(&x), &abs(&w), None);
        let terms = geo.col_rows() as f64;
        let u = f64::from(f32::EPSILON) / 2.0;
        let gamma = terms * u / (1.0 - terms * u);
        let ours = conv2d_forward(&geo, &x, &w, &Epilogue::new(None, Activation::Identity));
        for (i, ((a, b), m)) in ours.iter().zip(&reference).zip(&magnitudes).enumerate() {
            let error = (f64::from(*a) - b).abs();
            assert!(error <= gamma * m, "[{i}]: {a} vs {b}, bound {}", gamma * m);
        }
    }

    /// The gradients are checked through the adjoint identity: for the linear map
    /// `x ↦ conv(x, w)`, `⟨g, conv(x, w)⟩ = ⟨input_grad(w, g), x⟩ = ⟨weight_grad(x, g), w⟩`,
    /// and element-wise through unit probes of the direct convolution.
    #[test]
    fn gradients_are_the_adjoints_of_the_direct_convolution() {
        let mut rng = StdRng::seed_from_u64(11);
        for geo in geometries() {
            let x = random(&mut rng, geo.batch * geo.input_len());
            let w = random(&mut rng, geo.c_out * geo.col_rows());
            let g = random(&mut rng, geo.batch * geo.output_len());
            let dot =
                |a: &[f64], b: &[f32]| a.iter().zip(b).map(|(p, q)| p * f64::from(*q)).sum::<f64>();
            let grad_x = conv2d_input_grad(&geo, &w, &g);
            let grad_w = conv2d_weight_grad(&geo, &x, &g);
            // d⟨g, conv(x, w)⟩ / dx_i = ⟨g, conv(e_i, w)⟩.
            let mut expected_x = Vec::with_capacity(x.len());
            for i in 0..x.len() {
                let mut probe = vec![0.0f32; x.len()];
                probe[i] = 1.0;
                expected_x.push(dot(&naive_forward(&geo, &probe, &w, None), &g));
            }
            assert_close(&grad_x, &expected_x, "input gradient", &geo);
            let mut expected_w = Vec::with_capacity(w.len());
            for i in 0..w.len() {
                let mut probe = vec![0.0f32; w.len()];
                probe[i] = 1.0;
                expected_w.push(dot(&naive_forward(&geo, &x, &probe, None), &g));
            }
            assert_close(&grad_w, &expected_w, "weight gradient", &geo);
            let zeros = vec![0.0f32; geo.c_out * geo.col_rows()];
            let expected_b: Vec<f64> = (0..geo.c_out)
                .map(|o| {
                    let mut probe = vec![0.0f32; geo.c_out];
                    probe[o] = 1.0;
                    dot(&naive_forward(&geo, &x, &zeros, Some(&probe)), &g)
                })
                .collect();
            assert_close(
                &conv2d_bias_grad(&geo, &g),
                &expected_b,
                "bias gradient",
                &geo,
            );
        }
    }

    #[test]
    fn many_bands_give_the_same_result_as_one() {
        // Tall and wide enough that the band budget splits the image into many bands, checked
        // against the direct convolution through the adjoint identities
        // ⟨g, conv(x, w)⟩ = ⟨input_grad, x⟩ = ⟨weight_grad, w⟩, for every input-gradient path:
        // streamed forward (2 outputs), Winograd (stride 1, 16 inputs), and the two-phase
        // scatter with a zero border and with a reflected one (scattered on the padded image),
        // and a 7x7 stride-2 stem (im2col from column phases).
        let base = ConvGeometry {
            batch: 2,
            c_in: 16,
            c_out: 8,
            input: [40, 600],
            kernel: [3, 3],
            stride: [1, 1],
            padding: [1, 1],
            border: Border::Reflect,
        };
        let cases = [
            ConvGeometry { c_out: 2, ..base },
            base,
            ConvGeometry {
                stride: [2, 2],
                border: Border::Zeros,
                ..base
            },
            ConvGeometry {
                stride: [2, 2],
                padding: [2, 2],
                ..base
            },
            ConvGeometry {
                kernel: [7, 7],
                stride: [2, 2],
                padding: [3, 3],
                border: Border::Zeros,
                ..base
            },
        ];
        for geo in cases {
            let bands = geo.bands(geo.scatter_min_rows()).len();
            assert!(bands > 4, "{bands} bands for {geo:?}");
            let mut rng = StdRng::seed_from_u64(3);
            let x = random(&mut rng, geo.batch * geo.input_len());
            let w = random(&mut rng, geo.c_out * geo.col_rows());
            let reference = naive_forward(&geo, &x, &w, None);
            let ours = conv2d_forward(&geo, &x, &w, &Epilogue::new(None, Activation::Identity));
            assert_close(&ours, &reference, "forward", &geo);
            let g = random(&mut rng, geo.batch * geo.output_len());
            let lhs: f64 = reference
                .iter()
                .zip(&g)
                .map(|(a, b)| a * f64::from(*b))
                .sum();
            let inner = |a: &[f32], b: &[f32]| -> f64 {
                a.iter()
                    .zip(b)
                    .map(|(p, q)| f64::from(*p) * f64::from(*q))
                    .sum()
            };
            let via_x = inner(&conv2d_input_grad(&geo, &w, &g), &x);
            let via_w = inner(&conv2d_weight_grad(&geo, &x, &g), &w);
            for rhs in [via_x, via_w] {
                assert!(
                    (lhs - rhs).abs() < 1e-3 * lhs.abs().max(1.0),
                    "{lhs} {rhs} {geo:?}"
                );
            }
        }
    }

    #[test]
    fn degenerate_geometries_are_reported_invalid() {
        let base = geometries()[0];
        assert!(base.is_valid());
        assert!(
            !ConvGeometry {
                stride: [0, 1],
                ..base
            }
            .is_valid()
        );
        assert!(!ConvGeometry { batch: 0, ..base }.is_valid());
        assert!(
            !ConvGeometry {
                kernel: [12, 3],
                padding: [0, 0],
                ..base
            }
            .is_valid()
        );
        let reflect = ConvGeometry {
            border: Border::Reflect,
            input: [3, 3],
            padding: [3, 3],
            ..base
        };
        assert!(
            !reflect.is_valid(),
            "reflection padding must be smaller than the side"
        );
    }

    #[test]
    fn fused_activations_pass_nan_through() {
        let geo = geometries()[0];
        let mut x = vec![0.5f32; geo.batch * geo.input_len()];
        x[0] = f32::NAN;
        let w = vec![0.1f32; geo.c_out * geo.col_rows()];
        let activations = [
            Activation::Relu,
            Activation::Elu { alpha: 1.0 },
            Activation::Sigmoid,
        ];
        for activation in activations {
            let out = conv2d_forward(&geo, &x, &w, &Epilogue::new(None, activation));
            assert!(out[0].is_nan(), "{activation:?} hid a NaN");
        }
        assert!(exp_m1_non_positive(f32::NAN).is_nan());
        assert!(!Activation::Elu { alpha: -1.0 }.is_fusable());
        assert!(!Activation::Elu { alpha: f32::NAN }.is_fusable());
    }

    #[test]
    fn fast_exp_m1_is_accurate_on_the_non_positive_axis() {
        let mut worst = 0.0f64;
        for i in 0..=200_000 {
            let y = -(i as f32) * 1e-3 * (1.0 + (i % 7) as f32 * 0.1); // 0 .. −340
            let exact = f64::from(y).exp_m1();
            worst = worst.max((f64::from(exp_m1_non_positive(y)) - exact).abs());
        }
        assert!(worst < 1.5e-7, "worst absolute error {worst}");
        assert_eq!(exp_m1_non_positive(0.0), 0.0);
        assert_eq!(exp_m1_non_positive(f32::NEG_INFINITY), -1.0);
    }

    #[test]
    fn fused_activations_and_their_gradients_match_the_definitions() {
        let geo = geometries()[8];
        let mut rng = StdRng::seed_from_u64(5);
        let x = random(&mut rng, geo.batch * geo.input_len());
        let w = random(&mut rng, geo.c_out * geo.col_rows());
        let plain = conv2d_forward(&geo, &x, &w, &Epilogue::new(None, Activation::Identity));
        for (activation, f) in [
            (Activation::Relu, (|v: f32| v.max(0.0)) as fn(f32) -> f32),
            (Activation::Elu { alpha: 0.7 }, |v: f32| {
                if v > 0.0 { v } else { 0.7 * (v.exp() - 1.0) }
            }),
            (Activation::Sigmoid, |v: f32| 1.0 / (1.0 + (-v).exp())),
        ] {
            let fused = conv2d_forward(&geo, &x, &w, &Epilogue::new(None, activation));
            for (a, p) in fused.iter().zip(&plain) {
                assert!((a - f(*p)).abs() < 1e-6, "{activation:?}: {a} vs {}", f(*p));
            }
            // Chain rule from the output alone equals the central difference of f.
            let mut grad = vec![1.0f32; fused.len()];
            activation.backward_in_place(&fused, &mut grad);
            for ((g, p), _) in grad.iter().zip(&plain).zip(0..) {
                if p.abs() < 1e-3 {
                    continue; // the kink
                }
                let h = 1e-3f64;
                let fd = (f64::from(f((*p as f64 + h) as f32))
                    - f64::from(f((*p as f64 - h) as f32)))
                    / (2.0 * h);
                assert!(
                    (f64::from(*g) - fd).abs() < 1e-2,
                    "{activation:?} at {p}: {g} vs {fd}"
                );
            }
        }
    }
}
