//! Trajectory files: KITTI odometry (12 columns, or 13 with a leading frame index) and TUM
//! (`timestamp tx ty tz qx qy qz qw`). Each `read_*` opens a file and hands a reader to the
//! matching `parse_*`, which counts lines so that every error names the file and the line.

use std::fmt::Write as _;
use std::io::BufRead;
use std::path::Path;

use nalgebra::{Matrix3, Quaternion, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::atomic_file::write_atomic;
use crate::calib::matrix_3x4_text;
use crate::{GeomError, Pose};

/// How far (Frobenius norm of `RᵀR - I`) a stored rotation may be from orthonormal before the
/// row is rejected: text files round to about 1e-6, anything above 1e-3 is not a rotation.
const MAX_ORTHONORMALITY_ERROR: f64 = 1e-3;

/// A camera trajectory: `T_world_cam` per frame, with the frame indices or timestamps the file
/// carried (KITTI 13-column files and TUM files respectively).
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// `T_world_cam` per row, in file order.
    pub poses: Vec<Pose>,
    /// The frame index of each row, when the file carried one (KITTI 13-column form).
    pub frame_indices: Option<Vec<usize>>,
    /// The timestamp of each row in seconds, when the file carried one (TUM form).
    pub timestamps_s: Option<Vec<f64>>,
}

impl Trajectory {
    /// A trajectory without indices or timestamps.
    pub fn from_poses(poses: Vec<Pose>) -> Self {
        Self {
            poses,
            frame_indices: None,
            timestamps_s: None,
        }
    }

    /// The number of poses.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Whether the trajectory holds no pose.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// The frame index of row `row`: the stored index, or the row itself when none was stored.
    pub fn frame_index(&self, row: usize) -> usize {
        self.frame_indices
            .as_ref()
            .map_or(row, |indices| indices[row])
    }
}

fn parse_numbers(line: &str, path: &Path, line_no: usize) -> Result<Vec<f64>, GeomError> {
    line.split_whitespace()
        .enumerate()
        .map(|(col, text)| match text.parse::<f64>() {
            Ok(x) if x.is_finite() => Ok(x),
            _ => Err(GeomError::BadNumber {
                path: path.to_path_buf(),
                line: line_no,
                what: format!("column {}", col + 1),
                value: text.to_string(),
            }),
        })
        .collect()
}

fn rotation_from_rows(
    m: Matrix3<f64>,
    path: &Path,
    line_no: usize,
) -> Result<UnitQuaternion<f64>, GeomError> {
    let err = (m.transpose() * m - Matrix3::identity()).norm();
    if err > MAX_ORTHONORMALITY_ERROR || m.determinant() <= 0.0 {
        return Err(GeomError::BadNumber {
            path: path.to_path_buf(),
            line: line_no,
            what: "rotation block".to_string(),
            value: format!("{:?} (orthonormality error {err:.2e})", m.as_slice()),
        });
    }
    // Shepperd's quaternion of the (nearly orthonormal) rows is a guess a hair from the nearest
    // rotation, so the iterative projection converges in a step or two instead of dozens.
    let guess = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
    let rotation = Rotation3::from_matrix_eps(&m, 1e-12, 100, guess.to_rotation_matrix());
    Ok(UnitQuaternion::from_rotation_matrix(&rotation))
}

/// Data lines of a text file: 1-based number and content, skipping blank lines and `#` comments.
fn data_lines<'a>(
    reader: impl BufRead + 'a,
    path: &'a Path,
) -> impl Iterator<Item = Result<(usize, String), GeomError>> + 'a {
    reader
        .lines()
        .enumerate()
        .filter_map(move |(i, line)| match line {
            Err(source) => Some(Err(GeomError::io(path)(source))),
            Ok(text) => {
                let trimmed = text.trim();
                (!trimmed.is_empty() && !trimmed.starts_with('#'))
                    .then(|| Ok((i + 1, trimmed.to_string())))
            }
        })
}

/// Reads a KITTI pose file (12 or 13 numbers per row); see [`parse_kitti_poses`].
pub fn read_kitti_poses(path: &Path) -> Result<Trajectory, GeomError> {
    let file = std::fs::File::open(path).map_err(GeomError::io(path))?;
    parse_kitti_poses(std::io::BufReader::new(file), path)
}

/// Parses KITTI poses: each row is the top three rows of `T_world_cam`, row-major (12 numbers),
/// optionally preceded by a frame index (13 numbers). All rows must have the same form, frame
/// indices must increase, and every value must be finite. `path` only names the source in errors.
pub fn parse_kitti_poses(reader: impl BufRead, path: &Path) -> Result<Trajectory, GeomError> {
    let mut poses = Vec::new();
    let mut indices = Vec::new();
    let mut columns = None;
    for item in data_lines(reader, path) {
        let (line_no, text) = item?;
        let values = parse_numbers(&text, path, line_no)?;
        let found = values.len();
        if found != 12 && found != 13 {
            return Err(GeomError::BadRowLength {
                path: path.to_path_buf(),
                line: line_no,
                expected: "12 or 13",
                found,
            });
        }
        match columns {
            None => columns = Some(found),
            Some(earlier) if earlier != found => {
                return Err(GeomError::MixedRowLength {
                    path: path.to_path_buf(),
                    line: line_no,
                    found,
                    earlier,
                });
            }
            Some(_) => {}
        }
        let matrix = if found == 13 {
            let index = values[0];
            if index < 0.0 || index.fract() != 0.0 {
                return Err(GeomError::BadNumber {
                    path: path.to_path_buf(),
                    line: line_no,
                    what: "frame index (column 1)".to_string(),
                    value: index.to_string(),
                });
            }
            let index = index as usize;
            if let Some(&previous) = indices.last()
                && index <= previous
            {
                return Err(GeomError::FrameIndexOrder {
                    path: path.to_path_buf(),
                    line: line_no,
                    index,
                    previous,
                });
            }
            indices.push(index);
            &values[1..]
        } else {
            &values[..]
        };
        let rotation = Matrix3::new(
            matrix[0], matrix[1], matrix[2], matrix[4], matrix[5], matrix[6], matrix[8], matrix[9],
            matrix[10],
        );
        let translation = Vector3::new(matrix[3], matrix[7], matrix[11]);
        let rotation = rotation_from_rows(rotation, path, line_no)?;
        poses.push(Pose::from_parts(Translation3::from(translation), rotation));
    }
    if poses.is_empty() {
        return Err(GeomError::Empty {
            path: path.to_path_buf(),
        });
    }
    let frame_indices = (columns == Some(13)).then_some(indices);
    Ok(Trajectory {
        poses,
        frame_indices,
        timestamps_s: None,
    })
}

/// Errors unless the frame indices and timestamps `trajectory` carries have one entry per
/// pose (its fields are public, so a caller can build one that does not); names `path`.
fn check_columns(trajectory: &Trajectory, path: &Path) -> Result<(), GeomError> {
    let poses = trajectory.len();
    for (what, len) in [
        (
            "frame indices",
            trajectory.frame_indices.as_ref().map(Vec::len),
        ),
        ("timestamps", trajectory.timestamps_s.as_ref().map(Vec::len)),
    ] {
        if let Some(len) = len.filter(|&len| len != poses) {
            return Err(GeomError::Invalid(format!(
                "writing {}: {poses} poses but {len} {what}",
                path.display()
            )));
        }
    }
    Ok(())
}

/// Writes `trajectory` as a KITTI pose file (13 columns when it has frame indices), atomically.
///
/// Errors: frame indices that are not one per pose, or the write failing.
pub fn write_kitti_poses(path: &Path, trajectory: &Trajectory) -> Result<(), GeomError> {
    check_columns(trajectory, path)?;
    let mut text = String::new();
    for (row, pose) in trajectory.poses.iter().enumerate() {
        if trajectory.frame_indices.is_some() {
            let _ = write!(text, "{} ", trajectory.frame_index(row));
        }
        let top_rows = pose.to_homogeneous().fixed_view::<3, 4>(0, 0).into_owned();
        let _ = writeln!(text, "{}", matrix_3x4_text(&top_rows));
    }
    write_atomic(path, text.as_bytes())
}

/// Reads a TUM trajectory file; see [`parse_tum_poses`].
pub fn read_tum_poses(path: &Path) -> Result<Trajectory, GeomError> {
    let file = std::fs::File::open(path).map_err(GeomError::io(path))?;
    parse_tum_poses(std::io::BufReader::new(file), path)
}

/// Parses TUM rows `timestamp tx ty tz qx qy qz qw` (seconds, metres, unit quaternion; the
/// quaternion is normalised, a zero one is an error). `#` lines are comments.
pub fn parse_tum_poses(reader: impl BufRead, path: &Path) -> Result<Trajectory, GeomError> {
    let mut poses = Vec::new();
    let mut stamps = Vec::new();
    for item in data_lines(reader, path) {
        let (line_no, text) = item?;
        let v = parse_numbers(&text, path, line_no)?;
        if v.len() != 8 {
            return Err(GeomError::BadRowLength {
                path: path.to_path_buf(),
                line: line_no,
                expected: "8 (timestamp tx ty tz qx qy qz qw)",
                found: v.len(),
            });
        }
        let q = Quaternion::new(v[7], v[4], v[5], v[6]);
        if q.norm() < 1e-9 {
            return Err(GeomError::BadNumber {
                path: path.to_path_buf(),
                line: line_no,
                what: "quaternion (columns 5-8)".to_string(),
                value: "zero quaternion".to_string(),
            });
        }
        stamps.push(v[0]);
        poses.push(Pose::from_parts(
            Translation3::new(v[1], v[2], v[3]),
            UnitQuaternion::from_quaternion(q),
        ));
    }
    if poses.is_empty() {
        return Err(GeomError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok(Trajectory {
        poses,
        frame_indices: None,
        timestamps_s: Some(stamps),
    })
}

/// Reads a trajectory in KITTI form (12 or 13 numbers per row) or TUM form (8), told apart by
/// the first data row; a TUM trajectory keeps its timestamps (see [`frames_at_times`]).
pub fn read_trajectory(path: &Path) -> Result<Trajectory, GeomError> {
    let file = std::fs::File::open(path).map_err(GeomError::io(path))?;
    let first = data_lines(std::io::BufReader::new(file), path)
        .next()
        .transpose()?
        .ok_or_else(|| GeomError::Empty {
            path: path.to_path_buf(),
        })?;
    match first.1.split_whitespace().count() {
        8 => read_tum_poses(path),
        _ => read_kitti_poses(path),
    }
}

/// The index of the frame of `frame_times_s` (ascending, seconds) nearest each of `times_s`;
/// a time further than half the mean frame interval from every frame is an error naming it.
pub fn frames_at_times(times_s: &[f64], frame_times_s: &[f64]) -> Result<Vec<usize>, GeomError> {
    let n = frame_times_s.len();
    let increasing = |w: &[f64]| w[1].partial_cmp(&w[0]) == Some(std::cmp::Ordering::Greater);
    if n < 2 || !frame_times_s.windows(2).all(increasing) {
        return Err(GeomError::Invalid(format!(
            "frame times: {n} given, at least 2 increasing ones are needed"
        )));
    }
    let half_interval = 0.5 * (frame_times_s[n - 1] - frame_times_s[0]) / (n - 1) as f64;
    times_s
        .iter()
        .map(|&t| {
            let k = frame_times_s.partition_point(|&f| f < t);
            let nearest = [k.saturating_sub(1), k.min(n - 1)]
                .into_iter()
                .min_by(|&a, &b| {
                    (frame_times_s[a] - t)
                        .abs()
                        .total_cmp(&(frame_times_s[b] - t).abs())
                })
                .unwrap_or(0);
            if (frame_times_s[nearest] - t).abs() <= half_interval {
                Ok(nearest)
            } else {
                Err(GeomError::Invalid(format!(
                    "timestamp {t} s is no frame's (the frames run from {} s to {} s)",
                    frame_times_s[0],
                    frame_times_s[n - 1]
                )))
            }
        })
        .collect()
}

/// Writes `trajectory` as a TUM file, atomically. Without stored timestamps, the row index
/// divided by `default_rate_hz` is used.
///
/// Errors: timestamps that are not one per pose, a `default_rate_hz` that is not positive
/// and finite when it is needed, or the write failing.
pub fn write_tum_poses(
    path: &Path,
    trajectory: &Trajectory,
    default_rate_hz: f64,
) -> Result<(), GeomError> {
    check_columns(trajectory, path)?;
    if trajectory.timestamps_s.is_none() && !(default_rate_hz.is_finite() && default_rate_hz > 0.0)
    {
        return Err(GeomError::Invalid(format!(
            "writing {}: frame rate {default_rate_hz} Hz is not a positive number",
            path.display()
        )));
    }
    let mut text = String::new();
    for (row, pose) in trajectory.poses.iter().enumerate() {
        let stamp = trajectory
            .timestamps_s
            .as_ref()
            .map_or(row as f64 / default_rate_hz, |s| s[row]);
        let t = pose.translation.vector;
        let q = pose.rotation.quaternion();
        let _ = writeln!(
            text,
            "{stamp:.6} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9}",
            t.x, t.y, t.z, q.i, q.j, q.k, q.w
        );
    }
    write_atomic(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::Vector6;

    const TWO_ROWS: &[u8] = b"1 0 0 0 0 1 0 0 0 0 1 0\n\
        1 0 0 0.5 0 1 0 -0.1 0 0 1 2.25\n";

    #[test]
    fn either_form_is_read_and_times_find_their_frames() {
        let dir = tempfile::tempdir().unwrap();
        let kitti = dir.path().join("k.txt");
        std::fs::write(
            &kitti,
            "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0.5 0 1 0 0 0 0 1 2\n",
        )
        .unwrap();
        let tum = dir.path().join("t.txt");
        std::fs::write(&tum, "# comment\n0.2 0 0 1 0 0 0 1\n").unwrap();
        let k = read_trajectory(&kitti).unwrap();
        assert_eq!((k.len(), k.timestamps_s.is_none()), (2, true));
        assert!((k.poses[1].translation.vector.z - 2.0).abs() < 1e-12);
        let t = read_trajectory(&tum).unwrap();
        assert_eq!(t.timestamps_s, Some(vec![0.2]));
        let frames = [0.0, 0.1036, 0.2072, 0.3108];
        assert_eq!(
            frames_at_times(&[0.0, 0.21, 0.31], &frames).unwrap(),
            [0, 2, 3]
        );
        let err = frames_at_times(&[0.5], &frames).unwrap_err().to_string();
        assert!(err.contains("timestamp 0.5 s is no frame's"), "{err}");
        assert!(frames_at_times(&[0.0], &[0.1, 0.0]).is_err());
    }

    #[test]
    fn parses_twelve_columns() {
        let t = parse_kitti_poses(TWO_ROWS, Path::new("p.txt")).unwrap();
        assert_eq!(t.len(), 2);
        assert!(t.frame_indices.is_none());
        assert_relative_eq!(t.poses[1].translation.vector, Vector3::new(0.5, -0.1, 2.25));
    }

    #[test]
    fn parses_thirteen_columns_with_indices() {
        let text = b"0 1 0 0 0 0 1 0 0 0 0 1 0\n7 1 0 0 1 0 1 0 0 0 0 1 0\n";
        let t = parse_kitti_poses(&text[..], Path::new("p.txt")).unwrap();
        assert_eq!(t.frame_indices, Some(vec![0, 7]));
        assert_eq!(t.frame_index(1), 7);
    }

    #[test]
    fn eleven_numbers_name_file_and_line() {
        let text = b"1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1\n";
        let err = parse_kitti_poses(&text[..], Path::new("seq/09.txt")).unwrap_err();
        assert_eq!(
            err.to_string(),
            "seq/09.txt:2: expected 12 or 13, found 11 numbers"
        );
    }

    #[test]
    fn nan_is_rejected_with_its_column() {
        let text = b"1 0 0 nan 0 1 0 0 0 0 1 0\n";
        let err = parse_kitti_poses(&text[..], Path::new("a.txt")).unwrap_err();
        assert!(
            err.to_string().starts_with("a.txt:1: column 4: `nan`"),
            "{err}"
        );
    }

    #[test]
    fn empty_file_is_an_error() {
        let err = parse_kitti_poses(&b"\n\n"[..], Path::new("e.txt")).unwrap_err();
        assert!(matches!(err, GeomError::Empty { .. }), "{err}");
    }

    #[test]
    fn mixed_forms_and_unordered_indices_are_errors() {
        let mixed = b"1 0 0 0 0 1 0 0 0 0 1 0\n3 1 0 0 0 0 1 0 0 0 0 1 0\n";
        assert!(matches!(
            parse_kitti_poses(&mixed[..], Path::new("m")).unwrap_err(),
            GeomError::MixedRowLength { line: 2, .. }
        ));
        let unordered = b"3 1 0 0 0 0 1 0 0 0 0 1 0\n3 1 0 0 0 0 1 0 0 0 0 1 0\n";
        assert!(matches!(
            parse_kitti_poses(&unordered[..], Path::new("u")).unwrap_err(),
            GeomError::FrameIndexOrder { line: 2, .. }
        ));
    }

    #[test]
    fn non_rotation_block_is_rejected() {
        let text = b"2 0 0 0 0 1 0 0 0 0 1 0\n";
        let err = parse_kitti_poses(&text[..], Path::new("r.txt")).unwrap_err();
        assert!(err.to_string().contains("rotation block"), "{err}");
    }

    fn sample_trajectory() -> Trajectory {
        let poses = (0..5)
            .map(|i| {
                let f = f64::from(i);
                crate::se3_exp(&Vector6::new(f, 0.1 * f, -f, 0.01 * f, 0.2 * f, -0.03 * f))
            })
            .collect();
        Trajectory::from_poses(poses)
    }

    #[test]
    fn kitti_round_trip_with_and_without_indices() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.txt");
        let mut t = sample_trajectory();
        write_kitti_poses(&path, &t).unwrap();
        let back = read_kitti_poses(&path).unwrap();
        for (a, b) in t.poses.iter().zip(&back.poses) {
            assert_relative_eq!(a.to_homogeneous(), b.to_homogeneous(), epsilon = 1e-10);
        }
        t.frame_indices = Some(vec![0, 2, 4, 6, 8]);
        write_kitti_poses(&path, &t).unwrap();
        assert_eq!(
            read_kitti_poses(&path).unwrap().frame_indices,
            t.frame_indices
        );
    }

    #[test]
    fn tum_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.tum");
        let t = sample_trajectory();
        write_tum_poses(&path, &t, 10.0).unwrap();
        let back = read_tum_poses(&path).unwrap();
        assert_relative_eq!(back.timestamps_s.as_ref().unwrap()[3], 0.3, epsilon = 1e-9);
        for (a, b) in t.poses.iter().zip(&back.poses) {
            assert_relative_eq!(a.to_homogeneous(), b.to_homogeneous(), epsilon = 1e-8);
        }
    }

    #[test]
    fn writers_refuse_mismatched_columns_and_a_bad_rate() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.txt");
        let mut t = sample_trajectory();
        t.frame_indices = Some(vec![0, 1]);
        let err = write_kitti_poses(&path, &t).unwrap_err().to_string();
        assert!(err.contains("5 poses but 2 frame indices"), "{err}");
        let mut t = sample_trajectory();
        t.timestamps_s = Some(vec![0.0; 6]);
        let err = write_tum_poses(&path, &t, 10.0).unwrap_err().to_string();
        assert!(err.contains("5 poses but 6 timestamps"), "{err}");
        let err = write_tum_poses(&path, &sample_trajectory(), 0.0)
            .unwrap_err()
            .to_string();
        assert!(err.contains("frame rate 0 Hz"), "{err}");
        assert!(!path.exists(), "nothing was written");
    }

    #[test]
    fn tum_wrong_length_and_zero_quaternion() {
        let err = parse_tum_poses(&b"# c\n0 1 2 3 0 0 0\n"[..], Path::new("x.tum")).unwrap_err();
        assert!(err.to_string().starts_with("x.tum:2: expected 8"), "{err}");
        let err = parse_tum_poses(&b"0 1 2 3 0 0 0 0\n"[..], Path::new("x.tum")).unwrap_err();
        assert!(err.to_string().contains("zero quaternion"), "{err}");
    }

    #[test]
    fn missing_file_names_the_path() {
        let err = read_kitti_poses(Path::new("/no/such/poses.txt")).unwrap_err();
        assert!(err.to_string().starts_with("/no/such/poses.txt"), "{err}");
    }
}
