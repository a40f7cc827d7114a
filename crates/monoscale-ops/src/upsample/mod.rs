//! Nearest-neighbour 2x upsampling for the U-Net decoder, optionally adding the skip
//! connection in the same pass: on the Flex CPU backend (with or without autodiff) the
//! crate's own kernels ([`kernels`]), everywhere else burn's `interpolate` and an addition.
//! Same values and gradients either way (tested).
//!
//! Why: burn-flex's nearest interpolation took 36 ms over the decoder's five levels in a
//! training step's forward + backward (batch 3, 192x640), 22 ms of it at the last level;
//! docs/performance.md has the measurements.

mod flex;
pub(crate) mod kernels;

use burn::backend::{Dispatch, DispatchDevice};
use burn::tensor::module::interpolate;
use burn::tensor::ops::{InterpolateMode, InterpolateOptions};
use burn::tensor::{DType, Tensor};

use flex::UpsampleBackend;

/// `upsample(x) + skip` (or `upsample(x)` without a skip), `upsample` repeating every pixel
/// into a 2x2 block.
///
/// # Shapes
/// `x`: `[B, C, H, W]`, `skip`: `[B, C, 2H, 2W]`; returns `[B, C, 2H, 2W]`.
pub fn upsample_nearest_x2(x: Tensor<4>, skip: Option<Tensor<4>>) -> Tensor<4> {
    let [b, c, h, w] = x.dims();
    let on_flex = matches!(x.device().inner().as_dispatch(), DispatchDevice::Flex(_));
    let skip_fits = skip
        .as_ref()
        .is_none_or(|s| s.dims() == [b, c, 2 * h, 2 * w] && s.dtype() == DType::F32);
    if on_flex && x.dtype() == DType::F32 && skip_fits {
        let out = match skip {
            Some(skip) => <Dispatch as UpsampleBackend>::own_upsample_x2_add(
                x.into_dispatch(),
                skip.into_dispatch(),
            ),
            None => <Dispatch as UpsampleBackend>::own_upsample_x2(x.into_dispatch()),
        };
        return Tensor::from_dispatch(out);
    }
    burns(x, skip)
}

/// burn's nearest interpolation plus the skip.
fn burns(x: Tensor<4>, skip: Option<Tensor<4>>) -> Tensor<4> {
    let [_, _, h, w] = x.dims();
    let options =
        InterpolateOptions::new(InterpolateMode::Nearest).with_output_size([2 * h, 2 * w]);
    let up = interpolate(x, options);
    match skip {
        Some(skip) => up + skip,
        None => up,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::values;
    use burn::tensor::{Device, Distribution};

    /// Values and the gradients of x and of the skip equal burn's interpolate (+ add) on Flex
    /// through autodiff, with and without the skip, on odd and even sides.
    #[test]
    fn own_kernels_equal_burns_interpolate_in_values_and_gradients() {
        let device = Device::flex().autodiff();
        for (shape, with_skip) in [
            ([2, 3, 5, 7], true),
            ([2, 3, 5, 7], false),
            ([1, 2, 4, 6], true),
        ] {
            let [b, c, h, w] = shape;
            let random =
                |dims| Tensor::<4>::random(dims, Distribution::Uniform(-1.0, 1.0), &device);
            let (x, skip, weights) = (
                random(shape),
                random([b, c, 2 * h, 2 * w]),
                random([b, c, 2 * h, 2 * w]),
            );
            let run = |pool: fn(Tensor<4>, Option<Tensor<4>>) -> Tensor<4>| {
                let x = x.clone().detach().require_grad();
                let skip = skip.clone().detach().require_grad();
                let y = pool(x.clone(), with_skip.then(|| skip.clone()));
                let grads = (y.clone() * weights.clone()).sum().backward();
                let skip_grad = with_skip.then(|| values(skip.grad(&grads).unwrap()));
                (values(y), values(x.grad(&grads).unwrap()), skip_grad)
            };
            let (ours, reference) = (run(upsample_nearest_x2), run(burns));
            assert_eq!(ours.0, reference.0, "values for {shape:?}");
            assert_eq!(ours.2, reference.2, "skip gradient for {shape:?}");
            for (a, r) in ours.1.iter().zip(&reference.1) {
                // Four-term sums in a different order.
                assert!(
                    (a - r).abs() <= 1e-6,
                    "x gradient for {shape:?}: {a} vs {r}"
                );
            }
        }
    }

    /// Every input pixel becomes a 2x2 block.
    #[test]
    fn each_pixel_becomes_a_two_by_two_block() {
        let device = Device::flex();
        let x = Tensor::<4>::from_floats([[[[1.0, 2.0], [3.0, 4.0]]]], &device);
        let expected = [
            1.0, 1.0, 2.0, 2.0, 1.0, 1.0, 2.0, 2.0, 3.0, 3.0, 4.0, 4.0, 3.0, 3.0, 4.0, 4.0,
        ];
        assert_eq!(values(upsample_nearest_x2(x, None)), expected);
    }
}
