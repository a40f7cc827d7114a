//! What runs are scored on: a synthetic world (exact depth, road and poses) or a KITTI
//! odometry root (poses only), told apart once, and what that implies: the sequences opened
//! at the nets' size, the default sequences, the segment lengths of the odometry, the
//! sentence that names the data in a table, and the frame of each timestamp of an outside TUM
//! trajectory.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use monoscale_data::kitti_odometry::{open_kitti_odometry, read_times};
use monoscale_data::resize::Resolution;
use monoscale_data::sample::{FrameCheck, Sequence, SequenceOptions};
use monoscale_data::synth::{DatasetManifest, open_synthetic};
use monoscale_eval::KITTI_SEGMENT_LENGTHS_M;
use monoscale_geom::frames_at_times;

use super::SEGMENT_LENGTHS_M;

/// A sequence opened for scoring, with what its data implies for the odometry.
pub struct OpenedSequence {
    /// Its number.
    pub number: u32,
    /// Its frames at the nets' size.
    pub sequence: Sequence,
    /// The segment lengths its odometry is scored over, metres.
    pub segments_m: Vec<f64>,
}

/// The dataset runs are scored on.
pub enum ScoringData {
    /// A world written by `monoscale synth`.
    Synthetic {
        /// Its folder.
        path: PathBuf,
        /// Its `world.toml`.
        manifest: Box<DatasetManifest>,
    },
    /// A KITTI odometry root (`sequences/NN`, `poses/NN.txt`).
    KittiOdometry {
        /// Its folder.
        path: PathBuf,
    },
}

impl ScoringData {
    /// Opens `path`: a synthetic world by its `world.toml`, else a KITTI odometry root by its
    /// `sequences/` folder.
    pub fn open(path: &Path) -> anyhow::Result<Self> {
        let manifest_path = path.join("world.toml");
        if manifest_path.is_file() {
            return Ok(Self::Synthetic {
                path: path.to_path_buf(),
                manifest: Box::new(DatasetManifest::read(&manifest_path)?),
            });
        }
        if path.join("sequences").is_dir() {
            return Ok(Self::KittiOdometry {
                path: path.to_path_buf(),
            });
        }
        bail!(
            "{}: neither a synthetic world (world.toml) nor a KITTI odometry root (sequences/NN)",
            path.display()
        )
    }

    /// Opens `sequence` at the nets' `(height, width)`: for a synthetic world its
    /// `world.toml` must say that size and the default is its first test sequence; KITTI needs
    /// the sequence (camera 2).
    pub fn open_sequence(
        &self,
        (h, w): (usize, usize),
        sequence: Option<u32>,
    ) -> anyhow::Result<OpenedSequence> {
        let options = SequenceOptions {
            resolution: Resolution {
                width: w as u32,
                height: h as u32,
            },
            skip_bad_frames: false,
            check: FrameCheck::Header,
            camera_height_m: None,
        };
        let number = match sequence {
            Some(n) => n,
            None => match (self, self.default_sequences()?.first()) {
                (_, Some(&n)) => n,
                (Self::Synthetic { .. }, None) => {
                    bail!("the dataset has no test sequence: give --sequence")
                }
                (Self::KittiOdometry { path }, None) => bail!(
                    "{}: a KITTI odometry root: give the sequence",
                    path.display()
                ),
            },
        };
        let sequence = match self {
            Self::Synthetic { path, manifest } => {
                let world = (
                    manifest.world.height as usize,
                    manifest.world.width as usize,
                );
                if world != (h, w) {
                    bail!(
                        "{}: the world is {}x{}, the run's nets take {h}x{w}: render it at the \
                         run's size",
                        path.join("world.toml").display(),
                        manifest.world.width,
                        manifest.world.height
                    );
                }
                open_synthetic(path, number, 2, &options)?
            }
            Self::KittiOdometry { path } => open_kitti_odometry(path, number, 2, &options)?,
        };
        Ok(OpenedSequence {
            number,
            sequence,
            segments_m: self.segments_m().to_vec(),
        })
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        match self {
            Self::Synthetic { path, .. } | Self::KittiOdometry { path } => path,
        }
    }

    /// The sequences scored when none are given: the world's test split (KITTI has none).
    pub fn default_sequences(&self) -> anyhow::Result<Vec<u32>> {
        match self {
            Self::Synthetic { manifest, .. } => manifest
                .split
                .test
                .iter()
                .map(|s| {
                    s.parse::<u32>()
                        .with_context(|| format!("the world's test sequence name {s:?}"))
                })
                .collect(),
            Self::KittiOdometry { .. } => Ok(Vec::new()),
        }
    }

    /// The odometry's segment lengths: KITTI's 100..800 m, a fifth of that for the synthetic
    /// world's drives of a few hundred metres.
    pub fn segments_m(&self) -> &'static [f64] {
        match self {
            Self::Synthetic { .. } => &SEGMENT_LENGTHS_M,
            Self::KittiOdometry { .. } => &KITTI_SEGMENT_LENGTHS_M,
        }
    }

    /// The sentence naming the data, the frames and the sequences of a table.
    pub fn describe(&self, frames: usize, sequences: &[u32]) -> String {
        let frames = match frames {
            0 => "every frame".to_string(),
            n => format!("the first {n} frames"),
        };
        let list = sequences
            .iter()
            .map(|s| format!("{s:02}"))
            .collect::<Vec<_>>()
            .join(", ");
        let plural = if sequences.len() == 1 { "" } else { "s" };
        match self {
            Self::Synthetic { path, manifest } => format!(
                "Synthetic world {} ({}x{}, camera height {} m), {frames} of sequence{plural} \
                 {list}; nets alone, scored against the exact depth, road and poses.",
                path.display(),
                manifest.world.width,
                manifest.world.height,
                manifest.world.camera_height_m,
            ),
            Self::KittiOdometry { path } => format!(
                "KITTI odometry {}, {frames} of sequence{plural} {list}, camera 2; nets alone, \
                 scored against the poses (no exact depth or road: those cells are empty).",
                path.display()
            ),
        }
    }

    /// The frame of `sequence` whose `times.txt` timestamp is nearest each of `times_s`
    /// (within half a frame interval), for outside trajectories in TUM form.
    pub fn frames_of_timestamps(
        &self,
        sequence: u32,
        times_s: &[f64],
    ) -> anyhow::Result<Vec<usize>> {
        let path = self
            .path()
            .join("sequences")
            .join(format!("{sequence:02}"))
            .join("times.txt");
        let frames = read_times(&path)?;
        frames_at_times(times_s, &frames)
            .with_context(|| format!("sequence {sequence:02} ({})", path.display()))
    }
}
