//! `monoscale train` as a user runs it: a run killed with SIGKILL mid-epoch and resumed ends
//! with the same loss curve as an uninterrupted run of the same seed; bad starts are clear
//! errors.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use common::*;

/// A 3-sequence synthetic world at 64 x 128 and a tiny-preset config whose one epoch has 14
/// iterations with a checkpoint every 2.
fn setup(dir: &Path) -> (PathBuf, PathBuf) {
    let world = dir.join("world");
    success_of(monoscale(&[
        "synth",
        "--out",
        path_str(&world),
        "--sequences",
        "3",
        "--frames",
        "30",
        "--height",
        "64",
        "--width",
        "128",
    ]));
    let preset = Path::new(env!("CARGO_MANIFEST_DIR")).join("../monoscale-learn/presets/tiny.toml");
    let text = std::fs::read_to_string(preset).unwrap();
    assert!(text.contains("max_iterations_per_epoch = 6"));
    let config = dir.join("config.toml");
    std::fs::write(
        &config,
        text.replace(
            "max_iterations_per_epoch = 6",
            "max_iterations_per_epoch = 0",
        ),
    )
    .unwrap();
    (world, config)
}

fn train_args<'a>(world: &'a str, out: &'a str, config: &'a str) -> Vec<&'a str> {
    vec![
        "train",
        "depth-pose",
        "--data",
        world,
        "--out",
        out,
        "--config",
        config,
    ]
}

/// `(iteration, loss)` of every training row.
fn curve(run: &Path) -> Vec<(u64, f64)> {
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["kind"] == "train")
        .map(|v| {
            (
                v["iteration"].as_u64().unwrap(),
                v["loss"].as_f64().unwrap(),
            )
        })
        .collect()
}

fn train_rows(run: &Path) -> usize {
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .map(|t| {
            t.lines()
                .filter(|l| l.contains("\"kind\":\"train\""))
                .count()
        })
        .unwrap_or(0)
}

#[test]
fn a_run_killed_mid_epoch_resumes_onto_the_same_loss_curve() {
    let dir = tempfile::tempdir().unwrap();
    let (world, config) = setup(dir.path());
    let data = format!("synthetic:{}", world.display());
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    success_of(monoscale(&train_args(
        &data,
        path_str(&a),
        path_str(&config),
    )));
    let reference = curve(&a);
    assert_eq!(reference.len(), 14, "28 samples in batches of 2");

    let mut child = Command::new(env!("CARGO_BIN_EXE_monoscale"))
        .args(train_args(&data, path_str(&b), path_str(&config)))
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let started = Instant::now();
    while train_rows(&b) < 5 {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before it could be killed"
        );
        assert!(started.elapsed() < Duration::from_secs(300), "no progress");
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    let status = child.wait().unwrap();
    assert!(!status.success(), "killed, not finished");
    let killed_at = train_rows(&b);
    assert!(killed_at < 14, "killed mid-epoch, at {killed_at} rows");

    success_of(monoscale(&[
        "train",
        "depth-pose",
        "--resume",
        path_str(&b),
    ]));
    let resumed = curve(&b);
    let iterations: Vec<u64> = resumed.iter().map(|r| r.0).collect();
    assert_eq!(
        iterations,
        (1..=14).collect::<Vec<_>>(),
        "no row lost or repeated"
    );
    for ((_, x), (i, y)) in reference.iter().zip(&resumed) {
        assert!(
            (x - y).abs() <= 1e-6 * x.abs().max(1.0),
            "iteration {i}: {x} uninterrupted, {y} resumed"
        );
    }

    // A finished run trains longer with --resume --epochs; it cannot be cut below what it did.
    let err = expect_failure(&[
        "train",
        "depth-pose",
        "--resume",
        path_str(&a),
        "--epochs",
        "0",
    ]);
    assert!(
        err.contains("--epochs 0") && err.contains("finished 1 epochs"),
        "{err}"
    );
    success_of(monoscale(&[
        "train",
        "depth-pose",
        "--resume",
        path_str(&a),
        "--epochs",
        "2",
    ]));
    let longer = curve(&a);
    assert_eq!(longer.len(), 28, "a second epoch of 14 iterations");
    assert_eq!(
        longer[..14],
        reference[..],
        "the first epoch is kept as it was"
    );
}

#[test]
fn bad_starts_name_the_file_or_value() {
    let dir = tempfile::tempdir().unwrap();
    let (world, config) = setup(dir.path());
    let data = format!("synthetic:{}", world.display());
    let out = dir.path().join("run");
    let err = expect_failure(&[
        "train",
        "depth-pose",
        "--data",
        &data,
        "--out",
        path_str(&out),
        "--preset",
        "kity",
    ]);
    assert!(err.contains("unknown preset `kity`"), "{err}");

    let broken = dir.path().join("broken.toml");
    let text = std::fs::read_to_string(&config).unwrap();
    std::fs::write(&broken, text.replace("lr_depth = ", "lr_depht = ")).unwrap();
    let err = expect_failure(&train_args(&data, path_str(&out), path_str(&broken)));
    assert!(
        err.contains("broken.toml") && err.contains("lr_depht"),
        "{err}"
    );

    let mut args = train_args(&data, path_str(&out), path_str(&config));
    args.extend(["--camera-height", "-1"]);
    let err = expect_failure(&args);
    assert!(err.contains("--camera-height = -1"), "{err}");

    let err = expect_failure(&[
        "train",
        "scaled",
        "--data",
        &data,
        "--out",
        path_str(&out),
        "--config",
        path_str(&config),
    ]);
    assert!(err.contains("--init"), "{err}");
    assert!(!out.exists(), "a failed start writes nothing");

    let scaled = |extra: &[&'static str]| {
        let mut args = vec!["train", "scaled", "--data", &data, "--out", path_str(&out)];
        args.extend(["--config", path_str(&config)]);
        args.extend_from_slice(extra);
        expect_failure(&args)
    };
    let err = scaled(&["--scale-source", "stereo"]);
    assert!(err.contains("stereo") && err.contains("has none"), "{err}");
    let err = scaled(&["--scale-source", "pose-supervision", "--scale-losses", "ds"]);
    assert!(
        err.contains("--scale-losses ds is for --scale-source camera-height"),
        "{err}"
    );
    let zero = dir.path().join("zero.toml");
    let text = std::fs::read_to_string(&config).unwrap();
    std::fs::write(
        &zero,
        text.replace("pose_supervision = 1.0", "pose_supervision = 0.0"),
    )
    .unwrap();
    let mut args = vec!["train", "scaled", "--data", &data, "--out", path_str(&out)];
    args.extend([
        "--config",
        path_str(&zero),
        "--scale-source",
        "pose-supervision",
    ]);
    let err = expect_failure(&args);
    assert!(err.contains("loss.pose_supervision = 0"), "{err}");
    assert!(!out.exists(), "a refused scale source writes nothing");

    let err = expect_failure(&["train", "depth-pose", "--resume", path_str(&out)]);
    assert!(err.contains("not a training run"), "{err}");
}
