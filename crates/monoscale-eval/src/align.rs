//! Alignment of the estimate onto the ground truth before scoring (docs/architecture.md,
//! "Evaluation protocols"): none, least-squares scale, 6-DoF or 7-DoF Umeyama on the camera
//! positions of the matched frames.

use monoscale_geom::nalgebra::Point3;
use monoscale_geom::{Sim3, align_scale_only, umeyama};
use serde::Serialize;

use crate::{EvalError, MatchedTrajectories};

/// How the estimate is mapped onto the ground truth before errors are computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Alignment {
    /// Score the (re-based) estimate as it is.
    None,
    /// One least-squares scale on the positions about the first frame (`align_scale_only`).
    Scale,
    /// Rotation and translation (Umeyama, scale fixed at 1).
    #[serde(rename = "6dof")]
    Se3,
    /// Rotation, translation and scale (Umeyama with scale).
    #[serde(rename = "7dof")]
    Sim3,
}

impl Alignment {
    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Scale => "scale",
            Self::Se3 => "6dof",
            Self::Sim3 => "7dof",
        }
    }
}

/// Estimates the alignment on the matched positions and applies it to every estimated pose in
/// place: the camera centre moves as a point (scaled, rotated, translated) and the orientation is
/// rotated, as the KITTI evaluator does. Returns the transform used.
pub fn align_trajectory(
    matched: &mut MatchedTrajectories,
    alignment: Alignment,
) -> Result<Sim3, EvalError> {
    let est: Vec<Point3<f64>> = matched
        .est
        .iter()
        .map(|p| Point3::from(p.translation.vector))
        .collect();
    let gt: Vec<Point3<f64>> = (0..matched.est.len())
        .map(|k| Point3::from(matched.gt_of(k).translation.vector))
        .collect();
    let transform = match alignment {
        Alignment::None => return Ok(Sim3::identity()),
        Alignment::Scale => Sim3::from_scale(align_scale_only(&est, &gt)?),
        Alignment::Se3 => umeyama(&est, &gt, false)?,
        Alignment::Sim3 => umeyama(&est, &gt, true)?,
    };
    for pose in &mut matched.est {
        *pose = transform.transform_pose(pose);
    }
    Ok(transform)
}
