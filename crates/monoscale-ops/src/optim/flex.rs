//! The one-pass, in-place Adam step ([`super::kernels`]) as a burn backend extension on Flex.

use burn::backend::TensorMetadata;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, Flex, backend_extension};
use burn_flex::FlexTensor;

use super::kernels::{AdamStep, adam_step};
use crate::flex_values::{contiguous, f32_values};

/// Backends that run [`super::FusedAdam`]'s step in one pass.
#[backend_extension(Flex)]
pub trait FusedAdamBackend: Backend {
    /// One Adam step of a parameter with its gradient and moments (all of one shape);
    /// returns the updated parameter, first and second moments.
    fn fused_adam_step(
        param: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        moment_1: FloatTensor<Self>,
        moment_2: FloatTensor<Self>,
        step: AdamStep,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>);
}

impl FusedAdamBackend for Flex {
    fn fused_adam_step(
        param: FlexTensor,
        grad: FlexTensor,
        moment_1: FlexTensor,
        moment_2: FlexTensor,
        step: AdamStep,
    ) -> (FlexTensor, FlexTensor, FlexTensor) {
        let n = param.shape().num_elements();
        let [mut param, mut moment_1, mut moment_2] = [param, moment_1, moment_2].map(contiguous);
        // In place when the tensors own their storage (the optimizer hands over the only
        // handles); copied first otherwise.
        adam_step(
            step,
            &mut param.storage_mut::<f32>()[..n],
            &f32_values(&grad),
            &mut moment_1.storage_mut::<f32>()[..n],
            &mut moment_2.storage_mut::<f32>()[..n],
        );
        (param, moment_1, moment_2)
    }
}
