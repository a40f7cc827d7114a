//! Where a plane-fit scale factor's error comes from, on data with exact depth and an exact
//! road mask (the synthetic world; docs/training.md, "Where the factor's error comes from").
//!
//! The factor `s = h_known / ĥ` is right when it equals the depth's own error on the road,
//! exact / predicted. It can be wrong for two reasons, which the same reference fit
//! (monoscale-geom's, weights `M^MASK_WEIGHT_POWER`, every pixel, robust as the run's config
//! says) tells apart by swapping one input at a time for the truth: the mask (fitted to the
//! exact depth, a mask on the road alone gives exactly 1; raised sidewalks or kerbs in it move
//! the plane, the robust fit less so), and the depth's shape (fitted on the exact road, a depth
//! that is a scaled copy of the truth gives its road ratio; a road whose far part is too near
//! tilts the plane and moves ĥ).

use anyhow::bail;
use monoscale_geom::{Intrinsics, MASK_WEIGHT_POWER, fit_plane_to_depth, median};
use serde::Serialize;

/// The means over frames of [`FrameSources`], with how many frames they cover.
#[derive(Debug, Clone, Serialize)]
pub struct FactorSources {
    /// Frames in the means: those where all three fits found a plane and both the road and
    /// the rest have pixels with exact depth.
    pub frames: usize,
    /// `h_known / ĥ` from the predicted depth and the predicted mask: the nets' factor,
    /// fitted over every pixel (the nets' own fit takes every fourth, so it differs slightly).
    pub predicted_depth_predicted_mask: f64,
    /// `h_known / ĥ` from the exact depth and the predicted mask: 1 for a mask on the road
    /// alone; the mask's share of the factor's error otherwise.
    pub exact_depth_predicted_mask: f64,
    /// `h_known / ĥ` from the predicted depth and the exact road: the factor a perfect mask
    /// would give on this depth.
    pub predicted_depth_exact_road: f64,
    /// Median of exact / predicted depth over the road's pixels with exact depth in the
    /// scored range: what a right factor reads.
    pub road_depth_ratio: f64,
    /// The same over the other pixels with exact depth in the scored range.
    pub off_road_depth_ratio: f64,
}

/// One frame's numbers of [`FactorSources`].
#[derive(Debug, Clone, Copy, PartialEq)]
struct FrameSources {
    predicted_depth_predicted_mask: f64,
    exact_depth_predicted_mask: f64,
    predicted_depth_exact_road: f64,
    road_depth_ratio: f64,
    off_road_depth_ratio: f64,
}

/// Collects [`FrameSources`] frame by frame.
#[derive(Debug)]
pub struct FactorSourcesAccumulator {
    intrinsics: Intrinsics,
    known_height_m: f64,
    max_depth_m: f64,
    cauchy_scale: f64,
    frames: Vec<FrameSources>,
}

/// One frame's inputs, row-major and of one size.
pub struct FrameInputs<'a> {
    /// The nets' depth, metres.
    pub predicted_depth_m: &'a [f32],
    /// The plane net's mask, in [0, 1].
    pub predicted_mask: &'a [f32],
    /// The exact depth, metres (0 where there is none: the sky).
    pub exact_depth_m: &'a [f32],
    /// The exact road.
    pub road: &'a [bool],
    /// Pixels per row.
    pub width: usize,
}

impl FactorSourcesAccumulator {
    /// An accumulator for frames seen through `intrinsics` by a camera `known_height_m`
    /// above the road, taking the depth ratios over pixels whose exact depth is in the scored
    /// range `(0, max_depth_m]`, with the plane fit's Cauchy scale `cauchy_scale` (the run's
    /// `loss.plane_fit_cauchy_scale`; 0: the plain fit).
    pub fn new(
        intrinsics: Intrinsics,
        known_height_m: f64,
        max_depth_m: f64,
        cauchy_scale: f64,
    ) -> Self {
        Self {
            intrinsics,
            known_height_m,
            max_depth_m,
            cauchy_scale,
            frames: Vec::new(),
        }
    }

    /// Adds one frame; a frame where a fit finds no plane or the road or the rest has no
    /// pixel is left out of the means (counted in [`FactorSources::frames`] by its absence).
    /// Errors when the inputs are not of one size (`name` says which frame).
    pub fn add(&mut self, frame: &FrameInputs, name: &str) -> anyhow::Result<()> {
        let n = frame.predicted_depth_m.len();
        if [
            frame.predicted_mask.len(),
            frame.exact_depth_m.len(),
            frame.road.len(),
        ]
        .iter()
        .any(|&len| len != n)
        {
            bail!(
                "{name}: predicted depth of {n} pixels, mask of {}, exact depth of {} and road \
                 of {}: all must be of the nets' size",
                frame.predicted_mask.len(),
                frame.exact_depth_m.len(),
                frame.road.len()
            );
        }
        if let Some(sources) = self.frame_sources(frame) {
            self.frames.push(sources);
        }
        Ok(())
    }

    fn frame_sources(&self, frame: &FrameInputs) -> Option<FrameSources> {
        let mask_weights: Vec<f64> = frame
            .predicted_mask
            .iter()
            .map(|&m| {
                let m = if m.is_finite() {
                    m.clamp(0.0, 1.0)
                } else {
                    0.0
                };
                f64::from(m).powi(MASK_WEIGHT_POWER)
            })
            .collect();
        let road_weights: Vec<f64> = frame.road.iter().map(|&r| f64::from(u8::from(r))).collect();
        let factor = |depth: &[f32], weights: &[f64]| -> Option<f64> {
            let fit = fit_plane_to_depth(
                depth,
                weights,
                frame.width,
                &self.intrinsics,
                self.cauchy_scale,
            )
            .ok()?;
            (fit.height_m.is_finite() && fit.height_m > 0.0)
                .then(|| self.known_height_m / fit.height_m)
        };
        let (mut road, mut off_road) = (Vec::new(), Vec::new());
        for ((&exact, &predicted), &on_road) in frame
            .exact_depth_m
            .iter()
            .zip(frame.predicted_depth_m)
            .zip(frame.road)
        {
            let (exact, predicted) = (f64::from(exact), f64::from(predicted));
            let scored = exact > 0.0 && exact <= self.max_depth_m;
            if !(scored && predicted.is_finite() && predicted > 0.0) {
                continue;
            }
            match on_road {
                true => road.push(exact / predicted),
                false => off_road.push(exact / predicted),
            }
        }
        Some(FrameSources {
            predicted_depth_predicted_mask: factor(frame.predicted_depth_m, &mask_weights)?,
            exact_depth_predicted_mask: factor(frame.exact_depth_m, &mask_weights)?,
            predicted_depth_exact_road: factor(frame.predicted_depth_m, &road_weights)?,
            road_depth_ratio: median(&mut road)?,
            off_road_depth_ratio: median(&mut off_road)?,
        })
    }

    /// The means over the frames added; `None` when no frame counted.
    pub fn finish(self) -> Option<FactorSources> {
        let n = self.frames.len();
        let mean = |f: fn(&FrameSources) -> f64| self.frames.iter().map(f).sum::<f64>() / n as f64;
        (n > 0).then(|| FactorSources {
            frames: n,
            predicted_depth_predicted_mask: mean(|s| s.predicted_depth_predicted_mask),
            exact_depth_predicted_mask: mean(|s| s.exact_depth_predicted_mask),
            predicted_depth_exact_road: mean(|s| s.predicted_depth_exact_road),
            road_depth_ratio: mean(|s| s.road_depth_ratio),
            off_road_depth_ratio: mean(|s| s.off_road_depth_ratio),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const H: usize = 24;
    const W: usize = 32;
    const CAMERA_HEIGHT_M: f64 = 1.7;
    const SIDEWALK_HEIGHT_M: f64 = 0.15;

    fn intrinsics() -> Intrinsics {
        Intrinsics::new(20.0, 20.0, 16.0, 6.0).unwrap()
    }

    /// A level road below a level camera, raised sidewalks on the outer quarters of the image
    /// and a wall 30 m ahead above the horizon: the exact depth, and the road mask.
    fn scene() -> (Vec<f32>, Vec<bool>) {
        let k = intrinsics();
        let mut depth = vec![0.0f32; H * W];
        let mut road = vec![false; H * W];
        for v in 0..H {
            for u in 0..W {
                let i = v * W + u;
                let below = (v as f64 - k.cy) / k.fy;
                let sidewalk = !(W / 4..3 * W / 4).contains(&u);
                if below <= 0.05 {
                    depth[i] = 30.0;
                } else if sidewalk {
                    depth[i] = ((CAMERA_HEIGHT_M - SIDEWALK_HEIGHT_M) / below).min(30.0) as f32;
                } else {
                    depth[i] = (CAMERA_HEIGHT_M / below).min(30.0) as f32;
                    road[i] = true;
                }
            }
        }
        (depth, road)
    }

    fn sources(predicted: &[f32], mask: &[f32], exact: &[f32], road: &[bool]) -> FactorSources {
        sources_with(predicted, mask, exact, road, 0.0)
    }

    fn sources_with(
        predicted: &[f32],
        mask: &[f32],
        exact: &[f32],
        road: &[bool],
        cauchy_scale: f64,
    ) -> FactorSources {
        let mut acc =
            FactorSourcesAccumulator::new(intrinsics(), CAMERA_HEIGHT_M, 80.0, cauchy_scale);
        let frame = FrameInputs {
            predicted_depth_m: predicted,
            predicted_mask: mask,
            exact_depth_m: exact,
            road,
            width: W,
        };
        acc.add(&frame, "frame 0").unwrap();
        acc.finish().unwrap()
    }

    #[test]
    fn a_scaled_copy_with_the_exact_mask_reads_its_ratio_everywhere() {
        let (exact, road) = scene();
        let predicted: Vec<f32> = exact.iter().map(|d| d / 2.0).collect();
        let mask: Vec<f32> = road.iter().map(|&r| f32::from(u8::from(r))).collect();
        let s = sources(&predicted, &mask, &exact, &road);
        assert_eq!(s.frames, 1);
        for value in [
            s.predicted_depth_predicted_mask,
            s.predicted_depth_exact_road,
            s.road_depth_ratio,
            s.off_road_depth_ratio,
        ] {
            assert!((value - 2.0).abs() < 1e-5, "{s:?}");
        }
        assert!((s.exact_depth_predicted_mask - 1.0).abs() < 1e-5, "{s:?}");
    }

    #[test]
    fn a_mask_over_the_sidewalks_moves_the_factor_and_the_exact_road_does_not() {
        let (exact, road) = scene();
        let predicted: Vec<f32> = exact.iter().map(|d| d / 2.0).collect();
        let below_horizon: Vec<f32> = exact
            .iter()
            .enumerate()
            .map(|(i, _)| f32::from(u8::from((i / W) as f64 > intrinsics().cy + 1.0)))
            .collect();
        let s = sources(&predicted, &below_horizon, &exact, &road);
        assert!((s.exact_depth_predicted_mask - 1.0).abs() > 0.01, "{s:?}");
        assert!((s.predicted_depth_exact_road - 2.0).abs() < 1e-5, "{s:?}");
        assert!((s.road_depth_ratio - 2.0).abs() < 1e-5, "{s:?}");
    }

    #[test]
    fn the_robust_fit_lets_a_strip_of_sidewalk_in_the_mask_move_the_factor_less() {
        let (exact, road) = scene();
        let predicted: Vec<f32> = exact.iter().map(|d| d / 2.0).collect();
        // The road and a strip of sidewalk an eighth of the width on either side: a third of
        // the mask. (A mask half road and half sidewalk, as above, has no majority to find.)
        let mask: Vec<f32> = (0..H * W)
            .map(|i| {
                let (v, u) = (i / W, i % W);
                let strip = (W / 8..7 * W / 8).contains(&u);
                f32::from(u8::from(v as f64 > intrinsics().cy + 1.0 && strip))
            })
            .collect();
        let plain = sources(&predicted, &mask, &exact, &road);
        let robust = sources_with(&predicted, &mask, &exact, &road, 0.05);
        assert!(
            (plain.exact_depth_predicted_mask - 1.0).abs() > 0.01,
            "{plain:?}"
        );
        assert!(
            (robust.exact_depth_predicted_mask - 1.0).abs()
                < 0.5 * (plain.exact_depth_predicted_mask - 1.0).abs(),
            "robust {robust:?} against plain {plain:?}"
        );
    }

    #[test]
    fn inputs_of_other_sizes_are_an_error_naming_the_frame() {
        let (exact, road) = scene();
        let mut acc = FactorSourcesAccumulator::new(intrinsics(), CAMERA_HEIGHT_M, 80.0, 0.0);
        let frame = FrameInputs {
            predicted_depth_m: &exact,
            predicted_mask: &[0.5; 3],
            exact_depth_m: &exact,
            road: &road,
            width: W,
        };
        let err = acc
            .add(&frame, "sequence 05 frame 7")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("sequence 05 frame 7") && err.contains("mask of 3"),
            "{err}"
        );
    }
}
