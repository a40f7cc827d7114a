//! monoscale-eval: the numbers every monoscale claim rests on (docs/architecture.md, "Evaluation
//! protocols").
//!
//! - Odometry ([`evaluate_odometry`]): KITTI segment errors under the devkit protocol
//!   ([`Protocol::Kitti`]) and the paper's ([`Protocol::Paper`]), with alignment
//!   none / scale / 6-DoF / 7-DoF ([`Alignment`]), ATE and RPE.
//! - Depth ([`evaluate_depth_dirs`], [`depth_metrics`]): abs_rel, sq_rel, rmse, rmse_log, a1, a2,
//!   a3 with the Garg crop and depth caps, scaling none / median / given per-image factors
//!   ([`read_image_scale_factors`], for example camera-height factors).
//! - Scale factors ([`read_scale_factors`], [`scale_factor_stats`]): mean and standard deviation
//!   overall and per sequence.
//! - Results tables ([`ResultTable`]): the paper's tables as markdown, CSV and JSON.
//! - Plots ([`plot`]): PNG and SVG, text drawn with an embedded font (no system library).
//!
//! Every function takes an options struct and returns a serialisable report; readable tables
//! come from [`report`].
#![deny(missing_docs)]

mod align;
mod csv_rows;
mod depth;
mod depth_factors;
mod depth_io;
mod error;
mod matching;
mod odometry;
pub mod plot;
pub mod report;
mod scale_factor;
mod segments;
mod table;

pub use align::{Alignment, align_trajectory};
pub use depth::{
    DepthMetrics, DepthOptions, DepthReport, DepthScaling, ImageDepthResult, depth_metrics,
    evaluate_depth_dirs, evaluate_depth_maps, evaluate_depth_pairs, garg_crop,
};
pub use depth_factors::{
    ImageScaleFactor, factors_for_pairs, parse_image_scale_factors, read_image_scale_factors,
};
pub use depth_io::{DepthMap, pair_depth_files, read_depth};
pub use error::EvalError;
pub use matching::{MatchedTrajectories, match_frames};
pub use odometry::{
    LengthError, OdometryEvaluation, OdometryOptions, OdometryReport, Protocol,
    absolute_trajectory_error, evaluate_odometry, evaluate_odometry_files, relative_pose_error,
};
pub use scale_factor::{
    ScaleFactorRow, ScaleReport, SequenceScaleStats, parse_scale_factors, read_scale_factors,
    scale_factor_stats, write_scale_factors,
};
pub use segments::{KITTI_SEGMENT_LENGTHS_M, SegmentError, segment_errors, travelled_distances_m};
pub use table::{ResultTable, TableColumn, TableRow};
