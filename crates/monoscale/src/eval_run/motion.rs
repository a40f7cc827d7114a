//! Visual odometry of a run's egomotion net alone: consecutive-frame motions composed into a
//! trajectory, scored against the exact poses with no alignment (what a metric model must
//! get right by itself) and after one least-squares scale (what an up-to-scale model can do
//! at best).

use std::path::Path;

use monoscale_data::sample::Sequence;
use monoscale_eval::{
    Alignment, MatchedTrajectories, OdometryOptions, OdometryReport, Protocol, evaluate_odometry,
    match_frames,
};
use monoscale_geom::{Trajectory, read_kitti_poses};
use monoscale_learn::infer::RunModel;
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
/// against the KITTI pose file `gt_path`; `None` when the run has no egomotion net.
pub fn evaluate_motion(
    model: &RunModel,
    seq: &Sequence,
    count: usize,
    gt_path: &Path,
) -> anyhow::Result<Option<MotionEvaluation>> {
    let Some(trajectory) = predict_trajectory(model, seq, count)? else {
        return Ok(None);
    };
    let gt = read_kitti_poses(gt_path)?;
    let matched = match_frames(&gt, &trajectory, gt_path, Path::new("the predicted motion"))?;
    let score = |alignment| -> anyhow::Result<_> {
        let options = OdometryOptions {
            protocol: Protocol::Kitti,
            alignment,
            segment_lengths_m: SEGMENT_LENGTHS_M.to_vec(),
        };
        Ok(evaluate_odometry(matched.clone(), &options)?)
    };
    let unaligned = score(Alignment::None)?;
    let aligned = score(Alignment::Scale)?;
    Ok(Some(MotionEvaluation {
        protocol: Protocol::Kitti,
        segment_lengths_m: SEGMENT_LENGTHS_M.to_vec(),
        unaligned: unaligned.report,
        scale_aligned: aligned.report,
        trajectory,
        matched_unaligned: unaligned.matched,
        matched_scale_aligned: aligned.matched,
    }))
}

/// `T_first_cam` of frames `0..count`, which must be one unbroken drive.
fn predict_trajectory(
    model: &RunModel,
    seq: &Sequence,
    count: usize,
) -> anyhow::Result<Option<Trajectory>> {
    let unbroken = seq.frames[..count]
        .windows(2)
        .all(|w| w[0].segment == w[1].segment);
    if !unbroken {
        anyhow::bail!(
            "sequence {}: frames 0..{count} are not one unbroken drive",
            seq.name
        );
    }
    let positions: Vec<usize> = (0..count).collect();
    let Some(poses) = model.compose_trajectory(seq, &positions)? else {
        return Ok(None);
    };
    let mut trajectory = Trajectory::from_poses(poses);
    trajectory.frame_indices = Some(seq.frames[..count].iter().map(|f| f.index).collect());
    Ok(Some(trajectory))
}
