//! Odometry evaluation: matching, alignment, segment errors under the chosen protocol, ATE and
//! RPE, gathered into one [`OdometryReport`] (docs/architecture.md, "Evaluation protocols").

use std::path::Path;

use monoscale_geom::{frames_at_times, read_trajectory};
use serde::Serialize;

use crate::segments::{KITTI_SEGMENT_LENGTHS_M, SegmentError, segment_errors};
use crate::{Alignment, EvalError, MatchedTrajectories, align_trajectory, match_frames};

/// Radians per metre to degrees per 100 m.
const RAD_PER_M_TO_DEG_PER_100M: f64 = 180.0 / std::f64::consts::PI * 100.0;

/// Which segment protocol scores the trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Protocol {
    /// The KITTI devkit: a segment start every 10 frames; the score pools all segments.
    Kitti,
    /// The reference code of the paper: a start at every frame; the score is the mean of the
    /// per-length means.
    Paper,
}

impl Protocol {
    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Kitti => "kitti",
            Self::Paper => "paper",
        }
    }

    /// Frames between two segment starts.
    pub fn start_step(self) -> usize {
        match self {
            Self::Kitti => 10,
            Self::Paper => 1,
        }
    }
}

/// What to compute; [`Default`] is the devkit protocol without alignment.
#[derive(Debug, Clone, PartialEq)]
pub struct OdometryOptions {
    /// The segment protocol.
    pub protocol: Protocol,
    /// How the estimate is aligned onto the ground truth first.
    pub alignment: Alignment,
    /// Segment lengths, metres (positive).
    pub segment_lengths_m: Vec<f64>,
}

impl Default for OdometryOptions {
    fn default() -> Self {
        Self {
            protocol: Protocol::Kitti,
            alignment: Alignment::None,
            segment_lengths_m: KITTI_SEGMENT_LENGTHS_M.to_vec(),
        }
    }
}

/// Segment errors of one length.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LengthError {
    /// The segment length, metres.
    pub length_m: f64,
    /// Mean translation error, per cent (`None` without segments of this length).
    pub trans_err_pct: Option<f64>,
    /// Mean rotation error, degrees per 100 m (`None` without segments of this length).
    pub rot_err_deg_per_100m: Option<f64>,
    /// How many segments of this length were scored.
    pub segments: usize,
}

/// The odometry scores; its JSON form is what `monoscale eval odometry --json` prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OdometryReport {
    /// The segment protocol used.
    pub protocol: Protocol,
    /// The alignment used.
    pub align: Alignment,
    /// Translation error, per cent (`None` when no segment fits in the trajectory).
    pub trans_err_pct: Option<f64>,
    /// Rotation error, degrees per 100 m (`None` when no segment fits).
    pub rot_err_deg_per_100m: Option<f64>,
    /// Absolute trajectory error: RMSE of the position differences after alignment, metres.
    pub ate_m: f64,
    /// Mean translation error of consecutive-frame relative poses, metres (`None` without a
    /// pair of consecutive frames).
    pub rpe_trans_m: Option<f64>,
    /// Mean rotation error of consecutive-frame relative poses, degrees.
    pub rpe_rot_deg: Option<f64>,
    /// How many segments were scored.
    pub segments: usize,
    /// How many estimated frames were matched to the ground truth.
    pub frames: usize,
    /// The scale of the alignment (1 for `none` and `6dof`).
    pub alignment_scale: f64,
    /// The breakdown per segment length.
    pub per_length: Vec<LengthError>,
}

/// A report together with what it was computed from (for plots and further analysis).
#[derive(Debug, Clone)]
pub struct OdometryEvaluation {
    /// The scores.
    pub report: OdometryReport,
    /// The re-based ground truth and the re-based, aligned estimate.
    pub matched: MatchedTrajectories,
    /// Every scored segment.
    pub segments: Vec<SegmentError>,
}

/// Reads the ground truth and the estimate (each a KITTI or a TUM file, see
/// [`read_trajectory`]), gives a TUM estimate the frames its timestamps fall on (the ground
/// truth's own timestamps when it is a TUM file, else `frame_times_s`, such as a KITTI
/// sequence's `times.txt`), matches frames (see [`match_frames`]) and evaluates.
pub fn evaluate_odometry_files(
    gt_path: &Path,
    est_path: &Path,
    frame_times_s: Option<&[f64]>,
    options: &OdometryOptions,
) -> Result<OdometryEvaluation, EvalError> {
    let gt = read_trajectory(gt_path)?;
    let mut est = read_trajectory(est_path)?;
    if let (Some(times), None) = (&est.timestamps_s, &est.frame_indices) {
        let frame_times = gt
            .timestamps_s
            .as_deref()
            .or(frame_times_s)
            .ok_or_else(|| {
                EvalError::Invalid(format!(
                    "{}: a TUM estimate needs the frames' times: a TUM ground truth, or the \
                 sequence's times.txt (--times)",
                    est_path.display()
                ))
            })?;
        let frames = frames_at_times(times, frame_times)
            .map_err(|e| EvalError::Invalid(format!("{}: {e}", est_path.display())))?;
        est.frame_indices = Some(frames);
    }
    let matched = match_frames(&gt, &est, gt_path, est_path)?;
    evaluate_odometry(matched, options)
}

/// Aligns the matched estimate (in place) and computes segment errors, ATE and RPE.
pub fn evaluate_odometry(
    mut matched: MatchedTrajectories,
    options: &OdometryOptions,
) -> Result<OdometryEvaluation, EvalError> {
    if options.segment_lengths_m.is_empty()
        || options
            .segment_lengths_m
            .iter()
            .any(|l| !(l.is_finite() && *l > 0.0))
    {
        return Err(EvalError::Invalid(format!(
            "segment lengths must be positive metres, got {:?}",
            options.segment_lengths_m
        )));
    }
    let transform = align_trajectory(&mut matched, options.alignment)?;
    let segments = segment_errors(
        &matched,
        options.protocol.start_step(),
        &options.segment_lengths_m,
    );
    let per_length: Vec<LengthError> = options
        .segment_lengths_m
        .iter()
        .map(|&length_m| {
            let of_length: Vec<&SegmentError> =
                segments.iter().filter(|s| s.length_m == length_m).collect();
            LengthError {
                length_m,
                trans_err_pct: mean(of_length.iter().map(|s| s.trans_err)).map(|t| t * 100.0),
                rot_err_deg_per_100m: mean(of_length.iter().map(|s| s.rot_err_rad_per_m))
                    .map(|r| r * RAD_PER_M_TO_DEG_PER_100M),
                segments: of_length.len(),
            }
        })
        .collect();
    let (trans_err_pct, rot_err_deg_per_100m) = match options.protocol {
        Protocol::Kitti => (
            mean(segments.iter().map(|s| s.trans_err)).map(|t| t * 100.0),
            mean(segments.iter().map(|s| s.rot_err_rad_per_m))
                .map(|r| r * RAD_PER_M_TO_DEG_PER_100M),
        ),
        Protocol::Paper => (
            mean(per_length.iter().filter_map(|l| l.trans_err_pct)),
            mean(per_length.iter().filter_map(|l| l.rot_err_deg_per_100m)),
        ),
    };
    let (rpe_trans_m, rpe_rot_deg) = relative_pose_error(&matched);
    let report = OdometryReport {
        protocol: options.protocol,
        align: options.alignment,
        trans_err_pct,
        rot_err_deg_per_100m,
        ate_m: absolute_trajectory_error(&matched),
        rpe_trans_m,
        rpe_rot_deg: rpe_rot_deg.map(f64::to_degrees),
        segments: segments.len(),
        frames: matched.frames.len(),
        alignment_scale: transform.scale,
        per_length,
    };
    Ok(OdometryEvaluation {
        report,
        matched,
        segments,
    })
}

/// Absolute trajectory error: `sqrt(mean_k |t_gt(k) - t_est(k)|²)` over matched frames, metres.
pub fn absolute_trajectory_error(matched: &MatchedTrajectories) -> f64 {
    let sum_sq: f64 = matched
        .est
        .iter()
        .enumerate()
        .map(|(k, est)| {
            (matched.gt_of(k).translation.vector - est.translation.vector).norm_squared()
        })
        .sum();
    // match_frames guarantees at least one frame.
    (sum_sq / matched.est.len().max(1) as f64).sqrt()
}

/// Relative pose error over consecutive frames `i, i + 1` that both have an estimate:
/// `E = (T_gt_i⁻¹ T_gt_i+1)⁻¹ (T_est_i⁻¹ T_est_i+1)`; returns the mean `|t(E)|` (metres) and the
/// mean `angle(E)` (radians), `None` without such a pair.
pub fn relative_pose_error(matched: &MatchedTrajectories) -> (Option<f64>, Option<f64>) {
    let pairs = matched
        .frames
        .windows(2)
        .enumerate()
        .filter(|(_, f)| f[1] == f[0] + 1);
    let (trans, rot): (Vec<f64>, Vec<f64>) = pairs
        .map(|(k, _)| {
            let gt_rel = matched.gt_of(k).inverse() * matched.gt_of(k + 1);
            let est_rel = matched.est[k].inverse() * matched.est[k + 1];
            let error = gt_rel.inverse() * est_rel;
            (error.translation.vector.norm(), error.rotation.angle())
        })
        .unzip();
    (mean(trans.into_iter()), mean(rot.into_iter()))
}

/// The arithmetic mean, `None` for no values (never a division by zero).
fn mean(values: impl Iterator<Item = f64>) -> Option<f64> {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    (n > 0).then(|| sum / n as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use monoscale_geom::nalgebra::{Translation3, UnitQuaternion, Vector3};
    use monoscale_geom::{Pose, Trajectory};

    /// A wiggly drive: 1 m per frame forward with a slowly varying yaw and some pitch and height.
    fn drive(n: usize) -> Vec<Pose> {
        let mut pose = Pose::identity();
        (0..n)
            .map(|i| {
                let out = pose;
                let t = i as f64 * 0.05;
                let step = Pose::from_parts(
                    Translation3::new(0.02 * t.sin(), 0.01 * t.cos(), 1.0),
                    UnitQuaternion::from_scaled_axis(Vector3::new(
                        0.002 * t.cos(),
                        0.01 * t.sin(),
                        0.001,
                    )),
                );
                pose *= step;
                out
            })
            .collect()
    }

    fn matched(gt: Vec<Pose>, est: Vec<Pose>) -> MatchedTrajectories {
        let (gt, est) = (Trajectory::from_poses(gt), Trajectory::from_poses(est));
        match_frames(&gt, &est, Path::new("gt"), Path::new("est")).unwrap()
    }

    fn options(protocol: Protocol, alignment: Alignment, lengths: &[f64]) -> OdometryOptions {
        OdometryOptions {
            protocol,
            alignment,
            segment_lengths_m: lengths.to_vec(),
        }
    }

    #[test]
    fn identical_estimate_has_zero_error_under_every_alignment() {
        let gt = drive(1000);
        for alignment in [
            Alignment::None,
            Alignment::Scale,
            Alignment::Se3,
            Alignment::Sim3,
        ] {
            let opts = options(Protocol::Kitti, alignment, &KITTI_SEGMENT_LENGTHS_M);
            let r = evaluate_odometry(matched(gt.clone(), gt.clone()), &opts)
                .unwrap()
                .report;
            assert!(r.segments > 0);
            assert!(r.trans_err_pct.unwrap() < 1e-9, "{alignment:?}: {r:?}");
            assert!(
                r.rot_err_deg_per_100m.unwrap() < 1e-6,
                "{alignment:?}: {r:?}"
            );
            // Umeyama's SVD on a kilometre of positions leaves ~1e-8 m of round-off.
            assert!(
                r.ate_m < 1e-6 && r.rpe_trans_m.unwrap() < 1e-9,
                "{alignment:?}: {r:?}"
            );
            assert_relative_eq!(r.alignment_scale, 1.0, epsilon = 1e-9);
        }
    }

    #[test]
    fn doubled_estimate_is_undone_by_scale_alignment() {
        let gt = drive(600);
        let est: Vec<Pose> = gt
            .iter()
            .map(|p| Pose::from_parts(Translation3::from(p.translation.vector * 2.0), p.rotation))
            .collect();
        let opts = options(Protocol::Paper, Alignment::Scale, &KITTI_SEGMENT_LENGTHS_M);
        let r = evaluate_odometry(matched(gt.clone(), est.clone()), &opts)
            .unwrap()
            .report;
        assert_relative_eq!(r.alignment_scale, 0.5, epsilon = 1e-12);
        assert!(r.trans_err_pct.unwrap() < 1e-9 && r.ate_m < 1e-9, "{r:?}");
        // Without alignment each segment is off by its own chord, a little under its length.
        let opts = options(Protocol::Paper, Alignment::None, &KITTI_SEGMENT_LENGTHS_M);
        let r = evaluate_odometry(matched(gt, est), &opts).unwrap().report;
        let pct = r.trans_err_pct.unwrap();
        assert!((95.0..=100.0).contains(&pct), "{pct}");
    }

    #[test]
    fn constant_yaw_drift_gives_the_derived_rotation_error() {
        // Ground truth: straight along z, 1 m per frame, so dist(k) = k metres. A segment of
        // length L from frame i ends at the first j with j - i > L, i.e. j = i + L + 1: L + 1
        // steps. The estimate turns by delta about y at every step, so over the segment its
        // relative rotation is yaw((L + 1) delta) while the ground truth's is the identity:
        // angle(E) = (L + 1) delta and the rotation error is (L + 1) delta / L rad/m.
        // With 400 frames and L in {100, 200}: the kitti protocol (starts 0, 10, ...) scores
        // starts 0..=290 for L = 100 (30 segments) and 0..=190 for L = 200 (20 segments); the
        // paper protocol (every frame) 299 and 199 segments.
        let delta = 1e-4;
        let n = 400;
        let gt: Vec<Pose> = (0..n)
            .map(|i| {
                Pose::from_parts(
                    Translation3::new(0.0, 0.0, i as f64),
                    UnitQuaternion::identity(),
                )
            })
            .collect();
        let step = Pose::from_parts(
            Translation3::new(0.0, 0.0, 1.0),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.0, delta, 0.0)),
        );
        let est: Vec<Pose> = std::iter::successors(Some(Pose::identity()), |p| Some(p * step))
            .take(n)
            .collect();
        let to_deg_100m = 180.0 / std::f64::consts::PI * 100.0;
        let r100 = 101.0 * delta / 100.0 * to_deg_100m;
        let r200 = 201.0 * delta / 200.0 * to_deg_100m;

        let kitti = options(Protocol::Kitti, Alignment::None, &[100.0, 200.0]);
        let r = evaluate_odometry(matched(gt.clone(), est.clone()), &kitti)
            .unwrap()
            .report;
        assert_eq!(
            (r.per_length[0].segments, r.per_length[1].segments),
            (30, 20)
        );
        assert_relative_eq!(
            r.per_length[0].rot_err_deg_per_100m.unwrap(),
            r100,
            max_relative = 1e-9
        );
        assert_relative_eq!(
            r.per_length[1].rot_err_deg_per_100m.unwrap(),
            r200,
            max_relative = 1e-9
        );
        assert_relative_eq!(
            r.rot_err_deg_per_100m.unwrap(),
            (30.0 * r100 + 20.0 * r200) / 50.0,
            max_relative = 1e-9
        );
        // Consecutive frames: each relative rotation is off by exactly delta.
        assert_relative_eq!(
            r.rpe_rot_deg.unwrap(),
            delta.to_degrees(),
            max_relative = 1e-6
        );

        let paper = options(Protocol::Paper, Alignment::None, &[100.0, 200.0]);
        let r = evaluate_odometry(matched(gt, est), &paper).unwrap().report;
        assert_eq!(
            (r.per_length[0].segments, r.per_length[1].segments),
            (299, 199)
        );
        assert_relative_eq!(
            r.rot_err_deg_per_100m.unwrap(),
            (r100 + r200) / 2.0,
            max_relative = 1e-9
        );
    }

    #[test]
    fn short_trajectory_has_no_segment_score_but_an_ate() {
        let gt = drive(50);
        let opts = OdometryOptions::default();
        let r = evaluate_odometry(matched(gt.clone(), gt), &opts)
            .unwrap()
            .report;
        assert_eq!(r.segments, 0);
        assert_eq!(r.trans_err_pct, None);
        assert_eq!(r.ate_m, 0.0);
    }

    #[test]
    fn bad_segment_lengths_are_rejected() {
        let gt = drive(10);
        let opts = options(Protocol::Kitti, Alignment::None, &[100.0, -1.0]);
        assert!(matches!(
            evaluate_odometry(matched(gt.clone(), gt), &opts),
            Err(EvalError::Invalid(_))
        ));
    }
}
