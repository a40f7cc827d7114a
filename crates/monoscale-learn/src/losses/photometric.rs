//! Photometric reconstruction: SSIM + L1 photometric error, the per-pixel minimum over source
//! views, and monodepth2-style auto-masking.

use burn::tensor::Tensor;
use monoscale_ops::box_mean::box_mean_3x3_reflect;

use super::masked_mean;

/// SSIM stabiliser `C1 = 0.01²` (images in [0, 1]).
const SSIM_C1: f32 = 0.01 * 0.01;
/// SSIM stabiliser `C2 = 0.03²`.
const SSIM_C2: f32 = 0.03 * 0.03;
/// The error given to a source pixel that is not valid (behind the camera or outside the
/// image): above any photometric error (which is at most 1), so a valid source always wins
/// the per-pixel minimum.
pub const INVALID_ERROR: f32 = 10.0;

/// SSIM dissimilarity `(1 - SSIM(a, b)) / 2` clamped to [0, 1], SSIM over 3×3 windows
/// (reflection padded) with `C1 = 0.01²`, `C2 = 0.03²`.
///
/// # Shapes
/// `a`, `b` `[B, C, H, W]`; returns `[B, C, H, W]`.
pub fn ssim_dissimilarity(a: Tensor<4>, b: Tensor<4>) -> Tensor<4> {
    let mu_a = box_mean_3x3_reflect(a.clone());
    let mu_b = box_mean_3x3_reflect(b.clone());
    let sigma_a = box_mean_3x3_reflect(a.clone() * a.clone()) - mu_a.clone() * mu_a.clone();
    let sigma_b = box_mean_3x3_reflect(b.clone() * b.clone()) - mu_b.clone() * mu_b.clone();
    let sigma_ab = box_mean_3x3_reflect(a * b) - mu_a.clone() * mu_b.clone();
    let numerator = (mu_a.clone() * mu_b.clone())
        .mul_scalar(2.0)
        .add_scalar(SSIM_C1)
        * sigma_ab.mul_scalar(2.0).add_scalar(SSIM_C2);
    // Both factors are at least C1 and C2 (variances are non-negative up to rounding).
    let denominator = (mu_a.clone() * mu_a + mu_b.clone() * mu_b).add_scalar(SSIM_C1)
        * (sigma_a + sigma_b).add_scalar(SSIM_C2);
    let ssim = numerator / denominator.clamp_min(SSIM_C1 * SSIM_C2);
    ssim.neg().add_scalar(1.0).mul_scalar(0.5).clamp(0.0, 1.0)
}

/// Photometric error `pe(a, b) = α (1 - SSIM(a, b)) / 2 + (1 - α) |a - b|`, per pixel, mean
/// over channels; the paper uses `α = ssim_weight = 0.85` (0.15 L1 + 0.85 SSIM).
///
/// # Shapes
/// `a`, `b` `[B, C, H, W]` in [0, 1]; returns `[B, 1, H, W]`.
pub fn photometric_error(a: Tensor<4>, b: Tensor<4>, ssim_weight: f32) -> Tensor<4> {
    let l1 = (a.clone() - b.clone()).abs().mean_dim(1); // [B, 1, H, W]
    let ssim = ssim_dissimilarity(a, b).mean_dim(1); // [B, 1, H, W]
    ssim.mul_scalar(ssim_weight) + l1.mul_scalar(1.0 - ssim_weight)
}

/// Per-pixel minimum of the reprojection errors over the source views (monodepth2's
/// occlusion handling, used by the paper): `min_s pe(I_t, I_{s→t})`, where a source whose
/// pixel is invalid counts as [`INVALID_ERROR`].
///
/// # Shapes
/// `errors` and `valid` each hold one `[B, 1, H, W]` per source (at least one); returns
/// `(minimum [B, 1, H, W], any_valid [B, 1, H, W])`.
pub fn min_over_sources(errors: Vec<Tensor<4>>, valid: Vec<Tensor<4>>) -> (Tensor<4>, Tensor<4>) {
    let masked: Vec<Tensor<4>> = errors
        .into_iter()
        .zip(valid.iter())
        .map(|(e, v)| e * v.clone() + (v.clone().neg().add_scalar(1.0)).mul_scalar(INVALID_ERROR))
        .collect();
    let minimum = Tensor::cat(masked, 1).min_dim(1);
    let any_valid = Tensor::cat(valid, 1).max_dim(1);
    (minimum, any_valid)
}

/// Auto-mask (monodepth2): 1 where the best warped source explains the target strictly better
/// than the best unwarped source, `min_s pe(I_t, I_{s→t}) < min_s pe(I_t, I_s)`, else 0.
/// Removes pixels that do not move relative to the camera (a static camera, objects driving
/// along with it); carries no gradient.
///
/// # Shapes
/// Both `[B, 1, H, W]`; returns `[B, 1, H, W]`.
pub fn auto_mask(min_reprojection: Tensor<4>, min_identity: Tensor<4>) -> Tensor<4> {
    min_reprojection
        .detach()
        .lower(min_identity.detach())
        .float()
}

/// The auto-masked forward reconstruction loss from each source's reprojection error: the
/// per-pixel minimum over sources ([`min_over_sources`]), kept where it beats the best
/// unwarped source ([`auto_mask`], the identity errors computed here) and where some source
/// is valid, averaged ([`reconstruction_loss`]).
///
/// # Shapes
/// `errors`, `valid` one `[B, 1, H, W]` per source (at least one); `target` and each of
/// `sources` `[B, C, H, W]`; returns `[1]`.
pub fn auto_masked_reconstruction(
    errors: Vec<Tensor<4>>,
    valid: Vec<Tensor<4>>,
    target: &Tensor<4>,
    sources: &[Tensor<4>],
    ssim_weight: f32,
) -> Tensor<1> {
    let identity: Vec<Tensor<4>> = sources
        .iter()
        .map(|source| photometric_error(target.clone(), source.clone(), ssim_weight))
        .collect();
    let (min_error, any_valid) = min_over_sources(errors, valid);
    let min_identity = Tensor::cat(identity, 1).min_dim(1);
    let mask = auto_mask(min_error.clone(), min_identity) * any_valid;
    reconstruction_loss(min_error, mask)
}

/// Reconstruction loss: the mean of the per-pixel minimum reprojection error over the pixels
/// kept by `mask` (auto-mask times validity); 0 when no pixel is kept.
///
/// # Shapes
/// Both `[B, 1, H, W]`; returns `[1]`.
pub fn reconstruction_loss(min_reprojection: Tensor<4>, mask: Tensor<4>) -> Tensor<1> {
    masked_mean(min_reprojection, mask)
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, Distribution};

    #[test]
    fn identical_images_have_zero_error_and_different_ones_do_not() {
        let device = Device::flex();
        let a = Tensor::<4>::random([1, 3, 6, 8], Distribution::Uniform(0.0, 1.0), &device);
        let same: f32 = photometric_error(a.clone(), a.clone(), 0.85)
            .max()
            .into_scalar();
        assert!(same.abs() < 1e-5, "pe(a, a) = {same}");
        let b = a.clone().neg().add_scalar(1.0);
        let diff: f32 = photometric_error(a, b, 0.85).mean().into_scalar();
        assert!(diff > 0.1, "pe(a, 1 - a) = {diff}");
    }

    #[test]
    fn constant_images_have_ssim_one() {
        let device = Device::flex();
        let a = Tensor::<4>::full([1, 1, 5, 5], 0.3, &device);
        let d: f32 = ssim_dissimilarity(a.clone(), a).max().into_scalar();
        assert!(d.abs() < 1e-6);
    }

    #[test]
    fn invalid_sources_lose_the_minimum_and_identical_frames_are_masked() {
        let device = Device::flex();
        let e1 = Tensor::<4>::full([1, 1, 2, 2], 0.5, &device);
        let e2 = Tensor::<4>::full([1, 1, 2, 2], 0.2, &device);
        let v1 = Tensor::<4>::ones([1, 1, 2, 2], &device);
        let v2 = Tensor::<4>::zeros([1, 1, 2, 2], &device);
        let (m, any) = min_over_sources(vec![e1.clone(), e2], vec![v1, v2]);
        let m: Vec<f32> = m.into_data().try_into_vec().unwrap();
        assert_eq!(m, vec![0.5; 4]);
        let any: Vec<f32> = any.into_data().try_into_vec().unwrap();
        assert_eq!(any, vec![1.0; 4]);
        let mask = auto_mask(e1.clone(), e1.clone());
        let loss: f32 = reconstruction_loss(e1, mask).into_scalar();
        assert_eq!(
            loss, 0.0,
            "identical errors are masked, the empty mask gives 0"
        );
    }
}
