//! The warp, depth consistency and stereo consistency on synthetic-world frames with their exact
//! depth and poses, and a finite-difference check of the warp's gradients.

mod common;

use burn::tensor::{Device, Tensor};
use common::*;
use monoscale_geom::nalgebra::{Translation3, Vector6};
use monoscale_geom::{Pose, se3_exp};
use monoscale_learn::geometry::{reproject, sample, se3_exp as se3_exp_t, warp};
use monoscale_learn::losses::{
    depth_consistency, masked_mean, photometric_error, stereo_consistency,
};
use rand::{RngExt, SeedableRng, rngs::StdRng};

/// Relative disagreement between a target point's depth in the source frame and the true
/// source depth at its projection above which the point counts as hidden in the source
/// (occluded, or at a depth edge where bilinear sampling mixes two surfaces).
const VISIBILITY_TOLERANCE: f32 = 0.01;

/// 1 where the target pixel sees a surface that the source camera also sees, from the exact
/// depth and pose; `[1, 1, H, W]`.
fn visible_in_source(source: usize, device: &Device) -> Tensor<4> {
    let (k, inv_k) = k_tensors(1, device);
    let r = reproject(
        image_tensor(&target().depth_filled(), 1, device),
        pose_tensor(&t_source_target(source), 1, device),
        k,
        inv_k,
    );
    let sampled = sample(
        image_tensor(&frames()[source].depth_filled(), 1, device),
        &r,
    );
    let agrees = (r.depth_in_source_m.clone() - sampled)
        .abs()
        .lower_equal(r.depth_in_source_m.mul_scalar(VISIBILITY_TOLERANCE))
        .float();
    agrees * r.valid * image_tensor(&target().surface(), 1, device)
}

/// `(photometric error, L1)` of source `source` warped into the target view with
/// `t_source_target` and the true target depth times `depth_scale`, averaged over `mask`.
fn warped_error(
    source: usize,
    t_source_target: &Pose,
    depth_scale: f32,
    mask: &Tensor<4>,
) -> (f32, f32) {
    let device = mask.device();
    let (k, inv_k) = k_tensors(1, &device);
    let depth = image_tensor(&target().depth_filled(), 1, &device).mul_scalar(depth_scale);
    let (warped, _) = warp(
        image_tensor(&frames()[source].image, 3, &device),
        depth,
        pose_tensor(t_source_target, 1, &device),
        k,
        inv_k,
    );
    let target_image = image_tensor(&target().image, 3, &device);
    let l1 = (target_image.clone() - warped.clone()).abs().mean_dim(1);
    let pe = photometric_error(target_image, warped, 0.85);
    (
        masked_mean(pe, mask.clone()).into_scalar(),
        masked_mean(l1, mask.clone()).into_scalar(),
    )
}

/// Mean photometric error over `mask` between the target and the unwarped source: what the
/// auto-mask compares against, the error of assuming no motion.
fn unwarped_error(source: usize, mask: &Tensor<4>) -> f32 {
    let device = mask.device();
    let pe = photometric_error(
        image_tensor(&target().image, 3, &device),
        image_tensor(&frames()[source].image, 3, &device),
        0.85,
    );
    masked_mean(pe, mask.clone()).into_scalar()
}

#[test]
fn identity_warp_returns_the_image() {
    let device = Device::flex();
    let (k, inv_k) = k_tensors(1, &device);
    let image = image_tensor(&target().image, 3, &device);
    let (warped, valid) = warp(
        image.clone(),
        image_tensor(&target().depth_filled(), 1, &device),
        se3_exp_t(Tensor::zeros([1, 6], &device)),
        k,
        inv_k,
    );
    let err: f32 = (warped - image).abs().max().into_scalar();
    assert!(err < 1e-4, "max |warp - image| = {err}");
    assert_eq!(
        valid.mean().into_scalar::<f32>(),
        1.0,
        "every pixel stays valid"
    );
}

#[test]
fn a_point_beyond_the_image_edge_or_behind_the_camera_is_invalid() {
    let device = Device::flex();
    let (k, inv_k) = k_tensors(1, &device);
    // A translation that moves every point at the far depth right by `pixels`: just under half
    // a pixel keeps the last column on the image (valid); a whole pixel moves it off.
    let f = intrinsics().fx as f32;
    let shift = |pixels: f32| {
        let t = pose_tensor(
            &Pose::from_parts(
                Translation3::new(f64::from(pixels * FAR_DEPTH_M / f), 0.0, 0.0),
                Default::default(),
            ),
            1,
            &device,
        );
        let depth = Tensor::<4>::full([1, 1, H, W], FAR_DEPTH_M, &device);
        to_vec(reproject(depth, t, k.clone(), inv_k.clone()).valid)
    };
    let half = shift(0.499);
    let whole = shift(1.0);
    let last_column = |v: &[f32]| (0..H).map(|r| v[r * W + W - 1]).sum::<f32>();
    assert_eq!(
        last_column(&half),
        H as f32,
        "within half a pixel of the edge"
    );
    assert_eq!(last_column(&whole), 0.0, "a pixel beyond the edge");
    assert_eq!(half.iter().sum::<f32>(), (H * W) as f32);
    assert_eq!(whole.iter().sum::<f32>(), (H * (W - 1)) as f32);
    // 2 m backward: every point of a 1 m-deep scene is behind the camera.
    let behind = pose_tensor(
        &Pose::from_parts(Translation3::new(0.0, 0.0, -2.0), Default::default()),
        1,
        &device,
    );
    let near = Tensor::<4>::full([1, 1, H, W], 1.0, &device);
    let valid: f32 = reproject(near, behind, k, inv_k).valid.sum().into_scalar();
    assert_eq!(valid, 0.0);
}

/// Largest mean L1 difference (image in [0, 1]) of the exact warp over visible pixels: 5 grey
/// levels of the 8-bit frames, what bilinear resampling of their texture leaves.
const MAX_EXACT_L1: f32 = 5.0 / 255.0;

/// Evaluates `errors(source, step, visible mask)` (photometric error and L1) over `steps`,
/// which hold 0, the truth, for both sources, and checks that the truth reconstructs the
/// target and is a clear, strict minimum.
fn sweep(name: &str, errors: impl Fn(usize, f64, &Tensor<4>) -> (f32, f32), steps: &[f64]) {
    let device = Device::flex();
    for source in [0, 2] {
        let mask = visible_in_source(source, &device);
        let visible: f32 = mask.clone().mean().into_scalar();
        let results: Vec<(f32, f32)> = steps.iter().map(|&x| errors(source, x, &mask)).collect();
        let values: Vec<f32> = results.iter().map(|r| r.0).collect();
        let centre = steps
            .iter()
            .position(|&x| x == 0.0)
            .expect("the sweep holds 0");
        let (exact, exact_l1) = results[centre];
        let unwarped = unwarped_error(source, &mask);
        eprintln!(
            "source {source} ({:.0} % visible), {name} {steps:?}: pe {values:.4?}; exact L1 \
             {exact_l1:.4}, unwarped pe {unwarped:.4}",
            100.0 * visible
        );
        assert!(visible > 0.5, "visible fraction {visible}");
        // Near zero: a few grey levels, and a small fraction of what not warping leaves (the
        // rest is SSIM's sensitivity to the slight blur of bilinear resampling).
        assert!(exact_l1 < MAX_EXACT_L1, "exact warp L1 {exact_l1}");
        assert!(
            exact < 0.25 * unwarped,
            "exact warp pe {exact} vs unwarped {unwarped}"
        );
        // The truth is the strict minimum, and the error grows with the perturbation on both
        // sides (a sign or frame error in the warp would put the minimum elsewhere).
        for i in 0..centre {
            assert!(
                values[i] > values[i + 1],
                "{name}: not decreasing toward the truth: {values:?}"
            );
        }
        for i in centre..steps.len() - 1 {
            assert!(
                values[i + 1] > values[i],
                "{name}: not increasing away from the truth: {values:?}"
            );
        }
        // Clearly larger: the largest perturbation on either side adds more error than the
        // whole residual of the exact warp, i.e. it at least doubles the error.
        let smaller_end = values[0].min(values[steps.len() - 1]);
        assert!(
            smaller_end > 2.0 * exact,
            "{name}: perturbed {smaller_end} vs exact {exact}"
        );
    }
}

#[test]
fn true_depth_and_pose_reconstruct_the_target_and_a_lateral_shift_does_not() {
    sweep(
        "lateral shift (m)",
        |source, dx, mask| {
            let t = Translation3::new(dx, 0.0, 0.0) * t_source_target(source);
            warped_error(source, &t, 1.0, mask)
        },
        &[-0.3, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3],
    );
}

#[test]
fn true_depth_and_pose_reconstruct_the_target_and_a_yaw_does_not() {
    sweep(
        "yaw (rad)",
        |source, yaw, mask| {
            let t = se3_exp(&Vector6::new(0.0, 0.0, 0.0, 0.0, yaw, 0.0)) * t_source_target(source);
            warped_error(source, &t, 1.0, mask)
        },
        &[-0.03, -0.02, -0.01, 0.0, 0.01, 0.02, 0.03],
    );
}

#[test]
fn true_depth_and_pose_reconstruct_the_target_and_a_wrong_depth_does_not() {
    sweep(
        "log depth scale",
        |source, log_scale, mask| {
            warped_error(
                source,
                &t_source_target(source),
                log_scale.exp() as f32,
                mask,
            )
        },
        &[-0.6, -0.4, -0.2, 0.0, 0.2, 0.4, 0.6],
    );
}

#[test]
fn transformed_depth_matches_the_source_depth_only_at_the_true_scale() {
    let device = Device::flex();
    let (k, inv_k) = k_tensors(1, &device);
    for source in [0, 2] {
        let mask = visible_in_source(source, &device);
        let t = pose_tensor(&t_source_target(source), 1, &device);
        let source_depth = image_tensor(&frames()[source].depth_filled(), 1, &device);
        let dc = |scale: f32| -> f32 {
            let r = reproject(
                image_tensor(&target().depth_filled(), 1, &device).mul_scalar(scale),
                t.clone(),
                k.clone(),
                inv_k.clone(),
            );
            let sampled = sample(source_depth.clone(), &r);
            depth_consistency(r.depth_in_source_m, sampled, r.valid * mask.clone()).into_scalar()
        };
        let (exact, off) = (dc(1.0), dc(1.3));
        eprintln!(
            "source {source}: depth consistency exact {exact:.5}, target depth ×1.3 {off:.5}"
        );
        // Visible pixels agree to VISIBILITY_TOLERANCE by construction, so the normalised
        // difference |a - b| / (a + b) is below half of it.
        assert!(exact < VISIBILITY_TOLERANCE / 2.0, "{exact}");
        // Scaling the target depth by 1.3 while the source keeps its truth makes the two
        // disagree by about 0.3 / 2.3 = 0.13 wherever the motion is small against the depth.
        assert!(off > 0.1, "{off} vs {exact}");
    }
}

#[test]
fn stereo_consistency_is_small_with_the_true_baseline_and_depth() {
    let device = Device::flex();
    let baseline_m = stereo_baseline_m() as f32;
    let right = target_right_image();
    let (k, inv_k) = k_tensors(1, &device);
    let score = |depth_scale: f32, baseline: f32| -> f32 {
        stereo_consistency(
            image_tensor(&target().image, 3, &device),
            image_tensor(&right, 3, &device),
            image_tensor(&target().depth_filled(), 1, &device).mul_scalar(depth_scale),
            k.clone(),
            inv_k.clone(),
            &[baseline],
            0.85,
        )
        .into_scalar()
    };
    let exact = score(1.0, baseline_m);
    let half_depth = score(0.5, baseline_m);
    let no_baseline = score(1.0, 0.0);
    let mirrored = score(1.0, -baseline_m);
    eprintln!(
        "stereo pe: exact {exact:.5}, depth ×0.5 {half_depth:.5}, baseline 0 {no_baseline:.5}, \
         baseline to the left {mirrored:.5}"
    );
    // Occluded pixels are included here (no truth mask); the exact warp still leaves a small
    // fraction of the error of not warping (baseline 0), and every wrong setting at least
    // doubles it.
    assert!(
        exact < 0.25 * no_baseline,
        "{exact} vs unwarped {no_baseline}"
    );
    for (name, wrong) in [
        ("half depth", half_depth),
        ("no baseline", no_baseline),
        ("mirrored", mirrored),
    ] {
        assert!(wrong > 2.0 * exact, "{name}: {wrong} vs {exact}");
    }
}

/// Bilinear interpolation is piecewise linear in the sample location, with kinks where the
/// location crosses a row or column of pixel centres (or the border clamp); a central difference
/// that straddles a kink measures an average of two slopes. This gives, per target pixel,
/// the cell `(⌊x⌋, ⌊y⌋)` its sample falls in (pixel units), so that the check can keep only
/// the pixels whose two perturbed samples share a cell.
fn sample_cells(depth: &[f32], pose: &[f32], device: &Device) -> Vec<(i64, i64)> {
    let (k, inv_k) = k_tensors(1, device);
    let r = reproject(
        image_tensor(depth, 1, device),
        se3_exp_t(pose_row(pose, device)),
        k,
        inv_k,
    );
    let grid = to_vec(r.grid); // [1, H, W, 2], align_corners = false
    (0..H * W)
        .map(|p| {
            let x = (f64::from(grid[2 * p]) + 1.0) * W as f64 / 2.0 - 0.5;
            let y = (f64::from(grid[2 * p + 1]) + 1.0) * H as f64 / 2.0 - 0.5;
            (x.floor() as i64, y.floor() as i64)
        })
        .collect()
}

/// A `[1, 6]` pose vector.
fn pose_row(p: &[f32], device: &Device) -> Tensor<2> {
    Tensor::<2>::from_floats([[p[0], p[1], p[2], p[3], p[4], p[5]]], device)
}

/// The source image warped into the target view through `se3_exp(pose_vec)`.
fn warped_with(depth: Tensor<4>, pose_vec: Tensor<2>, image: Tensor<4>) -> Tensor<4> {
    let device = depth.device();
    let (k, inv_k) = k_tensors(1, &device);
    warp(image, depth, se3_exp_t(pose_vec), k, inv_k).0
}

/// Weights `c` of the scalar `Σ c · warp` the check differentiates, uniform in [-1, 1].
fn check_weights() -> Vec<f32> {
    let mut rng = StdRng::seed_from_u64(3);
    (0..3 * H * W)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect()
}

#[test]
fn warp_gradients_match_central_differences() {
    let device = Device::flex().autodiff();
    let source = 2;
    let xi: Vec<f32> = monoscale_geom::se3_log(&t_source_target(source))
        .iter()
        .map(|x| *x as f32)
        .collect();
    let image = image_tensor(&frames()[source].image, 3, &device);
    let c = check_weights();
    let base_depth = target().depth_filled();
    let n = H * W;
    let warped = |d: &[f32], p: &[f32]| -> Vec<f32> {
        to_vec(warped_with(
            image_tensor(d, 1, &device),
            pose_row(p, &device),
            image.clone(),
        ))
    };
    // Σ_{kept pixels} c · (a - b), summed in f64 on the host.
    let weighted_difference = |a: &[f32], b: &[f32], keep: &[bool]| -> f64 {
        (0..3 * n)
            .filter(|i| keep[i % n])
            .map(|i| (f64::from(a[i]) - f64::from(b[i])) * f64::from(c[i]))
            .sum()
    };
    // Autodiff gradient of Σ_{kept pixels} c · warp.
    let autodiff = |keep: &[bool]| -> (Vec<f32>, Vec<f32>) {
        let masked: Vec<f32> = (0..3 * n)
            .map(|i| if keep[i % n] { c[i] } else { 0.0 })
            .collect();
        let depth = image_tensor(&base_depth, 1, &device).require_grad();
        let pose = pose_row(&xi, &device).require_grad();
        let loss = (warped_with(depth.clone(), pose.clone(), image.clone())
            * image_tensor(&masked, 3, &device))
        .sum();
        let grads = loss.backward();
        (
            to_vec(depth.grad(&grads).unwrap()),
            to_vec(pose.grad(&grads).unwrap()),
        )
    };
    let same_cell = |a: &[(i64, i64)], b: &[(i64, i64)]| -> Vec<bool> {
        a.iter().zip(b).map(|(x, y)| x == y).collect()
    };

    // Pose: one central difference per component, over the pixels that stay in their cell.
    let eps_pose = 1e-3f32;
    let (mut ad_pose, mut fd_pose, mut kept_pose) = (vec![], vec![], vec![]);
    for i in 0..6 {
        let (mut plus, mut minus) = (xi.clone(), xi.clone());
        plus[i] += eps_pose;
        minus[i] -= eps_pose;
        let keep = same_cell(
            &sample_cells(&base_depth, &plus, &device),
            &sample_cells(&base_depth, &minus, &device),
        );
        let fd = weighted_difference(
            &warped(&base_depth, &plus),
            &warped(&base_depth, &minus),
            &keep,
        ) / (2.0 * f64::from(eps_pose));
        fd_pose.push(fd as f32);
        ad_pose.push(autodiff(&keep).1[i]);
        kept_pose.push(keep.iter().filter(|k| **k).count() as f32 / n as f32);
    }
    // Depth: each depth pixel moves only its own warped pixel, so one pair of evaluations with
    // every depth perturbed by ±0.1 % gives every pixel's central difference.
    let eps: Vec<f32> = base_depth.iter().map(|d| 1e-3 * d).collect();
    let plus: Vec<f32> = base_depth.iter().zip(&eps).map(|(d, e)| d + e).collect();
    let minus: Vec<f32> = base_depth.iter().zip(&eps).map(|(d, e)| d - e).collect();
    let keep = same_cell(
        &sample_cells(&plus, &xi, &device),
        &sample_cells(&minus, &xi, &device),
    );
    let (wp, wm) = (warped(&plus, &xi), warped(&minus, &xi));
    let (g_depth, _) = autodiff(&keep);
    let (mut ad_depth, mut fd_depth) = (vec![], vec![]);
    for p in (0..n).filter(|&p| keep[p]) {
        let sum: f64 = (0..3)
            .map(|ch| {
                let i = ch * n + p;
                (f64::from(wp[i]) - f64::from(wm[i])) * f64::from(c[i])
            })
            .sum();
        fd_depth.push((sum / (2.0 * f64::from(eps[p]))) as f32);
        ad_depth.push(g_depth[p]);
    }
    let outside_zero = (0..n).filter(|&p| !keep[p]).all(|p| g_depth[p] == 0.0);
    let e_pose = relative_error(&ad_pose, &fd_pose, 1e-6);
    let e_depth = relative_error(&ad_depth, &fd_depth, 1e-6);
    eprintln!(
        "warp gradient check: pose rel err {e_pose:.2e} (ad {ad_pose:?} fd {fd_pose:?}, pixels \
         kept {kept_pose:.3?}), depth rel err {e_depth:.2e} over {} of {n} pixels",
        ad_depth.len()
    );
    assert!(
        outside_zero,
        "the masked weights leave the other pixels without gradient"
    );
    assert!(
        kept_pose.iter().all(|k| *k > 0.5),
        "too few pixels stay in their cell"
    );
    assert!(ad_depth.len() > n / 2, "too few pixels stay in their cell");
    assert!(
        ad_depth.iter().any(|g| *g != 0.0),
        "the depth gradient is not all zero"
    );
    // Observed: pose 1.2e-4, depth 3.5e-4.
    assert!(e_pose < 2e-3, "pose gradient relative error {e_pose}");
    assert!(e_depth < 2e-3, "depth gradient relative error {e_depth}");
}
