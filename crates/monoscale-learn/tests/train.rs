//! Training runs end to end on a tiny synthetic world: the three stages and their run
//! folders, repeatability from a seed, the guard against non-finite steps, degenerate frames,
//! the scale terms pulling the plane-fit factor toward 1, and clear errors for bad starts.

use std::path::{Path, PathBuf};

use burn::module::{Module, ModuleVisitor, Param};
use burn::tensor::TensorData;
use burn::tensor::{Device, Tensor};
use monoscale_data::augment::AugmentParams;
use monoscale_data::depth::read_depth_png;
use monoscale_data::loader::{FlowMode, Loader, LoaderConfig};
use monoscale_data::sample::Sequence;
use monoscale_data::synth::{DatasetOptions, WorldConfig, write_dataset};
use monoscale_learn::checkpoint::load_checkpoint;
use monoscale_learn::infer::RunModel;
use monoscale_learn::losses::stereo_consistency;
use monoscale_learn::nets::DepthNet;
use monoscale_learn::train::{
    DataSource, RunDir, ScaleLosses, Silent, Stage, TrainBatch, TrainConfig, TrainOptions, Trainer,
    read_iteration_rows, read_validation_rows,
};

/// A 3-sequence world (train, validation, test) of `frames` frames at 64 x 128.
fn tiny_world(dir: &Path, frames: usize) -> PathBuf {
    tiny_world_with(dir, frames, false)
}

/// [`tiny_world`], with the right camera's images too when `stereo`.
fn tiny_world_with(dir: &Path, frames: usize, stereo: bool) -> PathBuf {
    let root = dir.join("world");
    let options = DatasetOptions {
        out_dir: root.clone(),
        world: WorldConfig {
            width: 128,
            height: 64,
            frames,
            stereo,
            ..WorldConfig::default()
        },
        sequences: 3,
        seed: 7,
        force: false,
    };
    write_dataset(&options, &|| {}).unwrap();
    root
}

fn tiny() -> TrainConfig {
    TrainConfig::preset("tiny").unwrap()
}

fn options(stage: Stage, world: &Path, out: &Path, config: TrainConfig) -> TrainOptions {
    TrainOptions {
        stage,
        data: format!("synthetic:{}", world.display()),
        out: out.to_path_buf(),
        config,
        init: None,
        plane: None,
        scale_losses: ScaleLosses::PAPER,
        camera_height_m: None,
    }
}

fn device() -> Device {
    Device::flex().autodiff()
}

/// The message of a start that must fail.
fn start_error(options: TrainOptions) -> String {
    match Trainer::start(options, &device()) {
        Ok(_) => panic!("expected an error"),
        Err(e) => e.to_string(),
    }
}

fn train(options: TrainOptions) -> Trainer {
    let mut trainer = Trainer::start(options, &device()).unwrap();
    trainer.run(&mut Silent).unwrap();
    trainer
}

/// Every parameter value of a net.
fn all_values<M: Module>(net: &M) -> Vec<f32> {
    struct Collect(Vec<f32>);
    impl ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            self.0
                .extend(param.val().into_data().try_to_vec::<f32>().unwrap());
        }
    }
    let mut c = Collect(Vec::new());
    net.visit(&mut c);
    c.0
}

#[test]
fn three_stages_leave_complete_run_folders() {
    let dir = tempfile::tempdir().unwrap();
    let world = tiny_world(dir.path(), 12);
    let stage1 = dir.path().join("stage1");
    train(options(Stage::DepthPose, &world, &stage1, tiny()));
    let rows = read_iteration_rows(&stage1.join("metrics.jsonl")).unwrap();
    assert_eq!(rows.len(), 5, "10 samples in batches of 2, one epoch");
    assert!(rows.iter().all(|r| r.loss.is_some_and(f64::is_finite)));
    assert!(rows[0].terms.contains_key("reconstruction"));
    assert!(rows[0].terms.contains_key("pose_consistency"));
    assert!(
        rows.iter().all(|r| r.scale_mean.is_none()),
        "no plane net in stage 1"
    );
    let validation = read_validation_rows(&stage1.join("metrics.jsonl")).unwrap();
    assert_eq!(validation.len(), 1);
    assert!(validation[0].best && validation[0].loss.is_some());
    let run = RunDir::new(&stage1);
    assert!(run.best_dir().join("depth.bpk").is_file());
    let latest = run.latest_checkpoint().unwrap().unwrap();
    assert!(latest.ends_with("iter-0000005"), "{}", latest.display());
    assert!(latest.join("optim-egomotion.bpk").is_file());

    let stage2 = dir.path().join("stage2");
    let mut plane = options(Stage::Plane, &world, &stage2, tiny());
    plane.init = Some(stage1.clone());
    train(plane);
    let rows = read_iteration_rows(&stage2.join("metrics.jsonl")).unwrap();
    assert!(rows[0].terms.contains_key("plane_consistency"));
    assert!(RunDir::new(&stage2).best_dir().join("plane.bpk").is_file());

    let stage3 = dir.path().join("stage3");
    let mut scaled = options(Stage::Scaled, &world, &stage3, tiny());
    scaled.init = Some(stage1);
    scaled.plane = Some(stage2);
    train(scaled);
    let rows = read_iteration_rows(&stage3.join("metrics.jsonl")).unwrap();
    assert!(rows[0].terms.contains_key("depth_scaling"));
    assert!(rows[0].terms.contains_key("translation_scaling"));
    assert!(
        rows.iter()
            .all(|r| r.scale_mean.is_some_and(f64::is_finite))
    );
    // A scaled run carries all three nets, so it can be used on its own.
    let best = RunDir::new(&stage3).best_dir();
    for net in ["depth", "egomotion", "plane"] {
        assert!(best.join(format!("{net}.bpk")).is_file(), "{net}");
    }
}

#[test]
fn the_same_seed_gives_the_same_loss_curve() {
    let dir = tempfile::tempdir().unwrap();
    let world = tiny_world(dir.path(), 10);
    let curve = |name: &str| {
        let out = dir.path().join(name);
        train(options(Stage::DepthPose, &world, &out, tiny()));
        read_iteration_rows(&out.join("metrics.jsonl"))
            .unwrap()
            .into_iter()
            .map(|r| r.loss.unwrap())
            .collect::<Vec<_>>()
    };
    let (a, b) = (curve("a"), curve("b"));
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() <= 1e-6 * x.abs().max(1.0), "{a:?} vs {b:?}");
    }
}

#[test]
fn a_non_finite_batch_is_skipped_and_changes_no_weight() {
    let dir = tempfile::tempdir().unwrap();
    let world = tiny_world(dir.path(), 8);
    let out = dir.path().join("run");
    let mut trainer =
        Trainer::start(options(Stage::DepthPose, &world, &out, tiny()), &device()).unwrap();
    let mut batch = trainer.first_batch().unwrap();
    let before = all_values(trainer.depth_net().unwrap());
    batch.targets = batch.targets.mul_scalar(f32::NAN);
    let row = trainer.step(&batch, 0).unwrap();
    assert!(row.skipped.is_some(), "{row:?}");
    assert_eq!(row.bad_steps, 1);
    assert_eq!(all_values(trainer.depth_net().unwrap()), before);
    // A good batch afterwards is applied and resets the run of bad steps.
    let good = trainer.first_batch().unwrap();
    let row = trainer.step(&good, 0).unwrap();
    assert!(row.skipped.is_none(), "{row:?}");
    assert_ne!(all_values(trainer.depth_net().unwrap()), before);
}

/// The logged terms of a stage-1 step on the first batch of `world` from the seeded start,
/// with the `tiny` config changed by `edit`, the run written to `out`.
fn first_step_terms(
    world: &Path,
    out: &Path,
    edit: impl FnOnce(&mut TrainConfig),
) -> std::collections::BTreeMap<String, f64> {
    let mut config = tiny();
    edit(&mut config);
    let mut trainer =
        Trainer::start(options(Stage::DepthPose, world, out, config), &device()).unwrap();
    let batch = trainer.first_batch().unwrap();
    trainer.step(&batch, 0).unwrap().terms
}

/// `loss.depth_weighted_reconstruction` reaches the objective: on the same first batch from
/// the same start, the weighted run's reconstruction terms differ and every other term is the
/// unweighted run's.
#[test]
fn depth_weighted_reconstruction_changes_only_the_reconstruction_terms() {
    let dir = tempfile::tempdir().unwrap();
    let world = tiny_world(dir.path(), 8);
    let first_terms = |weighted: bool| {
        first_step_terms(
            &world,
            &dir.path().join(format!("weighted-{weighted}")),
            |c| c.loss.depth_weighted_reconstruction = weighted,
        )
    };
    let (plain, weighted) = (first_terms(false), first_terms(true));
    for (name, value) in &plain {
        let other = weighted[name];
        assert!(
            value.is_finite() && other.is_finite(),
            "{name}: {value} {other}"
        );
        if name.ends_with("reconstruction") {
            assert!((value - other).abs() > 1e-6, "{name}: {value} {other}");
        } else {
            assert!(
                (value - other).abs() <= 1e-6 * value.abs().max(1.0),
                "{name}: {value} {other}"
            );
        }
    }
}

/// `loss.photometric_scales` reaches the objective: on the same first batch from the same
/// start, three scales add the coarse reconstruction term and leave every other term as it
/// was (the logged reconstruction stays the full-resolution one).
#[test]
fn coarser_scales_add_their_term_and_change_no_other() {
    let dir = tempfile::tempdir().unwrap();
    let world = tiny_world(dir.path(), 8);
    let first_terms = |scales: usize| {
        first_step_terms(&world, &dir.path().join(format!("scales-{scales}")), |c| {
            c.loss.photometric_scales = scales
        })
    };
    let (one, three) = (first_terms(1), first_terms(3));
    assert!(!one.contains_key("coarse_reconstruction"), "{one:?}");
    let coarse = three["coarse_reconstruction"];
    assert!(coarse.is_finite() && coarse > 0.0, "{coarse}");
    assert_eq!(three.len(), one.len() + 1, "{three:?}");
    for (name, value) in &one {
        let other = three[name];
        assert!(
            (value - other).abs() <= 1e-6 * value.abs().max(1.0),
            "{name}: {value} {other}"
        );
    }
}

#[test]
fn black_and_identical_frames_keep_the_weights_finite() {
    let dir = tempfile::tempdir().unwrap();
    for (name, value) in [("black", 0u8), ("sky", 200u8)] {
        let frames = dir.path().join(name);
        std::fs::create_dir_all(&frames).unwrap();
        for i in 0..6 {
            let image = image::RgbImage::from_pixel(128, 64, image::Rgb([value, value, value]));
            image.save(frames.join(format!("{i:06}.png"))).unwrap();
        }
        std::fs::write(
            frames.join("camera.toml"),
            "fx = 74.0\nfy = 123.0\ncx = 64.0\ncy = 32.0\ncamera_height_m = 1.7\nframe_rate_hz = 10.0\n",
        )
        .unwrap();
        let out = dir.path().join(format!("run-{name}"));
        let mut opts = options(Stage::DepthPose, &frames, &out, tiny());
        opts.data = format!("folder:{}", frames.display());
        train(opts);
        let rows = read_iteration_rows(&out.join("metrics.jsonl")).unwrap();
        assert!(!rows.is_empty());
        assert!(rows.iter().all(|r| r.loss.is_none_or(f64::is_finite)));
        let (_, depth): (_, DepthNet) =
            load_checkpoint(&RunDir::new(&out).weights_dir().unwrap(), &Device::flex()).unwrap();
        assert!(all_values(&depth).iter().all(|v| v.is_finite()), "{name}");
    }
}

#[test]
fn scale_terms_pull_the_scale_factor_toward_one() {
    let dir = tempfile::tempdir().unwrap();
    let world = tiny_world(dir.path(), 24);
    let mut config = tiny();
    config.schedule.max_iterations_per_epoch = 11;
    let stage1 = dir.path().join("stage1");
    train(options(Stage::DepthPose, &world, &stage1, config.clone()));
    let stage2 = dir.path().join("stage2");
    let mut plane = options(Stage::Plane, &world, &stage2, config.clone());
    plane.init = Some(stage1.clone());
    train(plane);
    // Stage 3 with larger steps than the preset's so that a CI-sized run shows the pull. The
    // tiny nets learn no depth structure in 11 iterations: this checks the mechanism (the
    // factor moves toward 1, here from about 0.47), not metric depth, which the demo and the
    // experiments judge against exact depth.
    config.optim.lr_depth = 2e-3;
    config.optim.lr_egomotion = 2e-3;
    config.schedule.scaled_epochs = 3;
    let stage3 = dir.path().join("stage3");
    let mut scaled = options(Stage::Scaled, &world, &stage3, config);
    scaled.init = Some(stage1);
    scaled.plane = Some(stage2);
    train(scaled);
    let rows = read_iteration_rows(&stage3.join("metrics.jsonl")).unwrap();
    let s: Vec<f64> = rows.iter().map(|r| r.scale_mean.unwrap()).collect();
    let start = (s[0] - 1.0).abs();
    let end = s[s.len() - 3..]
        .iter()
        .map(|v| (v - 1.0).abs())
        .sum::<f64>()
        / 3.0;
    assert!(start > 0.1, "the unscaled start should be off: {s:?}");
    assert!(end < 0.5 * start, "|s - 1| from {start} to {end}: {s:?}");
}

/// Stage 3 from a fresh stage-1 run on `world` with the scale losses `scale` and a weight
/// set by `set_weight`, once at `weight` (run `weighted`) and once at 0 (run `control`): the
/// two run folders. Both runs draw the same batches (same seed).
fn stage3_with_and_without(
    dir: &Path,
    world: &Path,
    scale: ScaleLosses,
    weight: f32,
    set_weight: fn(&mut TrainConfig, f32),
) -> (PathBuf, PathBuf) {
    let mut config = tiny();
    config.schedule.max_iterations_per_epoch = 11;
    let stage1 = dir.join("stage1");
    train(options(Stage::DepthPose, world, &stage1, config.clone()));
    config.optim.lr_depth = 2e-3;
    config.optim.lr_egomotion = 2e-3;
    config.schedule.scaled_epochs = 3;
    let stage3 = |weight: f32, name: &str| {
        let mut config = config.clone();
        set_weight(&mut config, weight);
        let out = dir.join(name);
        let mut run = options(Stage::Scaled, world, &out, config);
        run.init = Some(stage1.clone());
        run.scale_losses = scale;
        train(run);
        let rows = read_iteration_rows(&out.join("metrics.jsonl")).unwrap();
        assert!(rows.iter().all(|r| !r.terms.contains_key("depth_scaling")));
        out
    };
    (stage3(weight, "weighted"), stage3(0.0, "control"))
}

/// The mean distance, metres, between the translation that `run`'s egomotion net predicts
/// from each frame of `seq` (a validation sequence: frames no training step saw) to the next
/// and the exact one, scored against the truth itself rather than a logged batch term.
fn translation_error_m(run: &Path, seq: &Sequence) -> f64 {
    let model = RunModel::load(run, &Device::flex()).unwrap();
    let positions: Vec<usize> = (0..seq.frames.len()).collect();
    let motions = model
        .predict_sequence_motion(seq, &positions)
        .unwrap()
        .expect("an egomotion net");
    let errors: Vec<f64> = motions
        .iter()
        .zip(seq.frames.windows(2))
        .map(|(predicted, pair)| {
            let pose = |i: usize| pair[i].t_world_cam.expect("a synthetic frame's pose");
            let exact = pose(1).inverse() * pose(0);
            (predicted.translation.vector - exact.translation.vector).norm()
        })
        .collect();
    assert_eq!(errors.len(), seq.frames.len() - 1);
    errors.iter().sum::<f64>() / errors.len() as f64
}

/// Pose supervision (the paper's comparison) trains stage 3 from the true motions alone, no
/// plane net: on the held-out validation frames its egomotion net's translations end nearer
/// the exact ones than those of the same run with the supervision's weight at 0; data
/// without poses is refused before anything is written.
#[test]
fn pose_supervision_pulls_the_motion_toward_the_truth() {
    let dir = tempfile::tempdir().unwrap();
    let world = tiny_world(dir.path(), 24);
    // A strong weight, so that 33 iterations of tiny nets show the pull.
    let (supervised, control) = stage3_with_and_without(
        dir.path(),
        &world,
        ScaleLosses::POSE_SUPERVISION,
        20.0,
        |c, w| c.loss.pose_supervision = w,
    );
    let opened = DataSource::Synthetic(world.clone())
        .open(64, 128, None, false)
        .unwrap();
    let validation = &opened.validation[0];
    let supervised = translation_error_m(&supervised, validation);
    let control = translation_error_m(&control, validation);
    // Measured: 0.98 m against 1.21 m, of motions of 1.06-1.27 m a frame (the control's
    // translations stay near 0; the supervised ones reach about a fifth of the truth, and no
    // further in twice the iterations).
    assert!(
        supervised < 0.9 * control,
        "translation error on validation: {supervised} m supervised, {control} m without"
    );
    let stage1 = dir.path().join("stage1");
    let config = tiny();

    // The same world without its poses.
    let bare = dir.path().join("bare");
    copy_dir(&world, &bare);
    std::fs::remove_dir_all(bare.join("poses")).unwrap();
    let out = dir.path().join("refused");
    let mut refused = options(Stage::Scaled, &bare, &out, config);
    refused.init = Some(stage1);
    refused.scale_losses = ScaleLosses::POSE_SUPERVISION;
    let err = start_error(refused);
    assert!(err.contains("pose") && err.contains("000000.png"), "{err}");
    assert!(!out.exists());
}

/// Stereo (the paper's other comparison) from the loader to the loss: on real batches of a
/// stereo world, plain and flipped, the stereo term with the exact depth is below the term
/// with the depth halved or doubled (so images, offsets and their signs under a flip agree);
/// a stage-3 run logs the term and no camera-height term; a world without a right camera is
/// refused before anything is written.
#[test]
fn stereo_batches_agree_with_the_exact_depth_and_train() {
    let dir = tempfile::tempdir().unwrap();
    let world = tiny_world_with(dir.path(), 8, true);
    let opened = DataSource::Synthetic(world.clone())
        .open(64, 128, None, false)
        .unwrap();
    let plain = Device::flex();
    for flip_prob in [0.0, 1.0] {
        let config = LoaderConfig {
            batch_size: 3,
            workers: 1,
            flow_mode: FlowMode::None,
            augment: AugmentParams {
                flip_prob,
                ..AugmentParams::none()
            },
            stereo: true,
            ..LoaderConfig::default()
        };
        let loader = Loader::new(opened.train.clone(), config).unwrap();
        let batch = loader.epoch(0).next().unwrap().unwrap();
        assert!(batch.flipped.iter().all(|&f| f == (flip_prob == 1.0)));
        let depth: Vec<f32> = batch
            .ids
            .iter()
            .zip(&batch.flipped)
            .flat_map(|(&(seq, index), &flipped)| {
                let frame = &opened.train[seq].frames[index];
                let map = read_depth_png(frame.depth_path.as_ref().unwrap()).unwrap();
                let mut rows: Vec<Vec<f32>> = map
                    .depth_m
                    .chunks(map.width)
                    .map(|row| {
                        row.iter()
                            .map(|&d| if d > 0.0 { d } else { 200.0 })
                            .collect()
                    })
                    .collect();
                if flipped {
                    rows.iter_mut().for_each(|row| row.reverse());
                }
                rows.concat()
            })
            .collect();
        let train_batch = TrainBatch::from_batch(&batch, &plain);
        let stereo = train_batch.stereo.as_ref().expect("stereo views");
        let depth = Tensor::<4>::from_data(TensorData::new(depth, [3, 1, 64, 128]), &plain);
        let term = |scale: f32| -> f32 {
            stereo_consistency(
                train_batch.targets.clone(),
                stereo.images.clone(),
                depth.clone().mul_scalar(scale),
                train_batch.k.clone(),
                train_batch.inv_k.clone(),
                &stereo.offsets_m,
                0.85,
            )
            .into_scalar()
        };
        let (exact, half, double) = (term(1.0), term(0.5), term(2.0));
        assert!(
            exact < 0.8 * half && exact < 0.8 * double,
            "flip {flip_prob}: exact {exact}, half {half}, double {double}"
        );
    }

    let mut config = tiny();
    config.schedule.max_iterations_per_epoch = 4;
    let stage1 = dir.path().join("stage1");
    train(options(Stage::DepthPose, &world, &stage1, config.clone()));
    let stage3 = dir.path().join("stage3");
    let mut stereo = options(Stage::Scaled, &world, &stage3, config.clone());
    stereo.init = Some(stage1.clone());
    stereo.scale_losses = ScaleLosses::STEREO;
    train(stereo);
    let rows = read_iteration_rows(&stage3.join("metrics.jsonl")).unwrap();
    assert!(rows.iter().all(|r| r.terms.contains_key("stereo")));
    assert!(
        rows.iter()
            .all(|r| !r.terms.contains_key("translation_scaling"))
    );

    let mono = tiny_world_with(&dir.path().join("mono"), 8, false);
    let out = dir.path().join("refused");
    let mut refused = options(Stage::Scaled, &mono, &out, config);
    refused.init = Some(stage1);
    refused.scale_losses = ScaleLosses::STEREO;
    let err = start_error(refused);
    assert!(
        err.contains("stereo") && err.contains("000000.png"),
        "{err}"
    );
    assert!(!out.exists());
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

#[test]
fn bad_starts_are_clear_errors_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let world = tiny_world(dir.path(), 8);
    let stage1 = dir.path().join("stage1");
    train(options(Stage::DepthPose, &world, &stage1, tiny()));

    // --init pointing at a run of another stage.
    let stage2 = dir.path().join("stage2");
    let mut plane = options(Stage::Plane, &world, &stage2, tiny());
    plane.init = Some(stage1.clone());
    train(plane);
    let mut wrong = options(Stage::Scaled, &world, &dir.path().join("x"), tiny());
    wrong.init = Some(stage2.clone());
    let err = start_error(wrong);
    assert!(
        err.contains("`plane` run") && err.contains("stage2"),
        "{err}"
    );
    assert!(
        !dir.path().join("x").exists(),
        "nothing written by a failed start"
    );

    // A stage whose model settings differ from those its start run was trained with.
    let mut other_range = tiny();
    other_range.model.min_depth_m *= 0.5;
    let mut mismatched = options(Stage::Scaled, &world, &dir.path().join("v"), other_range);
    mismatched.init = Some(stage1.clone());
    mismatched.plane = Some(stage2.clone());
    let err = start_error(mismatched);
    assert!(
        err.contains("model.min_depth_m") && err.contains("stage1"),
        "{err}"
    );
    assert!(!dir.path().join("v").exists());

    // A camera height that is not above the ground.
    let mut low = options(Stage::DepthPose, &world, &dir.path().join("y"), tiny());
    low.camera_height_m = Some(0.0);
    let err = start_error(low);
    assert!(err.contains("--camera-height = 0"), "{err}");

    // A folder that already holds a run is not overwritten.
    let before = std::fs::read(stage1.join("metrics.jsonl")).unwrap();
    let err = start_error(options(Stage::DepthPose, &world, &stage1, tiny()));
    assert!(err.contains("already holds a run"), "{err}");
    assert_eq!(std::fs::read(stage1.join("metrics.jsonl")).unwrap(), before);

    // A data folder without images.
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    std::fs::write(
        empty.join("camera.toml"),
        "fx = 74.0\nfy = 123.0\ncx = 64.0\ncy = 32.0\ncamera_height_m = 1.7\nframe_rate_hz = 10.0\n",
    )
    .unwrap();
    let mut no_images = options(Stage::DepthPose, &world, &dir.path().join("z"), tiny());
    no_images.data = format!("folder:{}", empty.display());
    let err = start_error(no_images);
    assert!(err.contains("empty"), "{err}");
    assert!(!dir.path().join("z").exists());

    // A data source of an unknown kind.
    let mut unknown = options(Stage::DepthPose, &world, &dir.path().join("w"), tiny());
    unknown.data = "kitty:/nowhere".into();
    let err = start_error(unknown);
    assert!(
        err.contains("kitty:/nowhere") && err.contains("synthetic:DIR"),
        "{err}"
    );
}
