//! The tensor ground-plane fit on synthetic-world frames: camera height and normal from the
//! ground mask and the exact depth, agreement with `monoscale_geom`'s plain and robust fits, the
//! scale factor, and its gradients.

mod common;

use burn::tensor::{Device, Tensor};
use common::*;
use monoscale_geom::nalgebra::{Point2, Point3, Vector3};
use monoscale_geom::{fit_plane_robust, fit_plane_weighted};
use monoscale_learn::scale::{PLANE_DOWNSAMPLE, fit_ground_plane};
use rand::{RngExt, SeedableRng, rngs::StdRng};

/// Bound on the relative camera-height error of the fit over the ground mask on exact depth.
/// The issue asks for 5e-3; the f32 fit on exact depth gives at most 5e-7 (frames 0-2 and the
/// doubled depth), so a bound this much tighter still leaves a margin of 20 and catches a
/// regression long before the bound would.
const MAX_HEIGHT_ERROR: f64 = 1e-5;
/// Bound on the relative height difference and the normal difference between the tensor fit
/// and the f64 reference on the same subsampled points (observed: 3e-7 and 9e-8).
const MAX_REFERENCE_DIFFERENCE: f64 = 1e-5;

/// `n` values uniform in `[lo, hi)` from a fixed seed.
fn uniform(seed: u64, n: usize, lo: f32, hi: f32) -> Vec<f32> {
    let mut rng = StdRng::seed_from_u64(seed);
    (0..n).map(|_| rng.random_range(lo..hi)).collect()
}

#[test]
fn recovers_camera_height_and_normal_over_the_ground_mask() {
    let device = Device::flex();
    let (_, inv_k) = k_tensors(1, &device);
    for (i, view) in frames().iter().enumerate() {
        let fit = fit_ground_plane(
            image_tensor(&view.ground, 1, &device),
            image_tensor(&view.depth, 1, &device),
            inv_k.clone(),
            &[CAMERA_HEIGHT_M as f32],
            0.0,
        );
        assert_eq!(fit.valid_flags(), vec![true]);
        let h = to_vec(fit.height_m)[0];
        let n = to_vec(fit.normal);
        let n = Vector3::new(f64::from(n[0]), f64::from(n[1]), f64::from(n[2]));
        let rel = (f64::from(h) - CAMERA_HEIGHT_M).abs() / CAMERA_HEIGHT_M;
        let angle = n.dot(&view.ground_normal).min(1.0).acos();
        let tilt = view.ground_normal.dot(&Vector3::y()).min(1.0).acos();
        eprintln!(
            "frame {i}: h = {h:.5} m (rel err {rel:.2e}), normal error {angle:.2e} rad (the \
             normal is {tilt:.3} rad off the camera's y axis)"
        );
        assert!(rel < MAX_HEIGHT_ERROR, "camera height {h}");
        assert!(angle < 1e-3, "normal {n:?} vs {:?}", view.ground_normal);
        let s = to_vec(fit.scale)[0];
        assert!(f64::from(s - 1.0).abs() < MAX_HEIGHT_ERROR, "scale {s}");
    }
}

#[test]
fn doubled_depth_gives_scale_one_half() {
    let device = Device::flex();
    let (_, inv_k) = k_tensors(1, &device);
    let view = target();
    let fit = fit_ground_plane(
        image_tensor(&view.ground, 1, &device),
        image_tensor(&view.depth, 1, &device).mul_scalar(2.0),
        inv_k,
        &[CAMERA_HEIGHT_M as f32],
        0.0,
    );
    let (h, s) = (to_vec(fit.height_m)[0], to_vec(fit.scale)[0]);
    eprintln!("depth ×2: h = {h:.5} m, s = {s:.5}");
    assert!(
        f64::from(s - 0.5).abs() < 0.5 * MAX_HEIGHT_ERROR,
        "scale {s}"
    );
    assert!(
        (f64::from(h) - 2.0 * CAMERA_HEIGHT_M).abs() < 2.0 * CAMERA_HEIGHT_M * MAX_HEIGHT_ERROR,
        "height {h}"
    );
}

#[test]
fn agrees_with_the_f64_reference_fit_plain_and_robust() {
    let device = Device::flex();
    let (_, inv_k) = k_tensors(1, &device);
    let view = target();
    let depth = view.depth_filled();
    // A soft mask: random on the road, small but non-zero elsewhere (an imperfect plane net).
    let noise = uniform(1, H * W, 0.0, 1.0);
    let mask: Vec<f32> = view
        .ground
        .iter()
        .zip(&noise)
        .map(|(g, r)| if *g > 0.5 { 0.4 + 0.6 * r } else { 0.1 * r })
        .collect();
    let intr = intrinsics();
    let (mut points, mut weights) = (Vec::new(), Vec::new());
    for v in (0..H).step_by(PLANE_DOWNSAMPLE) {
        for u in (0..W).step_by(PLANE_DOWNSAMPLE) {
            let i = v * W + u;
            let p: Point3<f64> =
                intr.backproject(&Point2::new(u as f64, v as f64), f64::from(depth[i]));
            points.push(p);
            weights.push(f64::from(mask[i]).powi(3));
        }
    }
    let plain_height = fit_plane_weighted(&points, &weights).unwrap().height_m;
    for cauchy_scale in [0.0f32, 0.05] {
        let fit = fit_ground_plane(
            image_tensor(&mask, 1, &device),
            image_tensor(&depth, 1, &device),
            inv_k.clone(),
            &[CAMERA_HEIGHT_M as f32],
            cauchy_scale,
        );
        let reference = fit_plane_robust(&points, &weights, f64::from(cauchy_scale)).unwrap();
        let h = f64::from(to_vec(fit.height_m)[0]);
        let n = to_vec(fit.normal);
        let dn = (Vector3::new(f64::from(n[0]), f64::from(n[1]), f64::from(n[2]))
            - reference.normal)
            .norm();
        eprintln!(
            "Cauchy scale {cauchy_scale}: tensor fit h {h} vs f64 {} (plain {plain_height}), \
             |Δn| {dn:.2e}",
            reference.height_m
        );
        assert!(
            (h - reference.height_m).abs() < MAX_REFERENCE_DIFFERENCE * reference.height_m,
            "{h} vs {}",
            reference.height_m
        );
        assert!(
            dn < MAX_REFERENCE_DIFFERENCE,
            "normal {n:?} vs {:?}",
            reference.normal
        );
    }
}

#[test]
fn the_robust_fit_keeps_the_exact_road_and_its_gradient_is_finite() {
    let device = Device::flex().autodiff();
    let (_, inv_k) = k_tensors(1, &device);
    let view = target();
    let depth = image_tensor(&view.depth, 1, &device).require_grad();
    let fit = fit_ground_plane(
        image_tensor(&view.ground, 1, &device),
        depth.clone(),
        inv_k,
        &[CAMERA_HEIGHT_M as f32],
        0.05,
    );
    let h = f64::from(to_vec(fit.height_m.clone())[0]);
    assert!(
        (h - CAMERA_HEIGHT_M).abs() < MAX_HEIGHT_ERROR * CAMERA_HEIGHT_M,
        "camera height {h}"
    );
    let grads = fit.height_m.sum().backward();
    let g = to_vec(depth.grad(&grads).unwrap());
    assert!(g.iter().all(|x| x.is_finite()), "a non-finite gradient");
    assert!(g.iter().any(|&x| x != 0.0), "no gradient at all");
}

#[test]
fn height_gradients_match_central_differences() {
    let device = Device::flex().autodiff();
    let (_, inv_k) = k_tensors(1, &device);
    let view = target();
    // Noisy depth so the fit is not exact and every gradient entry is generic.
    let noise = uniform(2, H * W, -1.0, 1.0);
    let depth: Vec<f32> = view
        .depth_filled()
        .iter()
        .zip(&noise)
        .map(|(d, r)| d * (1.0 + 0.02 * r))
        .collect();
    let mask: Vec<f32> = view
        .ground
        .iter()
        .zip(&noise)
        .map(|(g, r)| if *g > 0.5 { 0.7 + 0.2 * r } else { 0.05 })
        .collect();
    let height = |d: Tensor<4>, m: Tensor<4>| {
        fit_ground_plane(m, d, inv_k.clone(), &[CAMERA_HEIGHT_M as f32], 0.0).height_m
    };
    let d_leaf = image_tensor(&depth, 1, &device).require_grad();
    let m_leaf = image_tensor(&mask, 1, &device).require_grad();
    let grads = height(d_leaf.clone(), m_leaf.clone()).sum().backward();
    let g_d = to_vec(d_leaf.grad(&grads).unwrap());
    let g_m = to_vec(m_leaf.grad(&grads).unwrap());
    let f = |d: &[f32], m: &[f32]| -> f32 {
        height(image_tensor(d, 1, &device), image_tensor(m, 1, &device)).into_scalar()
    };
    // The subsampled pixels are the only ones with a gradient; check all of them.
    let picks: Vec<usize> = (0..H)
        .step_by(PLANE_DOWNSAMPLE)
        .flat_map(|v| (0..W).step_by(PLANE_DOWNSAMPLE).map(move |u| v * W + u))
        .collect();
    let (mut ad_d, mut fd_d, mut ad_m, mut fd_m) = (vec![], vec![], vec![], vec![]);
    // `(g(x + eps e_i) - g(x - eps e_i)) / (2 eps)`.
    let central = |x: &[f32], i: usize, eps: f32, g: &dyn Fn(&[f32]) -> f32| {
        let (mut plus, mut minus) = (x.to_vec(), x.to_vec());
        plus[i] += eps;
        minus[i] -= eps;
        (g(&plus) - g(&minus)) / (2.0 * eps)
    };
    for &i in &picks {
        fd_d.push(central(&depth, i, 1e-2 * depth[i], &|d| f(d, &mask)));
        ad_d.push(g_d[i]);
        // f32 rounding of the fitted height is about 1e-6 relative, so the step is as large as
        // the cubic weight allows (its central difference is off by eps² / (3 m²) relative).
        fd_m.push(central(&mask, i, 5e-2 * mask[i], &|m| f(&depth, m)));
        ad_m.push(g_m[i]);
    }
    let untouched = (0..H * W)
        .filter(|i| !picks.contains(i))
        .all(|i| g_d[i] == 0.0 && g_m[i] == 0.0);
    assert!(
        untouched,
        "pixels outside the subsampled grid have no gradient"
    );
    let (e_d, e_m) = (
        relative_error(&ad_d, &fd_d, 1e-6),
        relative_error(&ad_m, &fd_m, 1e-6),
    );
    eprintln!(
        "plane fit gradient check: d h/d depth rel err {e_d:.2e}, d h/d mask rel err {e_m:.2e}"
    );
    assert!(e_d < 1e-2, "depth gradient relative error {e_d}");
    assert!(e_m < 1e-2, "mask gradient relative error {e_m}");
}
