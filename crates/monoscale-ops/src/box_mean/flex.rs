//! The box-mean kernels ([`super::kernels`]) as a burn backend extension: the forward op on
//! Flex and, on `Autodiff<Flex>`, the same forward recorded with its backward step.

use burn::backend::TensorMetadata;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Backend, Flex, backend_extension};
use burn_flex::FlexTensor;

use super::kernels::{BoxShape, box_mean_backward, box_mean_forward};
use crate::flex_values::{f32_values, from_values};

/// Backends that run [`super::box_mean_3x3_reflect`] through the crate's own kernels.
#[backend_extension(Flex, Autodiff)]
pub trait BoxMeanBackend: Backend {
    /// The 3x3 mean over reflection padding.
    ///
    /// # Shapes
    /// `x`: `[B, C, H, W]` with `H, W ≥ 2`; returns `[B, C, H, W]`.
    fn own_box_mean_3x3(x: FloatTensor<Self>) -> FloatTensor<Self>;
}

impl BoxMeanBackend for Flex {
    fn own_box_mean_3x3(x: FlexTensor) -> FlexTensor {
        let (shape, dims) = box_shape(&x);
        from_values(box_mean_forward(shape, &f32_values(&x)), dims)
    }
}

impl<C: CheckpointStrategy> BoxMeanBackend for Autodiff<Flex, C> {
    fn own_box_mean_3x3(x: FloatTensor<Self>) -> FloatTensor<Self> {
        let (shape, _) = box_shape(x.primitive());
        let out = Flex::own_box_mean_3x3(x.primitive().clone());
        match BoxMeanStep
            .prepare::<C>([x.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => prep.finish(shape, out),
            OpsKind::UnTracked(prep) => prep.finish(out),
        }
    }
}

/// Backward step: the input gets [`box_mean_backward`] of the output's gradient.
#[derive(Debug)]
struct BoxMeanStep;

impl Backward<Flex, 1> for BoxMeanStep {
    type State = BoxShape;

    fn backward(self, ops: Ops<BoxShape, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let grad = grads.consume::<Flex>(&ops.node);
        let [parent] = ops.parents;
        if let Some(node) = parent {
            let dims: [usize; 4] = grad.shape().dims();
            let grad_x = box_mean_backward(ops.state, &f32_values(&grad));
            grads.register::<Flex>(node.id, from_values(grad_x, dims));
        }
    }
}

/// The kernels' shape for `x` (`[B, C, H, W]`) and its dims.
fn box_shape(x: &FlexTensor) -> (BoxShape, [usize; 4]) {
    let dims: [usize; 4] = x.shape().dims();
    let [batch, channels, h, w] = dims;
    let shape = BoxShape {
        planes: batch * channels,
        size: [h, w],
    };
    (shape, dims)
}
