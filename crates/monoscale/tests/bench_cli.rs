//! `monoscale bench train` at a tiny size without PyTorch: the JSON report has its keys, and
//! the instrumented split adds up to about the un-instrumented step (no timing thresholds).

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
