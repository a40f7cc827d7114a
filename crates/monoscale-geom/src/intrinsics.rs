//! Pinhole intrinsics and how they change when an image is resized or flipped.

use nalgebra::{Matrix3, Point2, Point3};

use crate::GeomError;

/// Pinhole intrinsics in pixels: `u = fx x / z + cx`, `v = fy y / z + cy`.
///
/// Pixel centres sit at integer coordinates (as in OpenCV and KITTI's calibration): pixel
/// `u` covers `[u - 1/2, u + 1/2]`, so an image `W` pixels wide spans `[-1/2, W - 1/2]`.
/// Hence a resize by `s` maps a principal point `c` to `(c + 1/2) s - 1/2` (the image's edges
/// stay its edges) and a horizontal flip maps pixel `u` to `W - 1 - u`, so `cx` to
/// `W - 1 - cx` (docs/architecture.md, "Units and frames").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Focal length along `u`, pixels.
    pub fx: f64,
    /// Focal length along `v`, pixels.
    pub fy: f64,
    /// Principal point, `u` coordinate, pixels.
    pub cx: f64,
    /// Principal point, `v` coordinate, pixels.
    pub cy: f64,
}

impl Intrinsics {
    /// Builds intrinsics, rejecting non-finite values and non-positive focal lengths.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64) -> Result<Self, GeomError> {
        let all_finite = [fx, fy, cx, cy].iter().all(|x| x.is_finite());
        if !all_finite || fx <= 0.0 || fy <= 0.0 {
            return Err(GeomError::Invalid(format!(
                "intrinsics need finite values and positive focal lengths, got fx={fx} fy={fy} cx={cx} cy={cy}"
            )));
        }
        Ok(Self { fx, fy, cx, cy })
    }

    /// KITTI-like intrinsics for a `width` x `height` image: `fx = 0.58 W`, `fy = 1.92 H`,
    /// `cx = 0.5 W`, `cy = 0.5 H` (the synthetic world's default, docs/architecture.md, "The synthetic world").
    pub fn kitti_like(width: u32, height: u32) -> Self {
        let (w, h) = (f64::from(width), f64::from(height));
        Self {
            fx: 0.58 * w,
            fy: 1.92 * h,
            cx: 0.5 * w,
            cy: 0.5 * h,
        }
    }

    /// The 3x3 matrix `K`.
    pub fn matrix(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// The intrinsics after resizing an image from `from` to `to` (both `(width, height)`):
    /// `f -> f s`, `c -> (c + 1/2) s - 1/2` per axis. A zero size is an error.
    pub fn resized(&self, from: (u32, u32), to: (u32, u32)) -> Result<Self, GeomError> {
        if [from.0, from.1, to.0, to.1].contains(&0) {
            return Err(GeomError::Invalid(format!(
                "cannot resize intrinsics from {}x{} to {}x{}: image sizes must be at least 1 pixel",
                from.0, from.1, to.0, to.1
            )));
        }
        let sx = f64::from(to.0) / f64::from(from.0);
        let sy = f64::from(to.1) / f64::from(from.1);
        let centre = |c: f64, s: f64| (c + 0.5) * s - 0.5;
        Ok(Self {
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: centre(self.cx, sx),
            cy: centre(self.cy, sy),
        })
    }

    /// The intrinsics after cropping `left` columns and `top` rows off the image.
    pub fn cropped(&self, left: f64, top: f64) -> Self {
        Self {
            cx: self.cx - left,
            cy: self.cy - top,
            ..*self
        }
    }

    /// The intrinsics of the horizontally flipped image of width `width`: pixel `u` becomes
    /// `W - 1 - u`, so `cx -> W - 1 - cx`.
    pub fn flipped_horizontally(&self, width: u32) -> Self {
        Self {
            cx: f64::from(width) - 1.0 - self.cx,
            ..*self
        }
    }

    /// Projects a camera-frame point to a pixel; `None` when the point is not in front (`z <= 0`).
    pub fn project(&self, point_in_camera: &Point3<f64>) -> Option<Point2<f64>> {
        if point_in_camera.z <= 0.0 {
            return None;
        }
        let inv_z = 1.0 / point_in_camera.z;
        Some(Point2::new(
            self.fx * point_in_camera.x * inv_z + self.cx,
            self.fy * point_in_camera.y * inv_z + self.cy,
        ))
    }

    /// Back-projects pixel `(u, v)` with depth `depth_m` (the z coordinate, not the ray length).
    pub fn backproject(&self, pixel: &Point2<f64>, depth_m: f64) -> Point3<f64> {
        Point3::new(
            (pixel.x - self.cx) / self.fx * depth_m,
            (pixel.y - self.cy) / self.fy * depth_m,
            depth_m,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn kitti_like_matches_design_numbers_at_192x640() {
        let k = Intrinsics::kitti_like(640, 192);
        assert_relative_eq!(k.fx, 371.2, epsilon = 1e-9);
        assert_relative_eq!(k.fy, 368.64, epsilon = 1e-9);
        assert_relative_eq!(k.cx, 320.0);
        assert_relative_eq!(k.cy, 96.0);
    }

    #[test]
    fn project_inverts_backproject() {
        let k = Intrinsics::new(700.0, 710.0, 600.0, 180.0).unwrap();
        let p = Point2::new(123.4, 56.7);
        let q = k.project(&k.backproject(&p, 12.5)).unwrap();
        assert_relative_eq!(p, q, epsilon = 1e-9);
    }

    #[test]
    fn resize_keeps_the_image_edges_and_the_centre_pixel() {
        let k = Intrinsics::new(700.0, 710.0, 600.0, 180.0).unwrap();
        let r = k.resized((1240, 376), (620, 188)).unwrap();
        assert_relative_eq!(r.fx, 350.0);
        assert_relative_eq!(r.fy, 355.0);
        // The left edge u = -1/2 stays the left edge; pixel 600's centre lands half-way
        // between the new pixels 299 and 300.
        assert_relative_eq!(r.cx, 299.75);
        assert_relative_eq!(r.cy, 89.75);
        // A principal point on the image's centre stays on the centre: (W - 1) / 2.
        let centred = Intrinsics::new(700.0, 700.0, 619.5, 187.5).unwrap();
        let r = centred.resized((1240, 376), (640, 192)).unwrap();
        assert_relative_eq!(r.cx, 319.5, epsilon = 1e-9);
        assert_relative_eq!(r.cy, 95.5, epsilon = 1e-9);
    }

    #[test]
    fn resize_refuses_a_zero_size() {
        let k = Intrinsics::new(700.0, 710.0, 600.0, 180.0).unwrap();
        for (from, to) in [((0, 376), (640, 192)), ((1240, 376), (640, 0))] {
            let err = k.resized(from, to).unwrap_err().to_string();
            assert!(err.contains("at least 1 pixel"), "{err}");
        }
    }

    #[test]
    fn crop_moves_every_projection_by_the_offset() {
        let k = Intrinsics::new(700.0, 710.0, 600.0, 180.0).unwrap();
        let cropped = k.cropped(40.0, 100.0);
        let point = Point3::new(-2.0, 1.5, 9.0);
        let (full, crop) = (k.project(&point).unwrap(), cropped.project(&point).unwrap());
        assert_relative_eq!(crop.x, full.x - 40.0, epsilon = 1e-9);
        assert_relative_eq!(crop.y, full.y - 100.0, epsilon = 1e-9);
        assert_eq!((cropped.fx, cropped.fy), (k.fx, k.fy));
    }

    #[test]
    fn flip_maps_pixel_u_to_w_minus_1_minus_u() {
        let k = Intrinsics::new(400.0, 400.0, 300.0, 100.0).unwrap();
        let flipped = k.flipped_horizontally(640);
        // A point seen at pixel column 0 in the image is seen, mirrored, at column 639 of the
        // flipped one (what `image::imageops::flip_horizontal` does to the pixels).
        let point = k.backproject(&Point2::new(0.0, 40.0), 8.0);
        let mirrored = Point3::new(-point.x, point.y, point.z);
        assert_relative_eq!(flipped.project(&mirrored).unwrap().x, 639.0, epsilon = 1e-9);
        // And the principal point's column mirrors the same way: 300 -> 339.
        assert_relative_eq!(flipped.cx, 339.0);
    }

    #[test]
    fn behind_camera_does_not_project() {
        let k = Intrinsics::kitti_like(640, 192);
        assert!(k.project(&Point3::new(0.0, 0.0, -1.0)).is_none());
        assert!(k.project(&Point3::new(0.0, 0.0, 0.0)).is_none());
    }

    #[test]
    fn rejects_bad_focal_length() {
        assert!(Intrinsics::new(0.0, 1.0, 0.0, 0.0).is_err());
        assert!(Intrinsics::new(f64::NAN, 1.0, 0.0, 0.0).is_err());
    }
}
