//! Which code computes a convolution layer: the one place that decides, so the entries in
//! [`super`] and the kernels only carry out the choice.
//!
//! # The decision
//! 1. **Route** ([`route`]): burn's convolution, the Flex kernels with their own backward
//!    step, or the Flex inference kernels.
//!    - The Flex kernels run when the device is Flex, every operand is `f32`, the weight's
//!      input channels match the input, the bias is `[C_out]`, the activation can be fused
//!      ([`crate::activation::Activation::is_fusable`]) and the shapes make a non-empty convolution (a reflected
//!      border narrower than each side). They cover dilation 1 and one group only; uneven or
//!      `Same` padding never gets here (see `module_spec`). Everything else is burn's.
//!    - The inference kernels (a per-channel scale and residual in the epilogue, the decoder's
//!      upsampling read inside the kernel) additionally need no autodiff on *any* operand (a
//!      module made `valid()` can still hold autodiff tensors next to an inference input;
//!      these kernels have no backward step) and the scale, residual and skip in the shapes
//!      the layer implies. An affine or upsampled layer that misses this is composed from
//!      burn's ops around the first route, which also differentiates it.
//! 2. **Forward kernel** ([`forward_kernel`], on the Flex route), in this order:
//!    - the direct kernel (x86-64 with AVX-512F): 5x5 and larger kernels or stride 2 with
//!      8–64 outputs, and any kernel with at most 4 outputs, where im2col's `k_h·k_w` copies
//!      of every input cost more than the product that reads them;
//!    - Winograd F(4x4, 3x3): 3x3 stride 1 with at least 16 inputs, more than 4 outputs and
//!      enough pixels per input channel to amortise the transformed filters (the two
//!      conditions exclude each other, so the order of these two does not matter);
//!    - the channel split: deep layers with so few output rows that row bands would
//!      multiply the weight by a sliver of columns; the threads split the output channels;
//!    - otherwise bands of output rows: im2col + gemm, or for at most 4 outputs one
//!      im2col row at a time (the product would be a matrix-vector product).
//! 3. **Gradients** ([`input_grad_kernel`], [`weight_grad_kernel`]): the input gradient of a
//!    stride-1 layer is itself a forward convolution (so step 2 picks its kernel), strided
//!    ones scatter the columns back (on the padded image for a reflected border); the weight
//!    gradient takes Winograd F(2x2, 3x3) where the forward would take Winograd, row bands
//!    otherwise.
//!
//! docs/performance.md has the measurements behind each threshold.

use burn::backend::DispatchDevice;
use burn::tensor::{DType, Device, Tensor};

use super::ConvSpec;
#[cfg(target_arch = "x86_64")]
use super::kernels::direct;
use super::kernels::{Border, ConvGeometry, splits_channels, winograd};

/// Which code computes a layer ([`route`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Route {
    /// burn's convolution and element-wise ops.
    Burn,
    /// The Flex kernels with their own backward step (also on autodiff devices).
    Kernels,
    /// The Flex kernels, inference-only ops allowed (scale, residual, upsampled input).
    InferenceKernels,
}

/// One convolution layer as the dispatch sees it: the input the convolution reads, its
/// weight and spec, and the optional operands of the fused entries.
pub(super) struct Layer<'a> {
    /// The input the convolution reads (`[B, C_in, H, W]`); for the upsampling entry the
    /// half-resolution map, read as twice its height and width.
    pub(super) input: &'a Tensor<4>,
    /// True when [`Self::input`] is read upsampled 2x.
    pub(super) upsampled: bool,
    /// `[C_out, C_in, k_h, k_w]`.
    pub(super) weight: &'a Tensor<4>,
    /// `[C_out]`.
    pub(super) bias: Option<&'a Tensor<1>>,
    /// Per-channel scale `[C_out]` (inference).
    pub(super) scale: Option<&'a Tensor<1>>,
    /// Added before the activation, the output's shape (inference).
    pub(super) residual: Option<&'a Tensor<4>>,
    /// Added to the upsampled input, its shape (inference).
    pub(super) skip: Option<&'a Tensor<4>>,
    /// Stride, padding, border, activation.
    pub(super) spec: &'a ConvSpec,
}

impl<'a> Layer<'a> {
    /// A plain layer: `input`, `weight`, `bias`, no inference operands.
    pub(super) fn new(
        input: &'a Tensor<4>,
        weight: &'a Tensor<4>,
        bias: Option<&'a Tensor<1>>,
        spec: &'a ConvSpec,
    ) -> Self {
        Self {
            input,
            upsampled: false,
            weight,
            bias,
            scale: None,
            residual: None,
            skip: None,
            spec,
        }
    }

    /// The shape the convolution reads: the input's, doubled in height and width when it is
    /// read upsampled.
    fn read_shape(&self) -> [usize; 4] {
        let [b, c, h, w] = self.input.dims();
        match self.upsampled {
            true => [b, c, 2 * h, 2 * w],
            false => [b, c, h, w],
        }
    }
}

/// Step 1 of the decision (module doc): which code computes `layer`.
pub(super) fn route(layer: &Layer) -> Route {
    let read = layer.read_shape();
    let geo = geometry(read, layer.weight.dims(), layer.spec);
    let [c_out, w_in, _, _] = layer.weight.dims();
    let on_flex = matches!(
        layer.input.device().inner().as_dispatch(),
        DispatchDevice::Flex(_)
    );
    let all_f32 = layer.input.dtype() == DType::F32
        && layer.weight.dtype() == DType::F32
        && layer.bias.is_none_or(|b| b.dtype() == DType::F32);
    let kernels = on_flex
        && all_f32
        && w_in == read[1]
        && layer.bias.is_none_or(|b| b.dims() == [c_out])
        && layer.spec.activation.is_fusable()
        && geo.is_valid();
    if !kernels {
        return Route::Burn;
    }
    let output = geo.output().map(|[h, w]| [read[0], c_out, h, w]);
    let scale_fits = layer
        .scale
        .is_none_or(|s| s.dtype() == DType::F32 && s.dims() == [c_out]);
    let residual_fits = layer
        .residual
        .is_none_or(|r| r.dtype() == DType::F32 && Some(r.dims()) == output);
    let skip_fits = layer
        .skip
        .is_none_or(|s| s.dtype() == DType::F32 && s.dims() == read);
    let mut devices = [layer.input.device(), layer.weight.device()]
        .into_iter()
        .chain(layer.bias.map(Tensor::device))
        .chain(layer.scale.map(Tensor::device))
        .chain(layer.residual.map(Tensor::device))
        .chain(layer.skip.map(Tensor::device));
    let no_autodiff = devices.all(|device: Device| !device.is_autodiff());
    if scale_fits && residual_fits && skip_fits && no_autodiff {
        Route::InferenceKernels
    } else {
        Route::Kernels
    }
}

/// The kernels' geometry of `spec` applied to an input of shape `x` (`[B, C_in, H, W]`) with
/// a weight of shape `weight` (`[C_out, C_in, k_h, k_w]`).
pub(super) fn geometry(x: [usize; 4], weight: [usize; 4], spec: &ConvSpec) -> ConvGeometry {
    let [batch, c_in, h, w] = x;
    let [c_out, _, kh, kw] = weight;
    ConvGeometry {
        batch,
        c_in,
        c_out,
        input: [h, w],
        kernel: [kh, kw],
        stride: spec.stride,
        padding: spec.padding,
        border: spec.border,
    }
}

/// The forward kernels (step 2 of the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum ForwardKernel {
    /// Register-blocked direct convolution (x86-64 with AVX-512F or AVX2 + FMA).
    #[cfg(target_arch = "x86_64")]
    Direct,
    /// Winograd F(4x4, 3x3).
    Winograd,
    /// Whole-image im2col, output channels split over the threads.
    ChannelSplit,
    /// Bands of output rows: im2col + gemm, or streamed for at most 4 outputs.
    Banded,
}

/// Step 2 of the decision (module doc): the forward kernel of a valid geometry.
pub(super) fn forward_kernel(geo: &ConvGeometry) -> ForwardKernel {
    #[cfg(target_arch = "x86_64")]
    if direct::applies(geo) {
        return ForwardKernel::Direct;
    }
    if winograd::applies(geo) {
        ForwardKernel::Winograd
    } else if splits_channels(geo) {
        ForwardKernel::ChannelSplit
    } else {
        ForwardKernel::Banded
    }
}

/// The input-gradient kernels (step 3 of the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum InputGradKernel {
    /// A forward convolution of the output gradient with the flipped, transposed weight.
    AsConvolution,
    /// Columns scattered back onto the input rows (zero border).
    Scatter,
    /// Columns scattered onto the padded image, the mirrored border folded back.
    ScatterPadded,
}

/// Step 3 of the decision (module doc): the input-gradient kernel of a valid geometry.
pub(super) fn input_grad_kernel(geo: &ConvGeometry) -> InputGradKernel {
    let fits =
        geo.border == Border::Reflect || (0..2).all(|axis| geo.padding[axis] < geo.kernel[axis]);
    if geo.stride == [1, 1] && fits {
        InputGradKernel::AsConvolution
    } else if geo.border == Border::Reflect {
        InputGradKernel::ScatterPadded
    } else {
        InputGradKernel::Scatter
    }
}

/// The weight-gradient kernels (step 3 of the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum WeightGradKernel {
    /// Winograd F(2x2, 3x3).
    Winograd,
    /// A product per band of output rows (streamed for at most 4 outputs), summed.
    Banded,
}

/// Step 3 of the decision (module doc): the weight-gradient kernel of a valid geometry.
pub(super) fn weight_grad_kernel(geo: &ConvGeometry) -> WeightGradKernel {
    if winograd::applies(geo) {
        WeightGradKernel::Winograd
    } else {
        WeightGradKernel::Banded
    }
}
