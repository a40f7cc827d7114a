//! The sample pipeline end to end on a written folder fixture: batch layout, determinism for a
//! seed, flip consistency (images, intrinsics, flow), jitter on the inputs only, bad frames.

use std::path::Path;

use image::{Rgb, RgbImage};
use monoscale_data::augment::{AugmentDraw, AugmentParams};
use monoscale_data::flow::FarnebackParams;
use monoscale_data::folder::open_folder;
use monoscale_data::loader::{FlowMode, Loader, LoaderConfig, load_pair, load_sample};
use monoscale_data::resize::Resolution;
use monoscale_data::sample::{Sequence, SequenceOptions};

const W: u32 = 96;
const H: u32 = 48;

fn textured(shift_px: f32) -> RgbImage {
    RgbImage::from_fn(W, H, |x, y| {
        let (x, y) = (x as f32 + shift_px, y as f32);
        let v = 120.0 + 50.0 * (0.31 * x + 0.17 * y).sin() + 40.0 * (0.23 * x - 0.29 * y).cos();
        Rgb([v as u8, (v * 0.8) as u8, (255.0 - v) as u8])
    })
}

fn write_folder(dir: &Path, frames: usize) -> Sequence {
    for i in 0..frames {
        textured(2.0 * i as f32)
            .save(dir.join(format!("{i:03}.png")))
            .unwrap();
    }
    std::fs::write(
        dir.join("camera.toml"),
        "fx = 60.0\nfy = 60.0\ncx = 40.0\ncy = 24.0\ncamera_height_m = 1.3\nframe_rate_hz = 10.0\n",
    )
    .unwrap();
    open_folder(dir, &options()).unwrap()
}

fn options() -> SequenceOptions {
    SequenceOptions {
        resolution: Resolution {
            width: W,
            height: H,
        },
        ..SequenceOptions::default()
    }
}

fn config(workers: usize) -> LoaderConfig {
    LoaderConfig {
        batch_size: 3,
        workers,
        prefetch_batches: 2,
        seed: 42,
        ..LoaderConfig::default()
    }
}

#[test]
fn batches_have_the_documented_layout() {
    let dir = tempfile::tempdir().unwrap();
    let seq = write_folder(dir.path(), 9);
    let loader = Loader::new(vec![seq], config(2)).unwrap();
    assert_eq!(loader.len(), 7);
    let batches: Vec<_> = loader.epoch(0).map(Result::unwrap).collect();
    assert_eq!(
        batches.iter().map(|b| b.len).collect::<Vec<_>>(),
        vec![3, 3, 1]
    );
    let plane = (W * H) as usize;
    let b = &batches[0];
    assert_eq!((b.height, b.width), (H as usize, W as usize));
    assert_eq!(b.targets.len(), 3 * 3 * plane);
    assert_eq!(b.sources[1].len(), 3 * 3 * plane);
    assert_eq!(b.flows[0].len(), 3 * 2 * plane);
    assert!(b.inverse_flows[0].is_empty());
    assert!(b.targets.iter().all(|x| (0.0..=1.0).contains(x)));
    assert!(b.camera_height_m.iter().all(|&h| h == 1.3));
    let mut targets: Vec<usize> = batches
        .iter()
        .flat_map(|b| b.ids.iter().map(|id| id.1))
        .collect();
    targets.sort();
    assert_eq!(targets, (1..=7).collect::<Vec<_>>());
}

#[test]
fn a_longer_frame_stride_adds_samples_whose_sources_are_that_far_from_the_target() {
    let dir = tempfile::tempdir().unwrap();
    let seq = write_folder(dir.path(), 9);
    let two: Vec<_> = seq
        .samples_with_stride(2)
        .iter()
        .map(|s| (s.previous, s.target, s.next))
        .collect();
    assert_eq!(
        two,
        vec![(0, 2, 4), (1, 3, 5), (2, 4, 6), (3, 5, 7), (4, 6, 8)]
    );
    assert!(seq.samples_with_stride(0).is_empty());
    assert!(
        seq.samples_with_stride(5).is_empty(),
        "9 frames span at most 8"
    );
    let loader = Loader::new(
        vec![seq],
        LoaderConfig {
            batch_size: 1,
            shuffle: false,
            augment: AugmentParams::none(),
            max_frame_stride: 2,
            ..config(2)
        },
    )
    .unwrap();
    assert_eq!(loader.len(), 7 + 5);
    // Each frame is the pattern moved 2 px further: the flow from the target to a source
    // measures the stride (stride-1 samples first, then stride 2).
    let mean_abs_u: Vec<f32> = loader
        .epoch(0)
        .map(|b| {
            let b = b.unwrap();
            let plane = (W * H) as usize;
            b.flows[0][..plane].iter().map(|u| u.abs()).sum::<f32>() / plane as f32
        })
        .collect();
    assert!(
        mean_abs_u[..7].iter().all(|&u| (1.0..3.0).contains(&u)),
        "{mean_abs_u:?}"
    );
    assert!(
        mean_abs_u[7..].iter().all(|&u| (3.0..5.0).contains(&u)),
        "{mean_abs_u:?}"
    );
    let zero = LoaderConfig {
        max_frame_stride: 0,
        ..config(1)
    };
    let err = Loader::new(vec![], zero).unwrap_err().to_string();
    assert!(err.contains("max_frame_stride"), "{err}");
}

#[test]
fn same_seed_same_batches_whatever_the_worker_count() {
    let dir = tempfile::tempdir().unwrap();
    let seq = write_folder(dir.path(), 9);
    let one = Loader::new(vec![seq.clone()], config(1)).unwrap();
    let two = Loader::new(vec![seq], config(2)).unwrap();
    let a: Vec<_> = one.epoch(3).map(Result::unwrap).collect();
    let b: Vec<_> = two.epoch(3).map(Result::unwrap).collect();
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.ids, y.ids);
        assert_eq!(x.flipped, y.flipped);
        assert_eq!(x.target_inputs, y.target_inputs);
        assert_eq!(x.flows, y.flows);
    }
    assert_ne!(one.epoch_order(3), one.epoch_order(4));
    // The default augmentation flips some samples and not others over an epoch or two.
    let flips: Vec<bool> = (0..4)
        .flat_map(|e| one.epoch(e).flat_map(|b| b.unwrap().flipped))
        .collect();
    assert!(flips.iter().any(|&f| f) && flips.iter().any(|&f| !f));
}

#[test]
fn an_epoch_started_part_way_yields_the_remaining_batches_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let seq = write_folder(dir.path(), 9);
    let loader = Loader::new(vec![seq], config(2)).unwrap();
    let all: Vec<_> = loader.epoch(2).map(Result::unwrap).collect();
    assert_eq!(all.len(), loader.batches_per_epoch());
    assert!(all.len() >= 3, "the fixture needs a few batches");
    let rest: Vec<_> = loader.epoch_from(2, 2).map(Result::unwrap).collect();
    assert_eq!(rest.len(), all.len() - 2);
    for (x, y) in all[2..].iter().zip(&rest) {
        assert_eq!(x.ids, y.ids);
        assert_eq!(x.flipped, y.flipped);
        assert_eq!(x.target_inputs, y.target_inputs);
    }
    assert_eq!(loader.epoch_from(2, 99).count(), 0, "past the end: nothing");
}

#[test]
fn flip_mirrors_frames_intrinsics_and_flow_together() {
    let dir = tempfile::tempdir().unwrap();
    let seq = write_folder(dir.path(), 4);
    let index = seq.samples()[0];
    let params = FarnebackParams::default();
    let plain = AugmentDraw {
        flip: false,
        jitter: None,
    };
    let flip = AugmentDraw {
        flip: true,
        jitter: None,
    };
    let a = load_sample(
        &seq,
        0,
        index,
        &plain,
        FlowMode::ForwardAndInverse,
        &params,
        false,
    )
    .unwrap();
    let b = load_sample(
        &seq,
        0,
        index,
        &flip,
        FlowMode::ForwardAndInverse,
        &params,
        false,
    )
    .unwrap();
    assert_eq!(b.target, a.target.flipped_horizontally());
    assert_eq!(b.sources[1], a.sources[1].flipped_horizontally());
    // Pixel u becomes W - 1 - u, and so does the principal point.
    assert_eq!(b.intrinsics.cx, f64::from(W) - 1.0 - a.intrinsics.cx);
    assert_eq!(b.intrinsics.fx, a.intrinsics.fx);
    // Frames move +2 px per frame along u (texture shifts left as the index grows).
    let fa = &a.flows.as_ref().unwrap()[1];
    let fb = &b.flows.as_ref().unwrap()[1];
    let mean_u = |f: &monoscale_data::flow::Flow| {
        f.u.iter().map(|&u| f64::from(u)).sum::<f64>() / f.u.len() as f64
    };
    assert!((mean_u(fa) + 2.0).abs() < 0.3, "mean u {}", mean_u(fa));
    let epe = fb
        .mean_endpoint_difference(&fa.flipped_horizontally())
        .unwrap();
    assert!(
        epe < 0.05,
        "flow of the flipped pair vs mirrored flow: {epe} px"
    );
    let inv = &a.inverse_flows.as_ref().unwrap()[1];
    assert!((mean_u(inv) - 2.0).abs() < 0.3);
}

/// Samples carry the true motion `T_source_target` from the frames' poses, mirrored with a
/// flipped sample (a sideways step to the right becomes one to the left), and none when a
/// frame has no pose.
#[test]
fn samples_carry_true_motions_mirrored_with_the_flip() {
    use monoscale_geom::Pose;
    use monoscale_geom::nalgebra::{Translation3, UnitQuaternion, Vector3};
    let dir = tempfile::tempdir().unwrap();
    let mut seq = write_folder(dir.path(), 4);
    let index = seq.samples()[0];
    let params = FarnebackParams::default();
    let draw = |flip| AugmentDraw { flip, jitter: None };
    let load = |seq: &Sequence, flip| {
        load_sample(seq, 0, index, &draw(flip), FlowMode::None, &params, false).unwrap()
    };
    assert!(
        load(&seq, false).motions_gt.is_none(),
        "a folder has no poses"
    );
    // The camera steps 1 m forward and 0.2 m right per frame while yawing 0.05 rad.
    for (k, frame) in seq.frames.iter_mut().enumerate() {
        let k = k as f64;
        frame.t_world_cam = Some(Pose::from_parts(
            Translation3::new(0.2 * k, 0.0, k),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.05 * k),
        ));
    }
    let pose = |p: usize| seq.frames[p].t_world_cam.unwrap();
    let plain = load(&seq, false).motions_gt.unwrap();
    let expected = pose(index.next).inverse() * pose(index.target);
    let close = |a: &Pose, b: &Pose| (a.to_homogeneous() - b.to_homogeneous()).abs().max() < 1e-12;
    assert!(
        close(&plain[1], &expected),
        "{:?} vs {expected:?}",
        plain[1]
    );
    let previous = pose(index.previous).inverse() * pose(index.target);
    assert!(close(&plain[0], &previous));
    let flipped = load(&seq, true).motions_gt.unwrap();
    let t = (plain[1].translation.vector, flipped[1].translation.vector);
    assert!(
        (t.1.x + t.0.x).abs() < 1e-12 && (t.1.z - t.0.z).abs() < 1e-12,
        "{t:?}"
    );
    let yaw = |m: &Pose| m.rotation.scaled_axis().y;
    assert!((yaw(&flipped[1]) + yaw(&plain[1])).abs() < 1e-12);
    seq.frames[index.next].t_world_cam = None;
    assert!(load(&seq, false).motions_gt.is_none());
}

#[test]
fn jitter_changes_inputs_only() {
    let dir = tempfile::tempdir().unwrap();
    let seq = write_folder(dir.path(), 4);
    let index = seq.samples()[0];
    let params = AugmentParams {
        jitter_prob: 1.0,
        flip_prob: 0.0,
        ..AugmentParams::default()
    };
    let draw = params.draw(5);
    let j = load_sample(
        &seq,
        0,
        index,
        &draw,
        FlowMode::Forward,
        &FarnebackParams::default(),
        false,
    )
    .unwrap();
    let p = load_sample(
        &seq,
        0,
        index,
        &AugmentParams::none().draw(5),
        FlowMode::Forward,
        &FarnebackParams::default(),
        false,
    )
    .unwrap();
    assert_eq!(j.target, p.target);
    assert_eq!(j.flows, p.flows);
    assert_eq!(p.target_input, p.target);
    assert_ne!(j.target_input, j.target);
    assert_ne!(j.source_inputs[0], j.sources[0]);
}

#[test]
fn eval_pairs_load_with_flow() {
    let dir = tempfile::tempdir().unwrap();
    let seq = write_folder(dir.path(), 4);
    let pairs = seq.pairs();
    assert_eq!(pairs.len(), 3);
    let pair = load_pair(&seq, pairs[0], Some(&FarnebackParams::default())).unwrap();
    let flow = pair.flow.unwrap();
    assert_eq!((flow.width, flow.height), (W as usize, H as usize));
    assert!(pair.first != pair.second);
}

#[test]
fn unreadable_frame_fails_the_batch_or_is_skipped_on_request() {
    let dir = tempfile::tempdir().unwrap();
    let seq = write_folder(dir.path(), 6);
    let bad = dir.path().join("003.png");
    let bytes = std::fs::read(&bad).unwrap();
    std::fs::write(&bad, &bytes[..bytes.len() / 2]).unwrap();
    let mut cfg = config(2);
    cfg.shuffle = false;
    let loader = Loader::new(vec![seq.clone()], cfg).unwrap();
    let results: Vec<_> = loader.epoch(0).collect();
    let err = results
        .iter()
        .find_map(|r| r.as_ref().err())
        .unwrap()
        .to_string();
    assert!(err.contains("003.png"), "{err}");

    cfg.skip_bad_frames = true;
    let loader = Loader::new(vec![seq], cfg).unwrap();
    let batches: Vec<_> = loader.epoch(0).map(Result::unwrap).collect();
    let loaded: usize = batches.iter().map(|b| b.len).sum();
    let skipped: Vec<&String> = batches.iter().flat_map(|b| &b.skipped).collect();
    // Frame 3 is in the samples centred on 2, 3 and 4; samples 1 remains.
    assert_eq!((loaded, skipped.len()), (1, 3));
    assert!(skipped.iter().all(|s| s.contains("003.png")));
}
