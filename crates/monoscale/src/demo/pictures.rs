//! The demo's pictures: one test frame with the exact and the predicted depth of both models
//! and the plane mask, the trajectories of both models against the truth, the scale factor of
//! each test frame, and stage 3's training curves.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use monoscale_data::depth::read_depth_png;
use monoscale_data::image_buf::ImageF32;
use monoscale_data::picture::{depth_image, mask_overlay, stack_vertically, write_png};
use monoscale_eval::plot::{CurvePanel, plot_curves, plot_trajectories};
use monoscale_learn::infer::RunModel;
use serde::Serialize;

use crate::eval_run::{RunEvaluation, ScoringData};

/// The pictures, as paths relative to the output folder (for `report.md`).
#[derive(Debug, Clone, Serialize)]
pub struct Figures {
    /// Input, exact depth, unscaled and scaled predicted depth, plane mask (one test frame).
    pub frame: PathBuf,
    /// The test frame shown.
    pub frame_index: usize,
    /// Top-down trajectories of both models against the truth (when both have odometry).
    pub trajectories: Option<PathBuf>,
    /// The scale factor of every test frame, both models.
    pub scale_factor: PathBuf,
    /// Stage 3's loss terms over iterations.
    pub training_losses: PathBuf,
    /// Stage 3's batch scale factor over iterations (the paper's Fig. 3).
    pub training_scale_factor: PathBuf,
}

/// Draws the pictures into `OUT/figures`.
pub fn draw(
    out: &Path,
    world: &ScoringData,
    (unscaled_model, unscaled): (&RunModel, &RunEvaluation),
    (scaled_model, scaled): (&RunModel, &RunEvaluation),
    scaled_run: &Path,
) -> anyhow::Result<Figures> {
    let dir = out.join("figures");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let frame_index = draw_frame(
        &dir.join("frame.png"),
        world,
        scaled.frames / 2,
        unscaled_model,
        scaled_model,
    )?;
    let trajectories = match (&unscaled.odometry, &scaled.odometry) {
        (Some(u), Some(s)) => {
            plot_trajectories(
                &[
                    ("scaled model, no alignment", &s.matched_unaligned),
                    ("unscaled model, no alignment", &u.matched_unaligned),
                    ("unscaled model, scale-aligned", &u.matched_scale_aligned),
                ],
                &dir,
                "trajectories",
            )?;
            Some(PathBuf::from("figures/trajectories.png"))
        }
        _ => None,
    };
    let line = |e: &RunEvaluation| {
        e.frame_scales
            .iter()
            .map(|r| (r.frame as f64, r.scale_factor))
            .collect::<Vec<_>>()
    };
    let panel = CurvePanel {
        y_desc: "s = h_known / h".into(),
        lines: vec![
            ("unscaled model".into(), line(unscaled)),
            ("scaled model".into(), line(scaled)),
        ],
    };
    plot_curves(
        "Scale factor of each test frame (1 = metric)",
        "frame",
        vec![panel],
        &dir,
        "scale_factor",
    )?;
    let plots = scaled_run
        .strip_prefix(out)
        .unwrap_or(scaled_run)
        .join("plots");
    Ok(Figures {
        frame: PathBuf::from("figures/frame.png"),
        frame_index,
        trajectories,
        scale_factor: PathBuf::from("figures/scale_factor.png"),
        training_losses: plots.join("losses.png"),
        training_scale_factor: plots.join("scale_factor.png"),
    })
}

/// The test frame at `position`: the image, its exact depth, both models' depth (one colour
/// map, so a depth too small shows too bright) and the scaled model's plane mask, stacked;
/// returns the frame's index.
fn draw_frame(
    path: &Path,
    world: &ScoringData,
    position: usize,
    unscaled_model: &RunModel,
    scaled_model: &RunModel,
) -> anyhow::Result<usize> {
    let (h, w) = scaled_model.size();
    let seq = world.open_sequence((h, w), None)?.sequence;
    let frame = seq
        .frames
        .get(position)
        .with_context(|| format!("the test sequence has no frame at position {position}"))?;
    let rgb = seq.load_frame(position)?;
    let image = ImageF32::from_rgb8(&rgb);
    let predict = |model: &RunModel| -> anyhow::Result<_> {
        model
            .predict(&[&image], &seq.intrinsics, seq.camera_height_m)?
            .into_iter()
            .next()
            .context("no prediction for the frame")
    };
    let (unscaled, scaled) = (predict(unscaled_model)?, predict(scaled_model)?);
    let exact_path = frame
        .depth_path
        .as_ref()
        .context("the test frame has no exact depth")?;
    let exact = read_depth_png(exact_path)?;
    let (wu, hu) = (w as u32, h as u32);
    let mask = scaled.plane_mask.unwrap_or_else(|| vec![0.0; h * w]);
    let panels = [
        rgb.clone(),
        depth_image(&exact.depth_m, exact.width as u32, exact.height as u32)?,
        depth_image(&unscaled.depth_m, wu, hu)?,
        depth_image(&scaled.depth_m, wu, hu)?,
        mask_overlay(&rgb, &mask)?,
    ];
    write_png(path, &stack_vertically(&panels)?)?;
    Ok(frame.index)
}
