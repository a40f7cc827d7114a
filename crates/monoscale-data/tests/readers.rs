//! Readers on small fixtures in the real on-disk formats, written by each test into a temp dir,
//! and the bad-input cases (each error must name the file at fault).

use std::path::Path;

use image::{Rgb, RgbImage};
use monoscale_data::folder::open_folder;
use monoscale_data::kitti_odometry::{KITTI_CAMERA_HEIGHT_M, OdometrySplit, open_kitti_odometry};
use monoscale_data::resize::Resolution;
use monoscale_data::sample::{FrameCheck, SequenceOptions};

const NATIVE: (u32, u32) = (64, 20);
const TRAIN: Resolution = Resolution {
    width: 32,
    height: 16,
};

/// KITTI odometry sequence 00's calib.txt (rectified projections; values from the dataset).
const KITTI_CALIB_00: &str = "\
P0: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 0.000000000000e+00 0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 0.000000000000e+00 0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 0.000000000000e+00
P1: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 -3.861448000000e+02 0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 0.000000000000e+00 0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 0.000000000000e+00
P2: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 4.538225000000e+01 0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 -1.130887000000e-01 0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 3.779761000000e-03
P3: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 -3.372877000000e+02 0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 2.369057000000e+00 0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 4.915215000000e-03
Tr: 4.276802385584e-04 -9.999672484946e-01 -8.084491683471e-03 -1.198459927713e-02 -7.210626507497e-03 8.081198471645e-03 -9.999413164504e-01 -5.403984729748e-02 9.999738645903e-01 4.859485810390e-04 -7.206933692422e-03 -2.921968648686e-01
";

fn frame_image(i: u32, size: (u32, u32)) -> RgbImage {
    RgbImage::from_fn(size.0, size.1, |x, y| {
        Rgb([((x * 7 + i * 3) % 256) as u8, ((y * 11) % 256) as u8, 128])
    })
}

fn options() -> SequenceOptions {
    SequenceOptions {
        resolution: TRAIN,
        ..SequenceOptions::default()
    }
}

/// Writes `sequences/00` with `frames` frames per colour camera, times, poses (1 m forward per
/// frame) and a depth map for frame 1.
fn write_kitti_odometry(root: &Path, frames: u32) {
    let seq = root.join("sequences/00");
    for cam in [2, 3] {
        let dir = seq.join(format!("image_{cam}"));
        std::fs::create_dir_all(&dir).unwrap();
        for i in 0..frames {
            frame_image(i, NATIVE)
                .save(dir.join(format!("{i:06}.png")))
                .unwrap();
        }
    }
    std::fs::write(seq.join("calib.txt"), KITTI_CALIB_00).unwrap();
    let times: String = (0..frames)
        .map(|i| format!("{:.6e}\n", f64::from(i) * 0.1036))
        .collect();
    std::fs::write(seq.join("times.txt"), times).unwrap();
    std::fs::create_dir_all(root.join("poses")).unwrap();
    let poses: String = (0..frames)
        .map(|i| format!("1 0 0 0 0 1 0 0 0 0 1 {}\n", f64::from(i)))
        .collect();
    std::fs::write(root.join("poses/00.txt"), poses).unwrap();
    let depth_dir = root.join("depth/00");
    std::fs::create_dir_all(&depth_dir).unwrap();
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(
        NATIVE.0,
        NATIVE.1,
        image::Luma([2560]),
    )
    .save(depth_dir.join("000001.png"))
    .unwrap();
}

#[test]
fn kitti_odometry_reads_both_cameras_with_scaled_intrinsics_poses_and_depth() {
    let dir = tempfile::tempdir().unwrap();
    write_kitti_odometry(dir.path(), 5);
    let cam2 = open_kitti_odometry(dir.path(), 0, 2, &options()).unwrap();
    assert_eq!(cam2.frames.len(), 5);
    assert_eq!(cam2.native_size, NATIVE);
    assert_eq!(cam2.camera_height_m, KITTI_CAMERA_HEIGHT_M);
    let sx = f64::from(TRAIN.width) / f64::from(NATIVE.0);
    let sy = f64::from(TRAIN.height) / f64::from(NATIVE.1);
    assert!((cam2.intrinsics.fx - 718.856 * sx).abs() < 1e-9);
    // Pixel centres at integers: c -> (c + 1/2) s - 1/2.
    assert!((cam2.intrinsics.cy - ((185.2157 + 0.5) * sy - 0.5)).abs() < 1e-9);
    assert_eq!(cam2.samples().len(), 3);
    assert_eq!(cam2.samples()[0].target, 1);
    assert_eq!(cam2.pairs().len(), 4);
    assert!((cam2.frames[3].timestamp_s.unwrap() - 0.3108).abs() < 1e-12);
    // Camera 2 sits -P2[0,3]/fx = -0.0631 m along x from camera 0.
    let t = cam2.frames[2].t_world_cam.unwrap().translation.vector;
    assert!(
        (t.x + 45.38225 / 718.856).abs() < 1e-12 && (t.z - 2.0).abs() < 1e-12,
        "{t:?}"
    );
    assert!(cam2.frames[1].depth_path.is_some() && cam2.frames[0].depth_path.is_none());
    let img = cam2.load_frame(1).unwrap();
    assert_eq!(img.dimensions(), (TRAIN.width, TRAIN.height));

    let cam3 = open_kitti_odometry(dir.path(), 0, 3, &options()).unwrap();
    let t3 = cam3.frames[0].t_world_cam.unwrap().translation.vector;
    assert!((t3.x - 337.2877 / 718.856).abs() < 1e-12);
    assert!(cam3.frames.iter().all(|f| f.depth_path.is_none()));
    // Each camera's stereo partner is the other, at KITTI's 0.54 m baseline from calib.txt.
    let baseline = (337.2877 + 45.38225) / 718.856;
    assert!((cam2.stereo_offset_m.unwrap() - baseline).abs() < 1e-12);
    assert!((cam3.stereo_offset_m.unwrap() + baseline).abs() < 1e-12);
    assert_eq!(
        cam2.frames[1].stereo_path.as_ref(),
        Some(&cam3.frames[1].path)
    );
}

#[test]
fn default_split_is_designs() {
    let split = OdometrySplit::default();
    assert_eq!(split.train, vec![0, 2, 6, 7, 8, 11, 13, 14, 15, 16, 19]);
    assert_eq!((split.val, split.test), (vec![5], vec![9, 10]));
}

#[test]
fn missing_calib_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    write_kitti_odometry(dir.path(), 4);
    std::fs::remove_file(dir.path().join("sequences/00/calib.txt")).unwrap();
    let err = open_kitti_odometry(dir.path(), 0, 2, &options())
        .unwrap_err()
        .to_string();
    assert!(err.contains("sequences/00/calib.txt"), "{err}");
}

#[test]
fn pose_count_short_of_frames_names_the_pose_file() {
    let dir = tempfile::tempdir().unwrap();
    write_kitti_odometry(dir.path(), 4);
    std::fs::write(dir.path().join("poses/00.txt"), "1 0 0 0 0 1 0 0 0 0 1 0\n").unwrap();
    let err = open_kitti_odometry(dir.path(), 0, 2, &options())
        .unwrap_err()
        .to_string();
    assert!(err.contains("poses/00.txt"), "{err}");
}

fn truncate(path: &Path) {
    let bytes = std::fs::read(path).unwrap();
    std::fs::write(path, &bytes[..bytes.len() / 2]).unwrap();
}

#[test]
fn truncated_png_is_an_error_naming_it_or_is_skipped_on_request() {
    let dir = tempfile::tempdir().unwrap();
    write_kitti_odometry(dir.path(), 7);
    let bad = dir.path().join("sequences/00/image_2/000003.png");
    truncate(&bad);

    // A full check at open time names the file.
    let full = SequenceOptions {
        check: FrameCheck::Decode,
        ..options()
    };
    let err = open_kitti_odometry(dir.path(), 0, 2, &full)
        .unwrap_err()
        .to_string();
    assert!(err.contains("000003.png"), "{err}");

    // The quick header check lets it through; decoding it later names it.
    let seq = open_kitti_odometry(dir.path(), 0, 2, &options()).unwrap();
    let err = seq.load_frame(3).unwrap_err().to_string();
    assert!(err.contains("000003.png"), "{err}");

    // skip_bad_frames drops it with a warning and no sample spans the gap.
    let skip = SequenceOptions {
        skip_bad_frames: true,
        ..full
    };
    let seq = open_kitti_odometry(dir.path(), 0, 2, &skip).unwrap();
    assert_eq!(seq.frames.len(), 6);
    assert_eq!(seq.skipped.len(), 1);
    assert!(seq.skipped[0].path.ends_with("000003.png"));
    let targets: Vec<usize> = seq
        .samples()
        .iter()
        .map(|s| seq.frames[s.target].index)
        .collect();
    assert_eq!(targets, vec![1, 5]);
}

#[test]
fn frames_of_differing_sizes_name_the_odd_one() {
    let dir = tempfile::tempdir().unwrap();
    write_kitti_odometry(dir.path(), 4);
    let odd = dir.path().join("sequences/00/image_2/000002.png");
    frame_image(2, (NATIVE.0 + 2, NATIVE.1)).save(&odd).unwrap();
    let err = open_kitti_odometry(dir.path(), 0, 2, &options())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("000002.png") && err.contains("66x20") && err.contains("64x20"),
        "{err}"
    );
}

#[test]
fn fewer_than_three_frames_names_the_directory() {
    let dir = tempfile::tempdir().unwrap();
    write_kitti_odometry(dir.path(), 2);
    let err = open_kitti_odometry(dir.path(), 0, 2, &options())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("sequences/00/image_2") && err.contains("2 usable frame"),
        "{err}"
    );
}

const CAMERA_TOML: &str =
    "fx = 500.0\nfy = 505.0\ncx = 32.0\ncy = 10.0\ncamera_height_m = 0.42\nframe_rate_hz = 20.0\n";

fn write_folder(dir: &Path, frames: u32, camera_toml: &str) {
    for i in 0..frames {
        frame_image(i, NATIVE)
            .save(dir.join(format!("img_{i:04}.png")))
            .unwrap();
    }
    std::fs::write(dir.join("camera.toml"), camera_toml).unwrap();
}

#[test]
fn folder_reads_camera_toml() {
    let dir = tempfile::tempdir().unwrap();
    write_folder(dir.path(), 4, CAMERA_TOML);
    let seq = open_folder(dir.path(), &options()).unwrap();
    assert_eq!(seq.frames.len(), 4);
    assert_eq!(seq.camera_height_m, 0.42);
    assert!((seq.intrinsics.fx - 250.0).abs() < 1e-12);
    assert!((seq.intrinsics.fy - 505.0 * 16.0 / 20.0).abs() < 1e-12);
    assert!((seq.frames[3].timestamp_s.unwrap() - 0.15).abs() < 1e-12);
    assert_eq!(seq.samples().len(), 2);
}

#[test]
fn camera_toml_missing_a_field_names_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    write_folder(
        dir.path(),
        4,
        &CAMERA_TOML.replace("camera_height_m = 0.42\n", ""),
    );
    let err = open_folder(dir.path(), &options()).unwrap_err().to_string();
    assert!(
        err.contains("camera.toml") && err.contains("camera_height_m"),
        "{err}"
    );
}

#[test]
fn missing_camera_toml_names_it() {
    let dir = tempfile::tempdir().unwrap();
    write_folder(dir.path(), 4, CAMERA_TOML);
    std::fs::remove_file(dir.path().join("camera.toml")).unwrap();
    let err = open_folder(dir.path(), &options()).unwrap_err().to_string();
    assert!(err.contains("camera.toml"), "{err}");
}
