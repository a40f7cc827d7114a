//! The error type of monoscale-data: every variant names the file (and line or value) at fault.

use std::path::PathBuf;

/// Errors raised while reading datasets, decoding frames or building samples.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// A file or directory could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The path that failed.
        path: PathBuf,
        /// The underlying I/O error.
        source: std::io::Error,
    },
    /// An image file could not be decoded (missing, truncated or not an image).
    #[error("{path}: cannot decode image: {source}")]
    Image {
        /// The image file.
        path: PathBuf,
        /// The decoder's error.
        source: image::ImageError,
    },
    /// A frame's size differs from the first frame of its sequence.
    #[error(
        "{path}: image is {found_w}x{found_h} but the sequence's first frame {first} is {expected_w}x{expected_h}"
    )]
    SizeMismatch {
        /// The frame whose size differs.
        path: PathBuf,
        /// The first frame of the sequence (the reference size).
        first: PathBuf,
        /// Width of the first frame.
        expected_w: u32,
        /// Height of the first frame.
        expected_h: u32,
        /// Width found.
        found_w: u32,
        /// Height found.
        found_h: u32,
    },
    /// A sequence has too few frames to build one sample.
    #[error("{path}: {found} usable frame(s), at least {needed} are needed")]
    TooFewFrames {
        /// The sequence directory.
        path: PathBuf,
        /// Frames found.
        found: usize,
        /// Frames needed.
        needed: usize,
    },
    /// A text file (calibration, poses, split list, camera.toml) has bad content.
    #[error("{path}:{line}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number (0 when the whole file is at fault).
        line: usize,
        /// What was wrong and what was expected.
        message: String,
    },
    /// A `camera.toml` did not deserialise (missing or mistyped field).
    #[error("{path}: {source}")]
    Toml {
        /// The TOML file.
        path: PathBuf,
        /// The deserialiser's error, naming the field.
        source: toml::de::Error,
    },
    /// A geometry routine (calibration, poses, intrinsics) failed.
    #[error(transparent)]
    Geom(#[from] monoscale_geom::GeomError),
    /// A video file could not be read or decoded.
    #[error("{path}: {message}")]
    Video {
        /// The video file.
        path: PathBuf,
        /// What went wrong, and what is read instead.
        message: String,
    },
    /// An argument or option is out of its valid range.
    #[error("invalid {what}: {message}")]
    Invalid {
        /// Which option or argument.
        what: &'static str,
        /// What was wrong and what was expected.
        message: String,
    },
}

impl DataError {
    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }

    /// A parse error at `line` of `path`.
    pub fn parse(path: impl Into<PathBuf>, line: usize, message: impl Into<String>) -> Self {
        Self::Parse {
            path: path.into(),
            line,
            message: message.into(),
        }
    }
}
