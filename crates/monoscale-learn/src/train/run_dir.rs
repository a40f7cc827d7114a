//! The run folder: what a training run leaves behind, and the checkpoints it resumes from.
//!
//! ```text
//! RUN/run.toml                 stage, where its start weights came from, format version
//! RUN/config.toml              the resolved TrainConfig (every key)
//! RUN/metrics.jsonl            one JSON row per iteration and per validation
//! RUN/plots/*.png              loss terms and scale factor over iterations
//! RUN/checkpoints/latest       the name of the newest checkpoint folder
//! RUN/checkpoints/iter-NNNNNNN/  nets (<net>.toml + <net>.bpk), optimiser states
//!                              (optim-<net>.bpk) and progress.toml
//! RUN/checkpoints/best/        the nets of the epoch with the lowest validation loss
//! ```
//! A checkpoint folder is written under a `.tmp` name and renamed into place, and `latest` is
//! replaced atomically after it, so a run killed at any moment leaves a complete checkpoint.

use std::fs;
use std::path::{Path, PathBuf};

use burn::optim::ModuleOptimizer;
use burn::tensor::Device;
use serde::{Deserialize, Serialize};

use super::{ScaleLosses, Stage, TrainConfig, TrainError};
use crate::checkpoint::{Checkpointed, load_checkpoint, save_checkpoint};

/// The version of the run-folder layout this code writes and reads.
pub const RUN_FORMAT: u32 = 1;

/// `run.toml`: what a run is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunInfo {
    /// Layout version ([`RUN_FORMAT`]).
    pub format: u32,
    /// The stage this run trains.
    pub stage: Stage,
    /// The run whose weights this one started from (stages 2 and 3).
    pub init: Option<PathBuf>,
    /// The run whose plane net this one uses (stage 3).
    pub plane: Option<PathBuf>,
    /// The scale terms of stage 3.
    pub scale_losses: ScaleLosses,
    /// A camera height that overrides the dataset's, metres.
    pub camera_height_m: Option<f64>,
    /// The `--data` source, as given.
    pub data: String,
}

/// Where training stands: `progress.toml` in each checkpoint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Progress {
    /// The epoch to continue in (from 0).
    pub epoch: usize,
    /// The next batch of that epoch (from 0).
    pub batch: usize,
    /// Iterations done in this run (applied or skipped).
    pub iteration: usize,
    /// Steps skipped for non-finite values, in all.
    pub bad_steps: usize,
    /// Skipped steps in a row at the end.
    pub consecutive_bad_steps: usize,
    /// The lowest validation loss so far.
    pub best_validation: Option<f64>,
    /// The lowest validation reconstruction term so far (stage 3's guard on `best`).
    #[serde(default)]
    pub lowest_reconstruction: Option<f64>,
}

impl Progress {
    /// A run that has not started.
    pub const START: Self = Self {
        epoch: 0,
        batch: 0,
        iteration: 0,
        bad_steps: 0,
        consecutive_bad_steps: 0,
        best_validation: None,
        lowest_reconstruction: None,
    };
}

/// Paths inside a run folder.
#[derive(Debug, Clone)]
pub struct RunDir {
    /// The run folder.
    pub root: PathBuf,
}

impl RunDir {
    /// The run folder at `root` (nothing is touched).
    pub fn new(root: &Path) -> Self {
        Self {
            root: root.to_path_buf(),
        }
    }

    /// `run.toml`.
    pub fn info_path(&self) -> PathBuf {
        self.root.join("run.toml")
    }
    /// `config.toml`.
    pub fn config_path(&self) -> PathBuf {
        self.root.join("config.toml")
    }
    /// `metrics.jsonl`.
    pub fn metrics_path(&self) -> PathBuf {
        self.root.join("metrics.jsonl")
    }
    /// `plots/`.
    pub fn plots_dir(&self) -> PathBuf {
        self.root.join("plots")
    }
    /// `checkpoints/`.
    pub fn checkpoints_dir(&self) -> PathBuf {
        self.root.join("checkpoints")
    }
    /// `checkpoints/best/`.
    pub fn best_dir(&self) -> PathBuf {
        self.checkpoints_dir().join("best")
    }

    /// Creates a new run: refuses a folder that already holds a run (nothing in it is
    /// overwritten), then writes `run.toml` and `config.toml`.
    pub fn create(&self, info: &RunInfo, config: &TrainConfig) -> Result<(), TrainError> {
        if self.info_path().exists() {
            return Err(TrainError::BadRun {
                path: self.root.clone(),
                message: "already holds a run (run.toml exists): use --resume to continue it, or another --out".into(),
            });
        }
        fs::create_dir_all(self.checkpoints_dir())
            .map_err(|e| TrainError::io(&self.checkpoints_dir(), e))?;
        write_text(&self.config_path(), &config.to_toml())?;
        let info_text = toml::to_string_pretty(info).expect("RunInfo always serialises");
        write_text(&self.info_path(), &info_text)
    }

    /// Reads `run.toml` (checking the layout version) and `config.toml`.
    pub fn open(&self) -> Result<(RunInfo, TrainConfig), TrainError> {
        let path = self.info_path();
        if !path.is_file() {
            return Err(TrainError::BadRun {
                path: self.root.clone(),
                message: "not a training run (no run.toml)".into(),
            });
        }
        let text = fs::read_to_string(&path).map_err(|e| TrainError::io(&path, e))?;
        let info: RunInfo = toml::from_str(&text).map_err(|e| TrainError::BadConfigFile {
            path: path.clone(),
            message: e.to_string(),
        })?;
        if info.format != RUN_FORMAT {
            return Err(TrainError::BadRun {
                path: self.root.clone(),
                message: format!(
                    "run folder format {} (this monoscale reads format {RUN_FORMAT})",
                    info.format
                ),
            });
        }
        let config = TrainConfig::read(&self.config_path())?;
        Ok((info, config))
    }

    /// Sets the epochs of the run's stage in its `config.toml`, to train a run longer than it
    /// was started for (the schedule depends on the epoch only, so this equals a run started
    /// with that many); fewer epochs than its newest checkpoint has finished is an error.
    pub fn set_stage_epochs(&self, epochs: usize) -> Result<(), TrainError> {
        let (info, mut config) = self.open()?;
        let done = match self.latest_checkpoint()? {
            Some(dir) => read_progress(&dir)?.epoch,
            None => 0,
        };
        if epochs == 0 || epochs < done {
            return Err(TrainError::BadRun {
                path: self.root.clone(),
                message: format!(
                    "--epochs {epochs}: the run has finished {done} epochs; give at least \
                     that many (and at least 1)"
                ),
            });
        }
        info.stage.set_epochs(&mut config, epochs);
        write_text(&self.config_path(), &config.to_toml())
    }

    /// The newest checkpoint folder, if any.
    pub fn latest_checkpoint(&self) -> Result<Option<PathBuf>, TrainError> {
        let pointer = self.checkpoints_dir().join("latest");
        if !pointer.is_file() {
            return Ok(None);
        }
        let name = fs::read_to_string(&pointer).map_err(|e| TrainError::io(&pointer, e))?;
        let dir = self.checkpoints_dir().join(name.trim());
        if !dir.is_dir() {
            return Err(TrainError::BadRun {
                path: pointer,
                message: format!("names the missing checkpoint {}", dir.display()),
            });
        }
        Ok(Some(dir))
    }

    /// The folder whose weights a later stage starts from: `best` if there is one, else the
    /// newest checkpoint.
    pub fn weights_dir(&self) -> Result<PathBuf, TrainError> {
        if self.best_dir().is_dir() {
            return Ok(self.best_dir());
        }
        self.latest_checkpoint()?.ok_or_else(|| TrainError::BadRun {
            path: self.root.clone(),
            message: "holds no checkpoint yet".into(),
        })
    }

    /// Writes a checkpoint: `write` fills a temporary folder, which is then renamed to
    /// `checkpoints/NAME`; when `latest` is set the `latest` pointer follows and older
    /// iteration checkpoints are removed.
    pub fn write_checkpoint(
        &self,
        name: &str,
        latest: bool,
        write: impl FnOnce(&Path) -> Result<(), TrainError>,
    ) -> Result<PathBuf, TrainError> {
        let checkpoints = self.checkpoints_dir();
        let final_dir = checkpoints.join(name);
        let tmp = checkpoints.join(format!("{name}.tmp"));
        remove_dir_if_present(&tmp)?;
        fs::create_dir_all(&tmp).map_err(|e| TrainError::io(&tmp, e))?;
        write(&tmp)?;
        // A folder cannot be renamed over a non-empty one: move the old one aside first.
        let old = checkpoints.join(format!("{name}.old"));
        remove_dir_if_present(&old)?;
        if final_dir.exists() {
            fs::rename(&final_dir, &old).map_err(|e| TrainError::io(&final_dir, e))?;
        }
        fs::rename(&tmp, &final_dir).map_err(|e| TrainError::io(&final_dir, e))?;
        remove_dir_if_present(&old)?;
        if latest {
            write_text(&checkpoints.join("latest"), name)?;
            self.remove_older_iterations(name)?;
        }
        Ok(final_dir)
    }

    /// Removes every `iter-*` checkpoint but `keep`.
    fn remove_older_iterations(&self, keep: &str) -> Result<(), TrainError> {
        let dir = self.checkpoints_dir();
        let entries = fs::read_dir(&dir).map_err(|e| TrainError::io(&dir, e))?;
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().to_string();
            if name.starts_with("iter-") && name != keep && !name.ends_with(".tmp") {
                remove_dir_if_present(&entry.path())?;
            }
        }
        Ok(())
    }
}

/// The name of the checkpoint after `iteration` iterations.
pub fn iteration_checkpoint_name(iteration: usize) -> String {
    format!("iter-{iteration:07}")
}

/// Writes `text` to `path` atomically.
pub fn write_text(path: &Path, text: &str) -> Result<(), TrainError> {
    monoscale_geom::write_atomic(path, text.as_bytes()).map_err(|e| TrainError::BadRun {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

fn remove_dir_if_present(dir: &Path) -> Result<(), TrainError> {
    if dir.exists() {
        fs::remove_dir_all(dir).map_err(|e| TrainError::io(dir, e))?;
    }
    Ok(())
}

/// Writes `progress.toml` into a checkpoint folder.
pub fn write_progress(dir: &Path, progress: &Progress) -> Result<(), TrainError> {
    let text = toml::to_string_pretty(progress).expect("Progress always serialises");
    write_text(&dir.join("progress.toml"), &text)
}

/// Reads `progress.toml` from a checkpoint folder.
pub fn read_progress(dir: &Path) -> Result<Progress, TrainError> {
    let path = dir.join("progress.toml");
    let text = fs::read_to_string(&path).map_err(|e| TrainError::io(&path, e))?;
    toml::from_str(&text).map_err(|e| TrainError::BadConfigFile {
        path,
        message: e.to_string(),
    })
}

/// Writes a net and, when given, its optimiser state (`optim-<net>.bpk`) into `dir`.
pub fn save_net<N: Checkpointed>(
    dir: &Path,
    config: &N::Config,
    net: &N,
    optim: Option<&ModuleOptimizer>,
) -> Result<(), TrainError> {
    save_checkpoint(dir, config, net)?;
    if let Some(optim) = optim {
        let path = optim_path::<N>(dir);
        optim.save(&path).map_err(|e| TrainError::Record {
            path,
            message: e.to_string(),
        })?;
    }
    Ok(())
}

/// Loads a net from `dir`, checking that it was built with `expected` (the run's config).
pub fn load_net<N: Checkpointed>(
    dir: &Path,
    expected: &N::Config,
    device: &Device,
) -> Result<N, TrainError> {
    let (config, net) = load_checkpoint::<N>(dir, device)?;
    let (a, b) = (
        toml::to_string(&config).unwrap_or_default(),
        toml::to_string(expected).unwrap_or_default(),
    );
    if a != b {
        return Err(TrainError::BadRun {
            path: dir.to_path_buf(),
            message: format!(
                "its {} net was built with another config than this run's:\n{a}\nexpected:\n{b}",
                N::NAME
            ),
        });
    }
    Ok(net)
}

/// Loads an optimiser state saved by [`save_net`] into `optim`.
pub fn load_optim<N: Checkpointed>(
    dir: &Path,
    optim: ModuleOptimizer,
) -> Result<ModuleOptimizer, TrainError> {
    let path = optim_path::<N>(dir);
    optim.load(&path).map_err(|e| TrainError::Record {
        path,
        message: e.to_string(),
    })
}

fn optim_path<N: Checkpointed>(dir: &Path) -> PathBuf {
    dir.join(format!("optim-{}.bpk", N::NAME))
}
