//! The synthetic world: a procedural driving scene rendered by ray casting against analytic
//! primitives, with exact depth, poses and ground mask (docs/architecture.md, "The synthetic
//! world").
//!
//! A [`World`] is one sequence: a street of straights and arcs with a textured road, lane
//! markings, kerbs and sidewalks (raised by 0.15 m and not part of the ground mask), façades at
//! varied set-backs with windows and doors, parked cars, boxes, poles and trees, lit by one sun
//! and ambient light, and a camera driving the right-hand lane at 5-15 m/s. Everything follows
//! from the seed, and rendering is independent of thread scheduling, so a seed gives
//! byte-identical files.
//!
//! Conventions: camera `x` right, `y` down, `z` forward; depth is the camera-frame `z`;
//! `t_world_cam` maps camera coordinates into the world frame, which is frame 0's camera frame.
//!
//! ```no_run
//! use monoscale_data::synth::{World, WorldConfig};
//! let config = WorldConfig { width: 320, height: 96, frames: 3, ..Default::default() };
//! let world = World::new(&config, 7)?;
//! let frame = world.render_frame(0)?;
//! assert_eq!(frame.depth_m.len(), 320 * 96);
//! # Ok::<(), monoscale_data::synth::SynthError>(())
//! ```

mod camera_path;
mod config;
mod error;
mod grid;
mod layout;
mod open;
mod output;
mod preview;
mod render;
mod scene;
mod shading;
mod shapes;
mod street;
mod texture;

pub use camera_path::CameraState;
pub use config::{SIZE_MULTIPLE, SequenceParams, WorldConfig};
pub use error::SynthError;
pub use open::open_synthetic;
pub use output::{
    DatasetManifest, DatasetOptions, IntrinsicsRecord, SequenceRecord, Split, sequence_name,
    sequence_seed, write_dataset,
};
pub use preview::{preview_image, write_preview};
pub use render::{MAX_DEPTH_M, RenderedFrame, World, render_sequence};
