//! Depth metrics of Eigen et al. (NeurIPS 2014) as monocular-depth work reports them
//! (docs/architecture.md, "Evaluation protocols"): per image, over pixels inside the Garg crop
//! whose ground truth lies in `(min_depth_m, max_depth_m)`, the prediction is scaled (none,
//! median ratio or a given factor), clamped to `[min_depth_m, max_depth_m]`, and
//! `abs_rel = mean |d - d̂| / d`, `sq_rel = mean (d - d̂)² / d`, `rmse = sqrt(mean (d - d̂)²)`,
//! `rmse_log = sqrt(mean (ln d - ln d̂)²)`, `a_k = fraction with max(d/d̂, d̂/d) < 1.25^k`;
//! the reported numbers are means over images.

use std::ops::Range;
use std::path::{Path, PathBuf};

use monoscale_geom::median;
use serde::Serialize;

use crate::{DepthMap, EvalError, pair_depth_files, read_depth};

/// Garg crop as fractions of the image: rows, then columns (Garg et al., ECCV 2016).
const GARG_ROWS: (f64, f64) = (0.408_108_11, 0.991_891_89);
const GARG_COLS: (f64, f64) = (0.035_947_71, 0.964_052_29);

/// How predictions are scaled before scoring.
#[derive(Debug, Clone, PartialEq)]
pub enum DepthScaling {
    /// Metric predictions, scored as they are.
    None,
    /// Per image, `median(gt) / median(pred)` over the valid pixels.
    Median,
    /// One factor per image, in the order the images are scored (for example from the
    /// camera-height scale recovery).
    Given(Vec<f64>),
}

impl DepthScaling {
    /// The name used in reports.
    pub fn name(&self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Median => "median",
            Self::Given(_) => "given",
        }
    }
}

/// What to compute; [`Default`] is the usual KITTI setting (Garg crop, 1e-3 m to 80 m, no scaling).
#[derive(Debug, Clone, PartialEq)]
pub struct DepthOptions {
    /// How predictions are scaled.
    pub scaling: DepthScaling,
    /// Ground truth must exceed this; predictions are clamped up to it, metres.
    pub min_depth_m: f64,
    /// Ground truth must be below this; predictions are clamped down to it, metres.
    pub max_depth_m: f64,
    /// Score only the Garg crop (else the whole image).
    pub garg_crop: bool,
}

impl Default for DepthOptions {
    fn default() -> Self {
        Self {
            scaling: DepthScaling::None,
            min_depth_m: 1e-3,
            max_depth_m: 80.0,
            garg_crop: true,
        }
    }
}

impl DepthOptions {
    /// Errors unless `0 < min_depth_m < max_depth_m` (both finite): the logarithm in
    /// `rmse_log` and the ratios of `a_k` need positive clamped predictions, and the clamp
    /// needs an ordered range.
    fn check(&self) -> Result<(), EvalError> {
        let (lo, hi) = (self.min_depth_m, self.max_depth_m);
        if lo.is_finite() && hi.is_finite() && 0.0 < lo && lo < hi {
            Ok(())
        } else {
            Err(EvalError::Invalid(format!(
                "depth range {lo} m .. {hi} m: expected 0 < min_depth_m < max_depth_m"
            )))
        }
    }
}

/// The seven depth metrics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DepthMetrics {
    /// Mean absolute relative error.
    pub abs_rel: f64,
    /// Mean squared relative error, metres.
    pub sq_rel: f64,
    /// Root mean squared error, metres.
    pub rmse: f64,
    /// Root mean squared error of the natural logarithms.
    pub rmse_log: f64,
    /// Fraction of pixels with ratio below 1.25.
    pub a1: f64,
    /// Fraction below 1.25².
    pub a2: f64,
    /// Fraction below 1.25³.
    pub a3: f64,
}

/// One image's result.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageDepthResult {
    /// The metrics of this image.
    pub metrics: DepthMetrics,
    /// The factor the prediction was multiplied by.
    pub scale_factor: f64,
    /// How many pixels were scored.
    pub pixels: usize,
}

/// The depth scores over a set of images; its JSON form is what `monoscale eval depth --json`
/// prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DepthReport {
    /// Mean of the per-image metrics.
    #[serde(flatten)]
    pub metrics: DepthMetrics,
    /// How many images were scored.
    pub images: usize,
    /// The scaling used (`none`, `median`, `given`).
    pub scaling: &'static str,
    /// Mean of the per-image scale factors.
    pub scale_factor_mean: f64,
    /// Standard deviation (population) of the per-image scale factors.
    pub scale_factor_std: f64,
}

/// The Garg crop of a `width` x `height` image: the row range, then the column range (bounds
/// truncated to integers, as the reference evaluation does).
pub fn garg_crop(width: usize, height: usize) -> (Range<usize>, Range<usize>) {
    let at = |fraction: f64, size: usize| (fraction * size as f64) as usize;
    (
        at(GARG_ROWS.0, height)..at(GARG_ROWS.1, height),
        at(GARG_COLS.0, width)..at(GARG_COLS.1, width),
    )
}

/// The metrics of matched depths (`gt` and `pred` already masked, scaled and clamped, all
/// positive). Returns `None` for no pixels.
pub fn depth_metrics(gt: &[f64], pred: &[f64]) -> Option<DepthMetrics> {
    if gt.is_empty() || gt.len() != pred.len() {
        return None;
    }
    let n = gt.len() as f64;
    let (mut abs_rel, mut sq_rel, mut sq, mut sq_log) = (0.0, 0.0, 0.0, 0.0);
    let mut within = [0usize; 3];
    for (&d, &p) in gt.iter().zip(pred) {
        let diff = d - p;
        abs_rel += diff.abs() / d;
        sq_rel += diff * diff / d;
        sq += diff * diff;
        sq_log += (d.ln() - p.ln()).powi(2);
        let ratio = (d / p).max(p / d);
        for (k, count) in within.iter_mut().enumerate() {
            if ratio < 1.25f64.powi(k as i32 + 1) {
                *count += 1;
            }
        }
    }
    Some(DepthMetrics {
        abs_rel: abs_rel / n,
        sq_rel: sq_rel / n,
        rmse: (sq / n).sqrt(),
        rmse_log: (sq_log / n).sqrt(),
        a1: within[0] as f64 / n,
        a2: within[1] as f64 / n,
        a3: within[2] as f64 / n,
    })
}

/// The factor for one image: `None` asks for the median ratio.
fn image_result(
    gt: &DepthMap,
    pred: &DepthMap,
    factor: Option<f64>,
    options: &DepthOptions,
    paths: (&Path, &Path),
) -> Result<ImageDepthResult, EvalError> {
    let (gt_path, pred_path) = paths;
    if (gt.width, gt.height) != (pred.width, pred.height) {
        return Err(EvalError::SizeMismatch {
            gt: gt_path.to_path_buf(),
            pred: pred_path.to_path_buf(),
            gt_w: gt.width,
            gt_h: gt.height,
            pred_w: pred.width,
            pred_h: pred.height,
        });
    }
    let (rows, cols) = if options.garg_crop {
        garg_crop(gt.width, gt.height)
    } else {
        (0..gt.height, 0..gt.width)
    };
    let (mut gts, mut preds) = (Vec::new(), Vec::new());
    for v in rows {
        for u in cols.clone() {
            let d = f64::from(gt.depth_m[v * gt.width + u]);
            if d > options.min_depth_m && d < options.max_depth_m {
                let p = f64::from(pred.depth_m[v * gt.width + u]);
                if !p.is_finite() {
                    return Err(EvalError::DepthFormat {
                        path: pred_path.to_path_buf(),
                        message: format!(
                            "prediction at pixel (u {u}, v {v}) is {p}, not a finite depth"
                        ),
                    });
                }
                gts.push(d);
                preds.push(p);
            }
        }
    }
    if gts.is_empty() {
        return Err(EvalError::DepthFormat {
            path: gt_path.to_path_buf(),
            message: format!(
                "no ground-truth pixel between {} m and {} m{}",
                options.min_depth_m,
                options.max_depth_m,
                if options.garg_crop {
                    " inside the Garg crop"
                } else {
                    ""
                }
            ),
        });
    }
    let scale_factor = match factor {
        Some(f) => f,
        None => {
            let pred_median = median(&mut preds.clone()).unwrap_or(f64::NAN);
            if !(pred_median.is_finite() && pred_median > 0.0) {
                return Err(EvalError::DepthFormat {
                    path: pred_path.to_path_buf(),
                    message: format!(
                        "median prediction over valid pixels is {pred_median}; median scaling needs it positive"
                    ),
                });
            }
            median(&mut gts.clone()).unwrap_or(f64::NAN) / pred_median
        }
    };
    if !(scale_factor.is_finite() && scale_factor > 0.0) {
        return Err(EvalError::Invalid(format!(
            "{}: scale factor {scale_factor} is not a positive number",
            pred_path.display()
        )));
    }
    for p in &mut preds {
        *p = (*p * scale_factor).clamp(options.min_depth_m, options.max_depth_m);
    }
    let metrics = depth_metrics(&gts, &preds).expect("non-empty, equal lengths");
    Ok(ImageDepthResult {
        metrics,
        scale_factor,
        pixels: gts.len(),
    })
}

/// Scores every (ground truth, prediction) file pair and averages over images.
pub fn evaluate_depth_pairs(
    pairs: &[(PathBuf, PathBuf)],
    options: &DepthOptions,
) -> Result<DepthReport, EvalError> {
    evaluate_images(pairs.len(), options, |i, factor| {
        let (gt_path, pred_path) = &pairs[i];
        let (gt, pred) = (read_depth(gt_path)?, read_depth(pred_path)?);
        image_result(&gt, &pred, factor, options, (gt_path, pred_path))
    })
}

/// Scores in-memory (ground truth, prediction) maps, for predictions that never touch the
/// disk (a run's nets evaluated directly); the same rules as [`evaluate_depth_pairs`].
pub fn evaluate_depth_maps(
    pairs: &[(DepthMap, DepthMap)],
    options: &DepthOptions,
) -> Result<DepthReport, EvalError> {
    evaluate_images(pairs.len(), options, |i, factor| {
        let (gt, pred) = &pairs[i];
        let names = (Path::new("ground truth"), Path::new("prediction"));
        image_result(gt, pred, factor, options, names)
    })
}

/// Checks the options, scores `count` images with `score(index, factor)` (`None` asks for the
/// median ratio) and averages.
fn evaluate_images(
    count: usize,
    options: &DepthOptions,
    mut score: impl FnMut(usize, Option<f64>) -> Result<ImageDepthResult, EvalError>,
) -> Result<DepthReport, EvalError> {
    options.check()?;
    if count == 0 {
        return Err(EvalError::Invalid(
            "no depth images to evaluate".to_string(),
        ));
    }
    if let DepthScaling::Given(factors) = &options.scaling
        && factors.len() != count
    {
        return Err(EvalError::Invalid(format!(
            "{} scale factors given for {count} images",
            factors.len(),
        )));
    }
    let mut results = Vec::with_capacity(count);
    for i in 0..count {
        let factor = match &options.scaling {
            DepthScaling::None => Some(1.0),
            DepthScaling::Median => None,
            DepthScaling::Given(factors) => Some(factors[i]),
        };
        results.push(score(i, factor)?);
    }
    Ok(mean_report(&results, options))
}

/// The mean of per-image results.
fn mean_report(results: &[ImageDepthResult], options: &DepthOptions) -> DepthReport {
    let n = results.len() as f64;
    let mean = |f: fn(&DepthMetrics) -> f64| results.iter().map(|r| f(&r.metrics)).sum::<f64>() / n;
    let factor_mean = results.iter().map(|r| r.scale_factor).sum::<f64>() / n;
    let factor_var = results
        .iter()
        .map(|r| (r.scale_factor - factor_mean).powi(2))
        .sum::<f64>()
        / n;
    DepthReport {
        metrics: DepthMetrics {
            abs_rel: mean(|m| m.abs_rel),
            sq_rel: mean(|m| m.sq_rel),
            rmse: mean(|m| m.rmse),
            rmse_log: mean(|m| m.rmse_log),
            a1: mean(|m| m.a1),
            a2: mean(|m| m.a2),
            a3: mean(|m| m.a3),
        },
        images: results.len(),
        scaling: options.scaling.name(),
        scale_factor_mean: factor_mean,
        scale_factor_std: factor_var.sqrt(),
    }
}

/// Pairs `gt_dir` with `pred_dir` by file stem ([`pair_depth_files`]) and scores every pair.
pub fn evaluate_depth_dirs(
    gt_dir: &Path,
    pred_dir: &Path,
    options: &DepthOptions,
) -> Result<DepthReport, EvalError> {
    evaluate_depth_pairs(&pair_depth_files(gt_dir, pred_dir)?, options)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn metrics_of_a_hand_computed_pair() {
        // gt = [1, 2, 3.8], pred = [2, 2, 2]:
        // |d - p| / d = 1, 0, 1.8/3.8 -> abs_rel = (1 + 1.8/3.8) / 3
        // (d - p)² / d = 1, 0, 3.24/3.8 -> sq_rel = (1 + 3.24/3.8) / 3
        // (d - p)² = 1, 0, 3.24 -> rmse = sqrt(4.24 / 3)
        // ln d - ln p = -ln 2, 0, ln 1.9 -> rmse_log = sqrt((ln²2 + ln²1.9) / 3)
        // ratios 2, 1, 1.9 against 1.25, 1.5625, 1.953125 -> a1 = 1/3, a2 = 1/3, a3 = 2/3
        let m = depth_metrics(&[1.0, 2.0, 3.8], &[2.0, 2.0, 2.0]).unwrap();
        let (ln2, ln19) = (2f64.ln(), 1.9f64.ln());
        assert_relative_eq!(m.abs_rel, (1.0 + 1.8 / 3.8) / 3.0, epsilon = 1e-15);
        assert_relative_eq!(m.sq_rel, (1.0 + 3.24 / 3.8) / 3.0, epsilon = 1e-14);
        assert_relative_eq!(m.rmse, (4.24f64 / 3.0).sqrt(), epsilon = 1e-14);
        assert_relative_eq!(
            m.rmse_log,
            ((ln2 * ln2 + ln19 * ln19) / 3.0).sqrt(),
            epsilon = 1e-15
        );
        assert_relative_eq!(m.a1, 1.0 / 3.0);
        assert_relative_eq!(m.a2, 1.0 / 3.0);
        assert_relative_eq!(m.a3, 2.0 / 3.0);
        assert_eq!(depth_metrics(&[], &[]), None);
    }

    #[test]
    fn garg_crop_bounds_on_kitti_size() {
        // 375 x 1242: rows int(153.04) = 153 .. int(371.96) = 371; cols int(44.65) = 44 .. int(1197.35) = 1197.
        assert_eq!(garg_crop(1242, 375), (153..371, 44..1197));
    }

    fn map(width: usize, height: usize, f: impl Fn(usize, usize) -> f32) -> DepthMap {
        let data = (0..height)
            .flat_map(|v| (0..width).map(move |u| (u, v)))
            .map(|(u, v)| f(u, v))
            .collect();
        DepthMap::new(width, height, data).unwrap()
    }

    const NAMES: (&str, &str) = ("gt.png", "pred.png");

    fn score(
        gt: &DepthMap,
        pred: &DepthMap,
        factor: Option<f64>,
        options: &DepthOptions,
    ) -> Result<ImageDepthResult, EvalError> {
        image_result(
            gt,
            pred,
            factor,
            options,
            (Path::new(NAMES.0), Path::new(NAMES.1)),
        )
    }

    #[test]
    fn median_scaling_undoes_a_global_factor_and_crop_excludes_outside() {
        // 20 x 10: crop rows 4..9, cols 0..19. Outside the crop the prediction is garbage.
        let gt = map(20, 10, |u, v| 5.0 + u as f32 + v as f32);
        let pred = map(20, 10, |u, v| {
            if (4..9).contains(&v) && u < 19 {
                (5.0 + u as f32 + v as f32) / 3.0
            } else {
                1000.0
            }
        });
        let r = score(&gt, &pred, None, &DepthOptions::default()).unwrap();
        assert_relative_eq!(r.scale_factor, 3.0, max_relative = 1e-6);
        assert_eq!(r.pixels, 5 * 19);
        assert!(r.metrics.abs_rel < 1e-6 && r.metrics.a1 == 1.0, "{r:?}");
        // Unscaled, the same prediction is off by the factor: abs_rel = 2/3.
        let r = score(&gt, &pred, Some(1.0), &DepthOptions::default()).unwrap();
        assert_relative_eq!(r.metrics.abs_rel, 2.0 / 3.0, max_relative = 1e-6);
    }

    #[test]
    fn caps_drop_ground_truth_and_clamp_predictions() {
        // Whole image: gt 0 (no value) and 100 m (beyond 80) are dropped; the prediction 200 m on
        // the 40 m pixel is clamped to 80 (abs_rel 1), the one of 0 on the 10 m pixel to 1e-3.
        let gt = DepthMap::new(4, 1, vec![0.0, 100.0, 40.0, 10.0]).unwrap();
        let pred = DepthMap::new(4, 1, vec![5.0, 5.0, 200.0, 0.0]).unwrap();
        let options = DepthOptions {
            garg_crop: false,
            ..DepthOptions::default()
        };
        let r = score(&gt, &pred, Some(1.0), &options).unwrap();
        assert_eq!(r.pixels, 2);
        assert_relative_eq!(
            r.metrics.abs_rel,
            (1.0 + (10.0 - 1e-3) / 10.0) / 2.0,
            epsilon = 1e-12
        );
    }

    #[test]
    fn a_depth_range_that_is_not_positive_and_ordered_is_refused() {
        for (min_depth_m, max_depth_m) in [(0.0, 80.0), (10.0, 5.0), (1e-3, f64::NAN)] {
            let options = DepthOptions {
                min_depth_m,
                max_depth_m,
                ..DepthOptions::default()
            };
            let err = evaluate_depth_pairs(&[], &options).unwrap_err().to_string();
            assert!(
                err.contains("expected 0 < min_depth_m < max_depth_m"),
                "{err}"
            );
        }
    }

    #[test]
    fn bad_inputs_name_the_file() {
        let gt = map(8, 4, |_, _| 10.0);
        let small = map(4, 4, |_, _| 10.0);
        let err = score(&gt, &small, Some(1.0), &DepthOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("pred.png") && err.contains("4x4") && err.contains("8x4"),
            "{err}"
        );
        let nan = map(8, 4, |_, _| f32::NAN);
        let options = DepthOptions {
            garg_crop: false,
            ..DepthOptions::default()
        };
        let err = score(&gt, &nan, Some(1.0), &options)
            .unwrap_err()
            .to_string();
        assert!(err.contains("pred.png") && err.contains("NaN"), "{err}");
        let empty = map(8, 4, |_, _| 0.0);
        let err = score(&empty, &gt, Some(1.0), &options)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("gt.png") && err.contains("no ground-truth pixel"),
            "{err}"
        );
        let zeros = map(8, 4, |_, _| 0.0);
        let err = score(&gt, &zeros, None, &options).unwrap_err().to_string();
        assert!(err.contains("pred.png") && err.contains("median"), "{err}");
    }
}
