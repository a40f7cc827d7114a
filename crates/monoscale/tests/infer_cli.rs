//! `monoscale infer` on footage laid out as a user has it: a KITTI sequence folder, a folder
//! of images with camera.toml (one frame corrupt), one image; outputs and errors.

use std::path::{Path, PathBuf};

mod common;
use common::*;

/// A run of the committed model: the stage-2 run (depth + plane) has no egomotion, so the
/// tests use the stage-1 run with its egomotion net for trajectories and the stage-2 run for
/// masks.
fn model(stage: &str) -> PathBuf {
    demo_models().join(stage)
}

/// A 12-frame synthetic sequence at the committed model's size.
fn world(dir: &Path) -> PathBuf {
    demo_size_world(dir, 1, 12)
}

/// Runs `monoscale infer --run RUN --input INPUT --out OUT EXTRA...`.
fn infer(run: &str, input: &str, out: &str, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["infer", "--run", run, "--input", input, "--out", out];
    args.extend_from_slice(extra);
    monoscale(&args)
}

fn summary(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn a_kitti_sequence_gives_depth_masks_scale_rows_and_a_trajectory() {
    let dir = tempfile::tempdir().unwrap();
    let world = world(dir.path());
    let sequence = world.join("sequences/00");
    let out = dir.path().join("out");
    success_of(infer(
        path_str(&model("depth-pose")),
        path_str(&sequence),
        path_str(&out),
        &["--ply"],
    ));
    let s = summary(&out);
    assert_eq!(s["frames_written"], 12);
    assert_eq!(s["trajectory_frames"], 12);
    for file in [
        "depth/000011.png",
        "depth_colour/000000.png",
        "ply/000005.ply",
        "trajectory.png",
    ] {
        assert!(out.join(file).is_file(), "{file}");
    }
    let kitti = std::fs::read_to_string(out.join("trajectory_kitti.txt")).unwrap();
    assert_eq!(kitti.lines().count(), 12);
    let tum = std::fs::read_to_string(out.join("trajectory_tum.txt")).unwrap();
    assert_eq!(tum.lines().count(), 12);
    // Both forms read back through `eval odometry` as the same trajectory: zero error.
    let (kitti_path, tum_path) = (
        out.join("trajectory_kitti.txt"),
        out.join("trajectory_tum.txt"),
    );
    let times = sequence.join("times.txt");
    for (gt, est, extra) in [
        (&kitti_path, &kitti_path, None),
        (&kitti_path, &tum_path, Some(&times)),
        (&tum_path, &tum_path, None),
    ] {
        let mut args = vec![
            "eval",
            "odometry",
            "--gt",
            path_str(gt),
            "--est",
            path_str(est),
            "--json",
        ];
        if let Some(times) = extra {
            args.extend(["--times", path_str(times)]);
        }
        let report = json_of(monoscale(&args));
        assert_eq!(report["frames"], 12, "{report}");
        for key in ["ate_m", "rpe_trans_m", "rpe_rot_deg"] {
            let v = report[key]
                .as_f64()
                .unwrap_or_else(|| panic!("{key}: {report}"));
            assert!(
                v < 1e-6,
                "{} against {}: {key} {v}",
                est.display(),
                gt.display()
            );
        }
    }
    let err = expect_failure(&[
        "eval",
        "odometry",
        "--gt",
        path_str(&kitti_path),
        "--est",
        path_str(&tum_path),
    ]);
    assert!(err.contains("needs the frames' times"), "{err}");
    // The car drives forward (+z) at 5-15 m/s: the stage-1 model's motion points forward too,
    // at whatever scale it has.
    let last: Vec<f64> = kitti
        .lines()
        .last()
        .unwrap()
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    assert!(last[last.len() - 1] > 0.0, "{last:?}");
    // Depth PNGs are metres x 256 and match the range of the model.
    let depth = monoscale_data::depth::read_depth_png(&out.join("depth/000003.png")).unwrap();
    assert!(depth.depth_m.iter().all(|&d| (1.7..=80.1).contains(&d)));

    // The plane net's run: masks and a scale row with its confidence per frame; running again
    // into an infer output replaces it, a foreign non-empty folder is refused.
    let out2 = dir.path().join("out2");
    for round in 0..2 {
        success_of(infer(
            path_str(&model("plane")),
            path_str(&sequence),
            path_str(&out2),
            &[],
        ));
        if round == 0 {
            std::fs::write(out2.join("depth/stale.png"), b"from an earlier input").unwrap();
        }
    }
    assert!(
        !out2.join("depth/stale.png").exists(),
        "an earlier output is replaced, not mixed"
    );
    assert!(out2.join("mask/000000.png").is_file());
    let plot = image::open(out2.join("scale.png")).unwrap();
    assert!(plot.width() > 0 && out2.join("scale.svg").is_file());
    let csv = std::fs::read_to_string(out2.join("scale.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "frame,file,scale_factor,ground_fraction,relative_residual,tilt_deg,trusted"
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 12);
    assert!(
        rows.iter()
            .all(|r| r[2].parse::<f64>().is_ok() && r[3].parse::<f64>().is_ok())
    );
    // `trusted` is the confidence rule applied to the row's own evidence (the rule itself is
    // unit-tested on a level road, a wall and a sliver of ground).
    for r in &rows {
        let [ground, residual, tilt]: [f64; 3] = [3, 4, 5].map(|i| r[i].parse().unwrap());
        let rule = ground >= monoscale_learn::infer::MIN_GROUND_FRACTION
            && residual <= monoscale_learn::infer::MAX_RELATIVE_RESIDUAL
            && tilt <= monoscale_learn::infer::MAX_TILT_DEG;
        assert_eq!(r[6] == "true", rule, "{r:?}");
        assert!(tilt < 10.0, "the synthetic road is level: {r:?}");
    }
    assert_eq!(
        summary(&out2)["trajectory_frames"],
        0,
        "no egomotion net in a plane run"
    );
    let err = failure_of(infer(
        path_str(&model("plane")),
        path_str(&sequence),
        path_str(&world),
        &[],
    ));
    assert!(err.contains("not empty"), "{err}");
}

#[test]
fn a_folder_with_a_corrupt_frame_reports_it_and_one_image_needs_a_camera() {
    let dir = tempfile::tempdir().unwrap();
    let world = world(dir.path());
    let images = dir.path().join("footage");
    std::fs::create_dir_all(&images).unwrap();
    for i in 0..5 {
        let name = format!("{i:06}.png");
        std::fs::copy(
            world.join("sequences/00/image_2").join(&name),
            images.join(&name),
        )
        .unwrap();
    }
    std::fs::write(images.join("000002.png"), b"not a png").unwrap();
    let camera = "fx = 185.6\nfy = 184.32\ncx = 160.0\ncy = 48.0\ncamera_height_m = 1.7\nframe_rate_hz = 10.0\n";
    std::fs::write(images.join("camera.toml"), camera).unwrap();
    let out = dir.path().join("out");
    success_of(infer(
        path_str(&model("depth-pose")),
        path_str(&images),
        path_str(&out),
        &[],
    ));
    let s = summary(&out);
    assert_eq!(s["frames_written"], 4);
    let skipped = s["skipped"].as_array().unwrap();
    assert_eq!(skipped.len(), 1);
    assert!(skipped[0]["file"].as_str().unwrap().ends_with("000002.png"));
    assert!(!out.join("depth/000002.png").exists());
    assert_eq!(
        s["gaps"],
        serde_json::json!([[1, 3]]),
        "the motion over the gap is flagged"
    );
    assert_eq!(s["trajectory_frames"], 4);

    let one = images.join("000004.png");
    let err = failure_of(infer(
        path_str(&model("plane")),
        path_str(&one),
        path_str(&dir.path().join("one")),
        &[],
    ));
    assert!(err.contains("--camera"), "{err}");
    success_of(infer(
        path_str(&model("plane")),
        path_str(&one),
        path_str(&dir.path().join("one")),
        &["--camera", path_str(&images.join("camera.toml")), "--npy"],
    ));
    assert!(dir.path().join("one/npy/000004.npy").is_file());
    let err = failure_of(infer(
        path_str(&dir.path().join("no-run")),
        path_str(&one),
        path_str(&dir.path().join("x")),
        &[],
    ));
    assert!(err.contains("no-run"), "{err}");

    // Intrinsics for another image size: refused by the size the file gives, or by a
    // principal point outside the image, for a folder and for one image alike.
    std::fs::remove_file(images.join("000002.png")).unwrap();
    for (extra, expected) in [
        ("width = 640\nheight = 192\n", "for 640x192 images, but"),
        (
            "",
            "principal point (400, 48) lies outside the 320x96 image",
        ),
    ] {
        let camera = format!(
            "fx = 185.6\nfy = 184.32\ncx = {}\ncy = 48.0\ncamera_height_m = 1.7\nframe_rate_hz = 10.0\n{extra}",
            if extra.is_empty() { "400.0" } else { "160.0" }
        );
        let toml = dir.path().join("other.toml");
        std::fs::write(&toml, camera).unwrap();
        for input in [&images, &one] {
            let out = dir.path().join("refused");
            let err = failure_of(infer(
                path_str(&model("depth-pose")),
                path_str(input),
                path_str(&out),
                &["--camera", path_str(&toml)],
            ));
            assert!(
                err.contains("other.toml") && err.contains(expected),
                "{err}"
            );
            assert!(!out.exists());
        }
    }
}

#[cfg(not(feature = "video"))]
#[test]
fn a_video_without_the_video_feature_says_how_to_read_it() {
    let dir = tempfile::tempdir().unwrap();
    let video = dir.path().join("drive.mp4");
    std::fs::write(&video, b"an mp4 file").unwrap();
    let out = dir.path().join("out");
    let err = failure_of(infer(
        path_str(&model("depth-pose")),
        path_str(&video),
        path_str(&out),
        &[],
    ));
    assert!(err.contains("drive.mp4: a video"), "{err}");
    assert!(err.contains("--features video"), "{err}");
    assert!(err.contains("ffmpeg -i"), "{err}");
    assert!(
        !out.exists(),
        "nothing is written for input that cannot be read"
    );
}
