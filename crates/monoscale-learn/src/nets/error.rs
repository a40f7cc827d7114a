//! The error type of the networks: bad configurations, wrongly shaped inputs, weight files
//! that do not fit, checkpoints that cannot be read or written.

use std::path::{Path, PathBuf};

/// Errors from building, running, importing and checkpointing the networks.
#[derive(Debug, thiserror::Error)]
pub enum NetError {
    /// A configuration value is out of its valid range.
    #[error("bad network configuration: {field} = {value}: {expected}")]
    BadConfig {
        /// The config field as `section.field`, e.g. `encoder.image_height`.
        field: &'static str,
        /// The value found, as text.
        value: String,
        /// What is expected, in words.
        expected: &'static str,
    },
    /// An input tensor's shape does not match what the net was configured for.
    #[error("{input}: expected shape {expected:?}, found {found:?}")]
    BadInputShape {
        /// Which input (`image`, `target`, `flow`, ...).
        input: &'static str,
        /// The expected `[B, C, H, W]` (B is copied from the input).
        expected: [usize; 4],
        /// The shape found.
        found: [usize; 4],
    },
    /// An ImageNet weight file does not hold a torchvision resnet18 of the configured width.
    #[error("{path}: not a torchvision resnet18 of the configured width:\n{details}")]
    WeightMismatch {
        /// The weight file.
        path: PathBuf,
        /// One line per missing, unexpected or mis-shaped tensor.
        details: String,
    },
    /// A weight file's extension names no format we read.
    #[error("{path}: unknown weight format (expected a .pth, .pt or .safetensors file)")]
    UnknownWeightFormat {
        /// The weight file.
        path: PathBuf,
    },
    /// A weight, checkpoint or config file could not be read, parsed or written. The message
    /// names the file; what went wrong is the error's [`source`](std::error::Error::source)
    /// (printed after it by an error chain, e.g. anyhow's `{:#}`).
    #[error("{path}")]
    File {
        /// The file concerned.
        path: PathBuf,
        /// What went wrong (an I/O, TOML or weight-store error).
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

impl NetError {
    /// [`NetError::File`] for `path`, keeping `source` as the error's source.
    pub fn file(path: &Path, source: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> Self {
        Self::File {
            path: path.to_path_buf(),
            source: source.into(),
        }
    }
}
