//! The fused batch and group norms ([`super::kernels`]) as a burn backend extension: forward
//! ops on Flex and, on `Autodiff<Flex>`, the same forwards recorded with a backward step that
//! returns the input, `γ` and `β` gradients in two passes (burn-flex composes both directions
//! out of transposes, reductions and broadcasts).

use burn::backend::TensorMetadata;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, AutodiffBackend, Backend, Flex, backend_extension};
use burn_flex::FlexTensor;

use super::kernels::{
    BatchStatistics, NormShape, batch_norm_train_backward, batch_norm_train_forward,
    group_norm_backward, group_norm_forward, standardize_rows,
};
use crate::activation::Activation;
use crate::flex_values::{f32_values, from_values};

/// Backends that run [`super::batch_norm`]'s training path and [`super::group_norm`] through
/// the fused kernels.
#[backend_extension(Flex, Autodiff)]
pub trait FusedNormBackend: Backend {
    /// `activation(batch_norm(x))` with the batch's statistics, and those statistics.
    ///
    /// # Shapes
    /// `x`: `[B, C, H, W]`, `gamma`, `beta`: `[C]`; returns the output (`x`'s shape), the
    /// mean and the biased variance (`[C]`).
    fn fused_batch_norm_train(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        epsilon: f64,
        activation: Activation,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>);

    /// `activation(group_norm(x))` with `groups` groups of consecutive channels.
    ///
    /// # Shapes
    /// `x`: `[B, C, H, W]` with `C` a multiple of `groups`, `gamma`, `beta`: `[C]`; returns
    /// `x`'s shape.
    fn fused_group_norm(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        groups: usize,
        epsilon: f64,
        activation: Activation,
    ) -> FloatTensor<Self>;
}

/// Backends that run [`super::standardize_filters`] in one kernel (inference: no backward).
#[backend_extension(Flex)]
pub trait StandardizeBackend: Backend {
    /// Every filter (`[O, …]`: the values of each output channel) centred and scaled to unit
    /// variance, `ε` added to the variance.
    fn standardize_filters(weight: FloatTensor<Self>, epsilon: f64) -> FloatTensor<Self>;
}

impl StandardizeBackend for Flex {
    fn standardize_filters(weight: FlexTensor, epsilon: f64) -> FlexTensor {
        let dims: [usize; 4] = weight.shape().dims();
        let row_len = dims[1] * dims[2] * dims[3];
        from_values(
            standardize_rows(row_len, &f32_values(&weight), epsilon),
            dims,
        )
    }
}

impl FusedNormBackend for Flex {
    fn fused_batch_norm_train(
        x: FlexTensor,
        gamma: FlexTensor,
        beta: FlexTensor,
        epsilon: f64,
        activation: Activation,
    ) -> (FlexTensor, FlexTensor, FlexTensor) {
        let (shape, dims) = norm_shape(&x);
        let (out, stats) = batch_norm_train_forward(
            shape,
            &f32_values(&x),
            &f32_values(&gamma),
            &f32_values(&beta),
            epsilon,
            activation,
        );
        let channels = [shape.channels];
        (
            from_values(out, dims),
            from_values(stats.mean, channels),
            from_values(stats.variance, channels),
        )
    }

    fn fused_group_norm(
        x: FlexTensor,
        gamma: FlexTensor,
        beta: FlexTensor,
        groups: usize,
        epsilon: f64,
        activation: Activation,
    ) -> FlexTensor {
        let (shape, dims) = norm_shape(&x);
        let affine = (&*f32_values(&gamma), &*f32_values(&beta));
        let (out, _) =
            group_norm_forward(shape, groups, &f32_values(&x), affine, epsilon, activation);
        from_values(out, dims)
    }
}

impl<C: CheckpointStrategy> FusedNormBackend for Autodiff<Flex, C> {
    fn fused_batch_norm_train(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        epsilon: f64,
        activation: Activation,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        let nodes = [x.node(), gamma.node(), beta.node()];
        let (out, mean, variance) = Flex::fused_batch_norm_train(
            x.primitive().clone(),
            gamma.primitive().clone(),
            beta.primitive().clone(),
            epsilon,
            activation,
        );
        // The statistics only feed the running averages: untracked.
        let statistics = || {
            (
                <Self as AutodiffBackend>::from_inner(mean.clone()),
                <Self as AutodiffBackend>::from_inner(variance.clone()),
            )
        };
        match FusedNormStep.prepare::<C>(nodes).compute_bound().stateful() {
            OpsKind::Tracked(prep) => {
                let saved = SavedNorm {
                    groups: None,
                    x: x.into_primitive(),
                    gamma: gamma.into_primitive(),
                    beta: beta.into_primitive(),
                    stats: BatchStatistics {
                        mean: f32_values(&mean).into_owned(),
                        variance: f32_values(&variance).into_owned(),
                    },
                    epsilon,
                    activation,
                };
                let (mean, variance) = statistics();
                (prep.finish(saved, out), mean, variance)
            }
            OpsKind::UnTracked(prep) => {
                let (mean, variance) = statistics();
                (prep.finish(out), mean, variance)
            }
        }
    }

    fn fused_group_norm(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        groups: usize,
        epsilon: f64,
        activation: Activation,
    ) -> FloatTensor<Self> {
        let nodes = [x.node(), gamma.node(), beta.node()];
        let prep = match FusedNormStep.prepare::<C>(nodes).compute_bound().stateful() {
            OpsKind::Tracked(prep) => prep,
            OpsKind::UnTracked(prep) => {
                let out = Flex::fused_group_norm(
                    x.into_primitive(),
                    gamma.into_primitive(),
                    beta.into_primitive(),
                    groups,
                    epsilon,
                    activation,
                );
                return prep.finish(out);
            }
        };
        let (x, gamma, beta) = (
            x.into_primitive(),
            gamma.into_primitive(),
            beta.into_primitive(),
        );
        let (shape, dims) = norm_shape(&x);
        let affine = (&*f32_values(&gamma), &*f32_values(&beta));
        let (out, stats) =
            group_norm_forward(shape, groups, &f32_values(&x), affine, epsilon, activation);
        let saved = SavedNorm {
            groups: Some(groups),
            x,
            gamma,
            beta,
            stats,
            epsilon,
            activation,
        };
        prep.finish(saved, from_values(out, dims))
    }
}

/// What the backward step needs: which norm (`groups`: `None` for the batch norm), the
/// forward's input and parameters (shared, not copied), its statistics (per channel, or per
/// image and group), `ε` and the activation.
#[derive(Debug, Clone)]
struct SavedNorm {
    groups: Option<usize>,
    x: FlexTensor,
    gamma: FlexTensor,
    beta: FlexTensor,
    stats: BatchStatistics,
    epsilon: f64,
    activation: Activation,
}

/// Backward step of the fused norms: input, `γ` and `β` gradients for the parents that need
/// them.
#[derive(Debug)]
struct FusedNormStep;

impl Backward<Flex, 3> for FusedNormStep {
    type State = SavedNorm;

    fn backward(self, ops: Ops<SavedNorm, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_x, node_gamma, node_beta] = ops.parents;
        let grad_out = grads.consume::<Flex>(&ops.node);
        let saved = ops.state;
        let (shape, dims) = norm_shape(&saved.x);
        let (x, grad_out) = (f32_values(&saved.x), f32_values(&grad_out));
        let affine = (&*f32_values(&saved.gamma), &*f32_values(&saved.beta));
        let settings = (saved.epsilon, saved.activation);
        let (grad_x, grad_gamma, grad_beta) = match saved.groups {
            None => batch_norm_train_backward(shape, &x, affine, &saved.stats, settings, &grad_out),
            Some(groups) => {
                group_norm_backward(shape, groups, &x, affine, &saved.stats, settings, &grad_out)
            }
        };
        let channels = [shape.channels];
        if let Some(node) = node_x {
            grads.register::<Flex>(node.id, from_values(grad_x, dims));
        }
        if let Some(node) = node_gamma {
            grads.register::<Flex>(node.id, from_values(grad_gamma, channels));
        }
        if let Some(node) = node_beta {
            grads.register::<Flex>(node.id, from_values(grad_beta, channels));
        }
    }
}

/// The kernels' shape of `x` (`[B, C, H, W]`, checked by `norm::batch_norm`) and its dims.
fn norm_shape(x: &FlexTensor) -> (NormShape, [usize; 4]) {
    let dims: [usize; 4] = x.shape().dims();
    let [batch, channels, h, w] = dims;
    let shape = NormShape {
        batch,
        channels,
        plane: h * w,
    };
    (shape, dims)
}
