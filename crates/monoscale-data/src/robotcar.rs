//! Oxford RobotCar reader: the Bumblebee's centre camera (`RUN/stereo/centre/<µs>.png`, raw
//! Bayer GBRG mosaics named by their microsecond timestamps), processed the way the RobotCar
//! SDK's `load_image` does and then cropped as the reference does:
//!
//! 1. bilinear demosaicing (`colour_demosaicing`'s bilinear kernels and scipy's default
//!    `reflect` borders);
//! 2. undistortion through the SDK's look-up table (bilinear sampling, black outside);
//! 3. truncation to 8 bits (the SDK's `astype(np.uint8)`, but saturating where its cast wraps);
//! 4. the row crop `200 : -165` (rows 200 to `H - 165`), `cy` moved up by 200.
//!
//! Files read (all in the SDK's formats):
//! - camera model `models/stereo_narrow_left.txt`: line 1 `fx fy cx cy` (pixels, of the
//!   undistorted image), then 4 lines of `G_camera_image` (image/optical frame into the SDK's
//!   x-forward camera frame);
//! - look-up table `models/stereo_narrow_left_distortion_lut.bin`: `2 W H` little-endian
//!   `f64` with no header, **planar**: first the `W H` source columns `u`, then the `W H`
//!   source rows `v`, both row-major over the undistorted image and 0-based (the SDK reads it
//!   with `np.fromfile(.., np.double).reshape([2, N])`). The image size is not stored, so it
//!   must match the frames' size;
//! - poses `RUN/gps/ins.csv` or `RUN/gps/rtk.csv`: a header naming the columns, of which
//!   `timestamp` (µs), `northing`, `easting`, `down` (m) and `roll`, `pitch`, `yaw` (rad) are
//!   used; the pose is `T_world_ins = [Rz(yaw) Ry(pitch) Rx(roll) | (n, e, d)]`, interpolated to
//!   each image time (position linearly, orientation by slerp), as the SDK's
//!   `interpolate_ins_poses` does;
//! - extrinsics (optional) `extrinsics/stereo.txt` and `extrinsics/ins.txt`: `x y z roll pitch
//!   yaw`, combined as the SDK does (`G_camera_ins = T(stereo.txt) T(ins.txt)`).
//!
//! Camera poses are `T_world_cam = T_world_ins(t) G_camera_ins^-1 G_camera_image`, re-based so
//! that the first frame is the identity. Static frames are dropped with the reference's pose
//! rule when poses exist. The camera height defaults to 1.52 m (docs/architecture.md,
//! "Reference parameters").
//!
//! `tests/fixtures/robotcar` holds the SDK pipeline's output on a small mosaic and LUT
//! (`tools/make_robotcar_fixture.py`); the decoder reproduces it exactly.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use image::RgbImage;
use monoscale_geom::nalgebra::{Matrix4, Translation3, UnitQuaternion, Vector3};
use monoscale_geom::{Intrinsics, Pose};

use crate::DataError;
use crate::kitti_raw::rigid_pose;
use crate::listing::{list_images, parse_f64, read_text};
use crate::sample::{Frame, FrameDecoder, Sequence, SequenceOptions};
use crate::static_frames::{PoseRule, remove_static_by_pose};

/// RobotCar's camera height above the road, metres (docs/architecture.md, "Reference parameters").
pub const ROBOTCAR_CAMERA_HEIGHT_M: f64 = 1.52;

/// The SDK's camera-model name of the stereo centre camera.
pub const STEREO_CENTRE_MODEL: &str = "stereo_narrow_left";

/// Rows cut off the top and bottom of the undistorted image (bonnet and sky).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RowCrop {
    /// Rows removed at the top.
    pub top: u32,
    /// Rows removed at the bottom.
    pub bottom: u32,
}

impl Default for RowCrop {
    /// The reference's crop, rows `200 : -165`.
    fn default() -> Self {
        Self {
            top: 200,
            bottom: 165,
        }
    }
}

/// Which colour a GBRG mosaic samples at `(x, y)`: 0 red, 1 green, 2 blue.
fn gbrg_colour(x: usize, y: usize) -> usize {
    match (y % 2, x % 2) {
        (0, 1) => 2,
        (1, 0) => 0,
        _ => 1,
    }
}

/// Index `i` (at most one step outside) of an axis of length `n` extended by reflection about
/// the edge, repeating it (`scipy.ndimage.convolve`'s default mode `reflect`: `-1 -> 0`,
/// `n -> n - 1`), as `colour_demosaicing` convolves. This breaks the Bayer parity at the
/// border, so border pixels lose part of the missing colours (as in the SDK's images).
fn reflect(i: isize, n: usize) -> usize {
    i.clamp(0, n.saturating_sub(1) as isize) as usize
}

/// Bilinear demosaicing of a GBRG Bayer mosaic (`width * height` bytes, row-major): each
/// colour plane is the mosaic masked to that colour, convolved with `[0 1 0; 1 4 1; 0 1 0] / 4`
/// (green) or `[1 2 1; 2 4 2; 1 2 1] / 4` (red, blue) with reflected borders. Returns
/// interleaved RGB `f32` in 0..=255 for the whole image, of which only `rows` are computed
/// (the others are 0). A mosaic of another size than `width * height` is an error.
pub fn demosaic_gbrg(
    raw: &[u8],
    width: usize,
    height: usize,
    rows: Range<usize>,
) -> Result<Vec<f32>, DataError> {
    const GREEN: [[f32; 3]; 3] = [[0.0, 1.0, 0.0], [1.0, 4.0, 1.0], [0.0, 1.0, 0.0]];
    const RED_BLUE: [[f32; 3]; 3] = [[1.0, 2.0, 1.0], [2.0, 4.0, 2.0], [1.0, 2.0, 1.0]];
    if raw.len() != width * height {
        return Err(DataError::Invalid {
            what: "Bayer mosaic",
            message: format!("{} bytes for {width}x{height}", raw.len()),
        });
    }
    let mut out = vec![0.0f32; width * height * 3];
    // The kernels at a border pixel, where the reflection changes which sites are neighbours.
    let at_border = |x: usize, y: usize| {
        let mut acc = [0.0f32; 3];
        for (dy, row) in (-1isize..=1).zip(0..3) {
            let yy = reflect(y as isize + dy, height);
            for (dx, col) in (-1isize..=1).zip(0..3) {
                let xx = reflect(x as isize + dx, width);
                let c = gbrg_colour(xx, yy);
                let kernel = if c == 1 { &GREEN } else { &RED_BLUE };
                acc[c] += kernel[row][col] * f32::from(raw[yy * width + xx]);
            }
        }
        acc.map(|a| a / 4.0)
    };
    for y in rows.start..rows.end.min(height) {
        for x in 0..width {
            let rgb = if x == 0 || y == 0 || x + 1 == width || y + 1 == height {
                at_border(x, y)
            } else {
                interior_gbrg(raw, width, x, y)
            };
            let o = (y * width + x) * 3;
            out[o..o + 3].copy_from_slice(&rgb);
        }
    }
    Ok(out)
}

/// The same kernels away from the border, written out per site (the sums are exact in `f32`,
/// so the result is bit-identical): the missing colours are the means of the 2 or 4
/// neighbours of that colour.
fn interior_gbrg(raw: &[u8], width: usize, x: usize, y: usize) -> [f32; 3] {
    let p = |dx: isize, dy: isize| {
        f32::from(raw[(y as isize + dy) as usize * width + (x as isize + dx) as usize])
    };
    let centre = p(0, 0);
    let vertical = (p(0, -1) + p(0, 1)) / 2.0;
    let horizontal = (p(-1, 0) + p(1, 0)) / 2.0;
    match (y % 2, x % 2) {
        // Green on a green-blue row: red above and below, blue left and right.
        (0, 0) => [vertical, centre, horizontal],
        // Green on a red-green row: red left and right, blue above and below.
        (1, 1) => [horizontal, centre, vertical],
        _ => {
            let cross = (p(-1, 0) + p(1, 0) + p(0, -1) + p(0, 1)) / 4.0;
            let diagonal = (p(-1, -1) + p(1, -1) + p(-1, 1) + p(1, 1)) / 4.0;
            if y.is_multiple_of(2) {
                [diagonal, cross, centre] // blue site
            } else {
                [centre, cross, diagonal] // red site
            }
        }
    }
}

/// The SDK's undistortion look-up table: for each pixel of the undistorted image, where to
/// sample the distorted one.
#[derive(Debug, Clone, PartialEq)]
pub struct UndistortLut {
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
    /// Source column of each output pixel (row-major), 0-based.
    pub u: Vec<f64>,
    /// Source row of each output pixel (row-major), 0-based.
    pub v: Vec<f64>,
}

impl UndistortLut {
    /// Reads a LUT file for `width x height` images (format in the module docs); a file whose
    /// size does not fit, or a non-finite entry, is an error naming the file.
    pub fn read(path: &Path, width: usize, height: usize) -> Result<Self, DataError> {
        let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
        let n = width * height;
        if bytes.len() != 16 * n {
            return Err(DataError::parse(
                path,
                0,
                format!(
                    "{} bytes, but a LUT for {width}x{height} images is 2 x {n} f64 = {} bytes",
                    bytes.len(),
                    16 * n
                ),
            ));
        }
        let values: Vec<f64> = bytes
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
            .collect();
        if let Some(i) = values.iter().position(|x| !x.is_finite()) {
            return Err(DataError::parse(
                path,
                0,
                format!("entry {i} is {}, expected a pixel coordinate", values[i]),
            ));
        }
        let (u, v) = values.split_at(n);
        Ok(Self {
            width,
            height,
            u: u.to_vec(),
            v: v.to_vec(),
        })
    }

    /// The rows of the distorted image that output `rows` sample (bilinearly: `floor(v)` and
    /// the row below), the only ones that need demosaicing.
    pub fn source_rows(&self, rows: Range<usize>) -> Range<usize> {
        let h = self.height as f64;
        let end = rows.end.min(self.height);
        let (lo, hi) = self.v[rows.start.min(end) * self.width..end * self.width]
            .iter()
            .filter(|v| (0.0..=h - 1.0).contains(*v))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        if lo > hi {
            return 0..0;
        }
        lo.floor() as usize..(hi.floor() as usize + 2).min(self.height)
    }

    /// Undistorts output `rows` of an interleaved RGB image of the LUT's size: each output
    /// pixel samples the input bilinearly at `(u, v)`; samples outside `[0, W-1] x [0, H-1]`
    /// are 0 (the SDK's `map_coordinates(order=1)` with its constant mode), in `f64` as the
    /// SDK computes. Returns those rows only; an image of another size is an error.
    pub fn apply(&self, rgb: &[f32], rows: Range<usize>) -> Result<Vec<f64>, DataError> {
        let (w, h) = (self.width, self.height);
        if w == 0 || h == 0 || rgb.len() != w * h * 3 {
            return Err(DataError::Invalid {
                what: "undistortion input",
                message: format!(
                    "{} values, expected 3 x {w} x {h} for the LUT's image size",
                    rgb.len()
                ),
            });
        }
        let end = rows.end.min(h);
        let rows = rows.start.min(end)..end;
        let mut out = vec![0.0f64; rows.len() * w * 3];
        let first = rows.start * w;
        let lut = self.u[first..rows.end * w].iter().zip(&self.v[first..]);
        for (i, (&u, &v)) in lut.enumerate() {
            if !(u >= 0.0 && v >= 0.0 && u <= (w - 1) as f64 && v <= (h - 1) as f64) {
                continue;
            }
            let (x0, y0) = (u.floor() as usize, v.floor() as usize);
            let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
            let (fx, fy) = (u - x0 as f64, v - y0 as f64);
            let at = |x: usize, y: usize, c: usize| f64::from(rgb[(y * w + x) * 3 + c]);
            for c in 0..3 {
                let top = at(x0, y0, c) * (1.0 - fx) + at(x1, y0, c) * fx;
                let bottom = at(x0, y1, c) * (1.0 - fx) + at(x1, y1, c) * fx;
                out[i * 3 + c] = top * (1.0 - fy) + bottom * fy;
            }
        }
        Ok(out)
    }
}

/// The SDK camera model: intrinsics of the undistorted image and `G_camera_image`.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraModel {
    /// `fx fy cx cy` of the undistorted (uncropped) image.
    pub intrinsics: Intrinsics,
    /// The optical (x right, y down, z forward) frame into the SDK's x-forward camera frame.
    pub g_camera_image: Matrix4<f64>,
}

/// Parses the whitespace-separated numbers of line `line` (1-based) of `path`, exactly `n`.
fn numbers(text: &str, path: &Path, line: usize, n: usize) -> Result<Vec<f64>, DataError> {
    let fields: Vec<&str> = text.split_whitespace().collect();
    if fields.len() != n {
        return Err(DataError::parse(
            path,
            line,
            format!("{} numbers, expected {n}", fields.len()),
        ));
    }
    fields
        .iter()
        .map(|f| parse_f64(f, path, line, "value"))
        .collect()
}

/// Reads an SDK camera-model file (`fx fy cx cy`, then the 4x4 `G_camera_image`).
pub fn read_camera_model(path: &Path) -> Result<CameraModel, DataError> {
    let text = read_text(path)?;
    let lines: Vec<(usize, &str)> = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l))
        .filter(|(_, l)| !l.trim().is_empty())
        .collect();
    if lines.len() != 5 {
        return Err(DataError::parse(
            path,
            0,
            format!(
                "{} non-empty lines, expected 5 (`fx fy cx cy`, then 4 rows of G_camera_image)",
                lines.len()
            ),
        ));
    }
    let k = numbers(lines[0].1, path, lines[0].0, 4)?;
    let intrinsics = Intrinsics::new(k[0], k[1], k[2], k[3])
        .map_err(|e| DataError::parse(path, lines[0].0, e.to_string()))?;
    let mut g = Vec::with_capacity(16);
    for &(n, l) in &lines[1..] {
        g.extend(numbers(l, path, n, 4)?);
    }
    Ok(CameraModel {
        intrinsics,
        g_camera_image: Matrix4::from_row_slice(&g),
    })
}

/// The SDK's `build_se3_transform([x, y, z, roll, pitch, yaw])`: rotation
/// `Rz(yaw) Ry(pitch) Rx(roll)`, then the translation.
pub fn se3_from_xyzrpy(v: &[f64; 6]) -> Pose {
    let [x, y, z, roll, pitch, yaw] = *v;
    let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), pitch)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), roll);
    Pose::from_parts(Translation3::new(x, y, z), rotation)
}

/// Reads an SDK extrinsics file (first line `x y z roll pitch yaw`).
pub fn read_extrinsics(path: &Path) -> Result<Pose, DataError> {
    let text = read_text(path)?;
    let first = text.lines().next().unwrap_or_default();
    let v = numbers(first, path, 1, 6)?;
    Ok(se3_from_xyzrpy(&[v[0], v[1], v[2], v[3], v[4], v[5]]))
}

/// One row of an INS or RTK file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimedPose {
    /// Timestamp, microseconds.
    pub time_us: i64,
    /// `T_world_ins` (world: northing, easting, down).
    pub t_world_ins: Pose,
}

/// The columns of an INS/RTK file that poses are built from, in `se3_from_xyzrpy` order.
const POSE_COLUMNS: [&str; 6] = ["northing", "easting", "down", "roll", "pitch", "yaw"];

/// Reads `ins.csv` or `rtk.csv` (columns found by the header's names); timestamps must
/// increase. Errors name the file, the line and the column.
pub fn read_ins_csv(path: &Path) -> Result<Vec<TimedPose>, DataError> {
    let text = read_text(path)?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines
        .next()
        .ok_or_else(|| DataError::parse(path, 1, "empty file, expected a CSV header"))?;
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let column = |name: &str| {
        names.iter().position(|n| *n == name).ok_or_else(|| {
            DataError::parse(
                path,
                1,
                format!("no `{name}` column in the header `{header}`"),
            )
        })
    };
    let time_col = column("timestamp")?;
    let cols: Vec<usize> = POSE_COLUMNS
        .iter()
        .map(|n| column(n))
        .collect::<Result<_, _>>()?;
    let mut out: Vec<TimedPose> = Vec::new();
    for (i, line) in lines {
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != names.len() {
            return Err(DataError::parse(
                path,
                i + 1,
                format!("{} fields, the header has {}", fields.len(), names.len()),
            ));
        }
        let time_us: i64 = fields[time_col].parse().map_err(|_| {
            DataError::parse(
                path,
                i + 1,
                format!("timestamp `{}` is not an integer (µs)", fields[time_col]),
            )
        })?;
        if let Some(prev) = out.last()
            && time_us <= prev.time_us
        {
            return Err(DataError::parse(
                path,
                i + 1,
                format!(
                    "timestamp {time_us} does not increase (previous {})",
                    prev.time_us
                ),
            ));
        }
        let mut v = [0.0; 6];
        for ((o, &c), name) in v.iter_mut().zip(&cols).zip(POSE_COLUMNS) {
            *o = parse_f64(fields[c], path, i + 1, name)?;
        }
        out.push(TimedPose {
            time_us,
            t_world_ins: se3_from_xyzrpy(&v),
        });
    }
    Ok(out)
}

/// The pose at `time_us` between the bracketing rows: translation interpolated linearly,
/// rotation by slerp. `None` outside the rows' time range (or for a half-turn between two
/// rows, where slerp is undefined).
pub fn interpolate_pose(poses: &[TimedPose], time_us: i64) -> Option<Pose> {
    let after = poses.partition_point(|p| p.time_us < time_us);
    let b = poses.get(after)?;
    if b.time_us == time_us {
        return Some(b.t_world_ins);
    }
    let a = poses.get(after.checked_sub(1)?)?;
    let alpha = (time_us - a.time_us) as f64 / (b.time_us - a.time_us) as f64;
    let ta = a.t_world_ins.translation.vector;
    let tb = b.t_world_ins.translation.vector;
    let rotation = a
        .t_world_ins
        .rotation
        .try_slerp(&b.t_world_ins.rotation, alpha, 1e-12)?;
    Some(Pose::from_parts(
        Translation3::from(ta + (tb - ta) * alpha),
        rotation,
    ))
}

/// Turns raw RobotCar frames into demosaiced, undistorted, cropped RGB images.
#[derive(Debug, Clone)]
pub struct RobotCarDecoder {
    lut: UndistortLut,
    lut_path: PathBuf,
    crop: RowCrop,
    /// Output rows kept by the crop.
    kept_rows: Range<usize>,
    /// Distorted rows those sample: only these are demosaiced.
    source_rows: Range<usize>,
}

impl RobotCarDecoder {
    /// A decoder with `lut` (read from `lut_path`, named in errors) and `crop`.
    pub fn new(lut: UndistortLut, lut_path: PathBuf, crop: RowCrop) -> Self {
        let kept_rows =
            (crop.top as usize).min(lut.height)..lut.height.saturating_sub(crop.bottom as usize);
        let source_rows = lut.source_rows(kept_rows.clone());
        Self {
            lut,
            lut_path,
            crop,
            kept_rows,
            source_rows,
        }
    }
}

impl FrameDecoder for RobotCarDecoder {
    fn native_size(&self, path: &Path, file_size: (u32, u32)) -> Result<(u32, u32), DataError> {
        let (w, h) = file_size;
        if (w as usize, h as usize) != (self.lut.width, self.lut.height) {
            return Err(DataError::parse(
                path,
                0,
                format!(
                    "image is {w}x{h} but the undistortion LUT {} is for {}x{} images",
                    self.lut_path.display(),
                    self.lut.width,
                    self.lut.height
                ),
            ));
        }
        let cut = self.crop.top + self.crop.bottom;
        if h <= cut || w < 2 {
            return Err(DataError::parse(
                path,
                0,
                format!(
                    "image is {w}x{h}: the row crop {}:-{} needs more than {cut} rows (and 2 columns)",
                    self.crop.top, self.crop.bottom
                ),
            ));
        }
        Ok((w, h - cut))
    }

    fn decode(&self, path: &Path) -> Result<RgbImage, DataError> {
        let img = image::open(path).map_err(|source| DataError::Image {
            path: path.to_path_buf(),
            source,
        })?;
        let image::DynamicImage::ImageLuma8(raw) = img else {
            return Err(DataError::parse(
                path,
                0,
                format!(
                    "found {:?}, expected an 8-bit single-channel Bayer (GBRG) mosaic",
                    img.color()
                ),
            ));
        };
        let (w, h) = self.native_size(path, raw.dimensions())?;
        let (w, full_h) = (w as usize, raw.height() as usize);
        let mosaic = demosaic_gbrg(raw.as_raw(), w, full_h, self.source_rows.clone())?;
        let rgb = self.lut.apply(&mosaic, self.kept_rows.clone())?;
        // `as u8` truncates like the SDK's `astype(np.uint8)`; it also saturates where the SDK's
        // cast wraps (border values above 255 from the reflected demosaicing).
        let bytes: Vec<u8> = rgb.iter().map(|&x| x as u8).collect();
        RgbImage::from_raw(w as u32, h, bytes).ok_or_else(|| DataError::Invalid {
            what: "RobotCar frame",
            message: format!("{}: decoded buffer does not fit {w}x{h}", path.display()),
        })
    }
}

/// Where a RobotCar run's files are, and how it is processed.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotCarSource {
    /// The image folder (`RUN/stereo/centre`).
    pub images: PathBuf,
    /// The SDK camera-model file (`models/stereo_narrow_left.txt`).
    pub camera_model: PathBuf,
    /// The SDK undistortion LUT (`models/stereo_narrow_left_distortion_lut.bin`).
    pub lut: PathBuf,
    /// `RUN/gps/ins.csv` or `RUN/gps/rtk.csv`; `None` for no poses.
    pub poses: Option<PathBuf>,
    /// The SDK extrinsics folder (`stereo.txt`, `ins.txt`); `None` puts the camera at the INS
    /// with the INS axes (x forward, y right, z down).
    pub extrinsics: Option<PathBuf>,
    /// The row crop.
    pub crop: RowCrop,
    /// Static frames are dropped with this pose rule when poses exist; `None` keeps them.
    pub static_rule: Option<PoseRule>,
}

impl RobotCarSource {
    /// The stereo centre camera of run directory `run`, with the SDK `models` folder: images
    /// in `run/stereo/centre`, poses from `run/gps/ins.csv` when it exists, no extrinsics,
    /// the reference's crop and static-frame rule.
    pub fn stereo_centre(run: &Path, models: &Path) -> Self {
        let ins = run.join("gps/ins.csv");
        Self {
            images: run.join("stereo/centre"),
            camera_model: models.join(format!("{STEREO_CENTRE_MODEL}.txt")),
            lut: models.join(format!("{STEREO_CENTRE_MODEL}_distortion_lut.bin")),
            poses: ins.is_file().then_some(ins),
            extrinsics: None,
            crop: RowCrop::default(),
            static_rule: Some(PoseRule::default()),
        }
    }

    /// `G_camera_ins^-1 G_camera_image`: the optical frame into the INS frame.
    fn t_ins_optical(&self, model: &CameraModel) -> Result<Pose, DataError> {
        let t_camera_ins = match &self.extrinsics {
            Some(dir) => {
                read_extrinsics(&dir.join("stereo.txt"))? * read_extrinsics(&dir.join("ins.txt"))?
            }
            None => Pose::identity(),
        };
        Ok(t_camera_ins.inverse() * rigid_pose(&model.g_camera_image, &self.camera_model)?)
    }

    /// Opens the run as a sequence at `options.resolution`, frames in time order.
    pub fn open(&self, options: &SequenceOptions) -> Result<Sequence, DataError> {
        let model = read_camera_model(&self.camera_model)?;
        let mut frames = Vec::new();
        let mut times_us = Vec::new();
        for (i, path) in list_images(&self.images)?.into_iter().enumerate() {
            let stem = path
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or_default();
            let time_us: i64 = stem.parse().map_err(|_| {
                DataError::parse(
                    &path,
                    0,
                    "RobotCar frames are named by their timestamp in µs, e.g. 1418381798113072.png",
                )
            })?;
            frames.push(Frame {
                timestamp_s: Some(time_us as f64 * 1e-6),
                ..Frame::new(path, i)
            });
            times_us.push(time_us);
        }
        if let Some(pose_path) = &self.poses {
            let poses = read_ins_csv(pose_path)?;
            let t_ins_optical = self.t_ins_optical(&model)?;
            let mut first: Option<Pose> = None;
            for (f, &time_us) in frames.iter_mut().zip(&times_us) {
                let t_world_ins = interpolate_pose(&poses, time_us).ok_or_else(|| {
                    DataError::parse(
                        &f.path,
                        0,
                        format!(
                            "image time {time_us} µs is outside the poses of {} ({} .. {} µs)",
                            pose_path.display(),
                            poses.first().map_or(0, |p| p.time_us),
                            poses.last().map_or(0, |p| p.time_us)
                        ),
                    )
                })?;
                let t_world_cam = t_world_ins * t_ins_optical;
                let t_first_world = first.get_or_insert(t_world_cam.inverse());
                f.t_world_cam = Some(*t_first_world * t_world_cam);
            }
        }
        let size = frames
            .iter()
            .find_map(|f| crate::image_buf::image_dimensions(&f.path).ok())
            .ok_or_else(|| DataError::TooFewFrames {
                path: self.images.clone(),
                found: 0,
                needed: crate::sample::SAMPLE_FRAMES,
            })?;
        let lut = UndistortLut::read(&self.lut, size.0 as usize, size.1 as usize)?;
        let decoder = RobotCarDecoder::new(lut, self.lut.clone(), self.crop);
        let intrinsics = model.intrinsics.cropped(0.0, f64::from(self.crop.top));
        let mut seq = Sequence::with_decoder(
            format!("robotcar/{}", self.images.display()),
            self.images.clone(),
            frames,
            intrinsics,
            ROBOTCAR_CAMERA_HEIGHT_M,
            options,
            Arc::new(decoder),
        )?;
        if let (Some(rule), Some(_)) = (&self.static_rule, &self.poses) {
            let dropped = remove_static_by_pose(&mut seq, rule)?;
            if dropped > 0 {
                log::info!("{}: dropped {dropped} static frame(s)", seq.name);
            }
        }
        Ok(seq)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_colour_demosaics_exactly_inside_and_as_scipy_reflects_at_the_borders() {
        let (w, h) = (6, 5);
        let rgb = [200u8, 100, 50];
        let raw: Vec<u8> = (0..w * h).map(|i| rgb[gbrg_colour(i % w, i / w)]).collect();
        let out = demosaic_gbrg(&raw, w, h, 0..h).unwrap();
        for y in 1..h - 1 {
            for x in 1..w - 1 {
                assert_eq!(
                    out[(y * w + x) * 3..][..3],
                    [200.0, 100.0, 50.0],
                    "({x}, {y})"
                );
            }
        }
        // (0, 0) is green; the reflected border repeats it in place of a red (above) and a blue
        // (left) neighbour: red keeps 3 of its 4 weights, blue too, and green counts its own
        // value 6 times over 4 (as colour_demosaicing gives; the SDK's images are so).
        assert_eq!(out[..3], [150.0, 150.0, 37.5]);
    }

    #[test]
    fn demosaic_interpolates_missing_colours_from_neighbours() {
        // 4x4 GBRG mosaic with distinct values; check red and blue at a green site and green
        // at a red site in the interior.
        let raw: Vec<u8> = (0..16).map(|i| (i * 10) as u8).collect();
        let out = demosaic_gbrg(&raw, 4, 4, 0..4).unwrap();
        let px = |x: usize, y: usize| &out[(y * 4 + x) * 3..(y * 4 + x) * 3 + 3];
        // (1, 1) is green (odd row, odd column): red left/right at (0,1), (2,1); blue above and
        // below at (1,0), (1,2).
        let v = |x: usize, y: usize| f32::from(raw[y * 4 + x]);
        assert_eq!(px(1, 1)[1], v(1, 1));
        assert_eq!(px(1, 1)[0], (v(0, 1) + v(2, 1)) / 2.0);
        assert_eq!(px(1, 1)[2], (v(1, 0) + v(1, 2)) / 2.0);
        // (2, 1) is red: green from its 4 neighbours, blue from its 4 diagonals.
        assert_eq!(px(2, 1)[0], v(2, 1));
        assert_eq!(px(2, 1)[1], (v(1, 1) + v(3, 1) + v(2, 0) + v(2, 2)) / 4.0);
        assert_eq!(px(2, 1)[2], (v(1, 0) + v(3, 0) + v(1, 2) + v(3, 2)) / 4.0);
    }

    #[test]
    fn interpolation_is_linear_in_position_and_slerps_rotation() {
        let a = TimedPose {
            time_us: 1_000,
            t_world_ins: se3_from_xyzrpy(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        };
        let b = TimedPose {
            time_us: 3_000,
            t_world_ins: se3_from_xyzrpy(&[4.0, -2.0, 1.0, 0.0, 0.0, 0.4]),
        };
        let poses = [a, b];
        let mid = interpolate_pose(&poses, 1_500).unwrap();
        let t = mid.translation.vector;
        assert!((t - Vector3::new(1.0, -0.5, 0.25)).norm() < 1e-12, "{t:?}");
        assert!((mid.rotation.angle() - 0.1).abs() < 1e-12);
        assert_eq!(interpolate_pose(&poses, 3_000), Some(b.t_world_ins));
        assert_eq!(interpolate_pose(&poses, 999), None);
        assert_eq!(interpolate_pose(&poses, 3_001), None);
    }

    #[test]
    fn xyzrpy_applies_roll_then_pitch_then_yaw() {
        // Yaw 90 degrees turns x into y; roll 90 degrees (applied first) turns y into z.
        let p = se3_from_xyzrpy(&[1.0, 2.0, 3.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0]);
        let y = p.rotation * Vector3::y();
        assert!((y - Vector3::z()).norm() < 1e-12);
        let q = se3_from_xyzrpy(&[0.0, 0.0, 0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2]);
        assert!((q.rotation * Vector3::x() - Vector3::y()).norm() < 1e-12);
        assert_eq!(p.translation.vector, Vector3::new(1.0, 2.0, 3.0));
    }
}
