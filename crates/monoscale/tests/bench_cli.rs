//! `monoscale bench train` and `bench infer` at a tiny size without PyTorch: the JSON reports
//! have their keys, and their parts add up (no timing thresholds).

mod common;

use common::*;

/// One tiny `bench train --python none --json` report.
fn tiny_report() -> serde_json::Value {
    json_of(monoscale(&[
        "bench",
        "train",
        "--python",
        "none",
        "--json",
        "--height",
        "64",
        "--width",
        "128",
        "--width-multiplier",
        "0.125",
        "--batch",
        "2",
        "--iters",
        "3",
        "--rounds",
        "1",
    ]))
}

/// `|Σ compute phases - step| / step` of a report, after checking its keys and values.
fn split_mismatch(report: &serde_json::Value) -> f64 {
    for key in [
        "train_step_s",
        "torch_train_step_s",
        "train_step_ratio_vs_torch",
        "split_s",
        "loader_wait_fraction",
        "cpu_model",
        "threads",
        "rounds",
    ] {
        assert!(report.get(key).is_some(), "no `{key}` in {report}");
    }
    assert_eq!(report["torch_skipped"], "--python none");
    let step = report["train_step_s"].as_f64().unwrap();
    assert!(step > 0.0, "{report}");
    let phase = |key: &str| {
        let s = report["split_s"][key]
            .as_f64()
            .unwrap_or_else(|| panic!("no split_s.{key} in {report}"));
        assert!(s >= 0.0, "{key} = {s}");
        s
    };
    phase("loader_wait");
    let fraction = report["loader_wait_fraction"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&fraction), "{fraction}");
    let compute: f64 = ["nets", "warp_losses", "plane_fit", "backward", "optimizer"]
        .into_iter()
        .map(phase)
        .sum();
    (compute - step).abs() / step
}

#[test]
fn bench_train_reports_the_step_and_its_split() {
    // The machine may be shared: a step of a tenth of a second meets bursts of other load, so
    // a few tries are allowed for the sum of the phases to come within 25 % of the step.
    let mut mismatches = Vec::new();
    for _ in 0..5 {
        let mismatch = split_mismatch(&tiny_report());
        if mismatch <= 0.25 {
            return;
        }
        mismatches.push(mismatch);
    }
    panic!("the split never came within 25 % of the step: {mismatches:?}");
}

#[test]
fn bench_infer_reports_end_to_end_and_nets_alone() {
    let report = json_of(monoscale(&[
        "bench", "infer", "--preset", "tiny", "--frames", "3", "--rounds", "1", "--json",
    ]));
    assert_eq!(report["frames"], 3);
    let number = |key: &str| {
        report[key]
            .as_f64()
            .unwrap_or_else(|| panic!("{key} in {report}"))
    };
    let (end_to_end, nets) = (number("end_to_end_s"), number("nets_s"));
    assert!(end_to_end > 0.0 && nets > 0.0, "{report}");
    assert!((number("end_to_end_fps") - 3.0 / end_to_end).abs() < 1e-9);
    let parts = number("depth_plane_fit_s") + number("egomotion_s");
    assert!((parts - nets).abs() < 1e-9, "{report}");
    assert!(report["cpu_model"].is_string());
    let err = expect_failure(&["bench", "infer", "--preset", "tiny", "--frames", "1"]);
    assert!(err.contains("at least 2 frames"), "{err}");
}

#[test]
fn bench_nets_times_the_onnx_peers_or_says_why_not() {
    let small = [
        "--height",
        "64",
        "--width",
        "64",
        "--train-height",
        "64",
        "--train-width",
        "64",
        "--rounds",
        "1",
        "--infer-iters",
        "1",
        "--train-iters",
        "1",
        "--json",
    ];
    let mut args = vec!["bench", "nets"];
    args.extend(small);
    let report = json_of(monoscale(&args));
    let ours = report["infer_s"].as_f64().unwrap();
    for runtime in ["onnxruntime", "openvino"] {
        let ratio = &report[format!("infer_ratio_vs_{runtime}")];
        let timed = &report["peers"]["runtimes"][runtime];
        if let Some(ratio) = ratio.as_f64() {
            // The ratio is the peer's time over monoscale's, from the figures reported.
            let theirs = timed["infer_s"].as_f64().unwrap();
            assert!((ratio - theirs / ours).abs() < 1e-9, "{report}");
            assert!(timed["version"].is_string(), "{report}");
        } else {
            // Skipped: the reason is named (no python3, or the package is absent).
            let why = report["peers"]["skipped"][runtime]
                .as_str()
                .or(report["peers_skipped"].as_str());
            assert!(why.is_some_and(|w| !w.is_empty()), "{runtime}: {report}");
        }
    }
    args.extend(["--peers", "none"]);
    let report = json_of(monoscale(&args));
    assert_eq!(report["peers_skipped"], "--peers none");
    assert!(report["infer_ratio_vs_onnxruntime"].is_null());
}

/// `bench/gpu.sh`, the script for a GPU machine with only the binary: run here on the CPU in
/// its quick form, it writes and prints one report holding both benches' JSON for the
/// device, and a wrong binary path is a clear error.
#[test]
fn gpu_script_reports_both_benches_per_device() {
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../bench/gpu.sh");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("reports");
    let run = |bin: &str| {
        std::process::Command::new("bash")
            .arg(&script)
            .args(["--bin", bin, "--device", "cpu", "--quick", "--out"])
            .arg(&out)
            .output()
            .expect("bash runs")
    };
    let printed = json_of(run(env!("CARGO_BIN_EXE_monoscale")));
    let written: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(printed, written);
    assert_eq!(printed["device"], "cpu");
    for (bench, key) in [("nets", "infer_s"), ("train", "train_step_s")] {
        let seconds = printed[bench]["cpu"][key].as_f64();
        assert!(
            seconds.is_some_and(|s| s > 0.0),
            "{bench}.cpu.{key}: {printed}"
        );
    }
    let machine = std::fs::read_to_string(out.join("machine.txt")).unwrap();
    assert!(machine.contains("cpu cores"), "{machine}");

    let missing = dir.path().join("no-such-binary");
    let failed = run(path_str(&missing));
    assert_eq!(failed.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&failed.stderr);
    assert!(
        stderr.contains("no-such-binary") && stderr.contains("not an executable"),
        "{stderr}"
    );
}
