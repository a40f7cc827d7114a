//! Reprojection of target pixels into a source view and bilinear sampling of source images
//! (and source depth) at those locations: the view synthesis every photometric loss rests on.

use burn::tensor::ops::{GridSampleOptions, GridSamplePaddingMode, InterpolateMode};
use burn::tensor::{Device, Tensor, TensorData};

use super::camera::{MIN_PROJECTION_DEPTH_M, backproject, project};
use super::se3::transform_points;

/// Where the target pixels land in a source view, from the target depth and `T_source_target`.
#[derive(Debug, Clone)]
pub struct Reprojection {
    /// `grid_sample_2d` coordinates, `[B, H, W, 2]`, `x` along the width, with
    /// `align_corners = false`: -1 and 1 are the outer edges of the image (pixel `u` covers
    /// `[u - 1/2, u + 1/2]`), so `[-1, 1]²` is exactly the region [`Reprojection::valid`]
    /// accepts.
    pub grid: Tensor<4>,
    /// Depth (z, metres) of each target pixel's point in the source frame, `[B, 1, H, W]`:
    /// the transformed depth `D'_s` of the depth-consistency term.
    pub depth_in_source_m: Tensor<4>,
    /// 1 where the point is in front of the source camera (z > 1 mm) and projects onto the
    /// source image, `-1/2 <= u <= W - 1/2` and `-1/2 <= v <= H - 1/2` (inside some pixel's
    /// footprint, not only between the outermost pixel centres), else 0; `[B, 1, H, W]`,
    /// carries no gradient.
    pub valid: Tensor<4>,
}

/// Reprojects every target pixel into the source view.
///
/// `p_s = T_source_target · D_t(u, v) K⁻¹ (u, v, 1)ᵀ`, `(u_s, v_s) = π(K p_s)`.
///
/// # Shapes
/// `depth_target_m` `[B, 1, H, W]`, `t_source_target` `[B, 4, 4]`, `k` and `inv_k` `[B, 3, 3]`
/// (the same camera for both views).
pub fn reproject(
    depth_target_m: Tensor<4>,
    t_source_target: Tensor<3>,
    k: Tensor<3>,
    inv_k: Tensor<3>,
) -> Reprojection {
    let [b, _, h, w] = depth_target_m.dims();
    let points_in_target = backproject(depth_target_m, inv_k); // [B, 3, N]
    let points_in_source = transform_points(t_source_target, points_in_target); // [B, 3, N]
    let (pixels, depth) = project(points_in_source, k); // [B, 2, N], [B, 1, N]
    let (width, height) = (w as f32, h as f32);
    let u = pixels.clone().narrow(1, 0, 1); // [B, 1, N]
    let v = pixels.narrow(1, 1, 1);
    // The image covers [-1/2, W - 1/2] x [-1/2, H - 1/2]: a point on a border pixel stays valid
    // however the projection rounds (the identity warp keeps every pixel).
    let inside = depth
        .clone()
        .greater_elem(MIN_PROJECTION_DEPTH_M)
        .bool_and(u.clone().greater_equal_elem(-0.5))
        .bool_and(u.clone().lower_equal_elem(width - 0.5))
        .bool_and(v.clone().greater_equal_elem(-0.5))
        .bool_and(v.clone().lower_equal_elem(height - 0.5));
    // align_corners = false: x = (2u + 1) / W - 1 maps the image edges to -1 and 1.
    let x = u.add_scalar(0.5).mul_scalar(2.0 / width).sub_scalar(1.0);
    let y = v.add_scalar(0.5).mul_scalar(2.0 / height).sub_scalar(1.0);
    let grid = Tensor::cat(vec![x, y], 1)
        .swap_dims(1, 2)
        .reshape([b, h, w, 2]);
    Reprojection {
        grid,
        depth_in_source_m: depth.reshape([b, 1, h, w]),
        valid: inside.float().reshape([b, 1, h, w]),
    }
}

/// Samples `source` bilinearly at the reprojected locations (border padding: between a border
/// pixel's centre and the image edge the edge value is used; beyond the edge the sample is
/// marked invalid by [`Reprojection::valid`]).
///
/// # Shapes
/// `source` `[B, C, H, W]` (an image, or a source depth map for `D_s^interp`); returns the
/// same shape in the target view.
pub fn sample(source: Tensor<4>, reprojection: &Reprojection) -> Tensor<4> {
    let options = GridSampleOptions::new(InterpolateMode::Bilinear)
        .with_padding_mode(GridSamplePaddingMode::Border)
        .with_align_corners(false);
    source.grid_sample_2d(reprojection.grid.clone(), options)
}

/// Warps a source image into the target view: `(warped [B, C, H, W], valid [B, 1, H, W])`.
///
/// `valid` is [`Reprojection::valid`]: in front of the source camera and on the source image.
pub fn warp(
    source_image: Tensor<4>,
    depth_target_m: Tensor<4>,
    t_source_target: Tensor<3>,
    k: Tensor<3>,
    inv_k: Tensor<3>,
) -> (Tensor<4>, Tensor<4>) {
    let reprojection = reproject(depth_target_m, t_source_target, k, inv_k);
    (sample(source_image, &reprojection), reprojection.valid)
}

/// `T_partner_camera` per sample of a rectified stereo pair whose partner camera sits
/// `offsets_m[i]` metres along the camera's +x axis (positive: the partner is to the right,
/// as KITTI's camera 3 is of camera 2): `p_partner = p - (offset, 0, 0)`.
///
/// # Shapes
/// Returns `[offsets_m.len(), 4, 4]`.
pub fn stereo_transform(offsets_m: &[f32], device: &Device) -> Tensor<3> {
    let data: Vec<f32> = offsets_m
        .iter()
        .flat_map(|&offset| {
            [
                1.0, 0.0, 0.0, -offset, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
            ]
        })
        .collect();
    Tensor::from_data(TensorData::new(data, [offsets_m.len(), 4, 4]), device)
}
