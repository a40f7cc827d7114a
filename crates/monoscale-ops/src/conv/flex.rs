//! The banded im2col convolution ([`super::kernels`]) as a burn backend extension: a forward
//! op on Flex and, on `Autodiff<Flex>`, the same forward recorded with a backward step that
//! calls the banded input- and weight-gradient kernels (instead of burn's default, which
//! computes the weight gradient as a convolution with the output gradient as kernel).

use burn::backend::TensorMetadata;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Backend, Flex, backend_extension};
use burn_flex::FlexTensor;

use crate::flex_values::{contiguous, f32_values, from_values};

use super::ConvSpec;
use super::kernels::{
    ConvGeometry, Epilogue, conv2d_bias_grad, conv2d_forward, conv2d_forward_upsampled,
    conv2d_input_grad, conv2d_weight_grad,
};
use crate::activation::Activation;

/// Backends that run [`super::conv2d_fused`] through the banded kernels.
#[backend_extension(Flex, Autodiff)]
pub trait BandedConvBackend: Backend {
    /// 2-D convolution (dilation 1, one group) with the banded im2col kernels, its border
    /// and activation as `spec` says.
    ///
    /// # Shapes
    /// `x`: `[B, C_in, H, W]`, `weight`: `[C_out, C_in, k_h, k_w]`, `bias`: `[C_out]` (zeros
    /// for a convolution without bias); returns `[B, C_out, H_out, W_out]`.
    fn banded_conv2d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        spec: ConvSpec,
    ) -> FloatTensor<Self>;
}

impl BandedConvBackend for Flex {
    fn banded_conv2d(
        x: FlexTensor,
        weight: FlexTensor,
        bias: FlexTensor,
        spec: ConvSpec,
    ) -> FlexTensor {
        let bias = f32_values(&bias);
        forward(
            &x,
            &weight,
            &spec,
            Epilogue::new(Some(&bias), spec.activation),
        )
    }
}

/// Backends that run the inference-only fused convolutions: a per-channel scale and an
/// optional residual in the kernels' epilogue ([`super::conv2d_affine`]), and the decoder's
/// upsampling + skip read inside the kernel ([`super::conv2d_upsampled`]). Flex only: these
/// ops have no backward step, and the callers take burn's ops on autodiff devices.
#[backend_extension(Flex)]
pub trait InferenceConvBackend: Backend {
    /// `act(conv2d(x, weight) · scale + bias)` per output channel.
    ///
    /// # Shapes
    /// `x`: `[B, C_in, H, W]`, `weight`: `[C_out, C_in, k_h, k_w]`, `scale` and `bias`:
    /// `[C_out]`; returns `[B, C_out, H_out, W_out]`.
    fn affine_conv2d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        scale: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        spec: ConvSpec,
    ) -> FloatTensor<Self>;

    /// `act(conv2d(x, weight) · scale + bias + residual)` per output channel.
    ///
    /// # Shapes
    /// As [`Self::affine_conv2d`], with `residual` shaped like the output.
    fn affine_residual_conv2d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        scale: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        residual: FloatTensor<Self>,
        spec: ConvSpec,
    ) -> FloatTensor<Self>;

    /// `act(conv2d(up2(low), weight) + bias)`, `up2` the nearest 2x upsampling.
    ///
    /// # Shapes
    /// `low`: `[B, C_in, H/2, W/2]`, `weight`: `[C_out, C_in, k_h, k_w]`, `bias`: `[C_out]`;
    /// returns the convolution of the `[B, C_in, H, W]` upsampled map.
    fn upsampled_conv2d(
        low: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        spec: ConvSpec,
    ) -> FloatTensor<Self>;

    /// `act(conv2d(up2(low) + skip, weight) + bias)`.
    ///
    /// # Shapes
    /// As [`Self::upsampled_conv2d`], with `skip` `[B, C_in, H, W]`.
    fn upsampled_skip_conv2d(
        low: FloatTensor<Self>,
        skip: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        spec: ConvSpec,
    ) -> FloatTensor<Self>;
}

impl InferenceConvBackend for Flex {
    fn affine_conv2d(
        x: FlexTensor,
        weight: FlexTensor,
        scale: FlexTensor,
        bias: FlexTensor,
        spec: ConvSpec,
    ) -> FlexTensor {
        let (scale, bias) = (f32_values(&scale), f32_values(&bias));
        let epilogue = Epilogue {
            scale: Some(&scale),
            bias: Some(&bias),
            residual: None,
            activation: spec.activation,
        };
        forward(&x, &weight, &spec, epilogue)
    }

    fn affine_residual_conv2d(
        x: FlexTensor,
        weight: FlexTensor,
        scale: FlexTensor,
        bias: FlexTensor,
        residual: FlexTensor,
        spec: ConvSpec,
    ) -> FlexTensor {
        let (scale, bias) = (f32_values(&scale), f32_values(&bias));
        let residual = f32_values(&residual);
        let epilogue = Epilogue {
            scale: Some(&scale),
            bias: Some(&bias),
            residual: Some(&residual),
            activation: spec.activation,
        };
        forward(&x, &weight, &spec, epilogue)
    }

    fn upsampled_conv2d(
        low: FlexTensor,
        weight: FlexTensor,
        bias: FlexTensor,
        spec: ConvSpec,
    ) -> FlexTensor {
        forward_upsampled(&low, None, &weight, &bias, &spec)
    }

    fn upsampled_skip_conv2d(
        low: FlexTensor,
        skip: FlexTensor,
        weight: FlexTensor,
        bias: FlexTensor,
        spec: ConvSpec,
    ) -> FlexTensor {
        forward_upsampled(&low, Some(&skip), &weight, &bias, &spec)
    }
}

/// The upsampling convolution's kernel on Flex tensors (shapes checked by
/// `conv::conv2d_upsampled`).
fn forward_upsampled(
    low: &FlexTensor,
    skip: Option<&FlexTensor>,
    weight: &FlexTensor,
    bias: &FlexTensor,
    spec: &ConvSpec,
) -> FlexTensor {
    let [batch, c_in, h, w] = low.shape().dims();
    let geo = super::dispatch::geometry([batch, c_in, 2 * h, 2 * w], weight.shape().dims(), spec);
    let bias = f32_values(bias);
    let skip = skip.map(f32_values);
    let out = conv2d_forward_upsampled(
        &geo,
        &f32_values(low),
        skip.as_deref(),
        &f32_values(weight),
        &Epilogue::new(Some(&bias), spec.activation),
    );
    let [out_h, out_w] = geo.output().expect("checked by conv::conv2d_upsampled");
    from_values(out, [geo.batch, geo.c_out, out_h, out_w])
}

/// The forward kernel on Flex tensors (shapes checked by the callers in `conv`).
fn forward(x: &FlexTensor, weight: &FlexTensor, spec: &ConvSpec, epilogue: Epilogue) -> FlexTensor {
    let geo = geometry(x, weight, spec);
    let out = conv2d_forward(&geo, &f32_values(x), &f32_values(weight), &epilogue);
    let [out_h, out_w] = geo.output().expect("checked by the callers in conv");
    from_values(out, [geo.batch, geo.c_out, out_h, out_w])
}

impl<C: CheckpointStrategy> BandedConvBackend for Autodiff<Flex, C> {
    fn banded_conv2d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        spec: ConvSpec,
    ) -> FloatTensor<Self> {
        let geo = geometry(x.primitive(), weight.primitive(), &spec);
        let activation = spec.activation;
        let nodes = [x.node(), weight.node(), bias.node()];
        let out = Flex::banded_conv2d(
            x.primitive().clone(),
            weight.primitive().clone(),
            bias.into_primitive(),
            spec,
        );
        match BandedConvStep
            .prepare::<C>(nodes)
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let saved = SavedInputs {
                    x: x.into_primitive(),
                    weight: weight.into_primitive(),
                    activated: (activation != Activation::Identity).then(|| out.clone()),
                    activation,
                    geo,
                };
                prep.finish(saved, out)
            }
            OpsKind::UnTracked(prep) => prep.finish(out),
        }
    }
}

/// What the backward step needs: the forward inputs (shared, not copied), the activated
/// output when there is an activation to differentiate, and the geometry.
#[derive(Debug, Clone)]
struct SavedInputs {
    x: FlexTensor,
    weight: FlexTensor,
    activated: Option<FlexTensor>,
    activation: Activation,
    geo: ConvGeometry,
}

/// Backward step of the banded convolution: input, weight and bias gradients for the parents
/// that need them (a bias of zeros standing in for "no bias" is a constant, so it gets none).
#[derive(Debug)]
struct BandedConvStep;

impl Backward<Flex, 3> for BandedConvStep {
    type State = SavedInputs;

    fn backward(self, ops: Ops<SavedInputs, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_x, node_weight, node_bias] = ops.parents;
        let mut grad_tensor = grads.consume::<Flex>(&ops.node);
        let SavedInputs {
            x,
            weight,
            activated,
            activation,
            geo,
        } = ops.state;
        if let Some(activated) = &activated {
            // In place: the consumed gradient is normally this step's only handle (a shared
            // one is copied first by `storage_mut`).
            grad_tensor = contiguous(grad_tensor);
            let n = grad_tensor.shape().num_elements();
            let grad = &mut grad_tensor.storage_mut::<f32>()[..n];
            activation.backward_in_place(&f32_values(activated), grad);
        }
        let grad_out = f32_values(&grad_tensor);
        if let Some(node) = node_x {
            let grad = conv2d_input_grad(&geo, &f32_values(&weight), &grad_out);
            let [h, w] = geo.input;
            grads.register::<Flex>(node.id, from_values(grad, [geo.batch, geo.c_in, h, w]));
        }
        if let Some(node) = node_weight {
            let grad = conv2d_weight_grad(&geo, &f32_values(&x), &grad_out);
            let [kh, kw] = geo.kernel;
            grads.register::<Flex>(node.id, from_values(grad, [geo.c_out, geo.c_in, kh, kw]));
        }
        if let Some(node) = node_bias {
            let grad = conv2d_bias_grad(&geo, &grad_out);
            grads.register::<Flex>(node.id, from_values(grad, [geo.c_out]));
        }
    }
}

/// The kernels' geometry of a convolution (shapes checked by the caller, `conv::conv2d_fused`).
fn geometry(x: &FlexTensor, weight: &FlexTensor, spec: &ConvSpec) -> ConvGeometry {
    super::dispatch::geometry(x.shape().dims(), weight.shape().dims(), spec)
}
