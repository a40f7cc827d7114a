//! KITTI odometry reader: `sequences/NN/image_2|image_3/*.png`, `sequences/NN/calib.txt`,
//! `sequences/NN/times.txt`, `poses/NN.txt` when present, and (synthetic world) ground-truth
//! depth in `depth/NN/*.png`. Cameras 2 and 3 are read as separate monocular sequences.

use std::path::{Path, PathBuf};

use monoscale_geom::{Pose, nalgebra::Translation3, read_kitti_calib, read_kitti_poses};

use crate::DataError;
use crate::listing::{list_images, parse_f64, read_text, stem_number};
use crate::sample::{Frame, Sequence, SequenceOptions};

/// KITTI's camera height above the road, metres (docs/architecture.md, "Reference parameters").
pub const KITTI_CAMERA_HEIGHT_M: f64 = 1.70;

/// The KITTI odometry split (docs/architecture.md, "Reference parameters").
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OdometrySplit {
    /// Training sequences.
    pub train: Vec<u32>,
    /// Validation sequences.
    pub val: Vec<u32>,
    /// Test sequences.
    pub test: Vec<u32>,
}

impl Default for OdometrySplit {
    fn default() -> Self {
        Self {
            train: vec![0, 2, 6, 7, 8, 11, 13, 14, 15, 16, 19],
            val: vec![5],
            test: vec![9, 10],
        }
    }
}

/// KITTI's colour cameras are 2 (left) and 3 (right); anything else is an error.
pub(crate) fn check_colour_camera(camera: usize) -> Result<(), DataError> {
    if camera == 2 || camera == 3 {
        Ok(())
    } else {
        Err(DataError::Invalid {
            what: "KITTI camera",
            message: format!("{camera}: the colour cameras are 2 and 3"),
        })
    }
}

/// Opens sequence `sequence` of camera `camera` (2 or 3) under the dataset `root`.
///
/// Poses in `poses/NN.txt` are KITTI's camera-0 poses; they are moved to the chosen camera
/// with the rectified offset from `calib.txt` (`T_world_camX = T_world_cam0 T_cam0_camX`).
pub fn open_kitti_odometry(
    root: &Path,
    sequence: u32,
    camera: u32,
    options: &SequenceOptions,
) -> Result<Sequence, DataError> {
    check_colour_camera(camera as usize)?;
    let seq_dir = root.join("sequences").join(format!("{sequence:02}"));
    let image_dir = seq_dir.join(format!("image_{camera}"));
    let calib = read_kitti_calib(&seq_dir.join("calib.txt"))?;
    let intrinsics = calib.intrinsics(camera as usize)?;
    // Camera X's centre along x in camera 0 (rectified): P_X = K [I | t] with t = -C.
    let centre_x = |camera: u32| {
        let p = calib.projections[camera as usize];
        -p[(0, 3)] / p[(0, 0)]
    };
    let t_cam0_cam = Pose::from_parts(
        Translation3::new(centre_x(camera), 0.0, 0.0),
        Default::default(),
    );

    let paths = list_images(&image_dir)?;
    let mut frames: Vec<Frame> = paths
        .iter()
        .enumerate()
        .map(|(i, path)| Frame::new(path.clone(), stem_number(path).unwrap_or(i)))
        .collect();

    let times_path = seq_dir.join("times.txt");
    if times_path.is_file() {
        let times = read_times(&times_path)?;
        for frame in &mut frames {
            let t = times.get(frame.index).ok_or_else(|| {
                DataError::parse(
                    &times_path,
                    0,
                    format!(
                        "{} lines, but frame {} exists",
                        times.len(),
                        frame.path.display()
                    ),
                )
            })?;
            frame.timestamp_s = Some(*t);
        }
    }

    let poses_path = root.join("poses").join(format!("{sequence:02}.txt"));
    if poses_path.is_file() {
        let poses = read_kitti_poses(&poses_path)?.poses;
        for frame in &mut frames {
            let t_world_cam0 = poses.get(frame.index).ok_or_else(|| {
                DataError::parse(
                    &poses_path,
                    0,
                    format!(
                        "{} poses, but frame {} exists",
                        poses.len(),
                        frame.path.display()
                    ),
                )
            })?;
            frame.t_world_cam = Some(t_world_cam0 * t_cam0_cam);
        }
    }

    if camera == 2 {
        let depth_dir = root.join("depth").join(format!("{sequence:02}"));
        for frame in &mut frames {
            if let Some(name) = frame.path.file_name() {
                let depth = depth_dir.join(name).with_extension("png");
                frame.depth_path = depth.is_file().then_some(depth);
            }
        }
    }

    // The other colour camera (2 <-> 3), where it holds the same frame, is the stereo partner.
    let partner = 5 - camera;
    let partner_dir = seq_dir.join(format!("image_{partner}"));
    let mut has_partner = false;
    if partner_dir.is_dir() {
        for frame in &mut frames {
            if let Some(name) = frame.path.file_name() {
                let path = partner_dir.join(name);
                frame.stereo_path = path.is_file().then_some(path);
                has_partner |= frame.stereo_path.is_some();
            }
        }
    }

    let mut seq = Sequence::new(
        format!("kitti_odometry/{sequence:02}/image_{camera}"),
        image_dir,
        frames,
        intrinsics,
        KITTI_CAMERA_HEIGHT_M,
        options,
    )?;
    if has_partner && calib.projections[partner as usize][(0, 0)] > 0.0 {
        seq.stereo_offset_m = Some(centre_x(partner) - centre_x(camera));
    }
    Ok(seq)
}

/// Opens every `(sequence, camera)` combination, in that order.
pub fn open_kitti_odometry_many(
    root: &Path,
    sequences: &[u32],
    cameras: &[u32],
    options: &SequenceOptions,
) -> Result<Vec<Sequence>, DataError> {
    let mut out = Vec::with_capacity(sequences.len() * cameras.len());
    for &s in sequences {
        for &c in cameras {
            out.push(open_kitti_odometry(root, s, c, options)?);
        }
    }
    Ok(out)
}

/// Reads `times.txt`: one timestamp in seconds per line.
pub fn read_times(path: &Path) -> Result<Vec<f64>, DataError> {
    let text = read_text(path)?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| parse_f64(l, path, i + 1, "timestamp"))
        .collect()
}

/// The `image_N` directory of a sequence (for tools that write the layout).
pub fn image_dir(root: &Path, sequence: u32, camera: u32) -> PathBuf {
    root.join("sequences")
        .join(format!("{sequence:02}"))
        .join(format!("image_{camera}"))
}
