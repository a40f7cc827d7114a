//! How stage 3 (and every stage) chooses its `best` nets from the validation split: the value
//! epochs are compared by, and stage 3's guard against keeping a collapsed epoch
//! (docs/architecture.md, "Validation and best").

use super::Stage;
use crate::losses::{LossConfig, LossTerm, LossTerms};

/// Stage 3 keeps no epoch as `best` whose validation reconstruction is more than this much
/// above the run's lowest so far: a run that collapses (depth at its maximum everywhere) can
/// score its translation-scaling term, which is in metres and shrinks with the translations,
/// as nearly solved, but its reconstruction gives it away (docs/architecture.md, "Validation
/// and best").
pub(super) const SCALED_RECONSTRUCTION_TOLERANCE: f64 = 0.10;

/// Whether stage 3 may keep an epoch whose validation reconstruction is `reconstruction` as
/// `best`, `lowest` being the run's lowest so far (this epoch's included).
pub(super) fn keeps_reconstruction(reconstruction: Option<f64>, lowest: Option<f64>) -> bool {
    match (reconstruction, lowest) {
        (Some(r), Some(l)) => r <= l * (1.0 + SCALED_RECONSTRUCTION_TOLERANCE),
        _ => true,
    }
}

/// Means over the validation split (`None` without one).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct ValidationScores {
    /// What epochs are compared by ([`validation_value`]).
    pub(super) value: Option<f64>,
    /// The reconstruction term.
    pub(super) reconstruction: Option<f64>,
    /// The plane-fit scale factor, when a plane net takes part.
    pub(super) scale_mean: Option<f64>,
}

/// What validation compares between epochs: the plane loss in stage 2; the reconstruction
/// term in stage 1; in stage 3 the reconstruction term plus the scale terms at their base
/// weights ([`LossConfig::base_weight`]), since stage 3 is there for both and the scale terms
/// grow and start by epoch in training. The scale terms are ones the run trains with, so
/// a `--scale-losses none` run compares by reconstruction alone. `reconstruction` is the
/// reconstruction term of `terms`, read back once by the caller.
pub(super) fn validation_value(
    stage: Stage,
    reconstruction: Option<f32>,
    terms: &LossTerms,
    loss: &LossConfig,
) -> f32 {
    let value = |term: LossTerm| terms.get(term).map(|t| t.into_scalar::<f32>());
    let reconstruction = reconstruction.unwrap_or(f32::NAN);
    match stage {
        Stage::Plane => terms.total.clone().into_scalar(),
        Stage::DepthPose => reconstruction,
        Stage::Scaled => [
            LossTerm::DepthScaling,
            LossTerm::TranslationScaling,
            LossTerm::CameraHeight,
            LossTerm::PoseSupervision,
            LossTerm::Stereo,
        ]
        .into_iter()
        .filter_map(|term| value(term).map(|v| loss.base_weight(term) * v))
        .fold(reconstruction, |sum, v| sum + v),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, Tensor};

    /// The demo's stage-3 epochs (validation reconstruction 0.0788, 0.0790, 0.0821) may all
    /// be kept; a fourth at 0.111, and a collapsed translation-scaling-only run's at twice the
    /// lowest, may not.
    #[test]
    fn stage_three_never_keeps_a_collapsed_epoch() {
        let lowest = Some(0.0788);
        for r in [0.0788, 0.0790, 0.0821] {
            assert!(keeps_reconstruction(Some(r), lowest), "{r}");
        }
        assert!(!keeps_reconstruction(Some(0.111), lowest));
        assert!(!keeps_reconstruction(Some(0.16), lowest));
        assert!(keeps_reconstruction(None, None));
    }

    /// Stage 3 compares epochs by reconstruction plus its scale terms at their base weights;
    /// stage 1 by reconstruction alone; stage 2 by its whole loss.
    #[test]
    fn validation_weighs_what_each_stage_is_for() {
        let device = Device::flex();
        let loss = LossConfig::new();
        let scalar = |v: f32| Tensor::<1>::from_floats([v], &device);
        let epoch = 3; // the translation-scaling weight has grown to 0.6 · 7
        let terms = LossTerms::new(
            &loss,
            epoch,
            vec![
                (LossTerm::Reconstruction, scalar(0.08)),
                (LossTerm::Smoothness, scalar(1.0)),
                (LossTerm::DepthScaling, scalar(0.5)),
                (LossTerm::TranslationScaling, scalar(0.2)),
            ],
            &device,
        );
        let reconstruction = Some(0.08);
        let scaled = validation_value(Stage::Scaled, reconstruction, &terms, &loss);
        assert!(
            (scaled - (0.08 + 0.02 * 0.5 + 0.6 * 0.2)).abs() < 1e-6,
            "{scaled}"
        );
        let depth_pose = validation_value(Stage::DepthPose, reconstruction, &terms, &loss);
        assert!((depth_pose - 0.08).abs() < 1e-7, "{depth_pose}");
        let total: f32 = terms.total.clone().into_scalar();
        assert_eq!(validation_value(Stage::Plane, None, &terms, &loss), total);
    }
}
