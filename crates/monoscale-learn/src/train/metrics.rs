//! `metrics.jsonl`: one JSON row per training iteration and one per validation, appended as
//! training goes, and cut back to a checkpoint when a run resumes, so the curve of a resumed
//! run continues without repeats.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{Progress, Stage, TrainError};

/// One training iteration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IterationRow {
    /// Always `train`.
    pub kind: String,
    /// The stage.
    pub stage: Stage,
    /// Epoch (from 0).
    pub epoch: usize,
    /// Batch within the epoch (from 0).
    pub batch: usize,
    /// Iterations done in the run, this one included.
    pub iteration: usize,
    /// The weighted total loss (NaN is written as null).
    pub loss: Option<f64>,
    /// Every unweighted term by name.
    pub terms: BTreeMap<String, f64>,
    /// Mean plane-fit scale factor `s = h_known / ĥ` over the batch's valid planes.
    pub scale_mean: Option<f64>,
    /// Learning rate of the depth (or plane) net.
    pub lr: f64,
    /// Seconds of the step (forward, backward, optimiser).
    pub step_s: f64,
    /// Seconds spent waiting for the loader's batch.
    pub wait_s: f64,
    /// Samples per second over step and wait.
    pub samples_per_s: f64,
    /// Why the step was skipped (a non-finite loss or gradient), if it was.
    pub skipped: Option<String>,
    /// Skipped steps so far in the run.
    pub bad_steps: usize,
}

/// One validation pass at the end of an epoch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ValidationRow {
    /// Always `validation`.
    pub kind: String,
    /// The stage.
    pub stage: Stage,
    /// The epoch just finished (from 0).
    pub epoch: usize,
    /// Iterations done in the run.
    pub iteration: usize,
    /// The validation loss the best checkpoint is chosen by: the reconstruction term in the
    /// depth-pose stages, the plane loss in the plane stage (null without a validation split).
    pub loss: Option<f64>,
    /// Mean scale factor over the validation batches (stages with a plane net).
    pub scale_mean: Option<f64>,
    /// Whether this epoch's nets became `best`.
    pub best: bool,
}

/// Appends rows to `metrics.jsonl`.
#[derive(Debug)]
pub struct MetricsWriter {
    path: PathBuf,
    file: File,
}

impl MetricsWriter {
    /// Opens `path` for appending (created if missing).
    pub fn open(path: &Path) -> Result<Self, TrainError> {
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|e| TrainError::io(path, e))?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
        })
    }

    /// Appends one row and flushes it.
    pub fn write<T: Serialize>(&mut self, row: &T) -> Result<(), TrainError> {
        let mut line = serde_json::to_string(row).expect("metrics rows always serialise");
        line.push('\n');
        self.file
            .write_all(line.as_bytes())
            .and_then(|()| self.file.flush())
            .map_err(|e| TrainError::io(&self.path, e))
    }
}

/// Cuts `metrics.jsonl` back to what `progress` had seen: training rows up to its iteration,
/// validation rows of the epochs before its epoch; a torn last line is dropped. Rewritten
/// atomically.
pub fn truncate_metrics(path: &Path, progress: &Progress) -> Result<(), TrainError> {
    if !path.exists() {
        return Ok(());
    }
    let file = File::open(path).map_err(|e| TrainError::io(path, e))?;
    let mut kept = String::new();
    for line in BufReader::new(file).lines() {
        let line = line.map_err(|e| TrainError::io(path, e))?;
        let Ok(row) = serde_json::from_str::<serde_json::Value>(&line) else {
            continue; // a line torn by a kill
        };
        let number = |key: &str| row.get(key).and_then(serde_json::Value::as_u64);
        let keep = match row.get("kind").and_then(serde_json::Value::as_str) {
            Some("train") => number("iteration").is_some_and(|i| i as usize <= progress.iteration),
            Some("validation") => number("epoch").is_some_and(|e| (e as usize) < progress.epoch),
            _ => false,
        };
        if keep {
            kept.push_str(&line);
            kept.push('\n');
        }
    }
    super::run_dir::write_text(path, &kept)
}

/// Reads every training row of a `metrics.jsonl` (for plots and tests).
pub fn read_iteration_rows(path: &Path) -> Result<Vec<IterationRow>, TrainError> {
    read_rows(path, "train")
}

/// Reads every validation row of a `metrics.jsonl`.
pub fn read_validation_rows(path: &Path) -> Result<Vec<ValidationRow>, TrainError> {
    read_rows(path, "validation")
}

fn read_rows<T: for<'de> Deserialize<'de>>(path: &Path, kind: &str) -> Result<Vec<T>, TrainError> {
    let file = File::open(path).map_err(|e| TrainError::io(path, e))?;
    let mut rows = Vec::new();
    for (number, line) in BufReader::new(file).lines().enumerate() {
        let line = line.map_err(|e| TrainError::io(path, e))?;
        let value: serde_json::Value = match serde_json::from_str(&line) {
            Ok(v) => v,
            Err(_) => continue,
        };
        if value.get("kind").and_then(serde_json::Value::as_str) != Some(kind) {
            continue;
        }
        rows.push(
            serde_json::from_value(value).map_err(|e| TrainError::BadConfigFile {
                path: path.to_path_buf(),
                message: format!("line {}: {e}", number + 1),
            })?,
        );
    }
    Ok(rows)
}
