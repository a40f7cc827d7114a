//! The max-pooling kernels ([`super::kernels`]) as a burn backend extension: a forward op on
//! Flex and, on `Autodiff<Flex>`, the same forward recorded with the positions of the maxima
//! and a backward step that routes the output gradient to them.

use burn::backend::TensorMetadata;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Backend, Flex, backend_extension};
use burn_flex::FlexTensor;

use super::PoolSpec;
use super::kernels::{
    PoolGeometry, max_pool_backward, max_pool_forward, max_pool_forward_with_indices,
};
use crate::flex_values::{f32_values, from_values};

/// Backends that run [`super::max_pool2d`] through the crate's own kernels.
#[backend_extension(Flex, Autodiff)]
pub trait MaxPoolBackend: Backend {
    /// 2-D max pooling (dilation 1, floor rounding) as `spec` says.
    ///
    /// # Shapes
    /// `x`: `[B, C, H, W]`; returns `[B, C, H_out, W_out]`.
    fn own_max_pool2d(x: FloatTensor<Self>, spec: PoolSpec) -> FloatTensor<Self>;
}

impl MaxPoolBackend for Flex {
    fn own_max_pool2d(x: FlexTensor, spec: PoolSpec) -> FlexTensor {
        let (geo, out_shape) = geometry(&x, spec);
        from_values(max_pool_forward(&geo, &f32_values(&x)), out_shape)
    }
}

impl<C: CheckpointStrategy> MaxPoolBackend for Autodiff<Flex, C> {
    fn own_max_pool2d(x: FloatTensor<Self>, spec: PoolSpec) -> FloatTensor<Self> {
        let (geo, out_shape) = geometry(x.primitive(), spec);
        match MaxPoolStep
            .prepare::<C>([x.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let (out, indices) =
                    max_pool_forward_with_indices(&geo, &f32_values(x.primitive()));
                prep.finish(SavedMaxima { geo, indices }, from_values(out, out_shape))
            }
            OpsKind::UnTracked(prep) => prep.finish(Flex::own_max_pool2d(x.into_primitive(), spec)),
        }
    }
}

/// What the backward step needs: the geometry and where each output's maximum was.
#[derive(Debug, Clone)]
struct SavedMaxima {
    geo: PoolGeometry,
    indices: Vec<u32>,
}

/// Backward step of the max pooling.
#[derive(Debug)]
struct MaxPoolStep;

impl Backward<Flex, 1> for MaxPoolStep {
    type State = SavedMaxima;

    fn backward(self, ops: Ops<SavedMaxima, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_x] = ops.parents;
        let grad_out = grads.consume::<Flex>(&ops.node);
        if let Some(node) = node_x {
            let SavedMaxima { geo, indices } = ops.state;
            let grad = max_pool_backward(&geo, &indices, &f32_values(&grad_out));
            let [batch, channels, _, _] = grad_out.shape().dims();
            let [h, w] = geo.input;
            grads.register::<Flex>(node.id, from_values(grad, [batch, channels, h, w]));
        }
    }
}

/// The kernels' geometry for `x` (`[B, C, H, W]`, checked by `pool::max_pool2d`) and the
/// output shape.
fn geometry(x: &FlexTensor, spec: PoolSpec) -> (PoolGeometry, [usize; 4]) {
    let [batch, channels, h, w] = x.shape().dims();
    let geo = super::geometry([batch, channels, h, w], spec);
    let [out_h, out_w] = geo.output().expect("checked by pool::max_pool2d");
    (geo, [batch, channels, out_h, out_w])
}
