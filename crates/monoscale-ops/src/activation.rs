//! The activations the kernels apply as they write a layer's output ([`Activation`]), their
//! derivatives recovered from the output alone, and [`activate`], the same map with burn's
//! element-wise ops for the paths that do not fuse it.

use burn::tensor::Tensor;
use burn::tensor::activation::{elu, relu, sigmoid as burn_sigmoid};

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

/// `1 / (1 + exp(−y))` through [`exp_m1_non_positive`] of `−|y|` (no overflow at either
/// end; a NaN stays NaN). Inlined into the kernels' epilogues.
#[inline(always)]
pub(crate) fn sigmoid(y: f32) -> f32 {
    let t = exp_m1_non_positive(-y.abs()) + 1.0; // exp(−|y|) in (0, 1]
    let positive = 1.0 / (1.0 + t);
    if y >= 0.0 { positive } else { t * positive }
}

/// `exp(y) − 1` for `y ≤ 0`, branch-free so the ELU loop vectorises (libm's `expm1f` is a
/// scalar call per element). Range reduction `y = k·ln2 + r`, `|r| ≤ ln2/2`, then a degree-7
/// Taylor polynomial of `exp(r) − 1` (truncation below 2e-8 there) and `2^k` built from the
/// exponent bits; inputs below −87 (where `exp` underflows f32) give −1. Absolute error
/// below 1.5e-7 over (−∞, 0] (tested against f64). Inlined into the [`simd_kernel!`] clones.
#[inline(always)]
pub(crate) fn exp_m1_non_positive(y: f32) -> f32 {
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

/// `activation(x)` with burn's element-wise ops (the unfused path).
pub fn activate(x: Tensor<4>, activation: Activation) -> Tensor<4> {
    match activation {
        Activation::Identity => x,
        Activation::Relu => relu(x),
        Activation::Elu { alpha } => elu(x, f64::from(alpha)),
        Activation::Sigmoid => burn_sigmoid(x),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
        assert!(exp_m1_non_positive(f32::NAN).is_nan());
    }

    #[test]
    fn only_a_finite_positive_elu_is_fused() {
        assert!(Activation::Elu { alpha: 1.0 }.is_fusable());
        assert!(!Activation::Elu { alpha: -1.0 }.is_fusable());
        assert!(!Activation::Elu { alpha: f32::NAN }.is_fusable());
    }
}
