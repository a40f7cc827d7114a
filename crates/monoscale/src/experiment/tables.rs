//! The paper's Tables I–V arranged from evaluations: each cell is a field of a
//! [`RunEvaluation`] (or of an outside trajectory's odometry report), nothing is recomputed.

use std::path::Path;

use monoscale_eval::{DepthReport, OdometryReport, ResultTable, TableColumn};
use monoscale_learn::infer::RunModel;
use monoscale_learn::train::{ScaleLosses, Stage};

use super::{Experiment, ScoredRun};
use crate::eval_run::RunEvaluation;

/// Column names shared by the tables (and by tests that read cells back).
pub const S_MEAN: &str = "s mean";
/// The scale factor's standard deviation over frames.
pub const S_STD: &str = "s std";
/// Depth abs_rel with no scaling.
pub const ABS_REL_NONE: &str = "abs_rel (no scaling)";
/// Mean over frames of median(exact) / median(predicted).
pub const GT_OVER_PRED: &str = "median(exact)/median(pred)";
/// Depth abs_rel after per-frame median scaling.
pub const ABS_REL_MEDIAN: &str = "abs_rel (median-scaled)";
/// Segment translation error with no alignment.
pub const T_ERR: &str = "t_err (%)";
/// Segment rotation error with no alignment.
pub const R_ERR: &str = "r_err (°/100 m)";

/// Picks one depth report out of an evaluation.
type DepthOf = fn(&RunEvaluation) -> Option<&DepthReport>;
/// Picks one odometry report out of an evaluation.
type OdometryOf = fn(&RunEvaluation) -> Option<&OdometryReport>;

/// The depth scalings of Table III, in row order, with the evaluation's report for each.
const DEPTH_SCALINGS: [(&str, DepthOf); 5] = [
    ("no scaling", |e| e.depth_none.as_ref()),
    ("camera height", |e| e.depth_camera_height.as_ref()),
    ("DNet", |e| e.depth_dnet.as_ref()),
    ("RANSAC plane", |e| e.depth_ransac.as_ref()),
    ("median", |e| e.depth_median.as_ref()),
];

/// The odometry variants of Table IV, in row order: a suffix for the row label and the report.
const VO_VARIANTS: [(&str, OdometryOf); 4] = [
    ("", |e| e.odometry.as_ref().map(|o| &o.unaligned)),
    (", GT orientation", |e| {
        e.odometry.as_ref().map(|o| &o.gt_orientation)
    }),
    (", DNet-rescaled", |e| {
        e.odometry.as_ref().and_then(|o| o.dnet_rescaled.as_ref())
    }),
    (", scale-aligned", |e| {
        e.odometry.as_ref().map(|o| &o.scale_aligned)
    }),
];

/// An outside trajectory's odometry on one sequence (a Table IV row).
pub struct ExternalScore {
    /// The row label.
    pub label: String,
    /// The sequence.
    pub sequence: u32,
    /// Its scores after the scale alignment.
    pub report: OdometryReport,
}

/// The label of a run given without one: in the ablation a stage-3 run's scale losses
/// (`DS+TS`, `DS`, `TS`, `L_cam`, `none`), otherwise the run folder's name.
pub fn default_label(experiment: Experiment, model: &RunModel, path: &Path) -> String {
    if experiment == Experiment::Ablation && model.info.stage == Stage::Scaled {
        return scale_losses_label(model.info.scale_losses);
    }
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into(),
    )
}

/// `DS+TS`, `DS`, `TS`, `L_cam` (and their combinations) or `none`.
fn scale_losses_label(losses: ScaleLosses) -> String {
    let parts: Vec<&str> = [
        (losses.depth_scaling, "DS"),
        (losses.translation_scaling, "TS"),
        (losses.camera_height, "L_cam"),
        (losses.pose_supervision, "pose supervision"),
        (losses.stereo, "stereo"),
    ]
    .into_iter()
    .filter_map(|(on, name)| on.then_some(name))
    .collect();
    match parts.as_slice() {
        [] => "none".into(),
        _ => parts.join("+"),
    }
}

/// Builds the table of `experiment` from the scored runs (and, for `vo`, outside
/// trajectories, all scored over segments of `segments_m`); `protocol` says how the numbers
/// were measured.
pub fn make(
    experiment: Experiment,
    runs: &[ScoredRun],
    sequences: &[u32],
    externals: &[ExternalScore],
    segments_m: &[f64],
    protocol: &str,
) -> anyhow::Result<ResultTable> {
    Ok(match experiment {
        Experiment::ScaleFactor => scale_factor(runs, sequences, protocol)?,
        Experiment::Ablation => summary(
            "Table II: scale-loss ablation",
            runs,
            sequences[0],
            false,
            protocol,
        )?,
        Experiment::Depth => depth(runs, sequences[0], protocol)?,
        Experiment::Vo => vo(runs, sequences, externals, segments_m, protocol)?,
        Experiment::Retrain => summary(
            "Table V: before and after online retraining",
            runs,
            sequences[0],
            true,
            protocol,
        )?,
    })
}

/// `20..160` for the lengths 20, 40, .., 160.
fn segments_text(segments_m: &[f64]) -> String {
    match (segments_m.first(), segments_m.last()) {
        (Some(first), Some(last)) => format!("{first}..{last}"),
        _ => "no".into(),
    }
}

/// The evaluation of `run` on `sequence` (every run was scored on every chosen sequence).
fn on(run: &ScoredRun, sequence: u32) -> anyhow::Result<&RunEvaluation> {
    run.by_sequence
        .get(&sequence)
        .ok_or_else(|| anyhow::anyhow!("{} was not scored on sequence {sequence:02}", run.label))
}

/// The columns `NN <name>` of each sequence, in sequence order.
fn per_sequence_columns(sequences: &[u32], names: [(&str, usize); 2]) -> Vec<TableColumn> {
    sequences
        .iter()
        .flat_map(|s| {
            names.map(|(name, decimals)| TableColumn::new(format!("{s:02} {name}"), decimals))
        })
        .collect()
}

/// Table I: the scale factor's mean and std per sequence, a row per run.
fn scale_factor(
    runs: &[ScoredRun],
    sequences: &[u32],
    protocol: &str,
) -> anyhow::Result<ResultTable> {
    let columns = per_sequence_columns(sequences, [(S_MEAN, 3), (S_STD, 3)]);
    let mut table = ResultTable::new(
        "Table I: plane-fit scale factor s = h_known / ĥ per sequence",
        format!("{protocol} s = 1 is metric."),
        columns,
    );
    for run in runs {
        let mut values = Vec::new();
        for &s in sequences {
            let e = on(run, s)?;
            values.extend([e.scale_mean, e.scale_std]);
        }
        table.push_row(&run.label, values)?;
    }
    Ok(table)
}

/// Tables II and V: a row per run with its scale factor and unscaled depth error (and, with
/// `odometry`, its unaligned segment errors).
fn summary(
    title: &str,
    runs: &[ScoredRun],
    sequence: u32,
    odometry: bool,
    protocol: &str,
) -> anyhow::Result<ResultTable> {
    let mut columns = vec![
        TableColumn::new(S_MEAN, 3),
        TableColumn::new(S_STD, 3),
        TableColumn::new(ABS_REL_NONE, 3),
        TableColumn::new(GT_OVER_PRED, 3),
        TableColumn::new(ABS_REL_MEDIAN, 3),
    ];
    if odometry {
        columns.extend([TableColumn::new(T_ERR, 2), TableColumn::new(R_ERR, 2)]);
    }
    let mut table = ResultTable::new(title, protocol, columns);
    for run in runs {
        let e = on(run, sequence)?;
        let mut values = vec![
            e.scale_mean,
            e.scale_std,
            e.depth_none.as_ref().map(|d| d.metrics.abs_rel),
            e.gt_over_pred_median,
            e.depth_median.as_ref().map(|d| d.metrics.abs_rel),
        ];
        if odometry {
            let vo = e.odometry.as_ref().map(|o| &o.unaligned);
            values.extend([
                vo.and_then(|r| r.trans_err_pct),
                vo.and_then(|r| r.rot_err_deg_per_100m),
            ]);
        }
        table.push_row(&run.label, values)?;
    }
    Ok(table)
}

/// Table III: the seven depth metrics and the frame count, a row per run and scaling (empty where the run cannot scale that way: no plane net, or no ground found).
fn depth(runs: &[ScoredRun], sequence: u32, protocol: &str) -> anyhow::Result<ResultTable> {
    let columns = [
        ("abs_rel", 3),
        ("sq_rel (m)", 3),
        ("rmse (m)", 3),
        ("rmse_log", 3),
        ("a1", 3),
        ("a2", 3),
        ("a3", 3),
        ("frames", 0),
    ]
    .into_iter()
    .map(|(name, decimals)| TableColumn::new(name, decimals))
    .collect();
    let mut table = ResultTable::new(
        "Table III: depth with each scaling",
        format!(
            "{protocol} Depth capped at the world's range, no crop; DNet and RANSAC over the \
             frames where they found ground."
        ),
        columns,
    );
    for run in runs {
        let e = on(run, sequence)?;
        for (scaling, report) in DEPTH_SCALINGS {
            let values = match report(e) {
                Some(r) => {
                    let m = &r.metrics;
                    [m.abs_rel, m.sq_rel, m.rmse, m.rmse_log, m.a1, m.a2, m.a3]
                        .into_iter()
                        .map(Some)
                        .chain([Some(r.images as f64)])
                        .collect()
                }
                None => vec![None; 8],
            };
            table.push_row(format!("{}, {scaling}", run.label), values)?;
        }
    }
    Ok(table)
}

/// Table IV: segment errors per sequence, four rows per run (as predicted, with the exact
/// orientation, DNet-rescaled, scale-aligned) and one per outside trajectory.
fn vo(
    runs: &[ScoredRun],
    sequences: &[u32],
    externals: &[ExternalScore],
    segments_m: &[f64],
    protocol: &str,
) -> anyhow::Result<ResultTable> {
    let columns = per_sequence_columns(sequences, [(T_ERR, 2), (R_ERR, 2)]);
    let mut table = ResultTable::new(
        "Table IV: visual odometry",
        format!(
            "{protocol} KITTI segment protocol over {} m segments; no alignment unless the row \
             says scale-aligned; outside trajectories scale-aligned.",
            segments_text(segments_m)
        ),
        columns,
    );
    let cells = |report: Option<&OdometryReport>| {
        [
            report.and_then(|r| r.trans_err_pct),
            report.and_then(|r| r.rot_err_deg_per_100m),
        ]
    };
    for run in runs {
        for (suffix, report) in VO_VARIANTS {
            let mut values = Vec::new();
            for &s in sequences {
                values.extend(cells(report(on(run, s)?)));
            }
            table.push_row(format!("{}{suffix}", run.label), values)?;
        }
    }
    let mut labels: Vec<&str> = Vec::new();
    for e in externals {
        if !labels.contains(&e.label.as_str()) {
            labels.push(&e.label);
        }
    }
    for label in labels {
        let mut values = Vec::new();
        for &s in sequences {
            let found = externals
                .iter()
                .find(|e| e.label == label && e.sequence == s);
            values.extend(cells(found.map(|e| &e.report)));
        }
        table.push_row(format!("{label}, scale-aligned"), values)?;
    }
    Ok(table)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_losses_read_as_the_paper_names_them() {
        assert_eq!(scale_losses_label(ScaleLosses::PAPER), "DS+TS");
        assert_eq!(scale_losses_label(ScaleLosses::NONE), "none");
        let cam = ScaleLosses::parse("cam").unwrap();
        assert_eq!(scale_losses_label(cam), "L_cam");
        let ds = ScaleLosses::parse("ds").unwrap();
        assert_eq!(scale_losses_label(ds), "DS");
    }
}
