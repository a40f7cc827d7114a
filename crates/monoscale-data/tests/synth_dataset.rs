//! The written synthetic dataset: deterministic per seed, different across seeds, readable by the
//! KITTI odometry reader unchanged, and never written over without `force`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use monoscale_data::augment::AugmentDraw;
use monoscale_data::depth::read_depth_png;
use monoscale_data::flow::FarnebackParams;
use monoscale_data::image_buf::ImageF32;
use monoscale_data::kitti_odometry::open_kitti_odometry;
use monoscale_data::loader::{FlowMode, load_sample};
use monoscale_data::sample::SequenceOptions;
use monoscale_data::synth::{
    DatasetManifest, DatasetOptions, SynthError, World, WorldConfig, open_synthetic, write_dataset,
};
use monoscale_geom::nalgebra::Translation3;

fn options(out: &Path, seed: u64, sequences: usize, frames: usize) -> DatasetOptions {
    DatasetOptions {
        out_dir: out.to_path_buf(),
        world: WorldConfig {
            width: 320,
            height: 96,
            frames,
            stereo: true,
            suspension: true,
            ..Default::default()
        },
        sequences,
        seed,
        force: false,
    }
}

/// Every file under `root` (relative path -> bytes).
fn files(root: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                walk(root, &path, out);
            } else {
                let rel = path.strip_prefix(root).unwrap().to_path_buf();
                out.insert(rel, std::fs::read(&path).unwrap());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(root, root, &mut out);
    out
}

#[test]
fn same_seed_gives_byte_identical_files() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let count = std::sync::atomic::AtomicUsize::new(0);
    let on_frame = || {
        count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    };
    write_dataset(&options(&a, 42, 2, 3), &on_frame).unwrap();
    write_dataset(&options(&b, 42, 2, 3), &|| {}).unwrap();
    assert_eq!(count.into_inner(), 6, "one progress call per frame");
    let (fa, fb) = (files(&a), files(&b));
    // 2 sequences x 3 frames x (left, right, depth, ground) + calib, times, motion, poses each
    // + world.toml.
    assert_eq!(fa.len(), 2 * (3 * 4 + 4) + 1, "{:?}", fa.keys());
    assert_eq!(fa.keys().collect::<Vec<_>>(), fb.keys().collect::<Vec<_>>());
    for (path, bytes) in &fa {
        assert!(bytes == &fb[path], "{} differs", path.display());
    }
}

/// Mean absolute difference of two images of one size, in [0, 1].
fn image_difference(a: &Path, b: &Path) -> f64 {
    let (a, b) = (
        image::open(a).unwrap().into_rgb8(),
        image::open(b).unwrap().into_rgb8(),
    );
    let total: f64 = a
        .as_raw()
        .iter()
        .zip(b.as_raw())
        .map(|(x, y)| f64::from(x.abs_diff(*y)) / 255.0)
        .sum();
    total / a.as_raw().len() as f64
}

#[test]
fn different_seeds_give_different_streets() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let ma = write_dataset(&options(&a, 1, 2, 3), &|| {}).unwrap();
    let mb = write_dataset(&options(&b, 2, 2, 3), &|| {}).unwrap();
    // Every sequence differs from every other, within and across datasets.
    let seqs: Vec<_> = ma.sequence.iter().chain(&mb.sequence).collect();
    for (i, x) in seqs.iter().enumerate() {
        for y in &seqs[i + 1..] {
            assert_ne!(x.seed, y.seed);
            assert!(
                (x.params.street_width_m - y.params.street_width_m).abs() > 1e-6,
                "street widths {} and {}",
                x.params.street_width_m,
                y.params.street_width_m
            );
        }
    }
    let frame = "sequences/00/image_2/000000.png";
    let diff = image_difference(&a.join(frame), &b.join(frame));
    assert!(diff > 0.05, "first frames differ by only {diff:.4}");
    let seq1 = "sequences/01/image_2/000000.png";
    let diff = image_difference(&a.join(frame), &a.join(seq1));
    assert!(diff > 0.05, "sequences 00 and 01 differ by only {diff:.4}");
}

#[test]
fn kitti_odometry_reader_reads_the_dataset_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("synth");
    let opts = options(&out, 7, 1, 5);
    let manifest = write_dataset(&opts, &|| {}).unwrap();
    assert_eq!(
        DatasetManifest::read(&out.join("world.toml")).unwrap(),
        manifest
    );
    let world = World::new(&opts.world, manifest.sequence[0].seed).unwrap();
    let truth = world.trajectory();

    let left = open_kitti_odometry(&out, 0, 2, &SequenceOptions::default()).unwrap();
    assert_eq!(left.frames.len(), 5);
    assert_eq!(left.native_size, (320, 96));
    assert_eq!(left.native_intrinsics, world.intrinsics());
    for (i, frame) in left.frames.iter().enumerate() {
        assert_eq!(frame.index, i);
        let t = frame.timestamp_s.unwrap();
        assert!((t - i as f64 * 0.1).abs() < 1e-9, "time {t}");
        let pose = frame.t_world_cam.unwrap();
        let err = (pose.inverse() * truth[i]).translation.vector.norm();
        assert!(err < 1e-6, "frame {i}: pose off by {err} m");
        let rendered = world.render_frame(i).unwrap();
        let depth = read_depth_png(frame.depth_path.as_ref().unwrap()).unwrap();
        for (d, r) in depth.depth_m.iter().zip(&rendered.depth_m) {
            assert!((d - r).abs() <= 0.5 / 256.0 + 1e-6, "depth {d} vs {r}");
        }
    }

    let right = open_kitti_odometry(&out, 0, 3, &SequenceOptions::default()).unwrap();
    assert_eq!(right.frames.len(), 5);
    let baseline = Translation3::new(opts.world.stereo_baseline_m, 0.0, 0.0);
    for (i, frame) in right.frames.iter().enumerate() {
        let expected = truth[i] * baseline;
        let err = (frame.t_world_cam.unwrap().inverse() * expected)
            .translation
            .vector
            .norm();
        assert!(err < 1e-6, "right frame {i}: pose off by {err} m");
        let image = image::open(&frame.path).unwrap().into_rgb8();
        assert_eq!(image, world.render_right(i).unwrap());
    }

    // Each camera's stereo partner is the other: frame by frame, at ± the baseline.
    let b = opts.world.stereo_baseline_m;
    assert!((left.stereo_offset_m.unwrap() - b).abs() < 1e-9);
    assert!((right.stereo_offset_m.unwrap() + b).abs() < 1e-9);
    for (l, r) in left.frames.iter().zip(&right.frames) {
        assert_eq!(l.stereo_path.as_ref(), Some(&r.path));
        assert_eq!(r.stereo_path.as_ref(), Some(&l.path));
    }
    // A sample loads its target's partner view when asked, mirrored with a flip (which also
    // moves the partner to the other side).
    let index = left.samples()[0];
    let params = FarnebackParams::default();
    let load = |flip, stereo| {
        let draw = AugmentDraw { flip, jitter: None };
        load_sample(&left, 0, index, &draw, FlowMode::None, &params, stereo).unwrap()
    };
    assert!(load(false, false).stereo.is_none());
    let plain = load(false, true).stereo.unwrap();
    let partner = ImageF32::from_rgb8(&right.load_frame(index.target).unwrap());
    assert_eq!(plain.image, partner);
    assert!((plain.offset_m - b).abs() < 1e-9);
    let flipped = load(true, true).stereo.unwrap();
    assert_eq!(flipped.image, partner.flipped_horizontally());
    assert!((flipped.offset_m + b).abs() < 1e-9);
}

#[test]
fn open_synthetic_takes_the_camera_height_from_world_toml() {
    let dir = tempfile::tempdir().unwrap();
    let mut opts = options(dir.path(), 3, 1, 3);
    opts.world.camera_height_m = 1.52;
    write_dataset(&opts, &|| {}).unwrap();
    let seq = open_synthetic(dir.path(), 0, 2, &SequenceOptions::default()).unwrap();
    assert_eq!(seq.camera_height_m, 1.52);
    assert_eq!(seq.frames.len(), 3);
    let overridden = SequenceOptions {
        camera_height_m: Some(2.0),
        ..Default::default()
    };
    let seq = open_synthetic(dir.path(), 0, 3, &overridden).unwrap();
    assert_eq!(seq.camera_height_m, 2.0);
    let err = open_synthetic(
        &dir.path().join("missing"),
        0,
        2,
        &SequenceOptions::default(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("world.toml"), "{err}");
}

#[test]
fn a_non_empty_folder_is_not_written_over_without_force() {
    let dir = tempfile::tempdir().unwrap();
    let keep = dir.path().join("notes.txt");
    std::fs::write(&keep, "mine").unwrap();
    let err = write_dataset(&options(dir.path(), 1, 1, 3), &|| {}).unwrap_err();
    assert!(matches!(err, SynthError::OutputNotEmpty { .. }), "{err}");
    assert!(err.to_string().contains("--force"), "{err}");
    assert_eq!(files(dir.path()).len(), 1, "something was written");
    assert_eq!(std::fs::read_to_string(&keep).unwrap(), "mine");

    let mut bad = options(&dir.path().join("new"), 1, 1, 0);
    let err = write_dataset(&bad, &|| {}).unwrap_err();
    assert!(err.to_string().contains("frames"), "{err}");
    bad.world.frames = 3;
    bad.world.height = 100;
    let err = write_dataset(&bad, &|| {}).unwrap_err();
    assert!(err.to_string().contains("height"), "{err}");
    assert!(!dir.path().join("new").exists());

    let mut forced = options(dir.path(), 1, 1, 5);
    forced.force = true;
    write_dataset(&forced, &|| {}).unwrap();
    assert!(dir.path().join("world.toml").is_file());
    assert_eq!(std::fs::read_to_string(&keep).unwrap(), "mine");

    // A shorter, monocular, level dataset over it leaves none of the earlier frames behind.
    forced.world.frames = 3;
    forced.world.stereo = false;
    forced.world.suspension = false;
    write_dataset(&forced, &|| {}).unwrap();
    let left = open_kitti_odometry(dir.path(), 0, 2, &SequenceOptions::default()).unwrap();
    assert_eq!(left.frames.len(), 3);
    let names: Vec<String> = files(dir.path())
        .keys()
        .map(|p| p.display().to_string())
        .collect();
    assert!(
        !names
            .iter()
            .any(|n| n.contains("000003") || n.contains("image_3") || n.contains("motion")),
        "{names:?}"
    );
    assert!(names.iter().any(|n| n == "notes.txt"));
}
