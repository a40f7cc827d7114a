//! Pictures people look at instead of numbers: colour-mapped depth, a ground mask over a
//! dimmed frame, panels stacked into one PNG (the synthetic world's preview, the demo's report,
//! inference outputs).

use std::path::Path;

use image::codecs::png::PngEncoder;
use image::{ExtendedColorType, ImageEncoder, Rgb, RgbImage};
use monoscale_geom::write_atomic;

use crate::DataError;

/// Control colours of the depth colour map, from far (dark) to near (bright).
const DEPTH_COLOURS: [[f32; 3]; 5] = [
    [0.02, 0.01, 0.08],
    [0.30, 0.06, 0.45],
    [0.75, 0.20, 0.35],
    [0.98, 0.55, 0.15],
    [0.99, 0.95, 0.60],
];
/// Depths at or below this are drawn in the brightest colour, metres.
const NEAR_M: f32 = 2.0;
/// The colour of ground pixels in a mask overlay.
const GROUND_COLOUR: [f32; 3] = [255.0, 70.0, 200.0];

/// The colour map at `x` in `[0, 1]` (piecewise linear through [`DEPTH_COLOURS`]).
fn colour_map(x: f32) -> [u8; 3] {
    let x = x.clamp(0.0, 1.0) * (DEPTH_COLOURS.len() - 1) as f32;
    let i = (x.floor() as usize).min(DEPTH_COLOURS.len() - 2);
    let w = x - i as f32;
    let (a, b) = (DEPTH_COLOURS[i], DEPTH_COLOURS[i + 1]);
    [0, 1, 2].map(|k| ((a[k] + (b[k] - a[k]) * w) * 255.0).round() as u8)
}

/// The colour of a depth in metres: brighter is nearer (square root of inverse depth, so one
/// map reads the same for every image); zero, negative or non-finite depth is black.
pub fn depth_colour(depth_m: f32) -> [u8; 3] {
    if depth_m.is_finite() && depth_m > 0.0 {
        colour_map((NEAR_M / depth_m).sqrt())
    } else {
        [0, 0, 0]
    }
}

/// A `width x height` depth map (row-major, metres) as a colour image.
pub fn depth_image(depth_m: &[f32], width: u32, height: u32) -> Result<RgbImage, DataError> {
    check_len("depth map", depth_m.len(), width, height)?;
    Ok(RgbImage::from_fn(width, height, |x, y| {
        Rgb(depth_colour(depth_m[(y * width + x) as usize]))
    }))
}

/// `frame` dimmed to grey with the mask's weight (in [0, 1], row-major) blended in the ground
/// colour: a soft mask shows as a soft tint.
pub fn mask_overlay(frame: &RgbImage, mask: &[f32]) -> Result<RgbImage, DataError> {
    let (w, h) = frame.dimensions();
    check_len("mask", mask.len(), w, h)?;
    Ok(RgbImage::from_fn(w, h, |x, y| {
        let p = frame.get_pixel(x, y);
        let grey = (f32::from(p[0]) + f32::from(p[1]) + f32::from(p[2])) / 9.0;
        let m = mask[(y * w + x) as usize].clamp(0.0, 1.0);
        Rgb([0, 1, 2].map(|k| (grey + (GROUND_COLOUR[k] - grey) * m).round() as u8))
    }))
}

/// The images one above the other (they must share a width).
pub fn stack_vertically(panels: &[RgbImage]) -> Result<RgbImage, DataError> {
    let width = panels.first().map_or(0, RgbImage::width);
    if let Some(p) = panels.iter().find(|p| p.width() != width) {
        return Err(DataError::Invalid {
            what: "panels",
            message: format!(
                "panels to stack must share a width: {} and {}",
                width,
                p.width()
            ),
        });
    }
    let height = panels.iter().map(RgbImage::height).sum();
    let mut out = RgbImage::new(width, height);
    let mut top = 0;
    for p in panels {
        image::imageops::replace(&mut out, p, 0, i64::from(top));
        top += p.height();
    }
    Ok(out)
}

/// Writes `image` as a PNG at `path`, atomically (temporary file + rename).
pub fn write_png(path: &Path, image: &RgbImage) -> Result<(), DataError> {
    encode_png(
        path,
        image.as_raw(),
        image.width(),
        image.height(),
        ExtendedColorType::Rgb8,
    )
}

/// Writes a mask in [0, 1] (row-major) as an 8-bit grey PNG (0..255) at `path`, atomically.
pub fn write_mask_png(path: &Path, mask: &[f32], width: u32, height: u32) -> Result<(), DataError> {
    check_len("mask", mask.len(), width, height)?;
    let grey: Vec<u8> = mask
        .iter()
        .map(|m| (m.clamp(0.0, 1.0) * 255.0).round() as u8)
        .collect();
    encode_png(path, &grey, width, height, ExtendedColorType::L8)
}

fn encode_png(
    path: &Path,
    raw: &[u8],
    width: u32,
    height: u32,
    colour: ExtendedColorType,
) -> Result<(), DataError> {
    let mut bytes = Vec::new();
    PngEncoder::new(&mut bytes)
        .write_image(raw, width, height, colour)
        .map_err(|source| DataError::Image {
            path: path.to_path_buf(),
            source,
        })?;
    write_atomic(path, &bytes)?;
    Ok(())
}

fn check_len(what: &str, len: usize, width: u32, height: u32) -> Result<(), DataError> {
    if len == width as usize * height as usize {
        Ok(())
    } else {
        Err(DataError::Invalid {
            what: "picture",
            message: format!("a {what} of {len} values is not {width}x{height}"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colour_map_runs_dark_to_bright() {
        let lum = |c: [u8; 3]| u32::from(c[0]) + u32::from(c[1]) + u32::from(c[2]);
        let samples: Vec<u32> = (0..=10).map(|i| lum(colour_map(i as f32 / 10.0))).collect();
        assert!(samples.windows(2).all(|w| w[1] >= w[0]), "{samples:?}");
        assert_eq!(depth_colour(f32::NAN), [0, 0, 0]);
        assert_eq!(depth_colour(0.0), [0, 0, 0]);
        assert!(lum(depth_colour(3.0)) > lum(depth_colour(30.0)));
    }

    #[test]
    fn overlay_tints_ground_and_stacking_checks_widths() {
        let frame = RgbImage::from_pixel(2, 1, Rgb([90, 90, 90]));
        let overlay = mask_overlay(&frame, &[0.0, 1.0]).unwrap();
        assert_eq!(overlay.get_pixel(0, 0).0, [30, 30, 30]);
        assert_eq!(overlay.get_pixel(1, 0).0, [255, 70, 200]);
        assert!(mask_overlay(&frame, &[0.0]).is_err());
        let stacked = stack_vertically(&[frame.clone(), overlay]).unwrap();
        assert_eq!(stacked.dimensions(), (2, 2));
        assert_eq!(stacked.get_pixel(1, 1).0, [255, 70, 200]);
        let err = stack_vertically(&[frame, RgbImage::new(3, 1)]).unwrap_err();
        assert!(err.to_string().contains("share a width"), "{err}");
    }
}
