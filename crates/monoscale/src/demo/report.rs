//! The demo's report: the numbers of both models (`report.json`), the same as tables with
//! the pictures and what they mean (`report.md`), and the checks of the paper's claim against
//! the numbers measured in this run.

use std::fmt::Write as _;
use std::path::Path;

use monoscale_eval::{DepthReport, OdometryReport};
use monoscale_geom::write_atomic;
use serde::Serialize;

use super::ablation::AblationRow;
use super::pictures::Figures;
use super::plan::{DemoPlan, SEQUENCES, SIZE};
use super::stages::{StageRecord, StageSource};
use crate::eval_run::{FactorSources, RunEvaluation, SEGMENT_LENGTHS_M};

/// How close to 1 a metric model's scale factor and depth ratio must be.
const METRIC_TOLERANCE: f64 = 0.05;
/// How far from 1 the unscaled model must be for the comparison to mean something.
const UNSCALED_MIN_OFFSET: f64 = 0.10;
/// The largest abs_rel of the scaled model's depth with no scaling.
const MAX_SCALED_ABS_REL: f64 = 0.25;
/// The smallest plane-mask IoU with the exact road.
const MIN_PLANE_IOU: f64 = 0.8;
/// The scaled model's unaligned VO error may be at most this times the unscaled model's
/// scale-aligned error.
const MAX_VO_RATIO: f64 = 1.5;

/// Depth of one model on the test sequence.
#[derive(Debug, Serialize)]
pub struct DepthSummary {
    /// abs_rel with no scaling: metric depth or not.
    pub abs_rel: f64,
    /// Mean over frames of median(exact) / median(predicted): 1 for metric depth.
    pub gt_over_pred_median: f64,
    /// The depth as predicted.
    pub none: DepthReport,
    /// The depth times each frame's plane-fit scale factor.
    pub camera_height: Option<DepthReport>,
    /// The depth median-scaled per frame (its up-to-scale quality).
    pub median: DepthReport,
    /// The depth rescaled by DNet's test-time rule (a baseline needing no plane net).
    pub dnet: Option<DepthReport>,
    /// The depth rescaled by a RANSAC road plane in the lower-centre region.
    pub ransac: Option<DepthReport>,
}

/// Odometry of one model on the test sequence.
#[derive(Debug, Serialize)]
pub struct VoSummary {
    /// Translation error with no alignment, %.
    pub trans_err_pct: Option<f64>,
    /// Rotation error with no alignment, deg / 100 m.
    pub rot_err_deg_per_100m: Option<f64>,
    /// ATE with no alignment, metres.
    pub ate_m: f64,
    /// Segment lengths, metres.
    pub segment_lengths_m: Vec<f64>,
    /// The trajectory as predicted.
    pub unaligned: OdometryReport,
    /// After one least-squares scale.
    pub scale_aligned: OdometryReport,
}

/// One model's numbers.
#[derive(Debug, Serialize)]
pub struct ModelReport {
    /// Mean plane-fit scale factor `s = h_known / ĥ` over the test frames.
    pub scale_mean: Option<f64>,
    /// Its standard deviation.
    pub scale_std: Option<f64>,
    /// IoU of the plane mask (> 0.5) with the exact road.
    pub plane_iou: Option<f64>,
    /// Where the scale factor's error comes from (the mask or the depth's shape).
    pub factor_sources: Option<FactorSources>,
    /// Depth.
    pub depth: DepthSummary,
    /// Odometry.
    pub vo: Option<VoSummary>,
}

impl ModelReport {
    /// The report of one `eval run` result on the synthetic world (which has exact depth).
    pub fn from_evaluation(e: &RunEvaluation) -> anyhow::Result<Self> {
        let (none, median, gt_over_pred_median) = exact_depth_scores(e)?;
        Ok(Self {
            scale_mean: e.scale_mean,
            scale_std: e.scale_std,
            plane_iou: e.plane_iou,
            factor_sources: e.factor_sources.clone(),
            depth: DepthSummary {
                abs_rel: none.metrics.abs_rel,
                gt_over_pred_median,
                none: none.clone(),
                camera_height: e.depth_camera_height.clone(),
                median: median.clone(),
                dnet: e.depth_dnet.clone(),
                ransac: e.depth_ransac.clone(),
            },
            vo: e.odometry.as_ref().map(|o| VoSummary {
                trans_err_pct: o.unaligned.trans_err_pct,
                rot_err_deg_per_100m: o.unaligned.rot_err_deg_per_100m,
                ate_m: o.unaligned.ate_m,
                segment_lengths_m: o.segment_lengths_m.clone(),
                unaligned: o.unaligned.clone(),
                scale_aligned: o.scale_aligned.clone(),
            }),
        })
    }
}

/// The depth with no scaling, median-scaled, and the median ratio of an evaluation on data
/// with exact depth; an error for data without it.
pub fn exact_depth_scores(e: &RunEvaluation) -> anyhow::Result<(&DepthReport, &DepthReport, f64)> {
    match (&e.depth_none, &e.depth_median, e.gt_over_pred_median) {
        (Some(none), Some(median), Some(ratio)) => Ok((none, median, ratio)),
        _ => anyhow::bail!(
            "{}: sequence {:02} was scored without exact depth",
            e.run.display(),
            e.sequence
        ),
    }
}

/// One claim of the paper checked against this run's numbers.
#[derive(Debug, Serialize)]
pub struct Check {
    /// What is claimed.
    pub claim: String,
    /// What this run measured.
    pub measured: String,
    /// Whether the measurement meets the claim (`None`: not measurable in this run).
    pub pass: Option<bool>,
}

/// Everything the demo measured; written as `report.json`.
#[derive(Debug, Serialize)]
pub struct DemoReport {
    /// `--quick`: a small world and a few iterations; the numbers mean little.
    pub quick: bool,
    /// The world: sequences, frames each, image size.
    pub world: WorldSummary,
    /// Each stage: committed or live, iterations, seconds.
    pub stages: Vec<StageRecord>,
    /// The model of stages 1 and 2 (no scale losses).
    pub unscaled: ModelReport,
    /// The model after stage 3 with the depth- and translation-scaling losses.
    pub scaled: ModelReport,
    /// The claims checked.
    pub checks: Vec<Check>,
    /// Stage 3 with each scale-loss choice (`--ablation`).
    pub ablation: Option<Vec<AblationRow>>,
    /// The pictures.
    pub figures: Figures,
    /// Wall-clock seconds of this invocation.
    pub seconds: f64,
}

/// The world the demo rendered.
#[derive(Debug, Serialize)]
pub struct WorldSummary {
    /// Sequences (the last is the test sequence, the one before it validation).
    pub sequences: usize,
    /// Frames per sequence.
    pub frames: usize,
    /// Image height and width, pixels.
    pub size: (u32, u32),
}

impl DemoReport {
    /// Assembles the report and checks the claims.
    pub fn new(
        plan: &DemoPlan,
        stages: Vec<StageRecord>,
        unscaled: ModelReport,
        scaled: ModelReport,
        ablation: Option<Vec<AblationRow>>,
        figures: Figures,
        seconds: f64,
    ) -> Self {
        let checks = checks(&unscaled, &scaled, ablation.as_deref());
        Self {
            quick: plan.quick,
            world: WorldSummary {
                sequences: SEQUENCES,
                frames: plan.frames,
                size: SIZE,
            },
            stages,
            unscaled,
            scaled,
            checks,
            ablation,
            figures,
            seconds,
        }
    }

    /// Writes `report.json` and `report.md` into `out`, atomically.
    pub fn write(&self, out: &Path) -> anyhow::Result<()> {
        let json = serde_json::to_string_pretty(self)?;
        write_atomic(&out.join("report.json"), json.as_bytes())?;
        write_atomic(&out.join("report.md"), self.markdown().as_bytes())?;
        Ok(())
    }

    /// The headline numbers and the checks, for the terminal.
    pub fn print_summary(&self, out: &Path) {
        println!("{}", self.results_table());
        for c in &self.checks {
            println!("[{}] {}: {}", verdict(c.pass), c.claim, c.measured);
        }
        println!("\nReport, pictures and runs in {}", out.display());
    }

    fn markdown(&self) -> String {
        let mut md = String::new();
        let _ = writeln!(
            md,
            "# monoscale demo: scale recovery from the camera height\n"
        );
        if self.quick {
            let _ = writeln!(
                md,
                "**A `--quick` run: a {}-frame world and a few iterations, to test the pipeline; \
                 its numbers say little about the method.**\n",
                self.world.frames
            );
        }
        let _ = writeln!(
            md,
            "The synthetic world: {} sequences of {} frames at {}x{} (the last held out for \
             this test), exact depth, road mask and poses. Both models are scored with the \
             networks alone: predicted depth, predicted plane mask, composed egomotion.\n",
            self.world.sequences, self.world.frames, self.world.size.1, self.world.size.0
        );
        let _ = writeln!(
            md,
            "## Stages ({:.0} s in all for this run of the demo)\n\n| stage | weights | iterations | training steps | this run |\n|---|---|---|---|---|",
            self.seconds
        );
        for s in &self.stages {
            let source = match s.source {
                StageSource::Checkpoint => "committed checkpoint",
                StageSource::Live => "trained in this run",
            };
            let _ = writeln!(
                md,
                "| {} | {source} (`{}`) | {} | {:.0} s | {:.0} s |",
                s.stage,
                s.run.display(),
                s.iterations,
                s.training_seconds,
                s.seconds
            );
        }
        let _ = writeln!(
            md,
            "\n## Results on the test sequence\n\n{}",
            self.results_table()
        );
        let _ = writeln!(md, "{}\n", self.meaning());
        if let Some(table) = self.factor_sources_table() {
            let _ = writeln!(md, "{table}");
        }
        let _ = writeln!(
            md,
            "## The paper's claims, checked\n\n| claim | measured | |\n|---|---|---|"
        );
        for c in &self.checks {
            let _ = writeln!(md, "| {} | {} | {} |", c.claim, c.measured, verdict(c.pass));
        }
        if let Some(rows) = &self.ablation {
            let _ = writeln!(
                md,
                "\n## Ablation (the paper's Table II)\n\n{}",
                super::ablation::table(rows)
            );
        }
        let f = &self.figures;
        let _ = writeln!(
            md,
            "\n## Pictures\n\nTest frame {}: the input, its exact depth, the unscaled and the \
             scaled model's depth (one colour map: brighter is nearer), the scaled model's plane \
             mask.\n\n![frame]({})\n",
            f.frame_index,
            f.frame.display()
        );
        if let Some(t) = &f.trajectories {
            let _ = writeln!(md, "![trajectories]({})\n", t.display());
        }
        let _ = writeln!(
            md,
            "![scale factor per test frame]({})\n\nStage 3's training: the batch scale factor \
             (the paper's Fig. 3) and the loss terms.\n\n![training scale factor]({})\n\n\
             ![training losses]({})\n",
            f.scale_factor.display(),
            f.training_scale_factor.display(),
            f.training_losses.display()
        );
        let _ = writeln!(
            md,
            "This is a rendered world with an exactly flat road, not KITTI: it shows the method \
             working end to end, not the paper's KITTI numbers."
        );
        md
    }

    /// The two models side by side, as a markdown table.
    fn results_table(&self) -> String {
        let (u, s) = (&self.unscaled, &self.scaled);
        let mut t = String::from("| | unscaled model | scaled model |\n|---|---|---|\n");
        let mut row = |name: &str, a: String, b: String| {
            let _ = writeln!(t, "| {name} | {a} | {b} |");
        };
        row(
            "plane-fit scale factor, mean ± std",
            mean_std(u),
            mean_std(s),
        );
        row(
            "depth abs_rel, no scaling",
            f3(Some(u.depth.abs_rel)),
            f3(Some(s.depth.abs_rel)),
        );
        row(
            "median(exact) / median(predicted)",
            f3(Some(u.depth.gt_over_pred_median)),
            f3(Some(s.depth.gt_over_pred_median)),
        );
        // Rescaled scores cover the frames that had a factor: the count is shown when short.
        let counted = |m: &ModelReport, d: Option<&DepthReport>| match d {
            Some(d) if d.images < m.depth.none.images => {
                format!(
                    "{:.3} ({} of {} frames)",
                    d.metrics.abs_rel, d.images, m.depth.none.images
                )
            }
            Some(d) => format!("{:.3}", d.metrics.abs_rel),
            None => "n/a".into(),
        };
        let cam = |m: &ModelReport| counted(m, m.depth.camera_height.as_ref());
        row("depth abs_rel, camera-height scaled", cam(u), cam(s));
        let dnet = |m: &ModelReport| counted(m, m.depth.dnet.as_ref());
        row("depth abs_rel, DNet-rescaled", dnet(u), dnet(s));
        let ransac = |m: &ModelReport| counted(m, m.depth.ransac.as_ref());
        row("depth abs_rel, RANSAC-plane-rescaled", ransac(u), ransac(s));
        row(
            "depth abs_rel, median-scaled",
            f3(Some(u.depth.median.metrics.abs_rel)),
            f3(Some(s.depth.median.metrics.abs_rel)),
        );
        row("plane mask IoU", f3(u.plane_iou), f3(s.plane_iou));
        let vo = |m: &ModelReport, aligned: bool| {
            f3(m.vo.as_ref().and_then(|v| {
                if aligned {
                    v.scale_aligned.trans_err_pct
                } else {
                    v.trans_err_pct
                }
            }))
        };
        row(
            "VO translation error %, no alignment",
            vo(u, false),
            vo(s, false),
        );
        row(
            "VO translation error %, scale-aligned",
            vo(u, true),
            vo(s, true),
        );
        let ate = |m: &ModelReport| f3(m.vo.as_ref().map(|v| v.ate_m));
        row("ATE m, no alignment", ate(u), ate(s));
        let _ = writeln!(
            t,
            "\nOdometry: KITTI segment protocol with lengths {:?} m (the synthetic drives are a \
             few hundred metres long).",
            SEGMENT_LENGTHS_M
        );
        t
    }

    /// The scale factor beside the fits that swap the mask or the depth for the truth, and
    /// the ratios a right factor would read (docs/training.md, "Where the factor's error
    /// comes from"); `None` when neither model has them.
    fn factor_sources_table(&self) -> Option<String> {
        let (u, s) = (&self.unscaled, &self.scaled);
        if u.factor_sources.is_none() && s.factor_sources.is_none() {
            return None;
        }
        let mut t = String::from(
            "## Where the scale factor's error comes from\n\nThe same plane fit (every pixel, \
             weights mask³) with one input at a time swapped for the truth. A right factor \
             equals the depth's own error on the road.\n\n| | unscaled model | scaled model |\n\
             |---|---|---|\n",
        );
        let mut row = |name: &str, f: fn(&FactorSources) -> f64| {
            let v = |m: &ModelReport| f3(m.factor_sources.as_ref().map(f));
            let _ = writeln!(t, "| {name} | {} | {} |", v(u), v(s));
        };
        row("factor: predicted depth, predicted mask", |f| {
            f.predicted_depth_predicted_mask
        });
        row(
            "factor: exact depth, predicted mask (1: the mask holds the road alone)",
            |f| f.exact_depth_predicted_mask,
        );
        row(
            "factor: predicted depth, exact road (the factor with a perfect mask)",
            |f| f.predicted_depth_exact_road,
        );
        row(
            "exact / predicted depth on the road (what a right factor reads)",
            |f| f.road_depth_ratio,
        );
        row("exact / predicted depth off the road", |f| {
            f.off_road_depth_ratio
        });
        let translation =
            |m: &ModelReport| f3(m.vo.as_ref().map(|v| v.scale_aligned.alignment_scale));
        let _ = writeln!(
            t,
            "| exact / predicted translation (the VO scale alignment) | {} | {} |",
            translation(u),
            translation(s)
        );
        Some(t)
    }

    /// Two sentences on what the numbers mean, from the numbers.
    fn meaning(&self) -> String {
        let (u, s) = (&self.unscaled, &self.scaled);
        let scale = |m: &ModelReport| m.scale_mean.map_or("n/a".into(), |v| format!("{v:.2}"));
        let passed = self.checks.iter().filter(|c| c.pass == Some(true)).count();
        format!(
            "Stage 3 moved the plane-fit scale factor from {} to {} and the ratio of exact to \
             predicted depth from {:.2} to {:.2} (1 is metric), with no ground truth used in \
             training or at test time. {passed} of the {} checks below pass in this run.",
            scale(u),
            scale(s),
            u.depth.gt_over_pred_median,
            s.depth.gt_over_pred_median,
            self.checks.len()
        )
    }
}

/// The claims of the issue that asked for the demo, against the numbers.
fn checks(
    unscaled: &ModelReport,
    scaled: &ModelReport,
    ablation: Option<&[AblationRow]>,
) -> Vec<Check> {
    let near_one = |v: f64| (v - 1.0).abs() <= METRIC_TOLERANCE;
    let mut checks = vec![
        Check {
            claim: format!("scaled depth, no scaling: abs_rel ≤ {MAX_SCALED_ABS_REL}"),
            measured: format!("{:.3}", scaled.depth.abs_rel),
            pass: Some(scaled.depth.abs_rel <= MAX_SCALED_ABS_REL),
        },
        Check {
            claim: format!(
                "scaled depth: median(exact) / median(predicted), mean over frames, within 1 ± {METRIC_TOLERANCE}"
            ),
            measured: format!("{:.3}", scaled.depth.gt_over_pred_median),
            pass: Some(near_one(scaled.depth.gt_over_pred_median)),
        },
        Check {
            claim: format!(
                "scaled model: scale factor within 1 ± {METRIC_TOLERANCE}, std ≤ {METRIC_TOLERANCE}"
            ),
            measured: mean_std(scaled),
            pass: scaled
                .scale_mean
                .zip(scaled.scale_std)
                .map(|(m, sd)| near_one(m) && sd <= METRIC_TOLERANCE),
        },
        Check {
            claim: format!(
                "unscaled model: depth ratio and scale factor off by more than {:.0} %",
                UNSCALED_MIN_OFFSET * 100.0
            ),
            measured: format!(
                "depth ratio {:.3}, scale factor {}",
                unscaled.depth.gt_over_pred_median,
                unscaled
                    .scale_mean
                    .map_or("n/a".into(), |v| format!("{v:.3}"))
            ),
            pass: unscaled.scale_mean.map(|m| {
                (m - 1.0).abs() > UNSCALED_MIN_OFFSET
                    && (unscaled.depth.gt_over_pred_median - 1.0).abs() > UNSCALED_MIN_OFFSET
            }),
        },
        Check {
            claim: format!("plane mask IoU with the exact road ≥ {MIN_PLANE_IOU}"),
            measured: f3(scaled.plane_iou),
            pass: scaled.plane_iou.map(|v| v >= MIN_PLANE_IOU),
        },
    ];
    let scaled_vo = scaled.vo.as_ref().and_then(|v| v.trans_err_pct);
    let unscaled_aligned = unscaled
        .vo
        .as_ref()
        .and_then(|v| v.scale_aligned.trans_err_pct);
    checks.push(Check {
        claim: format!(
            "scaled VO error with no alignment ≤ {MAX_VO_RATIO} × the unscaled model's after scale alignment"
        ),
        measured: format!("{} % vs {} %", f3(scaled_vo), f3(unscaled_aligned)),
        pass: scaled_vo
            .zip(unscaled_aligned)
            .map(|(s, u)| s <= MAX_VO_RATIO * u),
    });
    if let Some(rows) = ablation {
        checks.push(super::ablation::ordering_check(rows));
    }
    checks
}

fn mean_std(m: &ModelReport) -> String {
    match (m.scale_mean, m.scale_std) {
        (Some(mean), Some(std)) => format!("{mean:.3} ± {std:.3}"),
        _ => "n/a".into(),
    }
}

fn f3(v: Option<f64>) -> String {
    v.map_or_else(|| "n/a".into(), |v| format!("{v:.3}"))
}

fn verdict(pass: Option<bool>) -> &'static str {
    match pass {
        Some(true) => "pass",
        Some(false) => "FAIL",
        None => "n/a",
    }
}
