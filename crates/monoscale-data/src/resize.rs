//! Resizing frames to the training resolution with an anti-aliasing filter, intrinsics to match.
//!
//! The reference resizes with PIL's `ANTIALIAS` (Lanczos, support widened by the downscale
//! factor); `image`'s Lanczos3 resize widens its kernel the same way when shrinking.

use image::RgbImage;
use image::imageops::FilterType;
use monoscale_geom::Intrinsics;

/// The training resolution, `(width, height)` in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Resolution {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

impl Resolution {
    /// The reference resolution, 640 x 192 (docs/architecture.md, "Reference parameters").
    pub const KITTI_TRAIN: Resolution = Resolution {
        width: 640,
        height: 192,
    };

    /// As a `(width, height)` tuple.
    pub fn wh(&self) -> (u32, u32) {
        (self.width, self.height)
    }
}

/// Resizes an 8-bit RGB image to `to` with Lanczos3 (anti-aliased); a no-op copy when the
/// size already matches.
pub fn resize_rgb8(rgb: &RgbImage, to: Resolution) -> RgbImage {
    if rgb.dimensions() == to.wh() {
        return rgb.clone();
    }
    image::imageops::resize(rgb, to.width, to.height, FilterType::Lanczos3)
}

/// The intrinsics of an image of `native` size `(width, height)` resized to `to` (an error
/// for a zero size).
pub fn resized_intrinsics(
    k: &Intrinsics,
    native: (u32, u32),
    to: Resolution,
) -> Result<Intrinsics, monoscale_geom::GeomError> {
    k.resized(native, to.wh())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resize_keeps_flat_colour_and_antialiases_stripes() {
        let flat = RgbImage::from_pixel(64, 32, image::Rgb([100, 150, 200]));
        let r = resize_rgb8(
            &flat,
            Resolution {
                width: 16,
                height: 8,
            },
        );
        assert_eq!(r.dimensions(), (16, 8));
        assert!(r.pixels().all(|p| p.0 == [100, 150, 200]));
        // One-pixel stripes shrunk 4x must average to grey, not alias to black or white.
        let stripes = RgbImage::from_fn(64, 32, |x, _| {
            image::Rgb([if x % 2 == 0 { 0 } else { 255 }; 3])
        });
        let r = resize_rgb8(
            &stripes,
            Resolution {
                width: 16,
                height: 8,
            },
        );
        for p in r.pixels().skip(17).take(10) {
            assert!((i32::from(p.0[0]) - 128).abs() < 12, "pixel {:?}", p.0);
        }
    }

    #[test]
    fn intrinsics_scale_with_the_resize() {
        let k = Intrinsics::new(718.856, 718.856, 607.1928, 185.2157).unwrap();
        let r = resized_intrinsics(&k, (1241, 376), Resolution::KITTI_TRAIN).unwrap();
        assert!((r.fx - 718.856 * 640.0 / 1241.0).abs() < 1e-9);
        assert!((r.cy - ((185.2157 + 0.5) * 192.0 / 376.0 - 0.5)).abs() < 1e-9);
    }
}
