//! Where training data comes from: `KIND:PATH` on the command line, opened with the dataset
//! readers of `monoscale-data` into a training and a validation split.

use std::path::{Path, PathBuf};

use monoscale_data::folder::open_folder;
use monoscale_data::kitti_odometry::{OdometrySplit, open_kitti_odometry_many};
use monoscale_data::kitti_raw::open_kitti_raw_split;
use monoscale_data::resize::Resolution;
use monoscale_data::robotcar::RobotCarSource;
use monoscale_data::sample::{FrameCheck, Sequence, SequenceOptions};
use monoscale_data::synth::{DatasetManifest, open_synthetic};

use super::TrainError;

/// A training data source.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DataSource {
    /// A dataset written by `monoscale synth`: its `world.toml` split.
    Synthetic(PathBuf),
    /// KITTI odometry: the standard split (cameras 2 and 3 as separate sequences).
    KittiOdometry(PathBuf),
    /// A folder of images with `camera.toml`: one sequence, all of it for training (no
    /// validation split; the best checkpoint is then the last).
    Folder(PathBuf),
    /// KITTI raw with the Eigen–Zhou split of monodepth2: `DIR/splits/eigen_zhou/train_files.txt`
    /// and `val_files.txt` name the frames (`DATE/DRIVE FRAME l|r`).
    KittiRaw(PathBuf),
    /// One Oxford RobotCar run's centre stereo camera, undistorted with the SDK camera models
    /// in the second folder; all of it for training (no validation split).
    RobotCar {
        /// The run folder (`stereo/centre`, `gps/ins.csv`).
        run: PathBuf,
        /// The SDK's `models/` folder.
        models: PathBuf,
    },
}

/// The opened splits.
#[derive(Debug, Clone)]
pub struct OpenedSource {
    /// Training sequences.
    pub train: Vec<Sequence>,
    /// Validation sequences (may be empty).
    pub validation: Vec<Sequence>,
}

impl DataSource {
    /// Parses `synthetic:DIR`, `kitti-odometry:DIR`, `kitti-raw:DIR`, `robotcar:RUN,MODELS`
    /// or `folder:DIR`.
    pub fn parse(text: &str) -> Result<Self, TrainError> {
        let bad = || TrainError::BadValue {
            what: "--data",
            value: text.to_string(),
            expected: "synthetic:DIR, kitti-odometry:DIR, kitti-raw:DIR, robotcar:RUN,MODELS or folder:DIR",
        };
        let (kind, path) = text.split_once(':').ok_or_else(bad)?;
        let path = PathBuf::from(path);
        match kind {
            "synthetic" => Ok(Self::Synthetic(path)),
            "kitti-odometry" => Ok(Self::KittiOdometry(path)),
            "folder" => Ok(Self::Folder(path)),
            "kitti-raw" => Ok(Self::KittiRaw(path)),
            "robotcar" => {
                let (run, models) = text[kind.len() + 1..].split_once(',').ok_or_else(bad)?;
                Ok(Self::RobotCar {
                    run: run.into(),
                    models: models.into(),
                })
            }
            _ => Err(bad()),
        }
    }

    /// Opens the training and validation sequences at `height` x `width`, with
    /// `camera_height_m` overriding the dataset's camera height when given.
    pub fn open(
        &self,
        height: usize,
        width: usize,
        camera_height_m: Option<f64>,
        skip_bad_frames: bool,
    ) -> Result<OpenedSource, TrainError> {
        let options = SequenceOptions {
            resolution: Resolution {
                width: width as u32,
                height: height as u32,
            },
            skip_bad_frames,
            check: FrameCheck::Header,
            camera_height_m,
        };
        match self {
            Self::Synthetic(root) => {
                let manifest_path = root.join("world.toml");
                let manifest =
                    DatasetManifest::read(&manifest_path).map_err(|e| TrainError::BadRun {
                        path: root.clone(),
                        message: format!("not a synthetic dataset: {e}"),
                    })?;
                let open = |names: &[String]| -> Result<Vec<Sequence>, TrainError> {
                    names
                        .iter()
                        .map(|name| {
                            let number = parse_sequence(&manifest_path, name)?;
                            open_synthetic(root, number, 2, &options).map_err(|e| {
                                TrainError::BadRun {
                                    path: root.clone(),
                                    message: e.to_string(),
                                }
                            })
                        })
                        .collect()
                };
                Ok(OpenedSource {
                    train: open(&manifest.split.train)?,
                    validation: open(&manifest.split.validation)?,
                })
            }
            Self::KittiOdometry(root) => {
                let split = OdometrySplit::default();
                Ok(OpenedSource {
                    train: open_kitti_odometry_many(root, &split.train, &[2, 3], &options)?,
                    validation: open_kitti_odometry_many(root, &split.val, &[2], &options)?,
                })
            }
            Self::Folder(dir) => Ok(OpenedSource {
                train: vec![open_folder(dir, &options)?],
                validation: vec![],
            }),
            Self::KittiRaw(root) => {
                let split = root.join("splits").join("eigen_zhou");
                Ok(OpenedSource {
                    train: open_kitti_raw_split(root, &split.join("train_files.txt"), &options)?,
                    validation: open_kitti_raw_split(root, &split.join("val_files.txt"), &options)?,
                })
            }
            Self::RobotCar { run, models } => Ok(OpenedSource {
                train: vec![RobotCarSource::stereo_centre(run, models).open(&options)?],
                validation: vec![],
            }),
        }
    }
}

fn parse_sequence(manifest: &Path, name: &str) -> Result<u32, TrainError> {
    name.parse().map_err(|_| TrainError::BadConfigFile {
        path: manifest.to_path_buf(),
        message: format!("split names sequence `{name}`: expected a number"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sources_parse_and_bad_ones_say_what_is_expected() {
        assert_eq!(
            DataSource::parse("synthetic:/tmp/w").unwrap(),
            DataSource::Synthetic("/tmp/w".into())
        );
        assert_eq!(
            DataSource::parse("kitti-raw:/data/raw").unwrap(),
            DataSource::KittiRaw("/data/raw".into())
        );
        assert_eq!(
            DataSource::parse("robotcar:/rc/2014-05-19,/sdk/models").unwrap(),
            DataSource::RobotCar {
                run: "/rc/2014-05-19".into(),
                models: "/sdk/models".into()
            }
        );
        for bad in ["/tmp/w", "kitti:/x", "robotcar:/rc/run-without-models"] {
            let err = DataSource::parse(bad).unwrap_err().to_string();
            assert!(err.contains(bad) && err.contains("synthetic:DIR"), "{err}");
        }
    }

    #[test]
    fn kitti_raw_without_its_split_files_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let err = DataSource::KittiRaw(dir.path().to_path_buf())
            .open(64, 128, None, false)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("eigen_zhou") && err.contains("train_files.txt"),
            "{err}"
        );
    }
}
