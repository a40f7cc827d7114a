//! [`TrainConfig`]: every knob of a training run in one TOML file, the checked-in presets, and
//! the checks that turn a bad value into an error naming the key.
//!
//! A config file must give every key (no silent defaults: a typo or a missing key is an error
//! naming it), so a run folder's `config.toml` alone says how its weights were made. The
//! presets are complete files a user can copy and edit (`presets/*.toml` in this crate).

use std::path::Path;

use monoscale_data::augment::AugmentParams;
use monoscale_data::flow::FarnebackParams;
use serde::{Deserialize, Serialize};

use super::{Stage, TrainError};
use crate::losses::LossConfig;
use crate::nets::{
    DepthDecoderConfig, DepthNetConfig, EgomotionNetConfig, PlaneDecoderConfig, PlaneNetConfig,
    ResNet18EncoderConfig, check_width_multiplier,
};

/// The checked-in presets: `(name, TOML text)`.
pub const PRESETS: [(&str, &str); 5] = [
    ("kitti", include_str!("../../presets/kitti.toml")),
    ("robotcar", include_str!("../../presets/robotcar.toml")),
    ("synthetic", include_str!("../../presets/synthetic.toml")),
    ("demo", include_str!("../../presets/demo.toml")),
    ("tiny", include_str!("../../presets/tiny.toml")),
];

/// The most image scales `loss.photometric_scales` may ask for: full resolution down to 1/8,
/// as monodepth2 (an image side is a multiple of 32, so every scale's is a whole number of
/// pixels, at least 8).
const MAX_PHOTOMETRIC_SCALES: usize = 4;

/// Network sizes and output ranges, shared by the three nets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// Training image height, pixels (a multiple of 32, at least 64).
    pub height: usize,
    /// Training image width, pixels (a multiple of 32, at least 64).
    pub width: usize,
    /// Channel multiplier of the depth net's ResNet18 encoder, and of the plane net's unless
    /// [`ModelConfig::plane_width_multiplier`] is set (1.0: the paper's).
    pub encoder_width_multiplier: f64,
    /// Channel multiplier of the plane net's encoder, when it differs from the depth net's;
    /// absent (as in every config older than the key): the depth net's. Read it through
    /// [`ModelConfig::plane_width`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plane_width_multiplier: Option<f64>,
    /// Channel multiplier of the egomotion net (1.0: the paper's 16 .. 256).
    pub egomotion_width_multiplier: f64,
    /// GroupNorm groups in the egomotion net.
    pub group_count: usize,
    /// Smallest depth the depth net can output, metres.
    pub min_depth_m: f64,
    /// Largest depth the depth net can output, metres.
    pub max_depth_m: f64,
    /// Metres of translation per unit of egomotion output (docs/architecture.md, "Networks":
    /// 0.3 is the reference's 0.01 in its 30 m unit).
    pub translation_scale: f64,
    /// Radians of rotation per unit of egomotion output.
    pub rotation_scale: f64,
}

impl ModelConfig {
    /// The plane net's encoder width: [`ModelConfig::plane_width_multiplier`], or the depth
    /// net's [`ModelConfig::encoder_width_multiplier`] when it is absent.
    pub fn plane_width(&self) -> f64 {
        self.plane_width_multiplier
            .unwrap_or(self.encoder_width_multiplier)
    }

    /// The first setting, other than the image size, in which `self` and `other` differ, as
    /// `(key, self's value, other's value)`: weights trained under one of these settings mean
    /// something else under another (a depth range, an output scale, a width), so a stage
    /// that starts from another run's weights must share them. The image size may differ
    /// (the nets are fully convolutional).
    pub fn first_difference(&self, other: &ModelConfig) -> Option<(&'static str, String, String)> {
        let numbers = [
            (
                "model.encoder_width_multiplier",
                self.encoder_width_multiplier,
                other.encoder_width_multiplier,
            ),
            (
                "model.egomotion_width_multiplier",
                self.egomotion_width_multiplier,
                other.egomotion_width_multiplier,
            ),
            (
                "model.group_count",
                self.group_count as f64,
                other.group_count as f64,
            ),
            ("model.min_depth_m", self.min_depth_m, other.min_depth_m),
            ("model.max_depth_m", self.max_depth_m, other.max_depth_m),
            (
                "model.translation_scale",
                self.translation_scale,
                other.translation_scale,
            ),
            (
                "model.rotation_scale",
                self.rotation_scale,
                other.rotation_scale,
            ),
        ];
        numbers
            .into_iter()
            .find(|(_, a, b)| a != b)
            .map(|(key, a, b)| (key, a.to_string(), b.to_string()))
    }
}

/// How batches are made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    /// Samples per batch in the depth-pose and scaled stages (the reference: 6).
    pub batch_size: usize,
    /// Samples per batch in the plane stage (the reference: 15).
    pub plane_batch_size: usize,
    /// Loader worker threads.
    pub workers: usize,
    /// Finished batches that may wait in the queue.
    pub prefetch_batches: usize,
    /// Shuffle the samples every epoch.
    pub shuffle: bool,
    /// Drop samples whose frames cannot be read (with a warning) instead of stopping.
    pub skip_bad_frames: bool,
    /// Stages 1 and 3 train on sources up to this many frames from the target: every
    /// stride from 1 to it makes its own samples (more parallax for far points; 1, the
    /// reference's, is consecutive frames only). Validation and the plane stage use
    /// consecutive frames. Absent in configs older than the key: 1.
    #[serde(default = "consecutive_frames")]
    pub max_frame_stride: usize,
    /// Colour jitter and flip.
    pub augment: AugmentParams,
    /// Farnebäck optical flow for the egomotion input.
    pub flow: FarnebackParams,
}

/// The default of [`DataConfig::max_frame_stride`]: consecutive frames only.
fn consecutive_frames() -> usize {
    1
}

/// Adam and the learning-rate schedule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimConfig {
    /// Learning rate of the depth net.
    pub lr_depth: f64,
    /// Learning rate of the egomotion net.
    pub lr_egomotion: f64,
    /// Learning rate of the plane net.
    pub lr_plane: f64,
    /// The depth and egomotion learning rates halve every this many epochs.
    pub halve_every_epochs: usize,
    /// Stage 3's depth and egomotion learning rates halve every this many epochs instead
    /// (absent: `halve_every_epochs`, as in every config before the key). The scale terms
    /// pull toward a target that moves with the prediction, so the batch factor swings about
    /// 1 with an amplitude that follows the step size, and a short stage 3 ends wherever the
    /// swing stops unless its rates fall (docs/training.md, "Stage 3's swing: an experiment").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scaled_halve_every_epochs: Option<usize>,
    /// The plane learning rate halves every this many epochs.
    pub plane_halve_every_epochs: usize,
    /// Adam's first-moment decay.
    pub beta_1: f32,
    /// Adam's second-moment decay.
    pub beta_2: f32,
    /// Adam's epsilon (PyTorch's 1e-8).
    pub epsilon: f32,
    /// Stage 3 normalises the depth encoder with stage 1's running BatchNorm statistics
    /// (frozen) instead of each batch's, so the depth whose scale the camera-height losses
    /// correct is the depth the net predicts at test time (docs/architecture.md, "Stage 3
    /// and BatchNorm").
    pub scaled_frozen_batch_norm: bool,
}

/// Epochs, checkpoints and the guards of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleConfig {
    /// Epochs of stage 1 (depth + egomotion, base loss).
    pub depth_pose_epochs: usize,
    /// Epochs of stage 2 (plane net).
    pub plane_epochs: usize,
    /// Epochs of stage 3 (scaled training).
    pub scaled_epochs: usize,
    /// At most this many iterations per epoch (0: every batch of the training split).
    pub max_iterations_per_epoch: usize,
    /// At most this many validation batches per epoch (0: the whole validation split).
    pub validation_batches: usize,
    /// A checkpoint every this many iterations (and at every epoch's end).
    pub checkpoint_every: usize,
    /// The run stops with an error after this many consecutive skipped (non-finite) steps.
    pub max_bad_steps: usize,
}

/// Every setting of a training run; `config.toml` in a run folder.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Seed of the weight initialisation, the data order and the augmentation.
    pub seed: u64,
    /// Network sizes.
    pub model: ModelConfig,
    /// Loss weights (docs/architecture.md, "Paper to code").
    pub loss: LossConfig,
    /// Batches.
    pub data: DataConfig,
    /// Optimiser.
    pub optim: OptimConfig,
    /// Epochs, checkpoints, guards.
    pub schedule: ScheduleConfig,
}

impl TrainConfig {
    /// The preset called `name` (see [`PRESETS`]).
    pub fn preset(name: &str) -> Result<Self, TrainError> {
        let (_, text) =
            PRESETS
                .iter()
                .find(|(n, _)| *n == name)
                .ok_or_else(|| TrainError::UnknownPreset {
                    name: name.to_string(),
                    known: PRESETS.map(|(n, _)| n).join(", "),
                })?;
        Self::from_toml(text, Path::new(&format!("<preset {name}>")))
    }

    /// Reads and checks a config file.
    pub fn read(path: &Path) -> Result<Self, TrainError> {
        let text = std::fs::read_to_string(path).map_err(|e| TrainError::io(path, e))?;
        Self::from_toml(&text, path)
    }

    /// Parses and checks config text; `origin` names it in errors.
    pub fn from_toml(text: &str, origin: &Path) -> Result<Self, TrainError> {
        let config: Self = toml::from_str(text).map_err(|e| TrainError::BadConfigFile {
            path: origin.to_path_buf(),
            message: e.to_string(),
        })?;
        config
            .validate()
            .map_err(|message| TrainError::BadConfigFile {
                path: origin.to_path_buf(),
                message,
            })?;
        Ok(config)
    }

    /// The TOML text of this config (every key written).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("a TrainConfig always serialises")
    }

    /// Checks the values that the nets and the loader do not check themselves; the message
    /// names the key as `section.field`.
    pub fn validate(&self) -> Result<(), String> {
        let m = &self.model;
        for (key, side) in [("model.height", m.height), ("model.width", m.width)] {
            if side < 64 || !side.is_multiple_of(32) {
                return Err(format!(
                    "{key} = {side}: expected a multiple of 32, at least 64"
                ));
            }
        }
        let scales = self.loss.photometric_scales;
        if !(1..=MAX_PHOTOMETRIC_SCALES).contains(&scales) {
            return Err(format!(
                "loss.photometric_scales = {scales}: expected 1 to {MAX_PHOTOMETRIC_SCALES} \
                 (full resolution down to 1/8)"
            ));
        }
        // The nets check their widths too, but name their own fields; here the error names the
        // config key (the plane net's width is the depth net's when its key is absent).
        for (key, width) in [
            ("model.encoder_width_multiplier", m.encoder_width_multiplier),
            ("model.plane_width_multiplier", m.plane_width()),
            (
                "model.egomotion_width_multiplier",
                m.egomotion_width_multiplier,
            ),
        ] {
            check_width_multiplier(key, width).map_err(|e| e.to_string())?;
        }
        for (key, value, zero_means) in [
            (
                "loss.plane_fit_cauchy_scale",
                self.loss.plane_fit_cauchy(),
                "the plain least-squares plane fit",
            ),
            (
                "loss.plane_appearance",
                self.loss.plane_appearance_weight(),
                "the paper's purely geometric plane target",
            ),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(format!(
                    "{key} = {value}: expected a finite number >= 0 (0: {zero_means})"
                ));
            }
        }
        let positive = [
            ("data.batch_size", self.data.batch_size),
            ("data.plane_batch_size", self.data.plane_batch_size),
            ("data.workers", self.data.workers),
            ("data.prefetch_batches", self.data.prefetch_batches),
            ("data.max_frame_stride", self.data.max_frame_stride),
            ("optim.halve_every_epochs", self.optim.halve_every_epochs),
            (
                "optim.scaled_halve_every_epochs",
                self.halve_every_epochs(Stage::Scaled),
            ),
            (
                "optim.plane_halve_every_epochs",
                self.optim.plane_halve_every_epochs,
            ),
            ("schedule.checkpoint_every", self.schedule.checkpoint_every),
            ("schedule.max_bad_steps", self.schedule.max_bad_steps),
        ];
        for (key, value) in positive {
            if value == 0 {
                return Err(format!("{key} = 0: expected at least 1"));
            }
        }
        for (key, lr) in [
            ("optim.lr_depth", self.optim.lr_depth),
            ("optim.lr_egomotion", self.optim.lr_egomotion),
            ("optim.lr_plane", self.optim.lr_plane),
        ] {
            if !(lr.is_finite() && lr > 0.0) {
                return Err(format!("{key} = {lr}: expected a finite rate > 0"));
            }
        }
        let o = &self.optim;
        for (key, beta) in [("optim.beta_1", o.beta_1), ("optim.beta_2", o.beta_2)] {
            if !(0.0..1.0).contains(&beta) {
                return Err(format!("{key} = {beta}: expected 0 <= beta < 1"));
            }
        }
        if !(o.epsilon.is_finite() && o.epsilon > 0.0) {
            return Err(format!("optim.epsilon = {}: expected > 0", o.epsilon));
        }
        Ok(())
    }

    /// The ResNet18 encoder config of the depth and plane nets, `width_multiplier` wide.
    fn encoder(&self, width_multiplier: f64) -> ResNet18EncoderConfig {
        ResNet18EncoderConfig::new()
            .with_width_multiplier(width_multiplier)
            .with_image_height(self.model.height)
            .with_image_width(self.model.width)
    }

    /// The depth net this config trains.
    pub fn depth_net(&self) -> DepthNetConfig {
        DepthNetConfig::new()
            .with_encoder(self.encoder(self.model.encoder_width_multiplier))
            .with_decoder(
                DepthDecoderConfig::new()
                    .with_min_depth_m(self.model.min_depth_m)
                    .with_max_depth_m(self.model.max_depth_m),
            )
    }

    /// The plane net this config trains.
    pub fn plane_net(&self) -> PlaneNetConfig {
        PlaneNetConfig::new()
            .with_encoder(self.encoder(self.model.plane_width()))
            .with_decoder(PlaneDecoderConfig::new())
    }

    /// The egomotion net this config trains.
    pub fn egomotion_net(&self) -> EgomotionNetConfig {
        EgomotionNetConfig::new()
            .with_width_multiplier(self.model.egomotion_width_multiplier)
            .with_group_count(self.model.group_count)
            .with_translation_scale(self.model.translation_scale)
            .with_rotation_scale(self.model.rotation_scale)
            .with_image_height(self.model.height)
            .with_image_width(self.model.width)
    }

    /// Every how many epochs `stage`'s depth/egomotion learning rates halve:
    /// `optim.halve_every_epochs`, or in stage 3 `optim.scaled_halve_every_epochs` where that
    /// is given.
    pub fn halve_every_epochs(&self, stage: Stage) -> usize {
        match (stage, self.optim.scaled_halve_every_epochs) {
            (Stage::Scaled, Some(every)) => every,
            _ => self.optim.halve_every_epochs,
        }
    }

    /// The depth/egomotion learning-rate factor of `stage` in epoch `epoch` (from 0): halved
    /// every [`TrainConfig::halve_every_epochs`] epochs.
    pub fn lr_factor(&self, stage: Stage, epoch: usize) -> f64 {
        halving(epoch, self.halve_every_epochs(stage))
    }

    /// The plane learning-rate factor in epoch `epoch` (from 0).
    pub fn plane_lr_factor(&self, epoch: usize) -> f64 {
        halving(epoch, self.optim.plane_halve_every_epochs)
    }
}

/// `0.5^(epoch / every)` (integer division; `every` is validated to be positive).
fn halving(epoch: usize, every: usize) -> f64 {
    let halvings = i32::try_from(epoch / every.max(1)).unwrap_or(i32::MAX);
    0.5f64.powi(halvings)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_parses_validates_and_round_trips() {
        for (name, _) in PRESETS {
            let config = TrainConfig::preset(name).unwrap();
            let back = TrainConfig::from_toml(&config.to_toml(), Path::new("x")).unwrap();
            assert_eq!(back.to_toml(), config.to_toml(), "{name}");
            config.depth_net().init(&burn::tensor::Device::flex()).ok();
        }
        let kitti = TrainConfig::preset("kitti").unwrap();
        assert_eq!(kitti.optim.lr_egomotion, 2e-4);
        assert_eq!(kitti.data.batch_size, 6);
        assert_eq!(kitti.data.plane_batch_size, 15);
        assert_eq!((kitti.model.height, kitti.model.width), (192, 640));
    }

    #[test]
    fn bad_files_name_the_key() {
        let good = TrainConfig::preset("tiny").unwrap().to_toml();
        let missing = good.replace("lr_plane = ", "lr_plane_typo = ");
        let err = TrainConfig::from_toml(&missing, Path::new("run.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("run.toml") && err.contains("lr_plane"),
            "{err}"
        );
        let bad_size = good.replace("height = 64", "height = 65");
        let err = TrainConfig::from_toml(&bad_size, Path::new("run.toml"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("model.height = 65"), "{err}");
        for scales in [0, 5] {
            let bad_scales = good.replace(
                "photometric_scales = 1",
                &format!("photometric_scales = {scales}"),
            );
            let err = TrainConfig::from_toml(&bad_scales, Path::new("run.toml"))
                .unwrap_err()
                .to_string();
            assert!(
                err.contains(&format!("loss.photometric_scales = {scales}")),
                "{err}"
            );
        }
        for key in ["plane_fit_cauchy_scale", "plane_appearance"] {
            for value in ["-0.05", "nan"] {
                let bad: Vec<String> = good
                    .lines()
                    .map(|line| match line.starts_with(&format!("{key} =")) {
                        true => format!("{key} = {value}"),
                        false => line.to_string(),
                    })
                    .collect();
                let bad = bad.join("\n");
                let err = TrainConfig::from_toml(&bad, Path::new("run.toml"))
                    .unwrap_err()
                    .to_string();
                assert!(err.contains(&format!("loss.{key}")), "{err}");
            }
        }
        let err = TrainConfig::preset("kity").unwrap_err().to_string();
        assert!(err.contains("kity") && err.contains("kitti"), "{err}");
    }

    /// The `demo` preset with the lines starting with `key =` left out.
    fn demo_preset_without(key: &str) -> TrainConfig {
        let older: Vec<&str> = PRESETS
            .iter()
            .find(|(name, _)| *name == "demo")
            .unwrap()
            .1
            .lines()
            .filter(|line| !line.starts_with(&format!("{key} =")))
            .collect();
        TrainConfig::from_toml(&older.join("\n"), Path::new("config.toml")).unwrap()
    }

    #[test]
    fn a_config_older_than_the_robust_fit_reads_as_the_plain_fit() {
        let preset = TrainConfig::preset("demo").unwrap();
        assert_eq!(preset.loss.plane_fit_cauchy(), 0.05);
        let older = demo_preset_without("plane_fit_cauchy_scale");
        assert_eq!(older.loss.plane_fit_cauchy_scale, None);
        assert_eq!(older.loss.plane_fit_cauchy(), 0.0);
        let back = TrainConfig::from_toml(&older.to_toml(), Path::new("x")).unwrap();
        assert_eq!(back.loss.plane_fit_cauchy_scale, None);
    }

    #[test]
    fn a_config_older_than_the_appearance_term_reads_as_the_papers_target() {
        let preset = TrainConfig::preset("demo").unwrap();
        assert!(preset.loss.plane_appearance_weight() > 0.0);
        for name in ["kitti", "robotcar"] {
            let real = TrainConfig::preset(name).unwrap();
            assert_eq!(real.loss.plane_appearance_weight(), 0.0, "{name}");
        }
        let older = demo_preset_without("plane_appearance");
        assert_eq!(older.loss.plane_appearance, None);
        assert_eq!(older.loss.plane_appearance_weight(), 0.0);
        let back = TrainConfig::from_toml(&older.to_toml(), Path::new("x")).unwrap();
        assert_eq!(back.loss.plane_appearance, None);
    }

    #[test]
    fn the_plane_net_takes_the_depth_nets_width_unless_its_own_is_set() {
        let mut config = TrainConfig::preset("tiny").unwrap();
        let depth_width = config.model.encoder_width_multiplier;
        assert_eq!(config.model.plane_width_multiplier, None);
        assert_eq!(config.plane_net().encoder.width_multiplier, depth_width);
        assert!(!config.to_toml().contains("plane_width_multiplier"));
        config.model.plane_width_multiplier = Some(2.0 * depth_width);
        let back = TrainConfig::from_toml(&config.to_toml(), Path::new("x")).unwrap();
        assert_eq!(back.plane_net().encoder.width_multiplier, 2.0 * depth_width);
        assert_eq!(back.depth_net().encoder.width_multiplier, depth_width);
        for bad in [0.0, -1.0, f64::NAN] {
            config.model.plane_width_multiplier = Some(bad);
            let err = config.validate().unwrap_err();
            assert!(err.contains("model.plane_width_multiplier"), "{err}");
        }
    }

    #[test]
    fn learning_rates_halve_on_schedule() {
        let mut c = TrainConfig::preset("kitti").unwrap();
        for stage in [Stage::DepthPose, Stage::Scaled] {
            assert_eq!(c.lr_factor(stage, 0), 1.0);
            assert_eq!(c.lr_factor(stage, 3), 1.0);
            assert_eq!(c.lr_factor(stage, 4), 0.5);
            assert_eq!(c.lr_factor(stage, 9), 0.25);
        }
        assert_eq!(c.plane_lr_factor(6), 0.5);
        // Stage 3's own schedule leaves stage 1's alone.
        c.optim.scaled_halve_every_epochs = Some(1);
        assert_eq!(c.lr_factor(Stage::Scaled, 2), 0.25);
        assert_eq!(c.lr_factor(Stage::DepthPose, 2), 1.0);
        c.optim.scaled_halve_every_epochs = Some(0);
        let err = c.validate().unwrap_err();
        assert!(err.contains("optim.scaled_halve_every_epochs = 0"), "{err}");
    }
}
