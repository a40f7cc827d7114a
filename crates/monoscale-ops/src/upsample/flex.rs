//! The upsampling kernels ([`super::kernels`]) as a burn backend extension: forward ops on
//! Flex and, on `Autodiff<Flex>`, the same forwards recorded with backward steps (the input's
//! gradient summed over 2x2 blocks; the skip's gradient is the output's).

use burn::backend::TensorMetadata;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Backend, Flex, backend_extension};
use burn_flex::FlexTensor;

use super::kernels::{UpsampleShape, upsample_backward, upsample_forward};
use crate::flex_values::{f32_values, from_values};

/// Backends that run [`super::upsample_nearest_x2`] through the crate's own kernels.
#[backend_extension(Flex, Autodiff)]
pub trait UpsampleBackend: Backend {
    /// Nearest-neighbour 2x upsampling.
    ///
    /// # Shapes
    /// `x`: `[B, C, H, W]`; returns `[B, C, 2H, 2W]`.
    fn own_upsample_x2(x: FloatTensor<Self>) -> FloatTensor<Self>;

    /// Nearest-neighbour 2x upsampling plus a skip connection.
    ///
    /// # Shapes
    /// `x`: `[B, C, H, W]`, `skip`: `[B, C, 2H, 2W]`; returns `[B, C, 2H, 2W]`.
    fn own_upsample_x2_add(x: FloatTensor<Self>, skip: FloatTensor<Self>) -> FloatTensor<Self>;
}

impl UpsampleBackend for Flex {
    fn own_upsample_x2(x: FlexTensor) -> FlexTensor {
        let (shape, out_dims) = upsample_shape(&x);
        from_values(upsample_forward(shape, &f32_values(&x), None), out_dims)
    }

    fn own_upsample_x2_add(x: FlexTensor, skip: FlexTensor) -> FlexTensor {
        let (shape, out_dims) = upsample_shape(&x);
        let out = upsample_forward(shape, &f32_values(&x), Some(&f32_values(&skip)));
        from_values(out, out_dims)
    }
}

impl<C: CheckpointStrategy> UpsampleBackend for Autodiff<Flex, C> {
    fn own_upsample_x2(x: FloatTensor<Self>) -> FloatTensor<Self> {
        let (shape, _) = upsample_shape(x.primitive());
        let out = Flex::own_upsample_x2(x.primitive().clone());
        match UpsampleStep
            .prepare::<C>([x.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => prep.finish(shape, out),
            OpsKind::UnTracked(prep) => prep.finish(out),
        }
    }

    fn own_upsample_x2_add(x: FloatTensor<Self>, skip: FloatTensor<Self>) -> FloatTensor<Self> {
        let (shape, _) = upsample_shape(x.primitive());
        let out = Flex::own_upsample_x2_add(x.primitive().clone(), skip.primitive().clone());
        match UpsampleStep
            .prepare::<C>([x.node(), skip.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => prep.finish(shape, out),
            OpsKind::UnTracked(prep) => prep.finish(out),
        }
    }
}

/// Backward step of both ops: the first parent (the upsampled input) gets the 2x2 block sums
/// of the output gradient; a second parent (the skip) gets the output gradient itself.
#[derive(Debug)]
struct UpsampleStep;

impl<const N: usize> Backward<Flex, N> for UpsampleStep {
    type State = UpsampleShape;

    fn backward(self, ops: Ops<UpsampleShape, N>, grads: &mut Gradients, _: &mut Checkpointer) {
        let grad = grads.consume::<Flex>(&ops.node);
        let shape = ops.state;
        let mut parents = ops.parents.into_iter();
        if let Some(Some(node)) = parents.next() {
            let [batch, channels, _, _] = grad.shape().dims();
            let [h, w] = shape.input;
            let grad_x = upsample_backward(shape, &f32_values(&grad));
            grads.register::<Flex>(node.id, from_values(grad_x, [batch, channels, h, w]));
        }
        if let Some(Some(node)) = parents.next() {
            grads.register::<Flex>(node.id, grad);
        }
    }
}

/// The kernels' shape for `x` (`[B, C, H, W]`) and the output's dims.
fn upsample_shape(x: &FlexTensor) -> (UpsampleShape, [usize; 4]) {
    let [batch, channels, h, w] = x.shape().dims();
    let shape = UpsampleShape {
        planes: batch * channels,
        input: [h, w],
    };
    (shape, [batch, channels, 2 * h, 2 * w])
}
