//! 2-D convolution for burn tensors: on the Flex CPU backend (with or without autodiff) it
//! runs the crate's own kernels ([`kernels`]: banded im2col + gemm, Winograd, direct) with
//! their own backward pass; everywhere else, and for what those kernels do not cover
//! (dilation, groups, uneven padding, other float types), it is burn's `conv2d`. Same values
//! either way (tested), so checkpoints and ImageNet weights do not care which path ran.
//! [`dispatch`] is the one place that decides which code runs a layer, and why.
//!
//! Why own kernels: Flex's own convolution re-lays the input out and builds the whole im2col
//! matrix before one matrix product, and computes the weight gradient as a convolution whose
//! kernel is the output gradient (many skinny products). docs/performance.md has the
//! measurements.
//!
//! Entries: [`conv2d_fused`] (convolution, bias, activation), [`conv2d_affine`] (with a
//! per-channel scale and a residual, for inference), [`conv2d_upsampled`] (the decoder's
//! upsample + skip + convolution), and [`forward`], [`forward_with`], [`forward_affine`]
//! for burn [`Conv2d`] modules.

mod dispatch;
mod flex;
mod kernels;

use burn::backend::Dispatch;
use burn::nn::PaddingConfig2d;
use burn::nn::conv::Conv2d;
use burn::tensor::ops::{ConvOptions, PadMode};
use burn::tensor::{Tensor, TensorData};

use crate::activation::{Activation, activate};
use crate::upsample::upsample_nearest_x2;

use dispatch::{Layer, Route, route};
use flex::{BandedConvBackend, InferenceConvBackend};
pub use kernels::Border;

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
    if route(&Layer::new(&x, &weight, bias.as_ref(), &spec)) != Route::Burn {
        let bias = bias.unwrap_or_else(|| zero_bias(&weight));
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

/// `activation(conv2d(pad(x), weight) · scale + bias [+ residual])` per output channel, for
/// inference: a convolution followed by a BatchNorm on running statistics (`scale`, `bias`)
/// and, in a ResNet block, the shortcut added before the ReLU.
///
/// On Flex without autodiff one kernel applies the scale, bias, residual and activation as
/// it writes the output (no scaled copy of the weight, no extra passes over the output).
/// Elsewhere the scale is folded into a copy of the weight and the residual added with
/// burn's ops, which also differentiate it. Same values either way (tested).
///
/// # Shapes
/// `x`: `[B, C_in, H, W]`, `weight`: `[C_out, C_in, k_h, k_w]`, `scale` and `bias`:
/// `[C_out]`, `residual`: the output's shape; returns `[B, C_out, H_out, W_out]`.
pub fn conv2d_affine(
    x: Tensor<4>,
    weight: Tensor<4>,
    scale: Tensor<1>,
    bias: Tensor<1>,
    residual: Option<Tensor<4>>,
    spec: ConvSpec,
) -> Tensor<4> {
    let layer = Layer {
        scale: Some(&scale),
        residual: residual.as_ref(),
        ..Layer::new(&x, &weight, Some(&bias), &spec)
    };
    if route(&layer) == Route::InferenceKernels {
        let (x, weight) = (x.into_dispatch(), weight.into_dispatch());
        let (scale, bias) = (scale.into_dispatch(), bias.into_dispatch());
        let out = match residual {
            Some(residual) => <Dispatch as InferenceConvBackend>::affine_residual_conv2d(
                x,
                weight,
                scale,
                bias,
                residual.into_dispatch(),
                spec,
            ),
            None => <Dispatch as InferenceConvBackend>::affine_conv2d(x, weight, scale, bias, spec),
        };
        return Tensor::from_dispatch(out);
    }
    let c_out = weight.dims()[0];
    let weight = weight * scale.reshape([c_out, 1, 1, 1]); // [C_out, C_in, k_h, k_w]
    match residual {
        None => conv2d_fused(x, weight, Some(bias), spec),
        Some(residual) => {
            let linear = ConvSpec {
                activation: Activation::Identity,
                ..spec
            };
            activate(
                conv2d_fused(x, weight, Some(bias), linear) + residual,
                spec.activation,
            )
        }
    }
}

/// `activation(conv2d(pad(up2(low) [+ skip]), weight, bias))` with `up2` the nearest 2x
/// upsampling: the decoder's upsample, skip add and convolution. On Flex without autodiff the
/// kernel reads the upsampled rows (with the skip added) as it transforms its input, so the
/// full-resolution map is never written out (for the layers Winograd takes; the others get it
/// written first); elsewhere [`crate::upsample::upsample_nearest_x2`] then
/// [`conv2d_fused`]. Same values either way (tested).
///
/// # Shapes
/// `low`: `[B, C_in, H, W]`, `skip`: `[B, C_in, 2H, 2W]`, `weight`: `[C_out, C_in, k_h, k_w]`,
/// `bias`: `[C_out]`; returns the convolution of the `[B, C_in, 2H, 2W]` map.
pub fn conv2d_upsampled(
    low: Tensor<4>,
    skip: Option<Tensor<4>>,
    weight: Tensor<4>,
    bias: Option<Tensor<1>>,
    spec: ConvSpec,
) -> Tensor<4> {
    let layer = Layer {
        upsampled: true,
        skip: skip.as_ref(),
        ..Layer::new(&low, &weight, bias.as_ref(), &spec)
    };
    if route(&layer) != Route::InferenceKernels {
        return conv2d_fused(upsample_nearest_x2(low, skip), weight, bias, spec);
    }
    let bias = bias.unwrap_or_else(|| zero_bias(&weight));
    let (low, weight, bias) = (
        low.into_dispatch(),
        weight.into_dispatch(),
        bias.into_dispatch(),
    );
    let out = match skip {
        Some(skip) => <Dispatch as InferenceConvBackend>::upsampled_skip_conv2d(
            low,
            skip.into_dispatch(),
            weight,
            bias,
            spec,
        ),
        None => <Dispatch as InferenceConvBackend>::upsampled_conv2d(low, weight, bias, spec),
    };
    Tensor::from_dispatch(out)
}

/// [`conv2d_affine`] with a burn [`Conv2d`] module's weight, stride and padding; its own bias,
/// if any, is scaled with the sums: `activation((conv(x) + conv.bias) · scale + bias
/// [+ residual])`. `Same` or uneven padding, dilation and groups go to the module's forward
/// and burn's ops.
///
/// # Shapes
/// `x`: `[B, C_in, H, W]`, `scale` and `bias`: `[C_out]`, `residual`: the output's shape;
/// returns `[B, C_out, H_out, W_out]`.
pub fn forward_affine(
    conv: &Conv2d,
    x: Tensor<4>,
    scale: Tensor<1>,
    bias: Tensor<1>,
    residual: Option<Tensor<4>>,
    activation: Activation,
) -> Tensor<4> {
    let bias = match &conv.bias {
        Some(own) => own.val() * scale.clone() + bias,
        None => bias,
    }; // [C_out]
    match module_spec(conv, activation) {
        Some(spec) => conv2d_affine(x, conv.weight.val(), scale, bias, residual, spec),
        None => {
            let c_out = scale.dims()[0];
            let mut module = conv.clone();
            module.bias = None;
            let y = module.forward(x) * scale.reshape([1, c_out, 1, 1])
                + bias.reshape([1, c_out, 1, 1]); // [B, C_out, H_out, W_out]
            let y = match residual {
                Some(residual) => y + residual,
                None => y,
            };
            activate(y, activation)
        }
    }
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
    match module_spec(conv, activation) {
        Some(spec) => conv2d_fused(x, weight, bias, spec),
        None => {
            let mut module = conv.clone();
            module.weight = burn::module::Param::from_tensor(weight);
            module.bias = bias.map(burn::module::Param::from_tensor);
            activate(module.forward(x), activation)
        }
    }
}

/// The [`ConvSpec`] of a module with symmetric explicit (or no) padding, dilation 1 and one
/// group, with `activation`; `None` for what the kernels do not cover.
fn module_spec(conv: &Conv2d, activation: Activation) -> Option<ConvSpec> {
    let padding = match conv.padding {
        PaddingConfig2d::Valid => Some([0, 0]),
        PaddingConfig2d::Explicit(top, left, bottom, right) => {
            (top == bottom && left == right).then_some([top, left])
        }
        PaddingConfig2d::Same => None,
    }?;
    (conv.dilation == [1, 1] && conv.groups == 1).then_some(ConvSpec {
        stride: conv.stride,
        padding,
        border: Border::Zeros,
        activation,
    })
}

/// Zeros `[C_out]` on `weight`'s device: the bias the kernels' ops take for a convolution
/// without one.
fn zero_bias(weight: &Tensor<4>) -> Tensor<1> {
    let c_out = weight.dims()[0];
    Tensor::from_data(
        TensorData::new(vec![0.0f32; c_out], [c_out]),
        &weight.device(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{assert_close, values};
    use burn::nn::conv::Conv2dConfig;
    use burn::tensor::activation::{elu, relu};
    use burn::tensor::{Device, Distribution};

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
            // The heads: one output channel, reflected border, fused sigmoid.
            (
                [1, 8, 6, 40],
                [1, 8, 3, 3],
                ConvSpec {
                    activation: Activation::Sigmoid,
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
            let kernels = route(&Layer::new(&x, &w, b.as_ref(), &spec));
            assert_eq!(kernels, Route::Kernels, "{spec:?}");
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
                Activation::Sigmoid => burn::tensor::activation::sigmoid(reference),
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
        assert_ne!(route(&Layer::new(&x, &w, Some(&b), &spec)), Route::Burn);
        let ours = conv2d_fused(x.clone(), w.clone(), Some(b.clone()), spec);
        let options = ConvOptions::new([1, 2], [1, 0], [1, 1], 1);
        let burns = burn::tensor::module::conv2d(x, w, Some(b), options);
        assert_close(&values(ours), &values(burns), "values");
    }

    /// The one-kernel affine path (scale, bias, residual and activation in the epilogue)
    /// equals burn's convolution followed by the same per-channel map, residual add and
    /// activation, on every kernel path: banded im2col (stem, strided), Winograd, the channel
    /// split of deep low-resolution layers, and a reflected border.
    #[test]
    fn affine_path_equals_burns_ops() {
        let device = Device::flex();
        let zeros = |stride, padding, activation| ConvSpec {
            stride,
            padding,
            border: Border::Zeros,
            activation,
        };
        let reflect_elu = ConvSpec {
            border: Border::Reflect,
            ..zeros([1, 1], [1, 1], Activation::Elu { alpha: 1.0 })
        };
        let cases = [
            (
                [2, 3, 16, 20],
                [4, 3, 7, 7],
                zeros([2, 2], [3, 3], Activation::Relu),
            ),
            (
                [1, 5, 8, 10],
                [6, 5, 1, 1],
                zeros([2, 2], [0, 0], Activation::Identity),
            ),
            (
                [2, 16, 9, 10],
                [6, 16, 3, 3],
                zeros([1, 1], [1, 1], Activation::Relu),
            ),
            (
                [1, 64, 3, 5],
                [20, 64, 3, 3],
                zeros([1, 1], [1, 1], Activation::Relu),
            ),
            ([2, 4, 6, 7], [3, 4, 3, 3], reflect_elu),
        ];
        let random = |shape| Tensor::<4>::random(shape, Distribution::Default, &device);
        let channels = |n, lo, hi| Tensor::<1>::random([n], Distribution::Uniform(lo, hi), &device);
        for (x_shape, w_shape, spec) in cases {
            let (x, w) = (random(x_shape), random(w_shape));
            let c_out = w_shape[0];
            let (scale, bias) = (channels(c_out, 0.2, 3.0), channels(c_out, -1.0, 1.0));
            let linear = conv2d_fused(
                x.clone(),
                w.clone(),
                None,
                ConvSpec {
                    activation: Activation::Identity,
                    ..spec
                },
            );
            let residual = random(linear.dims());
            let mapped = linear * scale.clone().reshape([1, c_out, 1, 1])
                + bias.clone().reshape([1, c_out, 1, 1]);
            for with_residual in [false, true] {
                let residual = with_residual.then(|| residual.clone());
                let layer = Layer {
                    scale: Some(&scale),
                    residual: residual.as_ref(),
                    ..Layer::new(&x, &w, Some(&bias), &spec)
                };
                assert_eq!(route(&layer), Route::InferenceKernels);
                let ours = conv2d_affine(
                    x.clone(),
                    w.clone(),
                    scale.clone(),
                    bias.clone(),
                    residual.clone(),
                    spec,
                );
                let reference = match residual {
                    Some(residual) => mapped.clone() + residual,
                    None => mapped.clone(),
                };
                let reference = activate(reference, spec.activation);
                let case = format!("{x_shape:?} * {w_shape:?} {spec:?} residual {with_residual}");
                assert_close(&values(ours), &values(reference), &case);
            }
        }
        // With autodiff the scale is folded into the weight instead (differentiable).
        let autodiff = device.clone().autodiff();
        let x = Tensor::<4>::random([1, 3, 6, 6], Distribution::Default, &autodiff);
        let (w, scale) = (random([2, 3, 3, 3]), channels(2, 0.5, 1.0));
        let spec = zeros([1, 1], [1, 1], Activation::Relu);
        let layer = Layer {
            scale: Some(&scale),
            ..Layer::new(&x, &w, Some(&scale), &spec)
        };
        assert_ne!(route(&layer), Route::InferenceKernels);
    }

    /// The upsampling convolution (the upsampled rows read inside the Winograd transform, or
    /// written out for the other kernels) equals upsampling, adding the skip, then the
    /// convolution, with and without a skip, on both borders.
    #[test]
    fn upsampled_path_equals_upsample_then_convolution() {
        let device = Device::flex();
        let spec = |border, activation| ConvSpec {
            stride: [1, 1],
            padding: [1, 1],
            border,
            activation,
        };
        let elu = Activation::Elu { alpha: 1.0 };
        let cases = [
            // 16 inputs and enough pixels: Winograd reads the upsampled rows.
            ([2, 16, 5, 6], [6, 16, 3, 3], spec(Border::Reflect, elu)),
            (
                [1, 16, 4, 9],
                [5, 16, 3, 3],
                spec(Border::Zeros, Activation::Relu),
            ),
            // Too few inputs for Winograd: the upsampled map is written out first.
            ([1, 3, 4, 5], [4, 3, 3, 3], spec(Border::Reflect, elu)),
        ];
        let random = |shape| Tensor::<4>::random(shape, Distribution::Default, &device);
        for (low_shape, w_shape, spec) in cases {
            let [b, c, h, w] = low_shape;
            let (low, weight) = (random(low_shape), random(w_shape));
            let bias = Tensor::<1>::random([w_shape[0]], Distribution::Default, &device);
            let skip = random([b, c, 2 * h, 2 * w]);
            for skip in [None, Some(skip)] {
                let case = format!(
                    "{low_shape:?} * {w_shape:?} {spec:?} skip {}",
                    skip.is_some()
                );
                let layer = Layer {
                    upsampled: true,
                    skip: skip.as_ref(),
                    ..Layer::new(&low, &weight, Some(&bias), &spec)
                };
                assert_eq!(route(&layer), Route::InferenceKernels, "{case}");
                let ours = conv2d_upsampled(
                    low.clone(),
                    skip.clone(),
                    weight.clone(),
                    Some(bias.clone()),
                    spec,
                );
                let upsampled = upsample_nearest_x2(low.clone(), skip);
                let reference = conv2d_fused(upsampled, weight.clone(), Some(bias.clone()), spec);
                assert_close(&values(ours), &values(reference), &case);
            }
        }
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
        assert_eq!(route(&Layer::new(&x, &w, None, &spec)), Route::Burn);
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
        assert_eq!(route(&Layer::new(&x, &w, None, &wide)), Route::Burn);
    }
}
