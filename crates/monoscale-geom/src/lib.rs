//! monoscale-geom: the geometry every other monoscale crate agrees on.
//!
//! Conventions (docs/architecture.md, "Units and frames"), restated because every function here
//! relies on them:
//! - Camera frame: x right, y down, z forward (KITTI / OpenCV); pixel `(u, v)` with `u` along the width.
//! - Units: metres, seconds, radians. No hidden unit factors anywhere.
//! - `T_a_b` (named `a_from_b` or `t_a_b` in code) maps coordinates in frame `b` into frame `a`,
//!   so products cancel: `t_world_source = t_world_target * t_target_source`.
//! - KITTI pose files hold `T_world_cam` per frame.
//! - Pose 6-vectors are `[v_x, v_y, v_z, w_x, w_y, w_z]` (translation part first) and map to a
//!   transform through the SE(3) exponential ([`se3_exp`]).
//! - Ground plane: unit normal `n` in camera coordinates pointing from the camera toward the
//!   ground (about `+y`); camera height `h = n · p` for points `p` on the plane, positive.
#![deny(missing_docs)]

mod atomic_file;
mod calib;
mod error;
mod intrinsics;
mod plane;
mod rescale;
mod se3;
mod stats;
mod trajectory;
mod umeyama;

pub use atomic_file::{temp_path, write_atomic};
pub use calib::{KittiCalib, parse_kitti_calib, read_kitti_calib};
pub use error::GeomError;
pub use intrinsics::Intrinsics;
pub use plane::{
    MASK_WEIGHT_POWER, PlaneFit, ROBUST_ITERATIONS, cauchy_weight, fit_plane_robust,
    fit_plane_to_depth, fit_plane_weighted, weighted_points,
};
pub use rescale::{DnetParams, RansacParams, dnet_camera_height, ransac_camera_height};
pub use se3::{Pose, mirrored_horizontally, se3_exp, se3_log};
pub use stats::median;
pub use trajectory::{
    Trajectory, frames_at_times, parse_kitti_poses, parse_tum_poses, read_kitti_poses,
    read_trajectory, read_tum_poses, write_kitti_poses, write_tum_poses,
};
pub use umeyama::{Sim3, align_scale_only, umeyama};

/// Re-exported so that downstream crates name the same linear-algebra types.
pub use nalgebra;
