//! monoscale-data: datasets, optical flow and the sample pipeline (docs/architecture.md,
//! "Crates"). Frames become 3-frame samples (target in the middle) of planar `f32` images
//! in [0, 1] with intrinsics at the training resolution, the known camera height and the
//! Farneback flow the egomotion network takes. No deep-learning code lives here.
#![deny(missing_docs)]

pub mod augment;
pub mod depth;
pub mod error;
pub mod flow;
pub mod folder;
pub mod image_buf;
pub mod kitti_odometry;
pub mod kitti_raw;
pub mod listing;
pub mod loader;
pub mod picture;
pub mod resize;
pub mod robotcar;
pub mod sample;
pub mod static_frames;
pub mod video;

pub use error::DataError;
pub mod synth;
