//! Normalisation layers of the nets with the following ReLU fused: the ResNet encoder's batch
//! norm while training (batch statistics; at inference `nets::resnet` folds the running
//! statistics into the convolution) and the egomotion net's group norm. On the Flex CPU
//! backend (with or without autodiff) fused kernels with their own two-pass backward
//! ([`kernels`]); everywhere else burn's `BatchNorm` / `GroupNorm` and the activation. The
//! batch norm's running statistics are updated as burn updates them.
//!
//! Why: burn-flex's training batch norm (forward + backward) took 46 ms for the stem's
//! 64-channel 96x320 map at batch 3 and about 140 ms over the encoder, 8 % of a training
//! step; its group norm + ReLU about 40 ms over the egomotion net's training step.
//! docs/performance.md has the measurements.

mod flex;
mod kernels;

use burn::backend::{Dispatch, DispatchDevice};
use burn::nn::{BatchNorm, GroupNorm};
use burn::tensor::{DType, Tensor};

use crate::activation::{Activation, activate};
use flex::{FusedNormBackend, StandardizeBackend};

/// `activation(bn(x))` as burn's `BatchNorm::forward` followed by the activation computes it
/// (batch statistics and a running-statistics update when training on an autodiff device,
/// running statistics otherwise); the fused kernel when that is the training path on Flex
/// with `f32` values and an `Identity` or `Relu` activation.
///
/// # Shapes
/// `x`: `[B, C, H, W]` with `C` the norm's features; returns `x`'s shape.
pub fn batch_norm(bn: &BatchNorm, x: Tensor<4>, activation: Activation) -> Tensor<4> {
    if !runs_fused(bn, &x, activation) {
        return activate(bn.forward(x), activation);
    }
    let (out, mean, variance) = <Dispatch as FusedNormBackend>::fused_batch_norm_train(
        x.into_dispatch(),
        bn.gamma.val().into_dispatch(),
        bn.beta.val().into_dispatch(),
        bn.epsilon,
        activation,
    );
    let [mean, variance] = [mean, variance].map(Tensor::<1>::from_dispatch);
    // burn's update: running ← (1 − momentum)·running + momentum·batch statistic.
    let momentum = bn.momentum;
    let blend = |running: Tensor<1>, batch: Tensor<1>| {
        running
            .mul_scalar(1.0 - momentum)
            .add(batch.detach().mul_scalar(momentum))
            .detach()
    };
    let device = mean.device();
    let running_mean = bn.running_mean.value_sync().to_device(&device);
    let running_var = bn.running_var.value_sync().to_device(&device);
    bn.running_mean.update(blend(running_mean, mean));
    bn.running_var.update(blend(running_var, variance));
    Tensor::from_dispatch(out)
}

/// `activation(gn(x))` as burn's `GroupNorm::forward` followed by the activation computes it;
/// the fused kernel on Flex with non-empty `f32` values, a learnable affine and an `Identity`
/// or `Relu` activation.
///
/// # Shapes
/// `x`: `[B, C, H, W]` with `C` the norm's channels; returns `x`'s shape.
pub fn group_norm(gn: &GroupNorm, x: Tensor<4>, activation: Activation) -> Tensor<4> {
    let on_flex = matches!(x.device().inner().as_dispatch(), DispatchDevice::Flex(_));
    let fits = x.dims()[1] == gn.num_channels
        && gn.num_groups > 0
        && gn.num_channels.is_multiple_of(gn.num_groups);
    let fusable = matches!(activation, Activation::Identity | Activation::Relu);
    let (Some(gamma), Some(beta)) = (&gn.gamma, &gn.beta) else {
        return activate(gn.forward(x), activation);
    };
    let non_empty = x.dims().iter().all(|&d| d > 0);
    if !(on_flex && fits && fusable && non_empty && x.dtype() == DType::F32) {
        return activate(gn.forward(x), activation);
    }
    let out = <Dispatch as FusedNormBackend>::fused_group_norm(
        x.into_dispatch(),
        gamma.val().into_dispatch(),
        beta.val().into_dispatch(),
        gn.num_groups,
        gn.epsilon,
        activation,
    );
    Tensor::from_dispatch(out)
}

/// Weight standardisation (Qiao et al. 2019): every output filter of `weight` centred and
/// divided by `√(σ² + ε)` of its values (biased variance). One kernel on plain Flex (no
/// autodiff: the egomotion net's inference, where burn's five ops cost ~2 ms per call), burn's
/// differentiable ops elsewhere.
///
/// # Shapes
/// `weight`: `[O, I, kh, kw]`; returns the same shape.
pub fn standardize_filters(weight: Tensor<4>, epsilon: f64) -> Tensor<4> {
    let device = weight.device();
    let on_plain_flex =
        !device.is_autodiff() && matches!(device.inner().as_dispatch(), DispatchDevice::Flex(_));
    let non_empty = weight.dims().iter().all(|&d| d > 0);
    if on_plain_flex && non_empty && weight.dtype() == DType::F32 {
        let out =
            <Dispatch as StandardizeBackend>::standardize_filters(weight.into_dispatch(), epsilon);
        return Tensor::from_dispatch(out);
    }
    let dims = weight.dims();
    let flat = weight.reshape([dims[0], dims[1] * dims[2] * dims[3]]); // [O, I·kh·kw]
    let centred = flat.clone() - flat.mean_dim(1); // [O, I·kh·kw]
    let std = centred
        .clone()
        .square()
        .mean_dim(1)
        .add_scalar(epsilon)
        .sqrt(); // [O, 1]
    (centred / std).reshape(dims)
}

/// True for the training path (autodiff device, norm not frozen) on Flex with non-empty `f32`
/// values, matching features and an activation the kernel fuses.
fn runs_fused(bn: &BatchNorm, x: &Tensor<4>, activation: Activation) -> bool {
    let on_flex = matches!(x.device().inner().as_dispatch(), DispatchDevice::Flex(_));
    let training = x.device().is_autodiff() && bn.training.val().is_enabled();
    let [features] = bn.gamma.dims();
    on_flex
        && training
        && x.dims().iter().all(|&d| d > 0)
        && x.dtype() == DType::F32
        && x.dims()[1] == features
        && matches!(activation, Activation::Identity | Activation::Relu)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{assert_close, values};
    use burn::nn::{BatchNormConfig, GroupNormConfig};
    use burn::tensor::{Device, Distribution};

    /// Output, the gradients of x, γ and β, and the running statistics after the step equal
    /// burn's `BatchNorm` (+ ReLU) on Flex through autodiff, with and without the ReLU, for a
    /// batch of 3 and of 1, small and large, with γ and β away from their initial 1 and 0.
    #[test]
    fn fused_training_batch_norm_equals_burns() {
        let device = Device::flex().autodiff();
        for (shape, activation) in [
            ([3, 4, 5, 7], Activation::Relu),
            ([3, 4, 5, 7], Activation::Identity),
            ([1, 6, 8, 9], Activation::Relu),
            // Over 64K values: the normalisation runs on the thread pool.
            ([2, 4, 96, 100], Activation::Relu),
        ] {
            let channels = shape[1];
            let random =
                |lo, hi| Tensor::<1>::random([channels], Distribution::Uniform(lo, hi), &device);
            let (gamma, beta) = (random(0.5, 2.0), random(-0.5, 0.5));
            let x = Tensor::<4>::random(shape, Distribution::Uniform(-2.0, 3.0), &device);
            let weights = Tensor::<4>::random(shape, Distribution::Uniform(-1.0, 1.0), &device);
            let run = |fused: bool| {
                // A fresh norm per run: clones share their running statistics.
                let mut bn = BatchNormConfig::new(channels).init(&device);
                bn.gamma = burn::module::Param::from_tensor(gamma.clone());
                bn.beta = burn::module::Param::from_tensor(beta.clone());
                let x = x.clone().detach().require_grad();
                let y = if fused {
                    assert!(runs_fused(&bn, &x, activation));
                    batch_norm(&bn, x.clone(), activation)
                } else {
                    activate(bn.forward(x.clone()), activation)
                };
                let grads = (y.clone() * weights.clone()).sum().backward();
                [
                    values(y),
                    values(x.grad(&grads).unwrap()),
                    values(bn.gamma.grad(&grads).unwrap()),
                    values(bn.beta.grad(&grads).unwrap()),
                    values(bn.running_mean.value_sync()),
                    values(bn.running_var.value_sync()),
                ]
            };
            let (ours, reference) = (run(true), run(false));
            let names = [
                "output",
                "x grad",
                "gamma grad",
                "beta grad",
                "running mean",
                "running var",
            ];
            for ((ours, reference), name) in ours.iter().zip(&reference).zip(names) {
                assert_close(
                    ours,
                    reference,
                    &format!("{name} for {shape:?} {activation:?}"),
                );
            }
        }
    }

    /// Output and the gradients of x, γ and β equal burn's `GroupNorm` (+ ReLU) on Flex
    /// through autodiff, with and without the ReLU, for 1 and several channels per group,
    /// small and large;
    /// and on plain Flex (inference) the output equals burn's too.
    #[test]
    fn fused_group_norm_equals_burns() {
        let device = Device::flex().autodiff();
        for (shape, groups, activation) in [
            ([2, 8, 5, 7], 4, Activation::Relu),
            ([2, 8, 5, 7], 4, Activation::Identity),
            ([3, 6, 4, 3], 6, Activation::Relu),
            // Over 64K values: statistics and normalisation run on the thread pool.
            ([2, 8, 64, 72], 4, Activation::Relu),
        ] {
            let channels = shape[1];
            let mut gn = GroupNormConfig::new(groups, channels).init(&device);
            let random =
                |lo, hi| Tensor::<1>::random([channels], Distribution::Uniform(lo, hi), &device);
            gn.gamma = Some(burn::module::Param::from_tensor(random(0.5, 2.0)));
            gn.beta = Some(burn::module::Param::from_tensor(random(-0.5, 0.5)));
            let x = Tensor::<4>::random(shape, Distribution::Uniform(-2.0, 3.0), &device);
            let weights = Tensor::<4>::random(shape, Distribution::Uniform(-1.0, 1.0), &device);
            let run = |fused: bool| {
                let x = x.clone().detach().require_grad();
                let y = if fused {
                    group_norm(&gn, x.clone(), activation)
                } else {
                    activate(gn.forward(x.clone()), activation)
                };
                let grads = (y.clone() * weights.clone()).sum().backward();
                let grad = |p: &Option<burn::module::Param<Tensor<1>>>| {
                    values(p.as_ref().unwrap().grad(&grads).unwrap())
                };
                [
                    values(y),
                    values(x.grad(&grads).unwrap()),
                    grad(&gn.gamma),
                    grad(&gn.beta),
                ]
            };
            let (ours, reference) = (run(true), run(false));
            for ((ours, reference), name) in
                ours.iter()
                    .zip(&reference)
                    .zip(["output", "x grad", "gamma grad", "beta grad"])
            {
                assert_close(
                    ours,
                    reference,
                    &format!("{name} for {shape:?} {groups} {activation:?}"),
                );
            }
            let mut inference = GroupNormConfig::new(groups, channels).init(&Device::flex());
            let plain = |p: &Option<burn::module::Param<Tensor<1>>>| {
                Some(burn::module::Param::from_tensor(
                    p.as_ref().unwrap().val().inner(),
                ))
            };
            (inference.gamma, inference.beta) = (plain(&gn.gamma), plain(&gn.beta));
            let x = x.inner();
            let ours = values(group_norm(&inference, x.clone(), activation));
            let reference = values(activate(inference.forward(x), activation));
            assert_close(&ours, &reference, "inference output");
        }
    }

    /// The standardisation kernel (plain Flex) equals burn's ops (autodiff Flex) on filters
    /// with a non-zero mean.
    #[test]
    fn standardised_filters_equal_burns_ops() {
        let plain = Device::flex();
        let w = Tensor::<4>::random([5, 3, 3, 3], Distribution::Uniform(-1.0, 3.0), &plain);
        let ours = values(standardize_filters(w.clone(), 1e-5));
        let autodiff = Device::flex().autodiff();
        let reference = values(standardize_filters(
            Tensor::from_data(w.into_data(), &autodiff),
            1e-5,
        ));
        assert_close(&ours, &reference, "standardised filters");
    }

    /// Off the training path (plain Flex, i.e. inference) the running statistics are used, as
    /// in burn, and nothing is updated.
    #[test]
    fn inference_uses_the_running_statistics() {
        let device = Device::flex();
        let bn = BatchNormConfig::new(2).init(&device);
        let x = Tensor::<4>::random([2, 2, 3, 3], Distribution::Uniform(-1.0, 1.0), &device);
        assert!(!runs_fused(&bn, &x, Activation::Relu));
        let y = batch_norm(&bn, x.clone(), Activation::Identity);
        assert_close(&values(y), &values(bn.forward(x)), "inference output");
        assert_eq!(values(bn.running_mean.value_sync()), [0.0, 0.0]);
    }
}
