//! The error type of the ONNX export: a run that cannot be loaded, a size the nets cannot
//! take, a layer the exporter cannot express, an output folder it cannot use or write.

use std::path::PathBuf;

use crate::nets::NetError;
use crate::train::TrainError;

/// Errors from exporting a run's nets to ONNX.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The run folder cannot be loaded (missing, malformed, weights that do not fit).
    #[error(transparent)]
    Run(#[from] TrainError),
    /// The export size is not one the nets take.
    #[error("export size {height}x{width} (height x width): {source}")]
    Size {
        /// The height asked for, pixels.
        height: usize,
        /// The width asked for, pixels.
        width: usize,
        /// Why the nets cannot take it.
        #[source]
        source: NetError,
    },
    /// A layer has a setting the exported graph does not express, or weights that are not
    /// `f32`.
    #[error("{layer}: {message}")]
    Layer {
        /// The layer, as a path in the net (`depth.encoder.conv1`).
        layer: String,
        /// What is not supported.
        message: String,
    },
    /// The output folder cannot be used.
    #[error("{path}: {message}")]
    OutFolder {
        /// The folder.
        path: PathBuf,
        /// Why not.
        message: String,
    },
    /// A file or folder could not be written or removed.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What the operating system said.
        #[source]
        source: std::io::Error,
    },
    /// A file could not be written atomically.
    #[error(transparent)]
    Write(#[from] monoscale_geom::GeomError),
}
