//! The error type of training: bad configs and run folders, data that cannot be loaded,
//! checkpoints that cannot be written or read, and runs stopped by non-finite steps.

use std::path::{Path, PathBuf};

use crate::nets::NetError;

/// Errors from setting up, running, checkpointing and resuming a training run.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A config file (or preset) does not parse or holds a bad value.
    #[error("{path}: {message}")]
    BadConfigFile {
        /// The file, or `<preset NAME>`.
        path: PathBuf,
        /// What is wrong, naming the key.
        message: String,
    },
    /// No preset has this name.
    #[error("unknown preset `{name}`: expected one of {known}")]
    UnknownPreset {
        /// The name asked for.
        name: String,
        /// The presets there are.
        known: String,
    },
    /// A command-line value is out of range.
    #[error("{what} = {value}: {expected}")]
    BadValue {
        /// Which option.
        what: &'static str,
        /// The value given.
        value: String,
        /// What is expected.
        expected: &'static str,
    },
    /// A tensor could not be read back as `f32` values (another element type, or a device
    /// read that failed): never an empty or garbage result.
    #[error("{what} could not be read as f32 values: {message}")]
    Unreadable {
        /// Which tensor.
        what: &'static str,
        /// Why not.
        message: String,
    },
    /// A run folder cannot be used for what was asked.
    #[error("{path}: {message}")]
    BadRun {
        /// The run folder.
        path: PathBuf,
        /// Why not.
        message: String,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The training data could not be loaded.
    #[error(transparent)]
    Data(#[from] monoscale_data::DataError),
    /// A net could not be built, run, saved or loaded.
    #[error(transparent)]
    Net(#[from] NetError),
    /// An optimiser state file could not be written or read.
    #[error("{path}: {message}")]
    Record {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// Too many steps in a row had a non-finite loss or gradient; the weights of the last
    /// good step are in the latest checkpoint.
    #[error(
        "stopped after {count} consecutive non-finite steps (last at iteration {iteration}: {reason}); the last good checkpoint is intact"
    )]
    TooManyBadSteps {
        /// The consecutive bad steps.
        count: usize,
        /// The iteration of the last one.
        iteration: usize,
        /// What was not finite.
        reason: String,
    },
}

impl TrainError {
    /// The tensor `what` could not be read back as `f32` values.
    pub fn unreadable(what: &'static str, error: impl std::fmt::Debug) -> Self {
        Self::Unreadable {
            what,
            message: format!("{error:?}"),
        }
    }

    /// An I/O error on `path`.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}
