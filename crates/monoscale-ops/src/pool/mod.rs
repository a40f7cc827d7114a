//! 2-D max pooling for the ResNet encoder's stem: on the Flex CPU backend (with or without
//! autodiff) the crate's own kernels ([`kernels`]), everywhere else burn's `max_pool2d`. Same
//! values and gradients either way (tested).
//!
//! Why: burn-flex's max pooling took 12.5 ms for the stem's 64x96x320 map at batch 1 (2
//! cores), a tenth of the depth net's inference; docs/performance.md has the measurements.

mod flex;
mod kernels;

use burn::backend::{Dispatch, DispatchDevice};
use burn::tensor::ops::MaxPoolOptions;
use burn::tensor::{DType, Tensor};

use flex::MaxPoolBackend;
use kernels::PoolGeometry;

/// A max pooling's window, stride and padding (each `[vertical, horizontal]`; dilation 1,
/// floor rounding of the output size).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PoolSpec {
    /// Window height and width.
    pub kernel: [usize; 2],
    /// Vertical and horizontal stride.
    pub stride: [usize; 2],
    /// Padding on both sides of each axis (never the maximum, as in burn and PyTorch).
    pub padding: [usize; 2],
}

/// Max pooling of `x` as `spec` says: the own kernels on Flex, burn's `max_pool2d` elsewhere.
///
/// # Shapes
/// `x`: `[B, C, H, W]`; returns `[B, C, H_out, W_out]`, `H_out = (H + 2p − k) / s + 1`.
pub fn max_pool2d(x: Tensor<4>, spec: PoolSpec) -> Tensor<4> {
    if runs_own_kernels(&x, spec) {
        let out = <Dispatch as MaxPoolBackend>::own_max_pool2d(x.into_dispatch(), spec);
        return Tensor::from_dispatch(out);
    }
    let options = MaxPoolOptions::new(spec.kernel)
        .with_stride(spec.stride)
        .with_padding(spec.padding);
    burn::tensor::module::max_pool2d(x, options)
}

/// The kernels' geometry of `spec` on an input of shape `x` (`[B, C, H, W]`).
fn geometry(x: [usize; 4], spec: PoolSpec) -> PoolGeometry {
    let [batch, channels, h, w] = x;
    PoolGeometry {
        planes: batch * channels,
        input: [h, w],
        kernel: spec.kernel,
        stride: spec.stride,
        padding: spec.padding,
    }
}

/// True when the own kernels apply: Flex device, `f32`, a non-degenerate geometry, and planes
/// small enough for `u32` positions.
fn runs_own_kernels(x: &Tensor<4>, spec: PoolSpec) -> bool {
    let on_flex = matches!(x.device().inner().as_dispatch(), DispatchDevice::Flex(_));
    let [_, _, h, w] = x.dims();
    let indexable = u32::try_from(h * w).is_ok();
    on_flex && x.dtype() == DType::F32 && indexable && geometry(x.dims(), spec).output().is_some()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::values;
    use burn::tensor::{Device, Distribution, TensorData};

    fn burns(x: Tensor<4>, spec: PoolSpec) -> Tensor<4> {
        let options = MaxPoolOptions::new(spec.kernel)
            .with_stride(spec.stride)
            .with_padding(spec.padding);
        burn::tensor::module::max_pool2d(x, options)
    }

    /// Values and input gradients equal burn's max pooling on Flex (through autodiff) for the
    fn spec(kernel: [usize; 2], stride: [usize; 2], padding: [usize; 2]) -> PoolSpec {
        PoolSpec {
            kernel,
            stride,
            padding,
        }
    }

    /// The ResNet stem's pooling (3x3, stride 2, padding 1) on odd and even sides, a
    /// non-overlapping window and an uneven one, with batch and channels.
    fn cases() -> [([usize; 4], PoolSpec); 4] {
        [
            ([2, 3, 9, 12], spec([3, 3], [2, 2], [1, 1])),
            ([1, 2, 8, 7], spec([3, 3], [2, 2], [1, 1])),
            ([1, 2, 6, 8], spec([2, 2], [2, 2], [0, 0])),
            ([2, 1, 7, 9], spec([3, 2], [1, 2], [1, 1])),
        ]
    }

    /// [`cases`] through autodiff: the values and the gradients equal burn's.
    #[test]
    fn own_kernels_equal_burns_max_pool_in_values_and_gradients() {
        let device = Device::flex().autodiff();
        for (shape, spec) in cases() {
            assert!(runs_own_kernels(&Tensor::<4>::zeros(shape, &device), spec));
            // Random values (no ties, so the gradient's route is unambiguous).
            let x = Tensor::<4>::random(shape, Distribution::Uniform(-1.0, 1.0), &device);
            let weights = Tensor::<4>::random(
                burns(x.clone(), spec).dims(),
                Distribution::Uniform(-1.0, 1.0),
                &device,
            );
            let [ours, reference] = [max_pool2d, burns].map(|pool| {
                let x = x.clone().detach().require_grad();
                let y = pool(x.clone(), spec);
                let grads = (y.clone() * weights.clone()).sum().backward();
                (values(y), values(x.grad(&grads).unwrap()))
            });
            assert_eq!(ours.0, reference.0, "values for {shape:?} {spec:?}");
            assert_eq!(ours.1, reference.1, "gradients for {shape:?} {spec:?}");
        }
    }

    /// Without autodiff (the forward without indices, whose stride-2 rows are split into
    /// even and odd columns) the values equal burn's too, odd widths and a NaN included.
    #[test]
    fn inference_pooling_equals_burns() {
        let device = Device::flex();
        let overlapping = spec([3, 3], [1, 1], [1, 1]);
        for (shape, spec) in cases().into_iter().chain([([1, 1, 5, 5], overlapping)]) {
            let x = Tensor::<4>::random(shape, Distribution::Uniform(-1.0, 1.0), &device);
            let ours = values(max_pool2d(x.clone(), spec));
            assert_eq!(ours, values(burns(x, spec)), "{shape:?} {spec:?}");
        }
        let mut nan = vec![0.5f32; 35];
        nan[12] = f32::NAN; // row 1, column 5 of a 5x7 plane
        let x = Tensor::<4>::from_data(TensorData::new(nan, [1, 1, 5, 7]), &device);
        let out = values(max_pool2d(x, spec([3, 3], [2, 2], [1, 1])));
        // Output columns 2 and 3 read column 5; output rows 0 and 1 read row 1.
        let nan_at = |i: usize| [2, 3, 6, 7].contains(&i);
        for (i, v) in out.iter().enumerate() {
            assert_eq!(v.is_nan(), nan_at(i), "output {i}: {v}");
        }
    }

    /// Padding never wins (an all-negative input keeps its own maximum at the border), the
    /// first of equal maxima gets the gradient, and a NaN in a window is the result.
    #[test]
    fn borders_ties_and_nan_follow_pytorch() {
        let device = Device::flex().autodiff();
        let spec = PoolSpec {
            kernel: [3, 3],
            stride: [2, 2],
            padding: [1, 1],
        };
        let x = Tensor::<4>::from_floats(
            [[[
                [-5.0, -2.0, -3.0],
                [-2.0, -4.0, f32::NAN],
                [-1.0, -1.0, -6.0],
            ]]],
            &device,
        )
        .require_grad();
        let y = max_pool2d(x.clone(), spec);
        let out = values(y.clone());
        // Windows: rows/cols {0,1} → −2 (first at (0,1)); {0,1}×{1,2} holds the NaN;
        // {1,2}×{0,1} → −1 (first at (2,0)); {1,2}×{1,2} holds the NaN.
        assert_eq!(out[0], -2.0);
        assert!(out[1].is_nan() && out[3].is_nan());
        assert_eq!(out[2], -1.0);
        let grads = y.sum().backward();
        let grad = values(x.grad(&grads).unwrap());
        assert_eq!(grad, [0.0, 1.0, 0.0, 0.0, 0.0, 2.0, 1.0, 0.0, 0.0]);
    }

    /// A window holding −∞ only routes its gradient to its own first position (as PyTorch
    /// does), not to the plane's first.
    #[test]
    fn a_window_of_minus_infinity_keeps_its_gradient_inside() {
        let device = Device::flex().autodiff();
        let spec = PoolSpec {
            kernel: [2, 2],
            stride: [2, 2],
            padding: [0, 0],
        };
        let inf = f32::NEG_INFINITY;
        let x = Tensor::<4>::from_floats(
            [[[
                [1.0, 2.0, 3.0, 4.0],
                [5.0, 6.0, 7.0, 8.0],
                [9.0, 1.0, inf, inf],
                [2.0, 3.0, inf, inf],
            ]]],
            &device,
        )
        .require_grad();
        let y = max_pool2d(x.clone(), spec);
        assert_eq!(values(y.clone()), [6.0, 8.0, 9.0, inf]);
        let grad = values(x.grad(&y.sum().backward()).unwrap());
        let mut expected = [0.0f32; 16];
        for i in [5, 7, 8, 10] {
            expected[i] = 1.0;
        }
        assert_eq!(grad, expected);
    }

    /// A window larger than the padded input is refused by the geometry (burn's path then
    /// reports it) instead of reaching the kernels.
    #[test]
    fn degenerate_geometries_do_not_reach_the_kernels() {
        let device = Device::flex();
        let x = Tensor::<4>::zeros([1, 1, 2, 2], &device);
        let big = PoolSpec {
            kernel: [5, 5],
            stride: [1, 1],
            padding: [1, 1],
        };
        let zero_stride = PoolSpec {
            stride: [0, 1],
            ..big
        };
        assert!(!runs_own_kernels(&x, big));
        assert!(!runs_own_kernels(&x, zero_stride));
    }
}
