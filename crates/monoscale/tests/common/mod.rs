//! Helpers shared by the command-line tests: run the built binary, and check how a run ended.
// Each test binary uses its own subset of these helpers.
#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output};

/// Runs the `monoscale` binary with `args`.
pub fn monoscale(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_monoscale"))
        .args(args)
        .output()
        .expect("binary runs")
}

/// A path as a command-line argument.
pub fn path_str(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// Checks that a run failed with an error, not a panic; returns its stderr.
pub fn failure_of(out: Output) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "succeeded: {stderr}");
    assert!(!stderr.contains("panicked"), "panic: {stderr}");
    assert!(stderr.starts_with("error:"), "{stderr}");
    stderr
}

/// Runs the binary expecting failure; returns stderr, after checking it is an error, not a panic.
pub fn expect_failure(args: &[&str]) -> String {
    failure_of(monoscale(args))
}

/// Checks that a run succeeded; returns its stdout.
pub fn success_of(out: Output) -> Vec<u8> {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

/// Checks that a run succeeded and printed one JSON object; returns it.
pub fn json_of(out: Output) -> serde_json::Value {
    serde_json::from_slice(&success_of(out)).expect("one JSON object")
}

/// The committed demo models (`models/demo`: the stage-1 and stage-2 runs).
pub fn demo_models() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/demo")
}

/// Renders a synthetic world of `sequences` × `frames` at the committed models' size
/// (96×320, seed 0) into `dir/world`; returns its path.
pub fn demo_size_world(dir: &Path, sequences: usize, frames: usize) -> std::path::PathBuf {
    let world = dir.join("world");
    let (sequences, frames) = (sequences.to_string(), frames.to_string());
    success_of(monoscale(&[
        "synth",
        "--out",
        path_str(&world),
        "--sequences",
        &sequences,
        "--frames",
        &frames,
        "--height",
        "96",
        "--width",
        "320",
    ]));
    world
}
