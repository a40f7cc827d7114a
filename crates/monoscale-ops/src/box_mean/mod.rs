//! The 3x3 mean over a reflection-padded map, the local statistics of SSIM: on the Flex CPU
//! backend (with or without autodiff) the crate's own separable kernels ([`kernels`]),
//! everywhere else burn's reflection `pad` and `avg_pool2d`. Same values and gradients either
//! way, up to the order of the sums (tested).
//!
//! Why: burn-flex pools through a general 3-D pooling loop, and SSIM takes five such means per
//! image pair. In a stage-3 step at the demo's size (96x320, batch 4, quarter width) burn's
//! average pooling, forward and backward, was a third of the step's time
//! (docs/performance-training.md, "SSIM's box mean", has the measurements).

mod flex;
mod kernels;

use burn::backend::{Dispatch, DispatchDevice};
use burn::tensor::module::avg_pool2d;
use burn::tensor::ops::{AvgPoolOptions, PadMode};
use burn::tensor::{DType, Tensor};

use flex::BoxMeanBackend;

/// The mean of each pixel's 3x3 window, the map reflected about its edge pixels (as
/// `reflect` padding by 1), keeping the shape: the own kernels on Flex for `f32` maps of at
/// least 2x2, burn's `pad` and `avg_pool2d` elsewhere.
///
/// # Shapes
/// `x`: `[B, C, H, W]`; returns `[B, C, H, W]`.
pub fn box_mean_3x3_reflect(x: Tensor<4>) -> Tensor<4> {
    let [_, _, h, w] = x.dims();
    let on_flex = matches!(x.device().inner().as_dispatch(), DispatchDevice::Flex(_));
    if on_flex && x.dtype() == DType::F32 && h >= 2 && w >= 2 {
        let out = <Dispatch as BoxMeanBackend>::own_box_mean_3x3(x.into_dispatch());
        return Tensor::from_dispatch(out);
    }
    burns(x)
}

/// burn's reflection padding and 3x3 average pooling.
fn burns(x: Tensor<4>) -> Tensor<4> {
    let padded = x.pad((1, 1, 1, 1), PadMode::Reflect);
    avg_pool2d(padded, AvgPoolOptions::new([3, 3]).with_stride([1, 1]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{assert_close, values};
    use burn::tensor::{Device, Distribution};

    /// Values and input gradients equal burn's `pad` + `avg_pool2d` on Flex through autodiff,
    /// on the smallest sides (2: the mirrored pixel is also the direct neighbour; 3: both
    /// mirrors read the middle pixel) and on larger odd and even ones, with a random output
    /// weighting so that every gradient element is tested.
    #[test]
    fn own_kernels_equal_burns_pad_and_pool_in_values_and_gradients() {
        let device = Device::flex().autodiff();
        for shape in [
            [1, 1, 2, 2],
            [2, 3, 3, 2],
            [1, 2, 3, 3],
            [1, 1, 2, 3],
            [1, 2, 2, 5],
            [2, 3, 7, 9],
            [1, 3, 12, 40],
        ] {
            let random = || Tensor::<4>::random(shape, Distribution::Uniform(-1.0, 1.0), &device);
            let (x, weights) = (random(), random());
            let run = |mean: fn(Tensor<4>) -> Tensor<4>| {
                let x = x.clone().detach().require_grad();
                let y = mean(x.clone());
                let grads = (y.clone() * weights.clone()).sum().backward();
                (values(y), values(x.grad(&grads).unwrap()))
            };
            let (ours, reference) = (run(box_mean_3x3_reflect), run(burns));
            assert_close(&ours.0, &reference.0, &format!("values for {shape:?}"));
            assert_close(&ours.1, &reference.1, &format!("gradient for {shape:?}"));
        }
    }

    /// A worked 2x3 example: with the mirrors, the corner's window holds its pixel, its row
    /// neighbour and its column neighbour twice each and the diagonal four times.
    #[test]
    fn a_corner_window_counts_its_mirrored_neighbours() {
        let device = Device::flex();
        let x = Tensor::<4>::from_floats([[[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]]], &device);
        let mean = values(box_mean_3x3_reflect(x));
        // Top-left: x00 once, x01 twice, x10 twice, x11 four times: (1 + 4 + 8 + 20) / 9.
        assert!((mean[0] - 33.0 / 9.0).abs() < 1e-6, "{}", mean[0]);
        // Top-middle: rows 0, 1, 1 over columns 0..3: (6 + 15 + 15) / 9.
        assert!((mean[1] - 36.0 / 9.0).abs() < 1e-6, "{}", mean[1]);
    }
}
