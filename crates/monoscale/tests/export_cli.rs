//! `monoscale export onnx`: the exported graphs, run in ONNX Runtime (`bench/onnx_run.py`),
//! give what the nets give on the same random inputs: freshly initialised tiny-preset nets at
//! their training size (batch 2), full-width KITTI-preset nets exported at 64x96, and the
//! committed trained demo nets (BatchNorm statistics, GroupNorm affines and biases far from
//! their initial values); `model.json` describes the files; bad sizes, runs and output
//! folders are errors. The ONNX Runtime comparison is skipped, with the reason printed, only
//! when Python cannot import onnxruntime (CI installs it).

use std::path::{Path, PathBuf};
use std::process::Command;

use burn::tensor::{Device, Tensor, TensorData};
use monoscale_data::flow::farneback;
use monoscale_data::image_buf::{ImageF32, gray_from_rgb8};
use monoscale_data::synth::{World, WorldConfig};
use monoscale_learn::checkpoint::{Checkpointed, save_checkpoint};
use monoscale_learn::device::with_seeded;
use monoscale_learn::infer::RunModel;
use monoscale_learn::train::{RUN_FORMAT, RunDir, RunInfo, ScaleLosses, Stage, TrainConfig};
use serde_json::{Value, json};

mod common;
use common::*;

/// Largest allowed difference of the depth, metres.
const DEPTH_TOL_M: f32 = 1e-4;
/// Largest allowed difference of the ground mask (a probability).
const MASK_TOL: f32 = 1e-5;
/// Largest allowed difference of the pose vector (metres and radians).
const POSE_TOL: f32 = 1e-5;

/// A committed demo run (`models/demo/<stage>`, trained, 96x320).
fn demo_run(stage: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../models/demo")
        .join(stage)
}

/// The ONNX Runtime runner script.
fn runner() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../bench/onnx_run.py")
}

/// True when `python3` imports onnxruntime; otherwise prints why the comparison is skipped.
fn onnxruntime_available() -> bool {
    match Command::new("python3")
        .args(["-c", "import onnxruntime"])
        .output()
    {
        Ok(out) if out.status.success() => true,
        Ok(out) => {
            eprintln!(
                "SKIPPED the ONNX Runtime comparison: python3 cannot import onnxruntime ({})",
                String::from_utf8_lossy(&out.stderr).trim()
            );
            false
        }
        Err(e) => {
            eprintln!("SKIPPED the ONNX Runtime comparison: no python3 ({e})");
            false
        }
    }
}

/// `n` values uniform in `[lo, hi)` from a fixed-seed generator (SplitMix64).
fn uniform(n: usize, seed: u64, lo: f32, hi: f32) -> Vec<f32> {
    let mut state = seed;
    (0..n)
        .map(|_| {
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            lo + (hi - lo) * ((z >> 40) as f32 / (1u64 << 24) as f32)
        })
        .collect()
}

/// A float32 array of `shape`.
#[derive(Clone)]
struct Array {
    shape: Vec<usize>,
    values: Vec<f32>,
}

impl Array {
    fn random(shape: &[usize], seed: u64, lo: f32, hi: f32) -> Self {
        let n = shape.iter().product();
        Self {
            shape: shape.to_vec(),
            values: uniform(n, seed, lo, hi),
        }
    }

    fn tensor(&self) -> Tensor<4> {
        let shape: [usize; 4] = self.shape.clone().try_into().unwrap();
        Tensor::from_data(TensorData::new(self.values.clone(), shape), &Device::flex())
    }

    fn of<const D: usize>(t: Tensor<D>) -> Self {
        Self {
            shape: t.dims().to_vec(),
            values: t.into_data().try_into_vec::<f32>().unwrap(),
        }
    }

    fn save(&self, path: &Path) {
        use npyz::WriterBuilder as _;
        let mut bytes = Vec::new();
        let shape: Vec<u64> = self.shape.iter().map(|&d| d as u64).collect();
        let mut writer = npyz::WriteOptions::new()
            .default_dtype()
            .shape(&shape)
            .writer(&mut bytes)
            .begin_nd()
            .unwrap();
        writer.extend(self.values.iter().copied()).unwrap();
        writer.finish().unwrap();
        std::fs::write(path, bytes).unwrap();
    }

    fn load(path: &Path) -> Self {
        let bytes = std::fs::read(path).unwrap();
        let file = npyz::NpyFile::new(&bytes[..]).unwrap();
        let shape = file.shape().iter().map(|&d| d as usize).collect();
        Self {
            shape,
            values: file.into_vec::<f32>().unwrap(),
        }
    }

    /// The smallest and largest value.
    fn range(&self) -> (f32, f32) {
        let lo = self.values.iter().copied().fold(f32::INFINITY, f32::min);
        let hi = self
            .values
            .iter()
            .copied()
            .fold(f32::NEG_INFINITY, f32::max);
        (lo, hi)
    }

    /// The largest absolute difference from `other` (same shape asserted).
    fn max_diff(&self, other: &Array) -> f32 {
        assert_eq!(self.shape, other.shape);
        self.values
            .iter()
            .zip(&other.values)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max)
    }
}

/// One model's comparison: its inputs, monoscale's outputs and the bound per output.
struct Check {
    file: PathBuf,
    inputs: Vec<(&'static str, Array)>,
    expected: Vec<(&'static str, Array, f32)>,
}

/// What the nets are fed: two images `[B, 3, H, W]` (the depth and plane nets see the first;
/// the egomotion net the first as target, the second as source) and the flow between them
/// `[B, 2, H, W]`.
struct Inputs {
    first: Array,
    second: Array,
    flow: Array,
}

impl Inputs {
    /// Images uniform in [0, 1], flow uniform in ±8 pixels.
    fn random(batch: usize, height: usize, width: usize) -> Self {
        let image = |seed| Array::random(&[batch, 3, height, width], seed, 0.0, 1.0);
        Self {
            first: image(1),
            second: image(2),
            flow: Array::random(&[batch, 2, height, width], 3, -8.0, 8.0),
        }
    }

    /// Two consecutive frames of the synthetic world the demo nets were trained on (road,
    /// façades, sky: depths up to the net's maximum) and their Farneback flow at the run's
    /// settings.
    fn synthetic(run: &Path, height: usize, width: usize) -> Self {
        let config = RunDir::new(run).open().unwrap().1;
        let world = World::new(
            &WorldConfig {
                width: width as u32,
                height: height as u32,
                frames: 2,
                ..Default::default()
            },
            7,
        )
        .unwrap();
        let frames: Vec<_> = (0..2).map(|i| world.render_frame(i).unwrap().rgb).collect();
        let flow = farneback(
            &gray_from_rgb8(&frames[0]),
            &gray_from_rgb8(&frames[1]),
            width,
            height,
            &config.data.flow,
        )
        .unwrap();
        let image = |rgb| Array {
            shape: vec![1, 3, height, width],
            values: ImageF32::from_rgb8(rgb).data,
        };
        Self {
            first: image(&frames[0]),
            second: image(&frames[1]),
            flow: Array {
                shape: vec![1, 2, height, width],
                values: [flow.u, flow.v].concat(),
            },
        }
    }
}

/// The nets of the run at `run` on `inputs` at their size: the checks for every file of the
/// export folder `out`.
fn checks(run: &Path, out: &Path, inputs: Inputs) -> Vec<Check> {
    let model = RunModel::load(run, &Device::flex()).unwrap();
    let [_, _, height, width] = inputs.first.shape[..] else {
        panic!("images are [B, 3, H, W]")
    };
    let mut checks = Vec::new();
    let mut depth = model.depth_net().clone();
    depth.encoder.image_height = height;
    depth.encoder.image_width = width;
    let depth_m = depth.forward(inputs.first.tensor()).unwrap().depth_m;
    checks.push(Check {
        file: out.join("depth.onnx"),
        inputs: vec![("image", inputs.first.clone())],
        expected: vec![("depth_m", Array::of(depth_m), DEPTH_TOL_M)],
    });
    if let Some(plane) = model.plane_net() {
        let mut plane = plane.clone();
        plane.encoder.image_height = height;
        plane.encoder.image_width = width;
        let mask = plane.forward(inputs.first.tensor()).unwrap();
        checks.push(Check {
            file: out.join("plane.onnx"),
            inputs: vec![("image", inputs.first.clone())],
            expected: vec![("mask", Array::of(mask), MASK_TOL)],
        });
    }
    if let Some(egomotion) = model.egomotion_net() {
        let mut egomotion = egomotion.clone();
        egomotion.image_height = height;
        egomotion.image_width = width;
        let pose = egomotion
            .forward(
                inputs.first.tensor(),
                inputs.second.tensor(),
                inputs.flow.tensor(),
            )
            .unwrap();
        checks.push(Check {
            file: out.join("egomotion.onnx"),
            inputs: vec![
                ("target", inputs.first),
                ("source", inputs.second),
                ("flow", inputs.flow),
            ],
            expected: vec![("pose", Array::of(pose), POSE_TOL)],
        });
    }
    checks
}

/// Runs every check's model in ONNX Runtime and asserts each output within its bound; prints
/// the differences. Returns without comparing when onnxruntime is missing.
fn compare_in_onnxruntime(work: &Path, checks: &[Check]) {
    if !onnxruntime_available() {
        return;
    }
    let mut jobs = Vec::new();
    for (k, check) in checks.iter().enumerate() {
        let mut inputs = serde_json::Map::new();
        for (name, array) in &check.inputs {
            let path = work.join(format!("{k}-in-{name}.npy"));
            array.save(&path);
            inputs.insert(name.to_string(), json!(path));
        }
        let outputs: serde_json::Map<String, Value> = check
            .expected
            .iter()
            .map(|(name, _, _)| {
                (
                    name.to_string(),
                    json!(work.join(format!("{k}-out-{name}.npy"))),
                )
            })
            .collect();
        jobs.push(json!({"model": check.file, "inputs": inputs, "outputs": outputs}));
    }
    let job = work.join("job.json");
    std::fs::write(&job, serde_json::to_vec(&jobs).unwrap()).unwrap();
    let out = Command::new("python3")
        .arg(runner())
        .arg(&job)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "onnx_run.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    for (k, check) in checks.iter().enumerate() {
        for (name, expected, tol) in &check.expected {
            let got = Array::load(&work.join(format!("{k}-out-{name}.npy")));
            let diff = got.max_diff(expected);
            let (lo, hi) = expected.range();
            eprintln!(
                "{} {name} {:?} in [{lo:.4}, {hi:.4}]: max |onnxruntime - monoscale| = \
                 {diff:.3e} (bound {tol:.0e})",
                check.file.display(),
                expected.shape
            );
            // A constant output (say depth clamped everywhere) would compare nothing.
            assert!(hi > lo, "{}: {name} is constant", check.file.display());
            assert!(
                diff <= *tol,
                "{}: {name} differs by {diff}",
                check.file.display()
            );
        }
    }
}

/// Runs `monoscale export onnx --run RUN --out OUT EXTRA...`.
fn export(run: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "export",
        "onnx",
        "--run",
        path_str(run),
        "--out",
        path_str(out),
    ];
    args.extend_from_slice(extra);
    monoscale(&args)
}

fn manifest(out: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("model.json")).unwrap()).unwrap()
}

/// Saves a freshly built `N` of `config` into the checkpoint folder `dir`.
fn save_fresh<N: Checkpointed>(dir: &Path, config: &N::Config) {
    let net = N::build(config, &Device::flex()).unwrap();
    save_checkpoint(dir, config, &net).unwrap();
}

/// A `scaled` run at `root` with fresh depth, plane and egomotion nets of `config` in
/// `checkpoints/best` (drawn from `config.seed`, so every run of a test compares the same
/// nets), and a camera-height override of 1.65 m.
fn fresh_run(root: &Path, config: &TrainConfig) {
    let run = RunDir::new(root);
    let info = RunInfo {
        format: RUN_FORMAT,
        stage: Stage::Scaled,
        init: None,
        plane: None,
        scale_losses: ScaleLosses::NONE,
        camera_height_m: Some(1.65),
        data: "none (fresh nets for the export test)".into(),
    };
    run.create(&info, config).unwrap();
    // Writing reads, and so draws, every parameter: all of it under the seed's lock, since
    // the tests beside this one share the device's generator.
    with_seeded(&Device::flex(), config.seed, || {
        run.write_checkpoint("best", false, |dir| {
            save_fresh::<monoscale_learn::nets::DepthNet>(dir, &config.depth_net());
            save_fresh::<monoscale_learn::nets::PlaneNet>(dir, &config.plane_net());
            save_fresh::<monoscale_learn::nets::EgomotionNet>(dir, &config.egomotion_net());
            Ok(())
        })
    })
    .unwrap();
}

#[test]
fn tiny_nets_match_onnxruntime_and_model_json_describes_them() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    fresh_run(&run, &TrainConfig::preset("tiny").unwrap());
    let out = dir.path().join("onnx");
    let stdout = String::from_utf8(success_of(export(&run, &out, &[]))).unwrap();
    assert!(stdout.contains("64x128"), "{stdout}");
    let m = manifest(&out);
    assert_eq!(m["opset"], 17);
    assert_eq!(m["image"]["height"], 64);
    assert_eq!(m["image"]["width"], 128);
    assert_eq!(m["camera"]["height"]["metres"], 1.65);
    assert_eq!(m["nets"]["depth"]["file"], "depth.onnx");
    assert_eq!(m["nets"]["depth"]["outputs"][0]["name"], "depth_m");
    assert_eq!(
        m["nets"]["depth"]["outputs"][0]["shape"],
        json!(["N", 1, 64, 128])
    );
    assert_eq!(m["nets"]["plane"]["outputs"][0]["name"], "mask");
    let ego = &m["nets"]["egomotion"];
    let inputs: Vec<&str> = ego["inputs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert_eq!(inputs, ["target", "source", "flow"]);
    assert_eq!(ego["outputs"][0]["shape"], json!(["N", 6]));
    assert_eq!(ego["translation_scale_m_per_unit"], 0.3);
    for file in ["depth.onnx", "plane.onnx", "egomotion.onnx", "model.json"] {
        assert!(out.join(file).is_file(), "{file}");
    }
    compare_in_onnxruntime(dir.path(), &checks(&run, &out, Inputs::random(2, 64, 128)));
}

#[test]
fn full_width_kitti_nets_exported_at_64x96_match_onnxruntime() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    fresh_run(&run, &TrainConfig::preset("kitti").unwrap());
    let out = dir.path().join("onnx");
    success_of(export(&run, &out, &["--height", "64", "--width", "96"]));
    let m = manifest(&out);
    assert_eq!(
        (m["image"]["height"].clone(), m["image"]["width"].clone()),
        (json!(64), json!(96))
    );
    assert_eq!(m["image"]["trained_width"], 640);
    compare_in_onnxruntime(dir.path(), &checks(&run, &out, Inputs::random(1, 64, 96)));
}

#[test]
fn trained_demo_nets_match_onnxruntime_and_a_second_export_replaces_the_first() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("onnx");
    let work = |name: &str| {
        let path = dir.path().join(name);
        std::fs::create_dir_all(&path).unwrap();
        path
    };
    // The plane run: depth and plane nets, no egomotion net, no camera-height override.
    success_of(export(&demo_run("plane"), &out, &[]));
    assert!(out.join("plane.onnx").is_file());
    assert!(!out.join("egomotion.onnx").exists());
    let m = manifest(&out);
    assert!(m["nets"]["egomotion"].is_null());
    assert!(m["camera"]["height"]["metres"].is_null());
    let frames = || Inputs::synthetic(&demo_run("plane"), 96, 320);
    let plane_checks = checks(&demo_run("plane"), &out, frames());
    compare_in_onnxruntime(&work("plane"), &plane_checks);
    // The depth-pose run into the same folder: its egomotion net, and no stale plane net.
    success_of(export(&demo_run("depth-pose"), &out, &[]));
    assert!(!out.join("plane.onnx").exists());
    assert!(out.join("egomotion.onnx").is_file());
    assert!(manifest(&out)["nets"]["plane"].is_null());
    let motion_checks = checks(&demo_run("depth-pose"), &out, frames());
    compare_in_onnxruntime(&work("depth-pose"), &motion_checks);
}

#[test]
fn bad_sizes_runs_and_folders_are_errors_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("onnx");
    let err = failure_of(export(&demo_run("plane"), &out, &["--height", "100"]));
    assert!(
        err.contains("100") && err.contains("multiple of 32"),
        "{err}"
    );
    let missing = dir.path().join("no-such-run");
    let err = failure_of(export(&missing, &out, &[]));
    assert!(
        err.contains("no-such-run") && err.contains("run.toml"),
        "{err}"
    );
    let broken = dir.path().join("broken");
    std::fs::create_dir_all(&broken).unwrap();
    std::fs::write(broken.join("run.toml"), "format = [").unwrap();
    let err = failure_of(export(&broken, &out, &[]));
    assert!(err.contains("run.toml"), "{err}");
    let busy = dir.path().join("busy");
    std::fs::create_dir_all(&busy).unwrap();
    std::fs::write(busy.join("notes.txt"), "mine").unwrap();
    let err = failure_of(export(&demo_run("plane"), &busy, &[]));
    assert!(err.contains("busy") && err.contains("notes.txt"), "{err}");
    assert!(busy.join("notes.txt").is_file());
}
