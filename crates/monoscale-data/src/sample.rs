//! The data model: a [`Sequence`] of frames with intrinsics at the training resolution and the
//! known camera height, and the 3-frame samples and 2-frame pairs drawn from it.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use image::RgbImage;
use monoscale_geom::{Intrinsics, Pose};

use crate::DataError;
use crate::image_buf::{decode_rgb8, image_dimensions};
use crate::resize::{Resolution, resize_rgb8, resized_intrinsics};

/// Frames per training sample: the target in the middle and two sources around it.
pub const SAMPLE_FRAMES: usize = 3;

/// One image of a sequence and what is known about it.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// The image file.
    pub path: PathBuf,
    /// The frame's index in the dataset's own numbering (file order before any removal).
    pub index: usize,
    /// Capture time in seconds, when the dataset gives one.
    pub timestamp_s: Option<f64>,
    /// Ground-truth pose `T_world_cam`, when the dataset gives one.
    pub t_world_cam: Option<Pose>,
    /// Ground-truth depth map (16-bit PNG, metres x 256, 0 = no measurement), when present.
    pub depth_path: Option<PathBuf>,
    /// The same instant seen by the rectified stereo partner camera, when the dataset has one
    /// (its offset is [`Sequence::stereo_offset_m`]).
    pub stereo_path: Option<PathBuf>,
    /// Frames of one segment are consecutive in time; a skipped bad frame starts a new
    /// segment so that no sample spans the gap.
    pub segment: usize,
}

impl Frame {
    /// A frame with only a path and an index (segment 0, nothing else known).
    pub fn new(path: PathBuf, index: usize) -> Self {
        Self {
            path,
            index,
            timestamp_s: None,
            t_world_cam: None,
            depth_path: None,
            stereo_path: None,
            segment: 0,
        }
    }
}

/// How thoroughly [`Sequence::new`] checks the frames before accepting them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FrameCheck {
    /// Read every image header (size and format); fast.
    #[default]
    Header,
    /// Decode every image fully (also catches truncated files); slow on large sequences.
    Decode,
}

/// Options shared by every reader.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SequenceOptions {
    /// The training resolution frames are resized to.
    pub resolution: Resolution,
    /// Drop unreadable or wrongly sized frames with a warning instead of failing.
    pub skip_bad_frames: bool,
    /// How the frames are checked when the sequence is opened.
    pub check: FrameCheck,
    /// Overrides the dataset's camera height, metres.
    pub camera_height_m: Option<f64>,
}

impl Default for SequenceOptions {
    fn default() -> Self {
        Self {
            resolution: Resolution::KITTI_TRAIN,
            skip_bad_frames: false,
            check: FrameCheck::Header,
            camera_height_m: None,
        }
    }
}

/// Turns a frame file into an 8-bit RGB image at the sequence's native size. Readers whose
/// files need more than decoding (RobotCar: demosaicing, undistortion, crop) supply their own.
pub trait FrameDecoder: std::fmt::Debug + Send + Sync {
    /// The native (decoded) size of the frame at `path` whose file header says `file_size`
    /// `(width, height)`; an error naming `path` when such a file cannot be decoded.
    fn native_size(&self, path: &Path, file_size: (u32, u32)) -> Result<(u32, u32), DataError>;
    /// Decodes the frame file at `path` to RGB at the native size.
    fn decode(&self, path: &Path) -> Result<RgbImage, DataError>;
}

/// The plain decoder: a frame file is a colour (or grey) image at its native size.
#[derive(Debug, Clone, Copy, Default)]
pub struct ImageFileDecoder;

impl FrameDecoder for ImageFileDecoder {
    fn native_size(&self, _path: &Path, file_size: (u32, u32)) -> Result<(u32, u32), DataError> {
        Ok(file_size)
    }

    fn decode(&self, path: &Path) -> Result<RgbImage, DataError> {
        decode_rgb8(path)
    }
}

/// A frame dropped by `skip_bad_frames`, and why (serialisable for reports).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SkippedFrame {
    /// The image file.
    pub path: PathBuf,
    /// The error that made it unusable.
    pub reason: String,
}

/// A monocular image sequence ready for sampling.
#[derive(Debug, Clone)]
pub struct Sequence {
    /// A name for reports, e.g. `kitti_odometry/09/image_2`.
    pub name: String,
    /// The directory the frames came from (named in errors).
    pub dir: PathBuf,
    /// The usable frames, in time order.
    pub frames: Vec<Frame>,
    /// Native image size `(width, height)`.
    pub native_size: (u32, u32),
    /// Intrinsics at the native size.
    pub native_intrinsics: Intrinsics,
    /// The training resolution.
    pub resolution: Resolution,
    /// Intrinsics at the training resolution.
    pub intrinsics: Intrinsics,
    /// Known camera height above the ground, metres.
    pub camera_height_m: f64,
    /// Frames dropped because `skip_bad_frames` was set.
    pub skipped: Vec<SkippedFrame>,
    /// When set, only frames with these dataset indices are sample targets (split files).
    pub targets: Option<BTreeSet<usize>>,
    /// Where the stereo partner camera of [`Frame::stereo_path`] sits: metres along this
    /// camera's +x axis (positive: to the right), rectified, same intrinsics.
    pub stereo_offset_m: Option<f64>,
    /// How frame files become images.
    pub decoder: Arc<dyn FrameDecoder>,
}

/// The three frames of one training sample, as positions in [`Sequence::frames`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SampleIndex {
    /// Source before the target.
    pub previous: usize,
    /// The target frame (the middle one).
    pub target: usize,
    /// Source after the target.
    pub next: usize,
}

/// Two consecutive frames (positions in [`Sequence::frames`]), as used at evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PairIndex {
    /// The earlier frame.
    pub first: usize,
    /// The later frame.
    pub second: usize,
}

impl Sequence {
    /// Checks the frames (readable, one size) and scales the intrinsics to the training
    /// resolution. Bad frames fail with an error naming the file, or are dropped with a
    /// warning when `options.skip_bad_frames` is set. Fewer than 3 usable frames is an error.
    pub fn new(
        name: String,
        dir: PathBuf,
        frames: Vec<Frame>,
        native_intrinsics: Intrinsics,
        camera_height_m: f64,
        options: &SequenceOptions,
    ) -> Result<Self, DataError> {
        Self::with_decoder(
            name,
            dir,
            frames,
            native_intrinsics,
            camera_height_m,
            options,
            Arc::new(ImageFileDecoder),
        )
    }

    /// As [`Sequence::new`], with frame files turned into images by `decoder`;
    /// `native_intrinsics` are those of the decoded images.
    pub fn with_decoder(
        name: String,
        dir: PathBuf,
        frames: Vec<Frame>,
        native_intrinsics: Intrinsics,
        camera_height_m: f64,
        options: &SequenceOptions,
        decoder: Arc<dyn FrameDecoder>,
    ) -> Result<Self, DataError> {
        let camera_height_m = options.camera_height_m.unwrap_or(camera_height_m);
        if !(camera_height_m.is_finite() && camera_height_m > 0.0) {
            return Err(DataError::Invalid {
                what: "camera_height_m",
                message: format!(
                    "{}: must be positive and finite, got {camera_height_m}",
                    dir.display()
                ),
            });
        }
        if options.resolution.width == 0 || options.resolution.height == 0 {
            return Err(DataError::Invalid {
                what: "resolution",
                message: format!("{:?} has a zero side", options.resolution),
            });
        }
        let mut kept: Vec<Frame> = Vec::with_capacity(frames.len());
        let mut skipped = Vec::new();
        let mut first: Option<(PathBuf, (u32, u32))> = None;
        let mut segment = 0;
        for mut frame in frames {
            let checked =
                check_frame(decoder.as_ref(), &frame.path, options.check).and_then(|size| {
                    match &first {
                        Some((first_path, first_size)) if *first_size != size => {
                            Err(DataError::SizeMismatch {
                                path: frame.path.clone(),
                                first: first_path.clone(),
                                expected_w: first_size.0,
                                expected_h: first_size.1,
                                found_w: size.0,
                                found_h: size.1,
                            })
                        }
                        _ => Ok(size),
                    }
                });
            match checked {
                Ok(size) => {
                    first.get_or_insert((frame.path.clone(), size));
                    frame.segment += segment;
                    kept.push(frame);
                }
                Err(err) if options.skip_bad_frames => {
                    log::warn!("skipping bad frame: {err}");
                    skipped.push(SkippedFrame {
                        path: frame.path.clone(),
                        reason: err.to_string(),
                    });
                    segment += 1;
                }
                Err(err) => return Err(err),
            }
        }
        let native_size = match first {
            Some((_, size)) if kept.len() >= SAMPLE_FRAMES => size,
            _ => {
                return Err(DataError::TooFewFrames {
                    path: dir,
                    found: kept.len(),
                    needed: SAMPLE_FRAMES,
                });
            }
        };
        let intrinsics = resized_intrinsics(&native_intrinsics, native_size, options.resolution)?;
        Ok(Self {
            name,
            dir,
            frames: kept,
            native_size,
            native_intrinsics,
            resolution: options.resolution,
            intrinsics,
            camera_height_m,
            skipped,
            targets: None,
            stereo_offset_m: None,
            decoder,
        })
    }

    /// Every 3-frame sample of consecutive frames (target in the middle) whose frames share a
    /// segment and whose target is allowed by [`Sequence::targets`].
    pub fn samples(&self) -> Vec<SampleIndex> {
        self.samples_with_stride(1)
    }

    /// Every sample whose sources lie `stride` frames before and after the target (1:
    /// consecutive frames), all three in one segment, the target allowed by
    /// [`Sequence::targets`]. A longer stride gives the photometric loss more parallax on far
    /// points, which move less than a pixel between consecutive frames at low resolution.
    /// A stride of 0 gives no samples.
    pub fn samples_with_stride(&self, stride: usize) -> Vec<SampleIndex> {
        let span = 2 * stride;
        if stride == 0 || self.frames.len() <= span {
            return Vec::new();
        }
        (0..self.frames.len() - span)
            .filter(|&i| self.frames[i].segment == self.frames[i + span].segment)
            .filter(|&i| {
                self.targets
                    .as_ref()
                    .is_none_or(|t| t.contains(&self.frames[i + stride].index))
            })
            .map(|i| SampleIndex {
                previous: i,
                target: i + stride,
                next: i + span,
            })
            .collect()
    }

    /// Every pair of consecutive frames sharing a segment (evaluation).
    pub fn pairs(&self) -> Vec<PairIndex> {
        self.frames
            .windows(2)
            .enumerate()
            .filter(|(_, w)| w[0].segment == w[1].segment)
            .map(|(i, _)| PairIndex {
                first: i,
                second: i + 1,
            })
            .collect()
    }

    /// Decodes frame `position` and resizes it to the training resolution; a frame whose size
    /// differs from the sequence's is an error naming the file.
    pub fn load_frame(&self, position: usize) -> Result<RgbImage, DataError> {
        let path = &self.frame_at(position)?.path;
        self.load_image(path)
    }

    /// The stereo partner's image of the frame at `position` at the training resolution;
    /// `None` when the frame has none.
    pub fn load_stereo_frame(&self, position: usize) -> Result<Option<RgbImage>, DataError> {
        match &self.frame_at(position)?.stereo_path {
            Some(path) => self.load_image(path).map(Some),
            None => Ok(None),
        }
    }

    fn frame_at(&self, position: usize) -> Result<&Frame, DataError> {
        self.frames.get(position).ok_or_else(|| DataError::Invalid {
            what: "frame position",
            message: format!(
                "{position} is past the {} frames of {}",
                self.frames.len(),
                self.name
            ),
        })
    }

    /// Decodes `path` (a frame of this sequence, or its stereo partner), checks its size
    /// against the sequence's and resizes it to the training resolution.
    fn load_image(&self, path: &Path) -> Result<RgbImage, DataError> {
        let rgb = self.decoder.decode(path)?;
        if rgb.dimensions() != self.native_size {
            return Err(DataError::SizeMismatch {
                path: path.to_path_buf(),
                first: self.frames[0].path.clone(),
                expected_w: self.native_size.0,
                expected_h: self.native_size.1,
                found_w: rgb.width(),
                found_h: rgb.height(),
            });
        }
        Ok(resize_rgb8(&rgb, self.resolution))
    }

    /// Keeps only the frames at `positions` (ascending), preserving segments: used by
    /// static-frame removal, which joins the neighbours of a dropped frame.
    pub fn retain_positions(&mut self, positions: &[usize]) {
        let mut keep = vec![false; self.frames.len()];
        for &p in positions {
            if let Some(k) = keep.get_mut(p) {
                *k = true;
            }
        }
        let mut i = 0;
        self.frames.retain(|_| {
            let k = keep[i];
            i += 1;
            k
        });
    }
}

fn check_frame(
    decoder: &dyn FrameDecoder,
    path: &Path,
    check: FrameCheck,
) -> Result<(u32, u32), DataError> {
    match check {
        FrameCheck::Header => decoder.native_size(path, image_dimensions(path)?),
        FrameCheck::Decode => decoder.decode(path).map(|img| img.dimensions()),
    }
}
