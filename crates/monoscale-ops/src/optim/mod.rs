//! Adam for the nets: [`FusedAdam`] computes burn's `Adam` update (same state record, same
//! values) in one pass over each parameter on the Flex CPU backend, and is burn's `Adam`
//! everywhere else.
//!
//! Why: burn's `Adam` composes the step out of about ten element-wise tensor ops, each a pass
//! over the parameter; for the depth net's 13.6M parameters that was about 80 ms per step on
//! 2 cores, 6 % of a training step. docs/performance.md has the measurements.

mod flex;
mod kernels;

use burn::backend::{Dispatch, DispatchDevice};
use burn::config::Config;
use burn::optim::{
    Adam, AdamConfig, AdamState, AdaptiveMomentumState, LearningRate, ModuleOptimizer, Optimizer,
};
use burn::tensor::{DType, Device, Tensor};

use flex::FusedAdamBackend;
use kernels::AdamStep;

/// Configuration of [`FusedAdam`] (no weight decay, no AMSGrad, no gradient clipping: the
/// paper's training uses none of them).
#[derive(Config, Debug)]
pub struct FusedAdamConfig {
    /// Decay of the first moment.
    #[config(default = 0.9)]
    pub beta_1: f32,
    /// Decay of the second moment.
    #[config(default = 0.999)]
    pub beta_2: f32,
    /// Added to `√v`; PyTorch's default (burn's is 1e-5).
    #[config(default = 1e-8)]
    pub epsilon: f32,
}

impl FusedAdamConfig {
    /// The optimizer for a whole module (burn's `ModuleOptimizer` around [`FusedAdam`]).
    pub fn init(&self) -> ModuleOptimizer {
        ModuleOptimizer::from(FusedAdam {
            config: self.clone(),
            fallback: AdamConfig::new()
                .with_beta_1(self.beta_1)
                .with_beta_2(self.beta_2)
                .with_epsilon(self.epsilon)
                .build(),
        })
    }
}

/// Adam whose per-parameter step runs as one kernel on Flex; burn's [`Adam`] otherwise. The
/// state is burn's [`AdamState`], so optimizer records are interchangeable with burn's.
#[derive(Clone)]
pub struct FusedAdam {
    config: FusedAdamConfig,
    fallback: Adam,
}

impl Optimizer for FusedAdam {
    type State<const D: usize> = AdamState<D>;

    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<Self::State<D>>,
    ) -> (Tensor<D>, Option<Self::State<D>>) {
        let on_flex = matches!(
            tensor.device().inner().as_dispatch(),
            DispatchDevice::Flex(_)
        );
        let all_f32 = tensor.dtype() == DType::F32 && grad.dtype() == DType::F32;
        let state_f32 = state.as_ref().is_none_or(|s| {
            let m = &s.momentum;
            m.max_moment_2.is_none()
                && m.moment_1.dtype() == DType::F32
                && m.moment_2.dtype() == DType::F32
        });
        if !(on_flex && all_f32 && state_f32) {
            return self.fallback.step(lr, tensor, grad, state);
        }
        let (time, moment_1, moment_2) = match state {
            Some(state) => {
                let m = state.momentum;
                (m.time + 1, m.moment_1, m.moment_2)
            }
            None => (1, grad.zeros_like(), grad.zeros_like()),
        };
        let step = AdamStep {
            lr,
            beta_1: self.config.beta_1,
            beta_2: self.config.beta_2,
            epsilon: self.config.epsilon,
            time: i32::try_from(time).unwrap_or(i32::MAX),
        };
        let (param, moment_1, moment_2) = <Dispatch as FusedAdamBackend>::fused_adam_step(
            tensor.into_dispatch(),
            grad.into_dispatch(),
            moment_1.into_dispatch(),
            moment_2.into_dispatch(),
            step,
        );
        let [param, moment_1, moment_2] =
            [param, moment_1, moment_2].map(Tensor::<D>::from_dispatch);
        let momentum = AdaptiveMomentumState::new(time, moment_1, moment_2);
        (param, Some(AdamState::new(momentum)))
    }

    fn to_device<const D: usize>(state: Self::State<D>, device: &Device) -> Self::State<D> {
        Adam::to_device(state, device)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::module::{Module, ModuleVisitor, Param};
    use burn::nn::conv::{Conv2d, Conv2dConfig};
    use burn::nn::{GroupNorm, GroupNormConfig, Linear, LinearConfig};
    use burn::optim::GradientsParams;
    use burn::tensor::Distribution;

    /// A small convolution, group norm and linear head: parameters of ranks 1, 2 and 4.
    #[derive(Module, Debug)]
    struct Small {
        conv: Conv2d,
        norm: GroupNorm,
        head: Linear,
    }

    impl Small {
        fn new(device: &Device) -> Self {
            Self {
                conv: Conv2dConfig::new([3, 8], [3, 3]).init(device),
                norm: GroupNormConfig::new(4, 8).init(device),
                head: LinearConfig::new(8, 6).init(device),
            }
        }

        /// `[B, 3, H, W]` to `[B, 6]`.
        fn forward(&self, x: Tensor<4>) -> Tensor<2> {
            let y = self.norm.forward(self.conv.forward(x)); // [B, 8, H - 2, W - 2]
            let pooled: Tensor<2> = y.mean_dim(3).mean_dim(2).flatten(1, 3); // [B, 8]
            self.head.forward(pooled)
        }
    }

    /// Every parameter's values, in module order.
    fn parameters(net: &Small) -> Vec<Vec<f32>> {
        struct Collect(Vec<Vec<f32>>);
        impl ModuleVisitor for Collect {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                self.0
                    .push(param.val().into_data().try_to_vec::<f32>().unwrap());
            }
        }
        let mut collect = Collect(Vec::new());
        net.visit(&mut collect);
        collect.0
    }

    /// Three steps of training a small module give the same parameters with the fused step
    /// as with burn's `Adam` of the same configuration.
    #[test]
    fn fused_adam_follows_burns_adam() {
        let device = Device::flex().autodiff();
        let net = Small::new(&device);
        let input = Tensor::<4>::random([2, 3, 12, 16], Distribution::Uniform(0.0, 1.0), &device);
        let adam = FusedAdamConfig::new();
        let burns = AdamConfig::new()
            .with_beta_1(adam.beta_1)
            .with_beta_2(adam.beta_2)
            .with_epsilon(adam.epsilon);
        let train = |mut optimizer: ModuleOptimizer| {
            let mut net = net.clone();
            for _ in 0..3 {
                let out = net.forward(input.clone());
                let mut grads = (out.clone() * out).sum().backward();
                let grads = GradientsParams::from_module(&mut grads, &net);
                net = optimizer.step(1e-3, net, grads);
            }
            parameters(&net)
        };
        let (ours, reference) = (train(adam.init()), train(burns.init()));
        assert_eq!(ours.len(), reference.len());
        for (a, b) in ours.iter().flatten().zip(reference.iter().flatten()) {
            assert!((a - b).abs() <= 1e-6 * b.abs().max(1.0), "{a} vs {b}");
        }
        // The steps moved the parameters (the comparison is not of two untouched nets).
        let initial = parameters(&net);
        assert!(
            ours.iter()
                .flatten()
                .zip(initial.iter().flatten())
                .any(|(a, b)| a != b)
        );
    }
}
