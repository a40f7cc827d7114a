//! The forward reconstruction at coarser image scales (monodepth2's multi-scale photometric
//! loss, without its extra decoder heads): the target's disparity, the images and the
//! intrinsics halved `n` times, the same poses, the same auto-masked per-pixel minimum.
//!
//! Why: a pixel's photometric gradient only sees its bilinear neighbourhood, so where the
//! depth is off by more than a pixel or two of motion (the near field, which moves 8–16 px and
//! more per frame at 96x320) the full-resolution loss cannot tell which way to go. At half
//! resolution the same error is half as many pixels, at an eighth an eighth (docs/training.md,
//! "Coarser image scales: an experiment").

use burn::tensor::module::avg_pool2d;
use burn::tensor::ops::AvgPoolOptions;
use burn::tensor::{Tensor, TensorData};

use super::{auto_masked_reconstruction, photometric_error};
use crate::geometry::{reproject, sample};

/// Floor on a pooled disparity before it is inverted, 1/m: the depth net's disparity is at
/// least `1 / max_depth_m`, so this only guards degenerate inputs against a division by 0.
const MIN_DISPARITY: f32 = 1e-6;

/// The mean over the coarser scales `1/2, 1/4, …, 1/2^coarse_scales` of the auto-masked
/// forward reconstruction loss ([`auto_masked_reconstruction`]): at each scale the target's
/// disparity and every image are 2×2 average-pooled once more, the intrinsics follow
/// ([`halve_intrinsics`]) and each source is warped into the target with the target's depth
/// `1 / disparity` and its pose `T_source_target`. The photometric errors are plain (no
/// depth weighting). 0 when `coarse_scales` is 0.
///
/// # Shapes
/// `disparity` `[B, 1, H, W]` (1/m), `target` and each of `sources` `[B, C, H, W]`, each of
/// `t_source_target` `[B, 4, 4]`, `k`, `inv_k` `[B, 3, 3]`; `H` and `W` divisible by
/// `2^coarse_scales`; returns `[1]`.
#[allow(clippy::too_many_arguments)]
pub fn coarse_reconstruction(
    disparity: Tensor<4>,
    target: Tensor<4>,
    sources: &[Tensor<4>],
    t_source_target: &[Tensor<3>],
    k: Tensor<3>,
    inv_k: Tensor<3>,
    ssim_weight: f32,
    coarse_scales: usize,
) -> Tensor<1> {
    let device = target.device();
    let halve = |x: Tensor<4>| avg_pool2d(x, AvgPoolOptions::new([2, 2]).with_stride([2, 2]));
    let (mut disparity, mut target) = (disparity, target);
    let mut sources: Vec<Tensor<4>> = sources.to_vec();
    let (mut k, mut inv_k) = (k, inv_k);
    let mut losses = Vec::with_capacity(coarse_scales);
    for _ in 0..coarse_scales {
        disparity = halve(disparity);
        target = halve(target);
        sources = sources.into_iter().map(halve).collect();
        (k, inv_k) = halve_intrinsics(k, inv_k);
        let depth_m = disparity.clone().clamp_min(MIN_DISPARITY).recip();
        let (errors, valid): (Vec<_>, Vec<_>) = sources
            .iter()
            .zip(t_source_target)
            .map(|(source, pose)| {
                let r = reproject(depth_m.clone(), pose.clone(), k.clone(), inv_k.clone());
                let warped = sample(source.clone(), &r);
                (
                    photometric_error(target.clone(), warped, ssim_weight),
                    r.valid,
                )
            })
            .unzip();
        losses.push(auto_masked_reconstruction(
            errors,
            valid,
            &target,
            &sources,
            ssim_weight,
        ));
    }
    match losses.len() {
        0 => Tensor::zeros([1], &device),
        n => Tensor::cat(losses, 0).sum().div_scalar(n as f32),
    }
}

/// `(K, K⁻¹)` of an image 2×2 average-pooled: with pixel centres at integer coordinates, a
/// resize by `s = 1/2` maps a focal length `f` to `f s` and a principal point `c` to
/// `(c + 1/2) s - 1/2` (docs/architecture.md, "Units and frames"), i.e. `K' = A K` and
/// `K'⁻¹ = K⁻¹ A⁻¹` with `A = [[s, 0, s/2 - 1/2], [0, s, s/2 - 1/2], [0, 0, 1]]`.
///
/// # Shapes
/// Both `[B, 3, 3]`; returns both `[B, 3, 3]`.
pub fn halve_intrinsics(k: Tensor<3>, inv_k: Tensor<3>) -> (Tensor<3>, Tensor<3>) {
    let [b, _, _] = k.dims();
    let device = k.device();
    let (s, offset) = (0.5f32, -0.25f32);
    let matrix = |m: [f32; 9]| {
        Tensor::<3>::from_data(TensorData::new(m.to_vec(), [1, 3, 3]), &device).expand([b, 3, 3])
    };
    let a = matrix([s, 0.0, offset, 0.0, s, offset, 0.0, 0.0, 1.0]);
    let a_inv = matrix([
        1.0 / s,
        0.0,
        -offset / s,
        0.0,
        1.0 / s,
        -offset / s,
        0.0,
        0.0,
        1.0,
    ]);
    (a.matmul(k), inv_k.matmul(a_inv))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::intrinsics_tensors;
    use burn::tensor::Device;
    use monoscale_geom::Intrinsics;

    /// The tensor rule agrees with the geometry crate's resize of the same intrinsics (the
    /// project's one statement of the pixel-centre rule), and the halved pair stays inverse.
    #[test]
    fn halved_intrinsics_match_the_geometry_resize_and_stay_inverse() {
        let device = Device::flex();
        let full = Intrinsics::new(185.6, 184.32, 160.0, 48.0).unwrap();
        let half = full.resized((320, 96), (160, 48)).unwrap();
        let (k, inv_k) = intrinsics_tensors(&[full], &device);
        let (want_k, want_inv_k) = intrinsics_tensors(&[half], &device);
        let (k2, inv_k2) = halve_intrinsics(k, inv_k);
        let values = |t: Tensor<3>| -> Vec<f32> { t.into_data().try_into_vec().unwrap() };
        for (got, want) in [(k2.clone(), want_k), (inv_k2.clone(), want_inv_k)] {
            let (got, want) = (values(got), values(want));
            for (g, w) in got.iter().zip(&want) {
                assert!(
                    (g - w).abs() < 1e-4 * w.abs().max(1.0),
                    "{got:?} vs {want:?}"
                );
            }
        }
        let identity = values(k2.matmul(inv_k2));
        for (i, v) in identity.iter().enumerate() {
            let want = if i % 4 == 0 { 1.0 } else { 0.0 };
            assert!((v - want).abs() < 1e-5, "{identity:?}");
        }
    }
}
