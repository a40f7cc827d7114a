//! `monoscale demo --ablation`: stage 3 from the same start with each choice of scale loss
//! (DS + TS, DS only, TS only, the naive camera-height loss L_cam, none), scored on the test
//! sequence: the paper's Table II.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context as _;
use burn::tensor::Device;
use monoscale_learn::infer::RunModel;
use monoscale_learn::train::ScaleLosses;
use serde::Serialize;

use super::UnscaledRuns;
use super::plan::DemoPlan;
use super::report::{Check, exact_depth_scores};
use super::stages::train_scaled;
use crate::eval_run::{ALL_FRAMES, RunEvaluation, ScoringData, evaluate_model};

/// The `--scale-losses` values of the ablation, in the order of the table. The first is the
/// paper's (the demo's scaled model).
const CHOICES: [&str; 5] = ["ds,ts", "ds", "ts", "cam", "none"];

/// One row of the ablation.
#[derive(Debug, Clone, Serialize)]
pub struct AblationRow {
    /// The scale losses of stage 3.
    pub scale_losses: String,
    /// Mean plane-fit scale factor on the test frames.
    pub scale_mean: Option<f64>,
    /// Its standard deviation.
    pub scale_std: Option<f64>,
    /// Depth abs_rel with no scaling.
    pub abs_rel: f64,
    /// Mean median(exact) / median(predicted).
    pub gt_over_pred_median: f64,
}

impl AblationRow {
    fn new(scale_losses: &str, e: &RunEvaluation) -> anyhow::Result<Self> {
        let (none, _, gt_over_pred_median) = exact_depth_scores(e)?;
        Ok(Self {
            scale_losses: scale_losses.into(),
            scale_mean: e.scale_mean,
            scale_std: e.scale_std,
            abs_rel: none.metrics.abs_rel,
            gt_over_pred_median,
        })
    }

    /// How far the scale factor is from 1 (infinite when there is none).
    fn offset(&self) -> f64 {
        self.scale_mean.map_or(f64::INFINITY, |s| (s - 1.0).abs())
    }
}

/// Trains (or continues) the four other stage-3 runs under `OUT/ablation` and scores all
/// five; `paper` is the demo's own scaled run and its score.
pub fn run(
    plan: &DemoPlan,
    out: &Path,
    world: &ScoringData,
    unscaled: &UnscaledRuns,
    paper: (&Path, &RunEvaluation),
    (device, train_device): (&Device, &Device),
) -> anyhow::Result<Vec<AblationRow>> {
    let mut rows = vec![AblationRow::new(CHOICES[0], paper.1)?];
    for choice in &CHOICES[1..] {
        let run = out.join("ablation").join(choice.replace(',', "-"));
        eprintln!("ablation: stage 3 with --scale-losses {choice}");
        train_scaled(
            plan,
            &run,
            world.path(),
            unscaled,
            ScaleLosses::parse(choice)?,
            train_device,
        )?;
        let model = RunModel::load(&run, device)?;
        let e = evaluate_model(&model, &run, world, None, ALL_FRAMES)
            .with_context(|| format!("scoring the ablation run {}", run.display()))?;
        rows.push(AblationRow::new(choice, &e)?);
    }
    Ok(rows)
}

/// The rows as a markdown table.
pub fn table(rows: &[AblationRow]) -> String {
    let mut t = String::from(
        "| scale losses | scale factor, mean ± std | depth abs_rel, no scaling | median(exact) / median(predicted) |\n|---|---|---|---|\n",
    );
    for r in rows {
        let scale = match (r.scale_mean, r.scale_std) {
            (Some(m), Some(s)) => format!("{m:.3} ± {s:.3}"),
            _ => "n/a".into(),
        };
        let _ = writeln!(
            t,
            "| {} | {scale} | {:.3} | {:.3} |",
            r.scale_losses, r.abs_rel, r.gt_over_pred_median
        );
    }
    t
}

/// Table II's ordering: DS + TS closest to 1, DS only and TS only next, no scale loss
/// furthest.
pub fn ordering_check(rows: &[AblationRow]) -> Check {
    let offset = |name: &str| {
        rows.iter()
            .find(|r| r.scale_losses == name)
            .map_or(f64::INFINITY, AblationRow::offset)
    };
    let (both, ds, ts, none) = (offset("ds,ts"), offset("ds"), offset("ts"), offset("none"));
    Check {
        claim: "ablation: |s − 1| smallest with DS+TS, then DS only and TS only, largest with none"
            .into(),
        measured: format!("DS+TS {both:.3}, DS {ds:.3}, TS {ts:.3}, none {none:.3}"),
        pass: [both, ds, ts, none]
            .iter()
            .all(|o| o.is_finite())
            .then(|| both <= ds.min(ts) && ds.max(ts) <= none),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(name: &str, scale: Option<f64>) -> AblationRow {
        AblationRow {
            scale_losses: name.into(),
            scale_mean: scale,
            scale_std: scale.map(|_| 0.01),
            abs_rel: 0.2,
            gt_over_pred_median: 1.0,
        }
    }

    #[test]
    fn the_ordering_check_follows_table_two_and_needs_every_factor() {
        let rows = |none| {
            vec![
                row("ds,ts", Some(1.01)),
                row("ds", Some(1.2)),
                row("ts", Some(0.7)),
                row("cam", Some(1.5)),
                row("none", none),
            ]
        };
        assert_eq!(ordering_check(&rows(Some(3.0))).pass, Some(true));
        assert_eq!(ordering_check(&rows(Some(1.1))).pass, Some(false));
        assert_eq!(ordering_check(&rows(None)).pass, None);
    }
}
