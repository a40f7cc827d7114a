//! [`LossTerms`]: every computed term kept by name for logging, and their weighted total.

use burn::tensor::{Device, Tensor};

use super::LossConfig;

/// The name of one loss term (its weight comes from [`LossConfig::weight`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LossTerm {
    /// Per-pixel minimum reconstruction error, auto-masked ([`super::reconstruction_loss`]).
    Reconstruction,
    /// The same at coarser image scales, their mean ([`super::coarse_reconstruction`]).
    CoarseReconstruction,
    /// The same with the inverse poses (sources rebuilt from the target).
    InverseReconstruction,
    /// [`super::edge_aware_smoothness`].
    Smoothness,
    /// [`super::depth_consistency`].
    DepthConsistency,
    /// [`super::pose_consistency`].
    PoseConsistency,
    /// [`super::depth_scaling_loss`].
    DepthScaling,
    /// [`super::translation_scaling_loss`].
    TranslationScaling,
    /// [`super::camera_height_loss`].
    CameraHeight,
    /// [`super::plane_consistency`].
    PlaneConsistency,
    /// [`super::plane_regulariser`].
    PlaneRegulariser,
    /// [`super::pose_supervision`].
    PoseSupervision,
    /// [`super::stereo_consistency`].
    Stereo,
}

impl LossTerm {
    /// A short snake-case name for logs.
    pub fn name(self) -> &'static str {
        match self {
            Self::Reconstruction => "reconstruction",
            Self::CoarseReconstruction => "coarse_reconstruction",
            Self::InverseReconstruction => "inverse_reconstruction",
            Self::Smoothness => "smoothness",
            Self::DepthConsistency => "depth_consistency",
            Self::PoseConsistency => "pose_consistency",
            Self::DepthScaling => "depth_scaling",
            Self::TranslationScaling => "translation_scaling",
            Self::CameraHeight => "camera_height",
            Self::PlaneConsistency => "plane_consistency",
            Self::PlaneRegulariser => "plane_regulariser",
            Self::PoseSupervision => "pose_supervision",
            Self::Stereo => "stereo",
        }
    }
}

/// The unweighted value of every computed term and the weighted total.
#[derive(Debug, Clone)]
pub struct LossTerms {
    /// `(term, unweighted value [1], weight used)` in the order given.
    pub terms: Vec<(LossTerm, Tensor<1>, f32)>,
    /// `Σ weight · value`, `[1]` (0 when no term was given).
    pub total: Tensor<1>,
}

impl LossTerms {
    /// Weighs `terms` with `config` for epoch `epoch` (counted from 0) and sums them. A term
    /// given twice counts twice.
    pub fn new(
        config: &LossConfig,
        epoch: usize,
        terms: Vec<(LossTerm, Tensor<1>)>,
        device: &Device,
    ) -> Self {
        let terms: Vec<_> = terms
            .into_iter()
            .map(|(term, value)| (term, value, config.weight(term, epoch)))
            .collect();
        let total = terms
            .iter()
            .fold(Tensor::<1>::zeros([1], device), |acc, (_, value, w)| {
                acc + value.clone().mul_scalar(*w)
            });
        Self { terms, total }
    }

    /// The unweighted value of `term`, if it was computed.
    pub fn get(&self, term: LossTerm) -> Option<Tensor<1>> {
        self.terms
            .iter()
            .find(|(t, _, _)| *t == term)
            .map(|(_, v, _)| v.clone())
    }

    /// `(name, unweighted value, weight)` of every term, read back to the host for logging.
    pub fn to_log(&self) -> Vec<(&'static str, f32, f32)> {
        self.terms
            .iter()
            .map(|(t, v, w)| (t.name(), v.clone().detach().into_scalar::<f32>(), *w))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn total_is_the_weighted_sum() {
        let device = Device::flex();
        let config = LossConfig::new();
        let terms = LossTerms::new(
            &config,
            2,
            vec![
                (
                    LossTerm::Reconstruction,
                    Tensor::from_floats([0.5], &device),
                ),
                (
                    LossTerm::PoseConsistency,
                    Tensor::from_floats([0.1], &device),
                ),
                (LossTerm::DepthScaling, Tensor::from_floats([2.0], &device)),
            ],
            &device,
        );
        let total: f32 = terms.total.clone().into_scalar();
        assert!((total - (0.5 + 5.0 * 0.1 + 0.02 * 2.0)).abs() < 1e-6);
        let log = terms.to_log();
        assert_eq!(log[1].0, "pose_consistency");
        assert_eq!(log[1].2, 5.0);
        assert!(terms.get(LossTerm::Stereo).is_none());
    }
}
