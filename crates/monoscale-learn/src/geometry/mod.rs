//! Differentiable geometry on tensors: back-projection, projection, the SE(3) exponential,
//! rigid transforms and the bilinear warp between views.
//!
//! Conventions are those of docs/architecture.md ("Units and frames") and of `monoscale_geom`:
//! camera frame x right, y down, z forward; pixel `(u, v)` with `u` the column index, so pixel
//! centres sit at integer coordinates `0..W-1`, `0..H-1`; depth is the z coordinate in metres;
//! `t_a_b` (`[B, 4, 4]`) maps frame-`b` points into frame `a`. Every function is stateless and
//! takes its device from its inputs, so nothing here names a backend.

mod camera;
mod se3;
mod warp;

pub use camera::{backproject, pixel_grid, project};
pub use se3::{se3_exp, transform_inverse, transform_points, translation_of};
pub use warp::{Reprojection, reproject, sample, stereo_transform, warp};
