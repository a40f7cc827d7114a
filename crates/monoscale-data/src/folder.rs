//! A plain folder of images from one's own robot, described by a small `camera.toml`:
//!
//! ```toml
//! fx = 718.9            # pixels, at the images' native size
//! fy = 718.9
//! cx = 607.2
//! cy = 185.2
//! camera_height_m = 1.70
//! frame_rate_hz = 10.0
//! ```

use std::path::Path;

use monoscale_geom::Intrinsics;
use serde::{Deserialize, Serialize};

use crate::DataError;
use crate::listing::{list_images, read_text};
use crate::sample::{Frame, Sequence, SequenceOptions};

/// The name of the camera description file inside the folder.
pub const CAMERA_TOML: &str = "camera.toml";

/// The contents of `camera.toml`; every field but the image size is required.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraToml {
    /// Focal length along `u`, pixels at the native image size.
    pub fx: f64,
    /// Focal length along `v`, pixels.
    pub fy: f64,
    /// Principal point `u`, pixels.
    pub cx: f64,
    /// Principal point `v`, pixels.
    pub cy: f64,
    /// Camera height above the ground, metres.
    pub camera_height_m: f64,
    /// Frame rate, Hz (frame timestamps are `index / frame_rate_hz`).
    pub frame_rate_hz: f64,
    /// The image width the intrinsics are for, pixels (optional; when given with `height`,
    /// images of another size are refused).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub width: Option<u32>,
    /// The image height the intrinsics are for, pixels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height: Option<u32>,
}

impl CameraToml {
    /// Checks that images of `(width, height)` (the first is `image`) are the ones these
    /// intrinsics describe: the size the file gives, or else a principal point inside the
    /// image. Intrinsics for another size would scale every depth wrongly without a word.
    pub fn check_image_size(
        &self,
        toml_path: &Path,
        (width, height): (u32, u32),
        image: &Path,
    ) -> Result<(), DataError> {
        let fail = |message: String| Err(DataError::parse(toml_path, 0, message));
        match (self.width, self.height) {
            (Some(w), Some(h)) if (w, h) != (width, height) => fail(format!(
                "the intrinsics are for {w}x{h} images, but {} is {width}x{height}",
                image.display()
            )),
            (Some(_), Some(_)) => Ok(()),
            (None, None) => {
                let inside = |c: f64, side: u32| c >= 0.0 && c <= f64::from(side) - 1.0;
                if inside(self.cx, width) && inside(self.cy, height) {
                    Ok(())
                } else {
                    fail(format!(
                        "the principal point ({}, {}) lies outside the {width}x{height} image \
                         {}: are the intrinsics for another image size? (give width and \
                         height to say which)",
                        self.cx,
                        self.cy,
                        image.display()
                    ))
                }
            }
            _ => fail("width and height come together (the image size of the intrinsics)".into()),
        }
    }
}

/// Parses a `camera.toml`; a missing or mistyped field is an error naming the file and field.
pub fn read_camera_toml(path: &Path) -> Result<CameraToml, DataError> {
    let text = read_text(path)?;
    let cam: CameraToml = toml::from_str(&text).map_err(|source| DataError::Toml {
        path: path.to_path_buf(),
        source,
    })?;
    if !(cam.frame_rate_hz.is_finite() && cam.frame_rate_hz > 0.0) {
        return Err(DataError::parse(
            path,
            0,
            format!("frame_rate_hz must be positive, got {}", cam.frame_rate_hz),
        ));
    }
    Ok(cam)
}

/// Opens the images of `dir` (sorted by name) with the camera described in `dir/camera.toml`.
pub fn open_folder(dir: &Path, options: &SequenceOptions) -> Result<Sequence, DataError> {
    open_folder_with_camera(dir, &dir.join(CAMERA_TOML), options)
}

/// Opens the images of `dir` (sorted by name) with the camera described in the `camera.toml`
/// at `toml_path` (for footage whose folder holds only images).
pub fn open_folder_with_camera(
    dir: &Path,
    toml_path: &Path,
    options: &SequenceOptions,
) -> Result<Sequence, DataError> {
    let cam = read_camera_toml(toml_path)?;
    let intrinsics = Intrinsics::new(cam.fx, cam.fy, cam.cx, cam.cy)
        .map_err(|e| DataError::parse(toml_path, 0, e.to_string()))?;
    let frames: Vec<Frame> = list_images(dir)?
        .into_iter()
        .enumerate()
        .map(|(i, path)| Frame {
            timestamp_s: Some(i as f64 / cam.frame_rate_hz),
            ..Frame::new(path, i)
        })
        .collect();
    let seq = Sequence::new(
        dir.display().to_string(),
        dir.to_path_buf(),
        frames,
        intrinsics,
        cam.camera_height_m,
        options,
    )?;
    let first = seq.frames.first().map_or(dir, |f| f.path.as_path());
    cam.check_image_size(toml_path, seq.native_size, first)?;
    Ok(seq)
}
