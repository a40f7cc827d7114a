//! Pinhole back-projection and projection on tensors.

use burn::tensor::{Device, Int, Tensor};

/// Smallest depth (metres) a projection divides by; points closer than this (or behind the
/// camera) are flagged invalid by [`crate::geometry::reproject`] and only kept finite here.
pub(crate) const MIN_PROJECTION_DEPTH_M: f32 = 1e-3;

/// Homogeneous pixel coordinates `(u, v, 1)` of an `height` x `width` image in row-major order.
///
/// # Shapes
/// Returns `[1, 3, height * width]`; column `i` is pixel `(i % width, i / width)`.
pub fn pixel_grid(height: usize, width: usize, device: &Device) -> Tensor<3> {
    let n = height * width;
    let index = Tensor::<1, Int>::arange(0..n as i64, device);
    let u = index.clone().remainder_scalar(width as i64).float(); // [N]
    let v = index.div_scalar(width as i64).float(); // [N]
    let ones = Tensor::<1>::ones([n], device);
    Tensor::stack::<2>(vec![u, v, ones], 0).reshape([1, 3, n])
}

/// Back-projects every pixel with its depth: `p = D(u, v) K⁻¹ (u, v, 1)ᵀ`.
///
/// # Shapes
/// `depth_m` `[B, 1, H, W]` (z coordinate, metres), `inv_k` `[B, 3, 3]`; returns points in the
/// camera frame, `[B, 3, H * W]`, row-major over pixels.
pub fn backproject(depth_m: Tensor<4>, inv_k: Tensor<3>) -> Tensor<3> {
    let [b, _, h, w] = depth_m.dims();
    let pixels = pixel_grid(h, w, &depth_m.device()).expand([b, 3, h * w]); // [B, 3, N]
    let rays = inv_k.matmul(pixels); // [B, 3, N], z = 1
    rays * depth_m.reshape([b, 1, h * w])
}

/// Projects camera-frame points: `(u, v) = (K p)_{xy} / (K p)_z`.
///
/// The divisor is clamped to [`MIN_PROJECTION_DEPTH_M`], so points at or behind the camera give
/// finite (meaningless) pixels; the returned depth tells the caller which ones to discard.
///
/// # Shapes
/// `points` `[B, 3, N]`, `k` `[B, 3, 3]`; returns `(pixels [B, 2, N], depth_m [B, 1, N])`.
pub fn project(points: Tensor<3>, k: Tensor<3>) -> (Tensor<3>, Tensor<3>) {
    let [b, _, n] = points.dims();
    let depth = points.clone().narrow(1, 2, 1); // [B, 1, N]
    let image = k.matmul(points); // [B, 3, N]
    let pixels =
        image.clone().narrow(1, 0, 2) / image.narrow(1, 2, 1).clamp_min(MIN_PROJECTION_DEPTH_M);
    (pixels.reshape([b, 2, n]), depth)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::intrinsics_tensors;
    use monoscale_geom::Intrinsics;

    #[test]
    fn backproject_then_project_returns_the_pixel_grid() {
        let device = Device::flex();
        let intrinsics = Intrinsics::new(20.0, 18.0, 4.5, 3.0).unwrap();
        let (k, inv_k) = intrinsics_tensors(&[intrinsics], &device);
        let depth = Tensor::<4>::random(
            [1, 1, 5, 7],
            burn::tensor::Distribution::Uniform(1.0, 30.0),
            &device,
        );
        let points = backproject(depth.clone(), inv_k);
        let z: Vec<f32> = points
            .clone()
            .narrow(1, 2, 1)
            .into_data()
            .try_into_vec()
            .unwrap();
        let d: Vec<f32> = depth.into_data().try_into_vec().unwrap();
        assert_eq!(z, d, "depth is the z coordinate");
        let (pixels, _) = project(points, k);
        let got: Vec<f32> = pixels.into_data().try_into_vec().unwrap();
        let want: Vec<f32> = pixel_grid(5, 7, &device)
            .narrow(1, 0, 2)
            .into_data()
            .try_into_vec()
            .unwrap();
        for (g, w) in got.iter().zip(&want) {
            assert!((g - w).abs() < 1e-4, "{g} vs {w}");
        }
        assert_eq!(want[8], 1.0, "u of pixel 8 in a 7-wide image");
        assert_eq!(want[35 + 8], 1.0, "v of pixel 8 in a 7-wide image");
    }
}
