//! What `monoscale infer --input` can read: one image, a folder of images, a KITTI-layout
//! sequence folder or a video (`--features video`), each resized to the run's image size with
//! its intrinsics scaled to match.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use image::RgbImage;
use monoscale_data::folder::{CAMERA_TOML, open_folder, open_folder_with_camera, read_camera_toml};
use monoscale_data::kitti_odometry::open_kitti_odometry;
use monoscale_data::resize::{Resolution, resize_rgb8, resized_intrinsics};
use monoscale_data::sample::{FrameCheck, Sequence, SequenceOptions};
use monoscale_data::video::is_video;
use monoscale_geom::Intrinsics;

/// Frames to run the nets on.
pub enum Input {
    /// Consecutive frames: depth per frame and a trajectory; a video's frames live in the
    /// temporary folder beside it until the sequence is done.
    Sequence(Sequence, Option<tempfile::TempDir>),
    /// One image: depth, mask and scale factor only.
    Image {
        /// The file.
        path: PathBuf,
        /// The image at the run's size.
        rgb: RgbImage,
        /// Intrinsics at the run's size.
        intrinsics: Intrinsics,
        /// The known camera height, metres.
        camera_height_m: f64,
    },
}

/// Opens `path` for nets taking `(height, width)` images. The camera comes from `camera`
/// (a `camera.toml`), else from the folder's own `camera.toml` or KITTI `calib.txt`;
/// `camera_height_m` overrides the height it gives.
pub fn open_input(
    path: &Path,
    camera: Option<&Path>,
    camera_height_m: Option<f64>,
    (height, width): (usize, usize),
) -> anyhow::Result<Input> {
    let resolution = Resolution {
        width: width as u32,
        height: height as u32,
    };
    let options = SequenceOptions {
        resolution,
        skip_bad_frames: true,
        check: FrameCheck::Header,
        camera_height_m,
    };
    if path.is_file() && is_video(path) {
        return open_video(path, camera, &options);
    }
    if path.is_file() {
        let camera = camera.with_context(|| {
            format!(
                "{}: one image needs --camera camera.toml (fx fy cx cy at its size, \
                 camera_height_m, frame_rate_hz)",
                path.display()
            )
        })?;
        let cam = read_camera_toml(camera)?;
        let native = image::open(path)
            .with_context(|| format!("reading the image {}", path.display()))?
            .to_rgb8();
        cam.check_image_size(camera, native.dimensions(), path)?;
        let k = Intrinsics::new(cam.fx, cam.fy, cam.cx, cam.cy)
            .with_context(|| format!("the intrinsics in {}", camera.display()))?;
        let intrinsics = resized_intrinsics(&k, native.dimensions(), resolution)?;
        let height_m = camera_height_m.unwrap_or(cam.camera_height_m);
        check_height(height_m)?;
        return Ok(Input::Image {
            path: path.to_path_buf(),
            rgb: resize_rgb8(&native, resolution),
            intrinsics,
            camera_height_m: height_m,
        });
    }
    if !path.is_dir() {
        bail!("{}: no such image or folder", path.display());
    }
    if let Some(height_m) = camera_height_m {
        check_height(height_m)?;
    }
    let seq = if let Some(camera) = camera {
        open_folder_with_camera(path, camera, &options)?
    } else if path.join(CAMERA_TOML).is_file() {
        open_folder(path, &options)?
    } else if path.join("calib.txt").is_file() && path.join("image_2").is_dir() {
        let (root, number) = kitti_sequence(path)?;
        open_kitti_odometry(root, number, 2, &options)?
    } else {
        bail!(
            "{}: expected an image, a folder of images with {CAMERA_TOML} (or --camera), or a \
             KITTI sequence folder (calib.txt and image_2/)",
            path.display()
        );
    };
    Ok(Input::Sequence(seq, None))
}

/// Without the `video` feature a video is an error that says how to read it.
#[cfg(not(feature = "video"))]
fn open_video(
    path: &Path,
    _camera: Option<&Path>,
    _options: &SequenceOptions,
) -> anyhow::Result<Input> {
    bail!(
        "{}: a video, and this monoscale was built without video decoding: build it with \
         `cargo build --release -p monoscale --features video` (H.264 in MP4/MOV or a raw \
         .h264 stream; needs a C++ compiler), or extract the frames (e.g. `ffmpeg -i {} \
         frames/%06d.png`) and give that folder with --camera",
        path.display(),
        path.display()
    )
}

/// A video's frames, decoded at the nets' size into a temporary folder with the camera
/// rescaled to match, opened as a sequence.
#[cfg(feature = "video")]
fn open_video(
    path: &Path,
    camera: Option<&Path>,
    options: &SequenceOptions,
) -> anyhow::Result<Input> {
    let camera = camera.with_context(|| {
        format!(
            "{}: a video needs --camera camera.toml (fx fy cx cy at the video's size, \
             camera_height_m, frame_rate_hz)",
            path.display()
        )
    })?;
    if let Some(height_m) = options.camera_height_m {
        check_height(height_m)?;
    }
    let cam = read_camera_toml(camera)?;
    let frames = tempfile::Builder::new()
        .prefix("monoscale-video-")
        .tempdir()
        .context("a temporary folder for the video's frames")?;
    let got = monoscale_data::video::extract_video_frames(
        path,
        (&cam, camera),
        options.resolution,
        frames.path(),
    )?;
    log::info!(
        "{}: {} frames of {}x{} at {} Hz",
        path.display(),
        got.frames,
        got.native_size.0,
        got.native_size.1,
        got.frame_rate_hz
    );
    let seq = open_folder(frames.path(), options)?;
    Ok(Input::Sequence(seq, Some(frames)))
}

/// `ROOT` and `NN` of a KITTI sequence folder `ROOT/sequences/NN`; any other layout is an
/// error (the reader opens `ROOT/sequences/NN` by number).
fn kitti_sequence(path: &Path) -> anyhow::Result<(&Path, u32)> {
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or_default();
    let number: Option<u32> = name.parse().ok();
    let parent = path.parent();
    match (number, parent, parent.and_then(Path::parent)) {
        (Some(n), Some(p), Some(root))
            if format!("{n:02}") == name && p.file_name().is_some_and(|f| f == "sequences") =>
        {
            Ok((root, n))
        }
        _ => bail!(
            "{}: a KITTI sequence folder is ROOT/sequences/NN (two digits)",
            path.display()
        ),
    }
}

fn check_height(height_m: f64) -> anyhow::Result<()> {
    if height_m.is_finite() && height_m > 0.0 {
        Ok(())
    } else {
        bail!("--camera-height = {height_m}: the camera height must be a positive number of metres")
    }
}
