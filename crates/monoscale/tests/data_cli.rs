//! `monoscale data check` end to end: a synthetic dataset written by `monoscale synth` opens
//! with the numbers it was written with; a truncated frame fails the check, naming the file,
//! unless `--skip-bad-frames` is given, which drops it with a warning.

use std::path::Path;
use std::process::Output;

mod common;
use common::monoscale;

fn synth(out: &Path) {
    let run = monoscale(&[
        "synth",
        "--out",
        out.to_str().unwrap(),
        "--sequences",
        "1",
        "--frames",
        "6",
        "--height",
        "64",
        "--width",
        "192",
        "--camera-height",
        "1.52",
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
}

fn check(root: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "data",
        "check",
        "synthetic",
        root.to_str().unwrap(),
        "--height",
        "64",
        "--width",
        "192",
        "--decode",
        "--json",
    ];
    args.extend_from_slice(extra);
    monoscale(&args)
}

#[test]
fn a_synthetic_dataset_opens_with_its_own_numbers() {
    let dir = tempfile::tempdir().unwrap();
    synth(dir.path());
    let run = check(dir.path(), &[]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(summary["frames"], 6);
    assert_eq!(summary["frames_with_pose"], 6);
    assert_eq!(summary["samples"], 4);
    assert_eq!(summary["camera_height_m"], 1.52);
    // fx = 0.58 W, cy = 0.5 H (docs/architecture.md, "The synthetic world").
    let fx = summary["intrinsics"][0].as_f64().unwrap();
    assert!((fx - 0.58 * 192.0).abs() < 1e-9, "fx {fx}");
    assert_eq!(summary["intrinsics"][3], 32.0);
}

#[test]
fn a_truncated_frame_fails_unless_skipped_with_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    synth(dir.path());
    let frame = dir.path().join("sequences/00/image_2/000003.png");
    let bytes = std::fs::read(&frame).unwrap();
    std::fs::write(&frame, &bytes[..bytes.len() / 3]).unwrap();

    let run = check(dir.path(), &[]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success(), "a truncated frame passed the check");
    assert!(
        stderr.starts_with("error:") && !stderr.contains("panicked"),
        "{stderr}"
    );
    assert!(stderr.contains("000003.png"), "{stderr}");

    let run = check(dir.path(), &["--skip-bad-frames"]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(
        stderr.contains("WARN") && stderr.contains("000003.png"),
        "{stderr}"
    );
    let summary: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(summary["frames"], 5);
    assert_eq!(summary["skipped"].as_array().unwrap().len(), 1);
}

#[test]
fn a_folder_without_camera_toml_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let run = monoscale(&["data", "check", "folder", dir.path().to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success());
    assert!(stderr.contains("camera.toml"), "{stderr}");
}
