//! How big the demo is: the world, the iterations of each live stage and the frames scored,
//! for the full demo and for `--quick`; and the record in the output folder that keeps a
//! quick and a full demo from mixing their files.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use monoscale_geom::write_atomic;
use monoscale_learn::train::{Stage, TrainConfig};

/// The training preset of every stage the demo trains (and of the committed checkpoints).
pub const PRESET: &str = "demo";
/// The world's image size, `(height, width)`: the `demo` preset's.
pub const SIZE: (u32, u32) = (96, 320);
/// Sequences of the world: four to train on, one to validate on, one held out for the test.
pub const SEQUENCES: usize = 6;
/// The world's seed (the committed checkpoints were trained on the world of this seed).
pub const WORLD_SEED: u64 = 0;
/// The name of the record that says what kind of demo an output folder holds.
const PLAN_FILE: &str = "demo.toml";

/// The sizes of one demo.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DemoPlan {
    /// `--quick`.
    pub quick: bool,
    /// `--from-scratch`.
    pub from_scratch: bool,
    /// Frames per sequence (10 Hz).
    pub frames: usize,
    /// Stage-3 epochs, and iterations per epoch.
    pub scaled: (usize, usize),
    /// Caps on the iterations per epoch of stages 1 and 2 trained here (0: whole epochs) and
    /// their epochs (`None`: the preset's).
    pub unscaled_cap: (usize, Option<usize>),
    /// Validation batches per epoch.
    pub validation_batches: usize,
}

impl DemoPlan {
    /// The full demo, or the `--quick` one; `from_scratch` trains stages 1 and 2 too.
    pub fn new(quick: bool, from_scratch: bool) -> Self {
        if quick {
            Self {
                quick,
                from_scratch,
                frames: 40,
                scaled: (2, 20),
                unscaled_cap: (6, Some(1)),
                validation_batches: 2,
            }
        } else {
            Self {
                quick,
                from_scratch,
                frames: 300,
                scaled: (3, 150),
                unscaled_cap: (0, None),
                validation_batches: 25,
            }
        }
    }

    /// The config a stage trained by the demo uses: the preset, sized by this plan.
    pub fn config(&self, stage: Stage) -> anyhow::Result<TrainConfig> {
        let mut config = TrainConfig::preset(PRESET)?;
        config.schedule.validation_batches = self.validation_batches;
        match stage {
            Stage::Scaled => {
                config.schedule.scaled_epochs = self.scaled.0;
                config.schedule.max_iterations_per_epoch = self.scaled.1;
            }
            Stage::DepthPose | Stage::Plane => {
                config.schedule.max_iterations_per_epoch = self.unscaled_cap.0;
                if let Some(epochs) = self.unscaled_cap.1 {
                    stage.set_epochs(&mut config, epochs);
                }
            }
        }
        Ok(config)
    }

    /// Makes `out` this demo's folder, for a demo starting from the committed runs in
    /// `models` (`None`: trained here): a new or empty folder gets the plan's record; a
    /// folder with the same record is continued; anything else is an error that names what is
    /// there. Returns the folder as an absolute path, so that the run folders it will hold
    /// name their data and start runs independently of the working directory.
    pub fn claim_output(&self, out: &Path, models: Option<&Path>) -> anyhow::Result<PathBuf> {
        let record = out.join(PLAN_FILE);
        let text = self.record(models);
        let settings = |t: &str| -> Vec<String> {
            t.lines()
                .filter(|l| !l.starts_with('#'))
                .map(str::to_string)
                .collect()
        };
        if record.is_file() {
            let found = std::fs::read_to_string(&record)
                .with_context(|| format!("reading {}", record.display()))?;
            if settings(&found) != settings(&text) {
                bail!(
                    "{} holds another kind of demo ({}): give another --out or remove the folder",
                    out.display(),
                    settings(&found).join(", ")
                );
            }
            return absolute(out);
        }
        let listing = std::fs::read_dir(out);
        if out.is_dir()
            && listing
                .with_context(|| format!("reading {}", out.display()))?
                .next()
                .is_some()
        {
            bail!(
                "{} is not empty and holds no demo ({} is missing): give another --out",
                out.display(),
                PLAN_FILE
            );
        }
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        write_atomic(&record, text.as_bytes())?;
        absolute(out)
    }

    fn record(&self, models: Option<&Path>) -> String {
        format!(
            "# what kind of demo this folder holds (monoscale demo continues only the same kind)\n\
             quick = {}\nfrom_scratch = {}\nmodels = {:?}\n",
            self.quick,
            self.from_scratch,
            models.map_or_else(|| "trained here".into(), |m| m.display().to_string())
        )
    }
}

fn absolute(dir: &Path) -> anyhow::Result<PathBuf> {
    dir.canonicalize()
        .with_context(|| format!("resolving {}", dir.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_output_folder_holds_one_kind_of_demo() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("demo");
        let models = Some(Path::new("/models/a"));
        let claimed = DemoPlan::new(true, false)
            .claim_output(&out, models)
            .unwrap();
        assert!(claimed.is_absolute());
        DemoPlan::new(true, false)
            .claim_output(&out, models)
            .unwrap();
        let err = DemoPlan::new(false, false)
            .claim_output(&out, models)
            .unwrap_err();
        assert!(err.to_string().contains("another kind of demo"), "{err}");
        let other = Some(Path::new("/models/b"));
        let err = DemoPlan::new(true, false)
            .claim_output(&out, other)
            .unwrap_err();
        assert!(err.to_string().contains("/models/a"), "{err}");
        std::fs::write(dir.path().join("other.txt"), "x").unwrap();
        let err = DemoPlan::new(false, false)
            .claim_output(dir.path(), models)
            .unwrap_err();
        assert!(err.to_string().contains("not empty"), "{err}");
    }

    #[test]
    fn stage_three_is_sized_by_the_plan() {
        let plan = DemoPlan::new(false, false);
        let c = plan.config(Stage::Scaled).unwrap();
        assert_eq!(
            (
                c.schedule.scaled_epochs,
                c.schedule.max_iterations_per_epoch
            ),
            (3, 150)
        );
        // The preset's stage-3 schedule: the rates halve after each epoch, stage 1's every 4.
        assert_eq!(c.lr_factor(Stage::Scaled, 2), 0.25);
        assert_eq!(c.lr_factor(Stage::DepthPose, 2), 1.0);
        let c = plan.config(Stage::DepthPose).unwrap();
        assert_eq!(c.schedule.max_iterations_per_epoch, 0);
        assert_eq!(c.schedule.depth_pose_epochs, 8);
    }
}
