//! 2-D convolution for the nets: on the Flex CPU backend (with or without autodiff) it runs
//! banded im2col kernels with their own backward pass ([`kernels`]); everywhere else, and for
//! what those kernels do not cover (dilation, groups, uneven padding, other float types), it is
//! burn's `conv2d`. Same values either way (tested), so checkpoints and ImageNet weights do not
//! care which path ran.
//!
//! Why: Flex's own convolution re-lays the input out and builds the whole im2col matrix before
//! one matrix product, and computes the weight gradient as a convolution whose kernel is the
//! output gradient (many skinny products). README "Networks" has the measurements.

mod flex;
mod kernels;

use burn::backend::{Dispatch, DispatchDevice};
use burn::nn::PaddingConfig2d;
use burn::nn::conv::Conv2d;
use burn::tensor::activation::{elu, relu};
use burn::tensor::ops::{ConvOptions, PadMode};
use burn::tensor::{DType, Tensor, TensorData};

use flex::BandedConvBackend;
use kernels::ConvGeometry;
pub use kernels::{Activation, Border};

/// A convolution with symmetric padding, its border and a fused activation: what
/// [`conv2d_fused`] runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConvSpec {
    /// Vertical and horizontal stride.
    pub stride: [usize; 2],
    /// Padding on both sides of each axis.
    pub padding: [usize; 2],
    /// What the padding holds.
    pub border: Border,
    /// Applied to the output.
    pub activation: Activation,
}

/// `activation(conv2d(pad(x), weight, bias))` with `pad` as `spec.border` says: one kernel on
/// Flex, padding + burn's convolution + activation elsewhere.
///
/// # Shapes
/// `x`: `[B, C_in, H, W]`, `weight`: `[C_out, C_in, k_h, k_w]`, `bias`: `[C_out]`; returns
/// `[B, C_out, H_out, W_out]`.
pub fn conv2d_fused(
    x: Tensor<4>,
    weight: Tensor<4>,
    bias: Option<Tensor<1>>,
    spec: ConvSpec,
) -> Tensor<4> {
    if runs_banded(&x, &weight, &bias, &spec) {
        let c_out = weight.dims()[0];
        let bias = bias.unwrap_or_else(|| {
            Tensor::from_data(
                TensorData::new(vec![0.0f32; c_out], [c_out]),
                &weight.device(),
            )
        });
        let out = <Dispatch as BandedConvBackend>::banded_conv2d(
            x.into_dispatch(),
            weight.into_dispatch(),
            bias.into_dispatch(),
            spec,
        );
        return Tensor::from_dispatch(out);
    }
    let [ph, pw] = spec.padding;
    let (x, padding) = match spec.border {
        Border::Zeros => (x, spec.padding),
        Border::Reflect => (x.pad((pw, pw, ph, ph), PadMode::Reflect), [0, 0]),
    };
    let options = ConvOptions::new(spec.stride, padding, [1, 1], 1);
    activate(
        burn::tensor::module::conv2d(x, weight, bias, options),
        spec.activation,
    )
}

/// Applies a burn [`Conv2d`] module (its weight, bias, stride and padding) through
/// [`conv2d_fused`]; `Same` or uneven padding, dilation and groups go to the module's own
/// forward (and `activation` is applied after it).
///
/// # Shapes
/// `x`: `[B, C_in, H, W]`; returns `[B, C_out, H_out, W_out]`.
pub fn forward(conv: &Conv2d, x: Tensor<4>, activation: Activation) -> Tensor<4> {
    let bias = conv.bias.as_ref().map(|bias| bias.val());
    forward_with(conv, x, conv.weight.val(), bias, activation)
}

/// [`forward`] with the module's stride and padding but the given weight and bias (a folded
/// BatchNorm, standardised weights).
///
/// # Shapes
/// `x`: `[B, C_in, H, W]`, `weight`: the module's weight shape, `bias`: `[C_out]`; returns
/// `[B, C_out, H_out, W_out]`.
pub fn forward_with(
    conv: &Conv2d,
    x: Tensor<4>,
    weight: Tensor<4>,
    bias: Option<Tensor<1>>,
    activation: Activation,
) -> Tensor<4> {
    let padding = match conv.padding {
        PaddingConfig2d::Valid => Some([0, 0]),
        PaddingConfig2d::Explicit(top, left, bottom, right) => {
            (top == bottom && left == right).then_some([top, left])
        }
        PaddingConfig2d::Same => None,
    };
    match padding {
        Some(padding) if conv.dilation == [1, 1] && conv.groups == 1 => {
            let spec = ConvSpec {
                stride: conv.stride,
                padding,
                border: Border::Zeros,
                activation,
            };
            conv2d_fused(x, weight, bias, spec)
        }
        _ => {
            let mut module = conv.clone();
            module.weight = burn::module::Param::from_tensor(weight);
            module.bias = bias.map(burn::module::Param::from_tensor);
            activate(module.forward(x), activation)
        }
    }
}

/// `activation(x)` with burn's element-wise ops (the unfused path).
pub fn activate(x: Tensor<4>, activation: Activation) -> Tensor<4> {
    match activation {
        Activation::Identity => x,
        Activation::Relu => relu(x),
        Activation::Elu { alpha } => elu(x, f64::from(alpha)),
    }
}

/// The kernels' geometry of `spec` applied to an input of shape `x` (`[B, C_in, H, W]`) with
/// a weight of shape `weight` (`[C_out, C_in, k_h, k_w]`).
fn geometry(x: [usize; 4], weight: [usize; 4], spec: &ConvSpec) -> ConvGeometry {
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

/// True when the banded kernels apply: Flex device, `f32`, a fusable activation, and shapes
/// that make a non-empty convolution (for a reflected border, padding smaller than each side).
fn runs_banded(
    x: &Tensor<4>,
    weight: &Tensor<4>,
    bias: &Option<Tensor<1>>,
    spec: &ConvSpec,
) -> bool {
    let on_flex = matches!(x.device().inner().as_dispatch(), DispatchDevice::Flex(_));
    let all_f32 = x.dtype() == DType::F32
        && weight.dtype() == DType::F32
        && bias.as_ref().is_none_or(|b| b.dtype() == DType::F32);
    let [_, c_in, _, _] = x.dims();
    let [c_out, w_in, _, _] = weight.dims();
    let geo = geometry(x.dims(), weight.dims(), spec);
    let bias_fits = bias.as_ref().is_none_or(|b| b.dims() == [c_out]);
    on_flex
        && all_f32
        && w_in == c_in
        && bias_fits
        && spec.activation.is_fusable()
        && geo.is_valid()
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::conv::Conv2dConfig;
    use burn::tensor::activation::{elu, relu};
    use burn::tensor::{Device, Distribution};

    fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().try_to_vec::<f32>().unwrap()
    }

    fn assert_close(ours: &[f32], burns: &[f32], what: &str) {
        assert_eq!(ours.len(), burns.len(), "{what}");
        for (i, (a, b)) in ours.iter().zip(burns).enumerate() {
            assert!(
                (a - b).abs() <= 1e-4 * b.abs().max(1.0),
                "{what}[{i}]: {a} vs {b}"
            );
        }
    }

    /// Values and all three gradients of the banded path equal burn's own padding,
    /// convolution and activation on Flex, for the layer shapes the nets use (stem, strided,
    /// projection, reflection-padded decoder conv + ELU, head) and a fused ReLU.
    #[test]
    fn banded_path_equals_burns_ops_in_values_and_gradients() {
        let device = Device::flex().autodiff();
        let zeros = |stride, padding| ConvSpec {
            stride,
            padding,
            border: Border::Zeros,
            activation: Activation::Identity,
        };
        let elu_spec = ConvSpec {
            border: Border::Reflect,
            activation: Activation::Elu { alpha: 1.0 },
            ..zeros([1, 1], [1, 1])
        };
        let cases = [
            ([2, 3, 16, 20], [4, 3, 7, 7], zeros([2, 2], [3, 3]), true),
            ([3, 4, 9, 12], [6, 4, 3, 3], zeros([1, 1], [1, 1]), false),
            ([1, 5, 8, 10], [3, 5, 1, 1], zeros([2, 2], [0, 0]), false),
            ([1, 8, 11, 13], [4, 8, 5, 5], zeros([2, 2], [2, 2]), true),
            ([2, 4, 6, 7], [3, 4, 3, 3], elu_spec, true),
            (
                [2, 6, 5, 9],
                [1, 6, 3, 3],
                ConvSpec {
                    activation: Activation::Identity,
                    ..elu_spec
                },
                true,
            ),
            (
                [1, 3, 7, 6],
                [5, 3, 3, 3],
                ConvSpec {
                    activation: Activation::Relu,
                    ..zeros([1, 1], [1, 1])
                },
                false,
            ),
            // 16 inputs and enough pixels: Winograd forward and weight gradient, fused ELU.
            ([2, 16, 9, 10], [6, 16, 3, 3], elu_spec, true),
        ];
        for (x_shape, w_shape, spec, with_bias) in cases {
            let x = Tensor::<4>::random(x_shape, Distribution::Default, &device).require_grad();
            let w = Tensor::<4>::random(w_shape, Distribution::Default, &device).require_grad();
            let b = with_bias.then(|| {
                Tensor::<1>::random([w_shape[0]], Distribution::Default, &device).require_grad()
            });
            assert!(runs_banded(&x, &w, &b, &spec), "{spec:?}");
            let ours = conv2d_fused(x.clone(), w.clone(), b.clone(), spec);
            let [ph, pw] = spec.padding;
            let (padded, padding) = match spec.border {
                Border::Zeros => (x.clone(), spec.padding),
                Border::Reflect => (x.clone().pad((pw, pw, ph, ph), PadMode::Reflect), [0, 0]),
            };
            let options = ConvOptions::new(spec.stride, padding, [1, 1], 1);
            let reference = burn::tensor::module::conv2d(padded, w.clone(), b.clone(), options);
            let reference = match spec.activation {
                Activation::Identity => reference,
                Activation::Relu => relu(reference),
                Activation::Elu { alpha } => elu(reference, f64::from(alpha)),
            };
            let probe = Tensor::<4>::random(reference.dims(), Distribution::Default, &device);
            let case = format!("{x_shape:?} * {w_shape:?} {spec:?}");
            assert_close(
                &values(ours.clone()),
                &values(reference.clone()),
                &format!("values {case}"),
            );
            let grads = (ours * probe.clone()).sum().backward();
            let ref_grads = (reference * probe).sum().backward();
            let grad_of = |t: &Tensor<4>, g| values(t.grad(g).unwrap());
            assert_close(
                &grad_of(&x, &grads),
                &grad_of(&x, &ref_grads),
                &format!("dx {case}"),
            );
            assert_close(
                &grad_of(&w, &grads),
                &grad_of(&w, &ref_grads),
                &format!("dw {case}"),
            );
            if let Some(b) = &b {
                let grad = |g| values(b.grad(g).unwrap());
                assert_close(&grad(&grads), &grad(&ref_grads), &format!("db {case}"));
            }
        }
    }

    #[test]
    fn inference_path_equals_burns_convolution() {
        let device = Device::flex();
        let x = Tensor::<4>::random([2, 3, 10, 14], Distribution::Default, &device);
        let w = Tensor::<4>::random([5, 3, 3, 3], Distribution::Default, &device);
        let b = Tensor::<1>::random([5], Distribution::Default, &device);
        let spec = ConvSpec {
            stride: [1, 2],
            padding: [1, 0],
            border: Border::Zeros,
            activation: Activation::Identity,
        };
        assert!(runs_banded(&x, &w, &Some(b.clone()), &spec));
        let ours = conv2d_fused(x.clone(), w.clone(), Some(b.clone()), spec);
        let options = ConvOptions::new([1, 2], [1, 0], [1, 1], 1);
        let burns = burn::tensor::module::conv2d(x, w, Some(b), options);
        assert_close(&values(ours), &values(burns), "values");
    }

    #[test]
    fn what_the_kernels_do_not_cover_goes_to_burn() {
        let device = Device::flex();
        let x = Tensor::<4>::zeros([1, 4, 8, 8], &device);
        let w = Tensor::<4>::zeros([4, 2, 3, 3], &device);
        let spec = ConvSpec {
            stride: [1, 1],
            padding: [1, 1],
            border: Border::Zeros,
            activation: Activation::Identity,
        };
        // Weight for 2 input channels per group on a 4-channel input: not one group.
        assert!(!runs_banded(&x, &w, &None, &spec));
        // Grouped, dilated and `Same`-padded modules run their own forward, same values.
        let x = Tensor::<4>::random([1, 4, 8, 8], Distribution::Default, &device);
        let modules = [
            Conv2dConfig::new([4, 4], [3, 3])
                .with_groups(2)
                .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1)),
            Conv2dConfig::new([4, 4], [3, 3])
                .with_dilation([2, 2])
                .with_padding(PaddingConfig2d::Explicit(2, 2, 2, 2)),
            Conv2dConfig::new([4, 4], [3, 3]).with_padding(PaddingConfig2d::Same),
        ];
        for config in modules {
            let module = config.init(&device);
            let ours = forward(&module, x.clone(), Activation::Relu);
            let burns = relu(module.forward(x.clone()));
            assert_close(&values(ours), &values(burns), &format!("{config:?}"));
        }
        let w = Tensor::<4>::zeros([4, 4, 3, 3], &device);
        // A reflected border wider than the image is not a banded convolution either.
        let wide = ConvSpec {
            padding: [8, 8],
            border: Border::Reflect,
            ..spec
        };
        assert!(!runs_banded(&x, &w, &None, &wide));
    }
}
