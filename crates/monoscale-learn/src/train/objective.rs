//! The training objectives of the three stages, each a function from nets and a batch to the
//! named loss terms (docs/architecture.md, "A training step"):
//! - [`depth_pose_objective`]: the base loss of stage 1 (photometric reconstruction through
//!   the warp with per-pixel minimum and auto-masking, inverse reconstruction, edge-aware
//!   smoothness, depth and pose consistency), plus, in stage 3, the scale terms against the
//!   frozen plane net's ground-plane fit with each sample's own known camera height;
//! - [`plane_objective`]: stage 2, the plane net against planes fitted to the frozen depth in
//!   the fixed lower-centre region.

use burn::tensor::Tensor;
use serde::{Deserialize, Serialize};

use super::{TrainBatch, TrainError};
use crate::geometry::{Reprojection, reproject, sample, se3_exp, translation_of};
use crate::losses::{
    LossConfig, LossTerm, LossTerms, auto_mask, auto_masked_reconstruction, camera_height_loss,
    coarse_reconstruction, colour_excess, consistency_weight, depth_difference, depth_scaling_loss,
    edge_aware_smoothness, masked_mean, photometric_error, plane_consistency, plane_region_prior,
    plane_regulariser, pose_consistency, pose_supervision, stereo_consistency,
    translation_scaling_loss,
};
use crate::nets::{DepthNet, EgomotionNet, PlaneNet};
use crate::scale::{GroundPlane, fit_ground_plane};

/// Which scale-recovery terms stage 3 adds (the paper's Table II ablation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ScaleLosses {
    /// The depth-scaling loss `L_DS`.
    pub depth_scaling: bool,
    /// The translation-scaling loss `L_TS`.
    pub translation_scaling: bool,
    /// The naive camera-height loss `L_cam`.
    pub camera_height: bool,
    /// Supervision of the translation by ground-truth poses (`--scale-source
    /// pose-supervision`, the paper's comparison), instead of the camera height.
    #[serde(default)]
    pub pose_supervision: bool,
    /// Stereo consistency with the target's rectified partner camera (`--scale-source
    /// stereo`, the paper's other comparison), instead of the camera height.
    #[serde(default)]
    pub stereo: bool,
}

impl ScaleLosses {
    /// None: stage 1's base loss alone.
    pub const NONE: Self = Self {
        depth_scaling: false,
        translation_scaling: false,
        camera_height: false,
        pose_supervision: false,
        stereo: false,
    };
    /// The paper's method: `L_DS` and `L_TS`.
    pub const PAPER: Self = Self {
        depth_scaling: true,
        translation_scaling: true,
        camera_height: false,
        pose_supervision: false,
        stereo: false,
    };
    /// The scale from ground-truth poses: the pose-supervision term alone.
    pub const POSE_SUPERVISION: Self = Self {
        depth_scaling: false,
        translation_scaling: false,
        camera_height: false,
        pose_supervision: true,
        stereo: false,
    };
    /// The scale from a stereo rig's known baseline: the stereo-consistency term alone.
    pub const STEREO: Self = Self {
        depth_scaling: false,
        translation_scaling: false,
        camera_height: false,
        pose_supervision: false,
        stereo: true,
    };

    /// Parses `ds,ts`, `ds`, `ts`, `cam`, `none` (and any comma list of `ds`, `ts`, `cam`).
    pub fn parse(text: &str) -> Result<Self, TrainError> {
        let mut out = Self::NONE;
        if text.trim() == "none" {
            return Ok(out);
        }
        for part in text.split(',').map(str::trim) {
            match part {
                "ds" => out.depth_scaling = true,
                "ts" => out.translation_scaling = true,
                "cam" => out.camera_height = true,
                _ => {
                    return Err(TrainError::BadValue {
                        what: "--scale-losses",
                        value: text.to_string(),
                        expected: "ds,ts | ds | ts | cam | none",
                    });
                }
            }
        }
        Ok(out)
    }

    /// Whether a camera-height term is on (then a plane net is needed).
    pub fn needs_plane(self) -> bool {
        self.depth_scaling || self.translation_scaling || self.camera_height
    }
}

/// What a depth-pose step computed: the loss terms and, when a plane net took part, the
/// plane fit on the target depth.
#[derive(Debug, Clone)]
pub struct DepthPoseLosses {
    /// The weighted terms and their total.
    pub terms: LossTerms,
    /// The ground plane fitted to the target depth with the frozen plane net's mask.
    pub plane: Option<GroundPlane>,
}

/// The phases of a depth-pose step, in the order [`depth_pose_objective_timed`] ends them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepPhase {
    /// Depth on the three frames and egomotion on the four pairs.
    Nets,
    /// SE(3) exponential, reprojection, sampling and the base loss terms.
    WarpLosses,
    /// The frozen plane net's mask.
    PlaneNet,
    /// The weighted least-squares plane fit.
    PlaneFit,
    /// The scale terms and the weighted total.
    ScaleLosses,
}

/// Told when each phase of [`depth_pose_objective_timed`] ends. The objective first reads a
/// value of each of the phase's results back, so on an eagerly executing backend (the CPU)
/// the time between two calls is that phase's; this costs a few device reads per step.
pub trait PhaseClock {
    /// `phase` has just finished.
    fn phase_done(&mut self, phase: StepPhase);
}

/// The stage-1/3 objective. `plane` (frozen, on any device; its mask is detached) is needed
/// when `scale` has a term; it is also used for the logged scale factor when given.
///
/// Depth runs on the three frames of each sample (target, previous, next) in one batch, and
/// egomotion on four pairs: (target, previous) and (target, next) for `T_source_target`, and
/// the inverse pairs for `T_target_source`.
pub fn depth_pose_objective(
    depth: &DepthNet,
    egomotion: &EgomotionNet,
    plane: Option<&PlaneNet>,
    batch: &TrainBatch,
    loss: &LossConfig,
    scale: ScaleLosses,
    epoch: usize,
) -> Result<DepthPoseLosses, TrainError> {
    depth_pose_objective_timed(depth, egomotion, plane, batch, loss, scale, epoch, None)
}

/// [`depth_pose_objective`] with a [`PhaseClock`] told the end of each phase (for
/// `monoscale bench train`'s split of a step).
#[allow(clippy::too_many_arguments)]
pub fn depth_pose_objective_timed(
    depth: &DepthNet,
    egomotion: &EgomotionNet,
    plane: Option<&PlaneNet>,
    batch: &TrainBatch,
    loss: &LossConfig,
    scale: ScaleLosses,
    epoch: usize,
    mut clock: Option<&mut dyn PhaseClock>,
) -> Result<DepthPoseLosses, TrainError> {
    // Without a clock no phase result is reduced or read back.
    let timing = clock.is_some();
    let mut phase_done = |phase: StepPhase, results: &[Tensor<1>]| {
        if let Some(clock) = clock.as_deref_mut() {
            for r in results {
                let _: f32 = r.clone().detach().sum().into_scalar();
            }
            clock.phase_done(phase);
        }
    };
    let b = batch.len;
    let device = batch.targets.device();
    let (flows, inverse_flows) = match (&batch.flows, &batch.inverse_flows) {
        (Some(f), Some(i)) => (f.clone(), i.clone()),
        _ => {
            return Err(TrainError::BadValue {
                what: "batch flows",
                value: "missing".into(),
                expected: "forward and inverse flows (FlowMode::ForwardAndInverse)",
            });
        }
    };
    // Depth of target, previous and next in one pass.
    let [t_in, s0_in, s1_in] = [
        batch.target_inputs.clone(),
        batch.source_inputs[0].clone(),
        batch.source_inputs[1].clone(),
    ];
    let out = depth.forward(Tensor::cat(
        vec![t_in.clone(), s0_in.clone(), s1_in.clone()],
        0,
    ))?;
    let depth_of = |i: usize| out.depth_m.clone().narrow(0, i * b, b); // [B, 1, H, W]
    let (depth_t, depth_s) = (depth_of(0), [depth_of(1), depth_of(2)]);
    // Poses: T_s0_t, T_s1_t, T_t_s0, T_t_s1.
    let pose = egomotion.forward(
        Tensor::cat(
            vec![t_in.clone(), t_in.clone(), s0_in.clone(), s1_in.clone()],
            0,
        ),
        Tensor::cat(vec![s0_in, s1_in, t_in.clone(), t_in.clone()], 0),
        Tensor::cat(
            vec![
                flows[0].clone(),
                flows[1].clone(),
                inverse_flows[0].clone(),
                inverse_flows[1].clone(),
            ],
            0,
        ),
    )?; // [4B, 6]
    if timing {
        phase_done(
            StepPhase::Nets,
            &[out.depth_m.clone().sum(), pose.clone().sum()],
        );
    }
    let transforms = se3_exp(pose); // [4B, 4, 4]
    let transform = |i: usize| transforms.clone().narrow(0, i * b, b); // [B, 4, 4]
    let forward = [transform(0), transform(1)];
    let inverse = [transform(2), transform(3)];
    let (k, inv_k) = (batch.k.clone(), batch.inv_k.clone());
    let ssim = loss.ssim_weight;

    // Forward reconstruction: each source warped into the target; the per-pixel minimum over
    // sources, auto-masked against the unwarped sources.
    let reprojections: Vec<Reprojection> = (0..2)
        .map(|i| {
            reproject(
                depth_t.clone(),
                forward[i].clone(),
                k.clone(),
                inv_k.clone(),
            )
        })
        .collect();
    // Each target pixel's point carried into each source against the source's own depth
    // sampled there: the depth-consistency term below, and the photometric errors' weights
    // when `depth_weighted_reconstruction` is on.
    let differences: Vec<Tensor<4>> = (0..2)
        .map(|i| {
            let r = &reprojections[i];
            depth_difference(r.depth_in_source_m.clone(), sample(depth_s[i].clone(), r))
        })
        .collect();
    let errors: Vec<Tensor<4>> = (0..2)
        .map(|i| {
            let warped = sample(batch.sources[i].clone(), &reprojections[i]);
            let error = photometric_error(batch.targets.clone(), warped, ssim);
            depth_weighted(error, || differences[i].clone(), loss)
        })
        .collect();
    let valid: Vec<Tensor<4>> = reprojections.iter().map(|r| r.valid.clone()).collect();
    let reconstruction =
        auto_masked_reconstruction(errors, valid, &batch.targets, &batch.sources, ssim);

    // Inverse reconstruction: the target warped into each source with the inverse pose.
    let inverse_reconstruction = mean_of((0..2).map(|i| {
        let r = reproject(
            depth_s[i].clone(),
            inverse[i].clone(),
            k.clone(),
            inv_k.clone(),
        );
        let warped = sample(batch.targets.clone(), &r);
        let error = photometric_error(batch.sources[i].clone(), warped, ssim);
        let error = depth_weighted(
            error,
            || depth_difference(r.depth_in_source_m.clone(), sample(depth_t.clone(), &r)),
            loss,
        );
        let identity = photometric_error(batch.sources[i].clone(), batch.targets.clone(), ssim);
        let keep = auto_mask(error.clone(), identity) * r.valid;
        masked_mean(error, keep)
    }));

    // Smoothness of all three disparity maps against their own images.
    let images = Tensor::cat(
        vec![
            batch.targets.clone(),
            batch.sources[0].clone(),
            batch.sources[1].clone(),
        ],
        0,
    );
    let smoothness = edge_aware_smoothness(out.disparity.clone(), images);

    // Depth consistency: the target depth carried into each source against the source depth
    // sampled there; pose consistency: forward and inverse pose compose to the identity.
    let depth_consistency_term = mean_of(
        (0..2).map(|i| masked_mean(differences[i].clone(), reprojections[i].valid.clone())),
    );
    let pose_consistency_term =
        mean_of((0..2).map(|i| pose_consistency(forward[i].clone(), inverse[i].clone())));

    let mut terms = vec![(LossTerm::Reconstruction, reconstruction)];
    if loss.photometric_scales > 1 {
        // The same reconstruction at 1/2 .. 1/2^(n-1) of the resolution, for a larger reach.
        let coarse = coarse_reconstruction(
            out.disparity.clone().narrow(0, 0, b),
            batch.targets.clone(),
            &batch.sources,
            &forward,
            k.clone(),
            inv_k.clone(),
            ssim,
            loss.photometric_scales - 1,
        );
        terms.push((LossTerm::CoarseReconstruction, coarse));
    }
    terms.extend([
        (LossTerm::InverseReconstruction, inverse_reconstruction),
        (LossTerm::Smoothness, smoothness),
        (LossTerm::DepthConsistency, depth_consistency_term),
        (LossTerm::PoseConsistency, pose_consistency_term),
    ]);
    if timing {
        let base: Vec<Tensor<1>> = terms.iter().map(|(_, t)| t.clone()).collect();
        phase_done(StepPhase::WarpLosses, &base);
    }

    let plane_fit = match plane {
        Some(plane_net) => {
            let mask = Tensor::from_inner(plane_net.forward(t_in.inner())?.detach());
            if timing {
                phase_done(StepPhase::PlaneNet, &[mask.clone().sum()]);
            }
            let ground = fit_ground_plane(
                mask,
                depth_t.clone(),
                inv_k.clone(),
                &batch.camera_heights_m,
                loss.plane_fit_cauchy(),
            );
            phase_done(
                StepPhase::PlaneFit,
                &[ground.scale.clone(), ground.height_m.clone()],
            );
            Some(ground)
        }
        None if scale.needs_plane() => {
            return Err(TrainError::BadValue {
                what: "scale losses",
                value: "without a plane net".into(),
                expected: "a plane net for L_DS, L_TS or L_cam",
            });
        }
        None => None,
    };
    if let Some(ground) = &plane_fit {
        if scale.depth_scaling {
            terms.push((
                LossTerm::DepthScaling,
                depth_scaling_loss(depth_t.clone(), ground),
            ));
        }
        if scale.translation_scaling {
            let ts = mean_of(
                forward
                    .iter()
                    .map(|t| translation_scaling_loss(translation_of(t.clone()), ground)),
            );
            terms.push((LossTerm::TranslationScaling, ts));
        }
        if scale.camera_height {
            terms.push((LossTerm::CameraHeight, camera_height_loss(ground)));
        }
    }
    if scale.pose_supervision {
        let truth = batch
            .motions_gt
            .as_ref()
            .ok_or_else(|| TrainError::BadValue {
                what: "pose supervision",
                value: "a batch without ground-truth poses".into(),
                expected: "data with a pose for every frame (e.g. poses/NN.txt)",
            })?;
        let supervision = mean_of(
            forward
                .iter()
                .zip(truth)
                .map(|(predicted, truth)| pose_supervision(predicted.clone(), truth.clone())),
        );
        terms.push((LossTerm::PoseSupervision, supervision));
    }
    if scale.stereo {
        let stereo = batch.stereo.as_ref().ok_or_else(|| TrainError::BadValue {
            what: "stereo",
            value: "a batch without stereo partner images".into(),
            expected: "data with a stereo partner for every frame",
        })?;
        let term = stereo_consistency(
            batch.targets.clone(),
            stereo.images.clone(),
            depth_t,
            k.clone(),
            inv_k.clone(),
            &stereo.offsets_m,
            ssim,
        );
        terms.push((LossTerm::Stereo, term));
    }
    let terms = LossTerms::new(loss, epoch, terms, &device);
    phase_done(StepPhase::ScaleLosses, std::slice::from_ref(&terms.total));
    Ok(DepthPoseLosses {
        terms,
        plane: plane_fit,
    })
}

/// The stage-2 objective: the plane net's mask on the target against a plane fitted (with
/// equal weights) to the frozen depth inside the lower-centre region
/// ([`plane_region_prior`]), `lambda_plane · L_plane + lambda_reg · L_reg`.
pub fn plane_objective(
    depth: &DepthNet,
    plane: &PlaneNet,
    batch: &TrainBatch,
    loss: &LossConfig,
    epoch: usize,
) -> Result<LossTerms, TrainError> {
    let device = batch.targets.device();
    let [b, _, h, w] = batch.targets.dims();
    let depth_m = Tensor::from_inner(
        depth
            .forward(batch.target_inputs.clone().inner())?
            .depth_m
            .detach(),
    ); // [B, 1, H, W], a constant
    let region = plane_region_prior(h, w, &device).expand([b, 1, h, w]);
    // The paper's plain fit: the region is the road by assumption (no robust reweighting).
    let reference = fit_ground_plane(
        region,
        depth_m.clone(),
        batch.inv_k.clone(),
        &batch.camera_heights_m,
        0.0,
    );
    let appearance = match loss.plane_appearance_weight() > 0.0 {
        true => Some(
            colour_excess(batch.targets.clone())
                .map_err(|e| TrainError::unreadable("target images", e))?
                .mul_scalar(loss.plane_appearance_weight()),
        ),
        false => None,
    };
    let mask = plane.forward(batch.target_inputs.clone())?; // [B, 1, H, W]
    let terms = vec![
        (
            LossTerm::PlaneConsistency,
            plane_consistency(
                mask.clone(),
                depth_m,
                batch.inv_k.clone(),
                &reference,
                appearance,
            ),
        ),
        (LossTerm::PlaneRegulariser, plane_regulariser(mask)),
    ];
    Ok(LossTerms::new(loss, epoch, terms, &device))
}

/// The mean of `[1]` tensors (at least one).
fn mean_of(terms: impl Iterator<Item = Tensor<1>>) -> Tensor<1> {
    let terms: Vec<Tensor<1>> = terms.collect();
    let n = terms.len().max(1) as f32;
    Tensor::cat(terms, 0).sum().div_scalar(n)
}

/// `error` times [`consistency_weight`] of the depth difference `difference` makes, when
/// `loss.depth_weighted_reconstruction` asks for it (the difference is only computed then).
fn depth_weighted(
    error: Tensor<4>,
    difference: impl FnOnce() -> Tensor<4>,
    loss: &LossConfig,
) -> Tensor<4> {
    match loss.depth_weighted_reconstruction {
        true => error * consistency_weight(difference()),
        false => error,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_loss_lists_parse() {
        assert_eq!(ScaleLosses::parse("ds,ts").unwrap(), ScaleLosses::PAPER);
        assert_eq!(ScaleLosses::parse("none").unwrap(), ScaleLosses::NONE);
        let cam = ScaleLosses::parse("cam").unwrap();
        assert!(cam.camera_height && !cam.depth_scaling && cam.needs_plane());
        assert!(!ScaleLosses::POSE_SUPERVISION.needs_plane());
        let err = ScaleLosses::parse("ds,xx").unwrap_err().to_string();
        assert!(err.contains("ds,xx") && err.contains("ds,ts"), "{err}");
    }
}
