//! `monoscale demo` as a newcomer runs it: `--quick` from the committed checkpoints makes the
//! model more metric with the nets alone at test time, continues an interrupted output folder
//! and refuses one of another kind; and the committed checkpoints replay the first iterations
//! of their recorded training runs.

use std::path::{Path, PathBuf};

mod common;
use common::*;

fn number(v: &serde_json::Value, path: &str) -> f64 {
    path.split('.')
        .fold(v, |v, key| &v[key])
        .as_f64()
        .unwrap_or_else(|| panic!("{path} is a number in the report"))
}

#[test]
fn quick_demo_moves_the_committed_model_toward_metric() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let report = json_of(monoscale(&[
        "demo",
        "--quick",
        "--out",
        path_str(&out),
        "--json",
    ]));

    let stages: Vec<(&str, &str)> = report["stages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| (s["stage"].as_str().unwrap(), s["source"].as_str().unwrap()))
        .collect();
    assert_eq!(
        stages,
        [
            ("depth-pose", "checkpoint"),
            ("plane", "checkpoint"),
            ("scaled", "live")
        ]
    );
    // Metric means median(exact / predicted) = 1: the live stage 3 must bring it closer.
    let unscaled = number(&report, "unscaled.depth.gt_over_pred_median");
    let scaled = number(&report, "scaled.depth.gt_over_pred_median");
    assert!(
        scaled.ln().abs() < unscaled.ln().abs(),
        "exact / predicted depth: unscaled {unscaled}, scaled {scaled}"
    );
    assert!(
        unscaled > 1.1,
        "the committed model is unscaled: {unscaled}"
    );
    for key in [
        "scaled.scale_mean",
        "scaled.scale_std",
        "unscaled.scale_mean",
        "unscaled.scale_std",
        "scaled.depth.abs_rel",
        "unscaled.depth.abs_rel",
        "scaled.plane_iou",
        "scaled.vo.trans_err_pct",
        "unscaled.vo.trans_err_pct",
        "scaled.factor_sources.exact_depth_predicted_mask",
        "scaled.factor_sources.predicted_depth_exact_road",
        "scaled.factor_sources.road_depth_ratio",
    ] {
        assert!(number(&report, key).is_finite(), "{key}");
    }
    assert_eq!(report["checks"].as_array().unwrap().len(), 6);
    for file in [
        "report.md",
        "figures/frame.png",
        "figures/trajectories.png",
        "figures/scale_factor.png",
        "scaled/plots/scale_factor.png",
        "trajectory_scaled.txt",
        "trajectory_unscaled.txt",
    ] {
        assert!(out.join(file).is_file(), "{file} was written");
    }
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("figures/frame.png")
            && md.contains("--quick")
            && md.contains("Where the scale factor's error comes from"),
        "{md}"
    );

    // Run again: everything is there, so nothing is trained and the numbers are the same.
    let again = json_of(monoscale(&[
        "demo",
        "--quick",
        "--out",
        path_str(&out),
        "--json",
    ]));
    assert_eq!(number(&again, "scaled.depth.gt_over_pred_median"), scaled);
    let scaled_stage = |r: &serde_json::Value| r["stages"][2].clone();
    assert_eq!(
        scaled_stage(&again)["iterations"],
        scaled_stage(&report)["iterations"]
    );
    assert!(number(&scaled_stage(&again), "seconds") < number(&scaled_stage(&report), "seconds"));
    let err = expect_failure(&["demo", "--out", path_str(&out)]);
    assert!(err.contains("another kind of demo"), "{err}");
}

#[test]
fn missing_committed_models_are_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let err = expect_failure(&[
        "demo",
        "--quick",
        "--out",
        path_str(&dir.path().join("demo")),
        "--models",
        path_str(&dir.path().join("nowhere")),
    ]);
    assert!(
        err.contains("committed runs") && err.contains("nowhere"),
        "{err}"
    );
}

/// `(loss, terms)` of the first `n` training rows of a metrics file.
fn first_rows(metrics: &Path, n: usize) -> Vec<serde_json::Value> {
    std::fs::read_to_string(metrics)
        .unwrap_or_else(|e| panic!("{}: {e}", metrics.display()))
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|r| r["kind"] == "train")
        .take(n)
        .collect()
}

/// The committed run's config, cut to `iterations` of one epoch with one validation batch.
fn replay_config(run: &Path, out: &Path, epochs_key: &str, iterations: usize) -> PathBuf {
    let text = std::fs::read_to_string(run.join("config.toml")).unwrap();
    let mut lines: Vec<String> = Vec::new();
    for line in text.lines() {
        let key = line.split('=').next().unwrap_or("").trim();
        lines.push(match key {
            k if k == epochs_key => format!("{k} = 1"),
            "max_iterations_per_epoch" => format!("{key} = {iterations}"),
            "validation_batches" => format!("{key} = 1"),
            _ => line.to_string(),
        });
    }
    let path = out.join(format!("{epochs_key}.toml"));
    std::fs::write(&path, lines.join("\n")).unwrap();
    path
}

#[test]
fn committed_models_replay_their_recorded_first_iterations() {
    // Two: the first step checks the seed's weights, the data and every loss term; the
    // second the first update. Kernels of another instruction set round differently, and
    // Adam's early steps (each gradient element divided by its own magnitude) grow that
    // tenfold a step in stage 1: replaying the AVX-512 recording on an AVX2 CPU differed by
    // 7e-5, 3e-4 and 4e-3 relative in iterations 1 to 3 (docs/training.md, "The demo's
    // models").
    const ITERATIONS: usize = 2;
    let dir = tempfile::tempdir().unwrap();
    // The world the committed runs were trained on (docs/training.md, "The demo's models").
    let world = demo_size_world(dir.path(), 6, 300);
    let data = format!("synthetic:{}", path_str(&world));
    let committed = demo_models();
    for (stage, epochs_key, init) in [
        ("depth-pose", "depth_pose_epochs", None),
        ("plane", "plane_epochs", Some(committed.join("depth-pose"))),
    ] {
        let run = committed.join(stage);
        let config = replay_config(&run, dir.path(), epochs_key, ITERATIONS);
        let out = dir.path().join(stage);
        let mut args = vec![
            "train",
            stage,
            "--data",
            &data,
            "--out",
            path_str(&out),
            "--config",
            path_str(&config),
        ];
        if let Some(init) = &init {
            args.extend(["--init", path_str(init)]);
        }
        success_of(monoscale(&args));
        let recorded = first_rows(&run.join("metrics.jsonl"), ITERATIONS);
        let replayed = first_rows(&out.join("metrics.jsonl"), ITERATIONS);
        assert_eq!(
            recorded.len(),
            ITERATIONS,
            "{stage}: the committed metrics are too short"
        );
        assert_eq!(replayed.len(), ITERATIONS);
        for (r, p) in recorded.iter().zip(&replayed) {
            let terms = r["terms"].as_object().unwrap();
            assert!(!terms.is_empty());
            let named = terms.iter().map(|(k, v)| (k.as_str(), v));
            for (name, want) in named.chain([("loss", &r["loss"])]) {
                let got = if name == "loss" {
                    &p["loss"]
                } else {
                    &p["terms"][name]
                };
                let (want, got) = (want.as_f64().unwrap(), got.as_f64().unwrap());
                assert!(
                    (got - want).abs() <= 1e-3 * want.abs(),
                    "{stage} iteration {}: {name} replayed {got}, recorded {want}",
                    r["iteration"]
                );
            }
        }
    }
}
