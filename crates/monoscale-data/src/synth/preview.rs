//! A picture of one frame for the README: the colour image, its depth (colour-mapped inverse
//! depth) and its ground mask, stacked vertically.

use std::path::Path;

use image::RgbImage;

use super::SynthError;
use super::render::{RenderedFrame, World};
use crate::picture::{depth_image, mask_overlay, stack_vertically, write_png};

/// The three panels of `frame` stacked: colour, depth (sky black), mask (road highlighted over
/// a dimmed copy of the image).
pub fn preview_image(frame: &RenderedFrame) -> Result<RgbImage, SynthError> {
    let (w, h) = frame.rgb.dimensions();
    let mask: Vec<f32> = frame
        .ground_mask
        .iter()
        .map(|&g| f32::from(u8::from(g)))
        .collect();
    Ok(stack_vertically(&[
        frame.rgb.clone(),
        depth_image(&frame.depth_m, w, h)?,
        mask_overlay(&frame.rgb, &mask)?,
    ])?)
}

/// Renders frame `index` of `world` and writes its preview PNG to `path` (atomically).
pub fn write_preview(world: &World, index: usize, path: &Path) -> Result<(), SynthError> {
    write_png(path, &preview_image(&world.render_frame(index)?)?)?;
    Ok(())
}
