//! Visual odometry of a run's egomotion net alone: consecutive-frame motions composed into a
//! trajectory, scored against the exact poses with no alignment (what a metric model must
//! get right by itself) and after one least-squares scale (what an up-to-scale model can do
//! at best); and the paper's Table IV variants: the rotations between frames taken from the
//! truth ("ground-truth orientation"), and each motion rescaled by DNet's test-time factor.

use std::path::Path;

use anyhow::{Context as _, bail};
use monoscale_data::sample::Sequence;
use monoscale_eval::{
    Alignment, MatchedTrajectories, OdometryEvaluation, OdometryOptions, OdometryReport, Protocol,
    evaluate_odometry, match_frames,
};
use monoscale_geom::nalgebra::Translation3;
use monoscale_geom::{Pose, Trajectory, read_kitti_poses};
use monoscale_learn::infer::{RunModel, compose_motions};
use serde::Serialize;

/// Segment lengths for the synthetic world's drives of a few hundred metres: KITTI's
/// 100..800 m divided by 5, so that each length has many segments.
pub const SEGMENT_LENGTHS_M: [f64; 8] = [20.0, 40.0, 60.0, 80.0, 100.0, 120.0, 140.0, 160.0];

/// The odometry of one run on one sequence.
#[derive(Debug, Serialize)]
pub struct MotionEvaluation {
    /// The segment protocol.
    pub protocol: Protocol,
    /// The segment lengths scored, metres.
    pub segment_lengths_m: Vec<f64>,
    /// The composed trajectory as predicted.
    pub unaligned: OdometryReport,
    /// The composed trajectory after the least-squares scale alignment.
    pub scale_aligned: OdometryReport,
    /// Predicted translations with the exact rotation between frames, no alignment: the
    /// translation net's own error (the paper's "GT orientation" rows).
    pub gt_orientation: OdometryReport,
    /// Each motion's translation times the DNet scale factor of its first frame (frames where
    /// DNet found no ground take the sequence's median factor), no alignment: test-time
    /// rescaling of an up-to-scale model. `None` when DNet found ground in no frame.
    pub dnet_rescaled: Option<OdometryReport>,
    /// `T_first_cam` per frame as predicted (KITTI pose-file order).
    #[serde(skip)]
    pub trajectory: Trajectory,
    /// Ground truth and the unaligned estimate, for plots.
    #[serde(skip)]
    pub matched_unaligned: MatchedTrajectories,
    /// Ground truth and the scale-aligned estimate, for plots.
    #[serde(skip)]
    pub matched_scale_aligned: MatchedTrajectories,
}

/// Composes the egomotion net's motion between frames `0..count` of `seq` and scores it
/// against the KITTI pose file `gt_path` over segments of `segments_m`; `dnet_scales` holds
/// DNet's factor of each of those frames. `None` when the run has no egomotion net.
pub fn evaluate_motion(
    model: &RunModel,
    seq: &Sequence,
    count: usize,
    gt_path: &Path,
    dnet_scales: &[Option<f64>],
    segments_m: &[f64],
) -> anyhow::Result<Option<MotionEvaluation>> {
    let frames = unbroken_frames(seq, count)?;
    let positions: Vec<usize> = (0..count).collect();
    let Some(motions) = model.predict_sequence_motion(seq, &positions)? else {
        return Ok(None);
    };
    let gt = read_kitti_poses(gt_path)?;
    let indexed = |poses: Vec<Pose>| {
        let mut trajectory = Trajectory::from_poses(poses);
        trajectory.frame_indices = Some(frames.clone());
        trajectory
    };
    let score = |trajectory: &Trajectory, alignment| {
        score_trajectory(
            &gt,
            gt_path,
            trajectory,
            "the predicted motion",
            alignment,
            segments_m,
        )
    };
    let trajectory = indexed(compose_motions(&motions));
    let unaligned = score(&trajectory, Alignment::None)?;
    let aligned = score(&trajectory, Alignment::Scale)?;
    let exact_rotations = with_exact_rotations(&motions, &gt, &frames, gt_path)?;
    let gt_orientation = score(&indexed(compose_motions(&exact_rotations)), Alignment::None)?;
    let dnet = match dnet_rescaled(&motions, dnet_scales) {
        Some(m) => Some(score(&indexed(compose_motions(&m)), Alignment::None)?.report),
        None => None,
    };
    Ok(Some(MotionEvaluation {
        protocol: Protocol::Kitti,
        segment_lengths_m: segments_m.to_vec(),
        unaligned: unaligned.report,
        scale_aligned: aligned.report,
        gt_orientation: gt_orientation.report,
        dnet_rescaled: dnet,
        trajectory,
        matched_unaligned: unaligned.matched,
        matched_scale_aligned: aligned.matched,
    }))
}

/// Scores `trajectory` (named `name` in errors; rows matched to the truth by their frame
/// indices) against the ground truth `gt` read from `gt_path`, under the KITTI protocol over
/// segments of `segments_m`.
pub fn score_trajectory(
    gt: &Trajectory,
    gt_path: &Path,
    trajectory: &Trajectory,
    name: &str,
    alignment: Alignment,
    segments_m: &[f64],
) -> anyhow::Result<OdometryEvaluation> {
    let matched = match_frames(gt, trajectory, gt_path, Path::new(name))?;
    let options = OdometryOptions {
        protocol: Protocol::Kitti,
        alignment,
        segment_lengths_m: segments_m.to_vec(),
    };
    Ok(evaluate_odometry(matched, &options)?)
}

/// The frame indices of positions `0..count`, which must be one unbroken drive.
fn unbroken_frames(seq: &Sequence, count: usize) -> anyhow::Result<Vec<usize>> {
    let unbroken = seq.frames[..count]
        .windows(2)
        .all(|w| w[0].segment == w[1].segment);
    if !unbroken {
        bail!(
            "sequence {}: frames 0..{count} are not one unbroken drive",
            seq.name
        );
    }
    Ok(seq.frames[..count].iter().map(|f| f.index).collect())
}

/// Each predicted `T_second_first` with its rotation replaced by the exact one between the
/// two frames (`T_world_second⁻¹ · T_world_first` of the ground truth); the predicted
/// translation is kept.
fn with_exact_rotations(
    motions: &[Pose],
    gt: &Trajectory,
    frames: &[usize],
    gt_path: &Path,
) -> anyhow::Result<Vec<Pose>> {
    let pose_of = |frame: usize| {
        gt.poses.get(frame).with_context(|| {
            format!(
                "{}: no pose for frame {frame} ({} rows)",
                gt_path.display(),
                gt.poses.len()
            )
        })
    };
    motions
        .iter()
        .zip(frames.windows(2))
        .map(|(motion, pair)| {
            let exact = pose_of(pair[1])?.inverse() * pose_of(pair[0])?;
            Ok(Pose::from_parts(
                Translation3::from(motion.translation.vector),
                exact.rotation,
            ))
        })
        .collect()
}

/// Each motion's translation times the DNet factor of its first frame; frames without one
/// take the median of those found. `None` when no frame has a factor.
fn dnet_rescaled(motions: &[Pose], scales: &[Option<f64>]) -> Option<Vec<Pose>> {
    let mut found: Vec<f64> = scales
        .iter()
        .flatten()
        .copied()
        .filter(|s| s.is_finite() && *s > 0.0)
        .collect();
    if found.is_empty() {
        return None;
    }
    found.sort_by(f64::total_cmp);
    let median = found[found.len() / 2];
    Some(
        motions
            .iter()
            .enumerate()
            .map(|(k, motion)| {
                let s = scales
                    .get(k)
                    .copied()
                    .flatten()
                    .filter(|s| s.is_finite() && *s > 0.0)
                    .unwrap_or(median);
                Pose::from_parts(
                    Translation3::from(motion.translation.vector * s),
                    motion.rotation,
                )
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use monoscale_geom::nalgebra::{UnitQuaternion, Vector3};

    fn motion(x: f64, yaw: f64) -> Pose {
        Pose::from_parts(
            Translation3::new(x, 0.0, 1.0),
            UnitQuaternion::from_euler_angles(0.0, yaw, 0.0),
        )
    }

    #[test]
    fn dnet_rescaling_scales_translations_and_fills_gaps_with_the_median() {
        let motions = [motion(1.0, 0.1), motion(2.0, 0.0), motion(0.0, 0.2)];
        let scaled = dnet_rescaled(&motions, &[Some(2.0), None, Some(4.0)]).unwrap();
        let expected = [2.0, 4.0, 4.0]; // the median of {2, 4} is the upper one, 4
        for ((s, m), k) in scaled.iter().zip(&motions).zip(expected) {
            assert!((s.translation.vector - m.translation.vector * k).norm() < 1e-12);
            assert!(s.rotation.angle_to(&m.rotation) < 1e-12);
        }
        assert!(dnet_rescaled(&motions, &[None, Some(f64::NAN), Some(-1.0)]).is_none());
    }

    #[test]
    fn exact_rotations_replace_the_predicted_ones_and_keep_the_translation() {
        let world: Vec<Pose> = (0..3)
            .map(|k| {
                Pose::from_parts(
                    Translation3::new(0.0, 0.0, k as f64),
                    UnitQuaternion::from_euler_angles(0.0, 0.3 * k as f64, 0.0),
                )
            })
            .collect();
        let gt = Trajectory::from_poses(world.clone());
        let predicted = [motion(0.5, 0.0), motion(0.5, 0.0)];
        let swapped = with_exact_rotations(&predicted, &gt, &[0, 1, 2], Path::new("gt")).unwrap();
        for (k, s) in swapped.iter().enumerate() {
            let exact = world[k + 1].inverse() * world[k];
            assert!(s.rotation.angle_to(&exact.rotation) < 1e-12);
            assert_eq!(s.translation.vector, Vector3::new(0.5, 0.0, 1.0));
        }
        let missing = with_exact_rotations(&predicted, &gt, &[0, 1, 7], Path::new("gt.txt"));
        assert!(
            missing
                .unwrap_err()
                .to_string()
                .contains("no pose for frame 7")
        );
    }
}
