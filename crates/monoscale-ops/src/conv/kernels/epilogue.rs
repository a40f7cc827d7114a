//! What the forward kernels do to a band's channel sums before they leave the cache: scale,
//! bias, residual and activation ([`Epilogue`]).

use crate::activation::{Activation, exp_m1_non_positive, sigmoid};

use super::geometry::{ConvGeometry, check_lengths};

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
    pub(super) fn apply(&self, values: &mut [f32], channel: usize, start: usize) {
        let scale = self.scale.map_or(1.0, |scale| scale[channel]);
        let offset = self.bias.map_or(0.0, |bias| bias[channel]);
        let residual = self.residual.map(|r| &r[start..][..values.len()]);
        apply_epilogue(self.activation, values, [scale, offset], residual);
    }

    /// Checks the slices' lengths against `geo` (panics with the mismatch, like
    /// [`conv2d_forward`]'s other checks).
    pub(super) fn check(&self, geo: &ConvGeometry) {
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
    pub(super) fn apply_epilogue(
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

/// `v ← f(v · scale + offset [+ residual])`, inlined into [`apply_epilogue`]'s
/// target-specific versions.
#[inline(always)]
pub(super) fn map_affine(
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
