//! Every loss weight, with the reference implementation's values (docs/architecture.md "Reference
//! parameters").

use burn::config::Config;

use super::LossTerm;

/// The weights of the loss terms (docs/architecture.md "Reference parameters").
///
/// Units: the reference implementation measures depth and translation in units of 30 m; here
/// they are metres. The scale-free terms (photometric, smoothness, depth consistency, `L_DS`)
/// are unaffected, but a term linear in metres (`L_TS`, pose consistency, pose supervision,
/// `L_cam`) is 30 times larger here for the same geometry, so with these same weights it
/// counts 30 times more against the others than in the reference. The checked-in training
/// presets therefore restate pose consistency for metres (5 / 30) and keep the reference's
/// translation scaling 0.6, which an experiment chose over 0.6 / 30 (docs/training.md, "Units
/// and two decisions"), restated as 0.2 for the Euclidean distance `L_TS` measures here where
/// the reference averages the three components' errors (the same pull on a forward motion;
/// [`super::translation_scaling_loss`]). The defaults here stay the reference's numbers.
#[derive(Config, Debug)]
pub struct LossConfig {
    /// SSIM share `α` of the photometric error `α (1 - SSIM) / 2 + (1 - α) L1`.
    #[config(default = 0.85)]
    pub ssim_weight: f32,
    /// Weight of the forward reconstruction term (target rebuilt from the sources).
    #[config(default = 1.0)]
    pub reconstruction: f32,
    /// Image scales the forward reconstruction is scored at: 1 (full resolution only, the
    /// reference's choice) or `n > 1` for full, 1/2, …, 1/2^(n-1) as well, averaged over the
    /// scales as monodepth2 does ([`super::coarse_reconstruction`]): the full-resolution term
    /// then weighs `reconstruction / n` and the coarse scales' mean `reconstruction (n-1) / n`.
    /// The logged and validated `reconstruction` stays the full-resolution term, so runs with
    /// any number of scales compare (docs/training.md, "Coarser image scales: an experiment").
    #[config(default = 1)]
    pub photometric_scales: usize,
    /// Weight of the inverse reconstruction term (sources rebuilt with the inverse poses).
    #[config(default = 0.3)]
    pub inverse_reconstruction: f32,
    /// Weight of the edge-aware smoothness on mean-normalised disparity.
    #[config(default = 0.05)]
    pub smoothness: f32,
    /// Weight of the depth-consistency term.
    #[config(default = 0.14)]
    pub depth_consistency: f32,
    /// Weigh each pixel's photometric error by how well its two depth predictions agree
    /// ([`super::consistency_weight`], Bian et al. 2019; the reference implementation does).
    /// On in the `kitti` and `robotcar` presets, as in the reference; off in the others: on
    /// the synthetic world it sharpened the depth a little but cost plane-mask quality and
    /// the demo's metric depth (docs/training.md, "Depth-weighted reconstruction: an
    /// experiment").
    #[config(default = false)]
    pub depth_weighted_reconstruction: bool,
    /// Weight of the pose-consistency term (forward vs inverse pose).
    #[config(default = 5.0)]
    pub pose_consistency: f32,
    /// Weight of the depth-scaling loss `L_DS`.
    #[config(default = 0.02)]
    pub depth_scaling: f32,
    /// Base weight of the translation-scaling loss `L_TS`; the weight at epoch `e` (from 0)
    /// is `translation_scaling · (1 + min(translation_scaling_growth · e, translation_scaling_cap))`.
    #[config(default = 0.6)]
    pub translation_scaling: f32,
    /// Per-epoch growth of the translation-scaling weight.
    #[config(default = 2.0)]
    pub translation_scaling_growth: f32,
    /// Cap on the growth term of the translation-scaling weight.
    #[config(default = 9.0)]
    pub translation_scaling_cap: f32,
    /// First epoch (counted from 0) in which the scale terms (`L_DS`, `L_TS`, `L_cam`) count:
    /// 1 means "from the second epoch".
    #[config(default = 1)]
    pub scale_start_epoch: usize,
    /// Weight of the naive camera-height loss `L_cam` (0: the paper's method does not use it;
    /// set it for the comparison).
    #[config(default = 0.0)]
    pub camera_height: f32,
    /// The Cauchy scale `c` of the robust plane fit that gives the scale factor `s` in stage 3,
    /// `infer` and `eval` (`monoscale_geom::fit_plane_robust`; beyond the paper): each masked
    /// point is reweighted by `1 / (1 + (r / c)²)` of its distance from the plane relative to
    /// the camera height, so raised sidewalks and kerbs in the mask count for little. 0 gives
    /// the paper's plain weighted least squares (as is an absent key, and stage 2's fit over the
    /// training region always). 0.05 in the checked-in presets (docs/training.md, "The robust
    /// plane fit: an experiment"). Absent (configs older than the key): the plain fit they were
    /// trained with; read it through [`LossConfig::plane_fit_cauchy`].
    pub plane_fit_cauchy_scale: Option<f32>,
    /// Weight of the plane-consistency term of the plane net (`lambda_plane`).
    #[config(default = 25.0)]
    pub plane: f32,
    /// Weight of the plane net's regulariser (`lambda_reg`).
    #[config(default = 0.05)]
    pub plane_regulariser: f32,
    /// Beyond the paper: stage 2's cost per standard deviation of colour distance from the
    /// training region beyond the road's own texture ([`super::colour_excess`]), added to
    /// each pixel's plane distance (docs/architecture.md, "Stage 2's appearance term"). 0, or
    /// an absent key (every config older than it), is the paper's purely geometric target;
    /// read it through [`LossConfig::plane_appearance_weight`]. 0.4 in the `demo` preset, 0 in
    /// the others (docs/training.md, "Stage 2's appearance term: an experiment").
    pub plane_appearance: Option<f32>,
    /// Weight of pose supervision with ground-truth poses, computed only in stage 3 with
    /// `--scale-source pose-supervision` (the paper's comparison; 1.0 is the reference's 30
    /// in its 30 m unit, restated for metres).
    #[config(default = 1.0)]
    pub pose_supervision: f32,
    /// Weight of stereo consistency with the rectified partner camera, computed only in stage
    /// 3 with `--scale-source stereo` (the paper's comparison; the reference's 0.4, a
    /// photometric term and so the same in any unit).
    #[config(default = 0.4)]
    pub stereo: f32,
}

impl LossConfig {
    /// The weight of `term` in epoch `epoch` (counted from 0), including the scale terms'
    /// start epoch and the translation-scaling schedule.
    pub fn weight(&self, term: LossTerm, epoch: usize) -> f32 {
        let base = self.base_weight(term);
        let scale_active = epoch >= self.scale_start_epoch;
        let gate = |w: f32| if scale_active { w } else { 0.0 };
        match term {
            LossTerm::DepthScaling | LossTerm::CameraHeight => gate(base),
            LossTerm::TranslationScaling => {
                let growth = (self.translation_scaling_growth * epoch as f32)
                    .min(self.translation_scaling_cap);
                gate(base * (1.0 + growth))
            }
            _ => base,
        }
    }

    /// The plane fit's Cauchy scale, [`LossConfig::plane_fit_cauchy_scale`] (0 when absent:
    /// the plain fit).
    pub fn plane_fit_cauchy(&self) -> f32 {
        self.plane_fit_cauchy_scale.unwrap_or(0.0)
    }

    /// Stage 2's appearance weight, [`LossConfig::plane_appearance`] (0 when absent: the
    /// paper's target).
    pub fn plane_appearance_weight(&self) -> f32 {
        self.plane_appearance.unwrap_or(0.0)
    }

    /// [`LossConfig::photometric_scales`] as a divisor (at least 1).
    fn scale_count(&self) -> f32 {
        self.photometric_scales.max(1) as f32
    }

    /// The weight of `term` as configured, without the scale terms' start epoch and the
    /// translation-scaling growth: one weighting for every epoch, so that validation losses
    /// of different epochs compare.
    pub fn base_weight(&self, term: LossTerm) -> f32 {
        match term {
            LossTerm::Reconstruction => self.reconstruction / self.scale_count(),
            LossTerm::CoarseReconstruction => {
                self.reconstruction * (self.scale_count() - 1.0) / self.scale_count()
            }
            LossTerm::InverseReconstruction => self.inverse_reconstruction,
            LossTerm::Smoothness => self.smoothness,
            LossTerm::DepthConsistency => self.depth_consistency,
            LossTerm::PoseConsistency => self.pose_consistency,
            LossTerm::DepthScaling => self.depth_scaling,
            LossTerm::TranslationScaling => self.translation_scaling,
            LossTerm::CameraHeight => self.camera_height,
            LossTerm::PlaneConsistency => self.plane,
            LossTerm::PlaneRegulariser => self.plane_regulariser,
            LossTerm::PoseSupervision => self.pose_supervision,
            LossTerm::Stereo => self.stereo,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn translation_scaling_schedule_matches_the_design() {
        let c = LossConfig::new();
        assert_eq!(
            c.weight(LossTerm::TranslationScaling, 0),
            0.0,
            "off in epoch 1"
        );
        assert!((c.weight(LossTerm::TranslationScaling, 1) - 0.6 * 3.0).abs() < 1e-6);
        assert!((c.weight(LossTerm::TranslationScaling, 4) - 0.6 * 9.0).abs() < 1e-6);
        assert!((c.weight(LossTerm::TranslationScaling, 20) - 0.6 * 10.0).abs() < 1e-6);
        assert_eq!(c.weight(LossTerm::DepthScaling, 0), 0.0);
        assert_eq!(c.weight(LossTerm::DepthScaling, 1), 0.02);
        assert_eq!(c.weight(LossTerm::PoseConsistency, 0), 5.0);
        // The base weights know no epoch: no start gate, no growth.
        assert_eq!(c.base_weight(LossTerm::TranslationScaling), 0.6);
        assert_eq!(c.base_weight(LossTerm::DepthScaling), 0.02);
        assert_eq!(c.base_weight(LossTerm::PoseConsistency), 5.0);
    }

    #[test]
    fn coarse_scales_share_the_reconstruction_weight() {
        let one = LossConfig::new();
        assert_eq!(one.weight(LossTerm::Reconstruction, 0), 1.0);
        assert_eq!(one.weight(LossTerm::CoarseReconstruction, 0), 0.0);
        let four = LossConfig::new()
            .with_reconstruction(2.0)
            .with_photometric_scales(4);
        assert_eq!(four.weight(LossTerm::Reconstruction, 3), 0.5);
        assert_eq!(four.weight(LossTerm::CoarseReconstruction, 3), 1.5);
    }

    #[test]
    fn config_round_trips_through_toml_style_json() {
        let c = LossConfig::new().with_stereo(1.0);
        let text = serde_json::to_string(&c).unwrap();
        let back: LossConfig = serde_json::from_str(&text).unwrap();
        assert_eq!(back.stereo, 1.0);
        assert_eq!(back.plane, 25.0);
    }
}
