//! The deployment peers of `monoscale bench nets`: the same depth and egomotion nets exported
//! to ONNX (`monoscale_learn::export`) and timed in ONNX Runtime and OpenVINO by
//! `bench/onnx_infer.py`, in the same rounds as monoscale and PyTorch, so that the inference
//! figure stands against what a user would deploy on a CPU. A runtime whose Python package is
//! absent is skipped with the reason.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use burn::tensor::Device;
use monoscale_learn::export::export_model;
use monoscale_learn::infer::RunModel;
use monoscale_learn::nets::trainable_param_count;
use monoscale_learn::train::TrainConfig;
use serde_json::{Value, json};

use crate::bench::run_python_twin;

/// A runtime's fastest times over the rounds, seconds at batch 1.
#[derive(Debug, Clone, PartialEq)]
pub struct PeerTimes {
    /// The runtime's version.
    pub version: String,
    /// Depth net.
    pub depth_s: f64,
    /// Egomotion net.
    pub egomotion_s: f64,
}

impl PeerTimes {
    /// Depth and egomotion together (what `infer_s` is on monoscale's side).
    pub fn infer_s(&self) -> f64 {
        self.depth_s + self.egomotion_s
    }
}

/// The exported nets and how to time them.
pub struct OnnxPeers {
    dir: tempfile::TempDir,
    python: String,
    script: PathBuf,
    runtimes: String,
    threads: usize,
    runs: usize,
    best: BTreeMap<String, PeerTimes>,
    skipped: BTreeMap<String, String>,
}

impl OnnxPeers {
    /// Exports freshly initialised nets of the `kitti` preset at `(height, width)` (the
    /// benchmark's nets: their parameter counts must equal `params`, depth then egomotion) for
    /// `runtimes` (comma-separated) run by `python` with `script`.
    pub fn prepare(
        (height, width): (usize, usize),
        params: (usize, usize),
        python: &str,
        script: &Path,
        runtimes: &str,
        (threads, runs): (usize, usize),
    ) -> anyhow::Result<Self> {
        let mut config = TrainConfig::preset("kitti")?;
        config.model.height = height;
        config.model.width = width;
        let model = RunModel::untrained(config, &Device::flex())?;
        let egomotion = model
            .egomotion_net()
            .context("the kitti preset's model has an egomotion net")?;
        let exported = (
            trainable_param_count(model.depth_net()),
            trainable_param_count(egomotion),
        );
        if exported != params {
            bail!(
                "the exported nets are not the ones timed: parameters {exported:?}, the \
                 benchmark's {params:?}"
            );
        }
        let dir = tempfile::tempdir().context("a scratch folder for the ONNX export")?;
        export_model(&model, "monoscale bench nets", dir.path(), (height, width))?;
        Ok(Self {
            dir,
            python: python.to_string(),
            script: script.to_path_buf(),
            runtimes: runtimes.to_string(),
            threads,
            runs,
            best: BTreeMap::new(),
            skipped: BTreeMap::new(),
        })
    }

    /// Times every runtime once more and keeps each one's fastest figures; a runtime that
    /// cannot run is recorded as skipped. `Err` only when the script cannot run at all.
    pub fn time_round(&mut self) -> Result<(), String> {
        let report = run_python_twin(
            &self.python,
            &self.script,
            &[
                ("--threads", self.threads.to_string()),
                ("--runs", self.runs.max(1).to_string()),
                ("--warmup", "1".into()),
                ("--runtimes", self.runtimes.clone()),
                ("--export-dir", self.dir.path().display().to_string()),
            ],
            &[],
        )?;
        if let Some(skipped) = report["skipped"].as_object() {
            for (name, why) in skipped {
                self.skipped
                    .insert(name.clone(), why.as_str().unwrap_or("skipped").to_string());
            }
        }
        let Some(runtimes) = report["runtimes"].as_object() else {
            return Err(format!(
                "{} printed no runtimes: {report}",
                self.script.display()
            ));
        };
        for (name, entry) in runtimes {
            let times = parse_times(entry)
                .ok_or_else(|| format!("{} printed `{entry}` for {name}", self.script.display()))?;
            let best = match self.best.get(name) {
                Some(b) => PeerTimes {
                    version: times.version.clone(),
                    depth_s: b.depth_s.min(times.depth_s),
                    egomotion_s: b.egomotion_s.min(times.egomotion_s),
                },
                None => times,
            };
            self.best.insert(name.clone(), best);
        }
        Ok(())
    }

    /// Each runtime's fastest times.
    pub fn best(&self) -> &BTreeMap<String, PeerTimes> {
        &self.best
    }

    /// The report's `peers` object: times per runtime, and the runtimes skipped with why.
    pub fn report(&self) -> Value {
        let times: serde_json::Map<String, Value> = self
            .best
            .iter()
            .map(|(name, t)| {
                let entry = json!({
                    "version": t.version,
                    "infer_depth_s": t.depth_s,
                    "infer_egomotion_s": t.egomotion_s,
                    "infer_s": t.infer_s(),
                });
                (name.clone(), entry)
            })
            .collect();
        json!({
            "runtimes": times,
            "skipped": self.skipped,
            "threads": self.threads,
            "statistic": "minimum over the timed runs after one warm-up, over all rounds",
        })
    }
}

/// One runtime's entry of the script's JSON: `{"version", "nets": {"depth": {"min_s"},
/// "egomotion": {"min_s"}}}`.
fn parse_times(entry: &Value) -> Option<PeerTimes> {
    let seconds = |net: &str| entry["nets"][net]["min_s"].as_f64().filter(|s| *s > 0.0);
    Some(PeerTimes {
        version: entry["version"].as_str()?.to_string(),
        depth_s: seconds("depth")?,
        egomotion_s: seconds("egomotion")?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runtime_entries_parse_or_are_refused() {
        let entry = json!({"version": "1.2", "nets": {"depth": {"min_s": 0.25}, "egomotion": {"min_s": 0.02}}});
        let t = parse_times(&entry).unwrap();
        assert_eq!(t.version, "1.2");
        assert!((t.infer_s() - 0.27).abs() < 1e-12);
        let missing = json!({"version": "1.2", "nets": {"depth": {"min_s": 0.25}}});
        assert!(parse_times(&missing).is_none());
        let zero = json!({"version": "1.2", "nets": {"depth": {"min_s": 0.0}, "egomotion": {"min_s": 0.02}}});
        assert!(parse_times(&zero).is_none());
    }
}
