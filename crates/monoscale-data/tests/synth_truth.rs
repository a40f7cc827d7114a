//! Geometry truth of the synthetic world: the ground-truth depth of the
//! road pixels lies on a plane at the camera height, and warping frame t+1 into frame t with the
//! ground-truth depth and pose reproduces frame t. Together these pin down the depth, pose and
//! intrinsics conventions of docs/architecture.md.

use monoscale_data::depth::read_depth_png;
use monoscale_data::synth::{DatasetOptions, RenderedFrame, World, WorldConfig, write_dataset};
use monoscale_geom::nalgebra::{Point2, Vector3};
use monoscale_geom::{Intrinsics, Pose, fit_plane_to_depth};

/// Small images keep the tests to seconds; the intrinsics scale with the size.
fn small(frames: usize) -> WorldConfig {
    WorldConfig {
        width: 320,
        height: 96,
        frames,
        ..Default::default()
    }
}

/// The road normal in the camera frame: the map's `+y` (down) seen from the camera.
fn true_normal(world: &World, index: usize) -> Vector3<f64> {
    let state = world.camera_state(index).unwrap();
    state.t_map_cam.rotation.inverse() * Vector3::y()
}

/// Fits the plane to the back-projected depth of the ground-mask pixels.
fn fit_ground(k: &Intrinsics, width: usize, depth_m: &[f32], mask: &[bool]) -> (Vector3<f64>, f64) {
    let road_pixels = depth_m
        .iter()
        .zip(mask)
        .filter(|(d, m)| **m && **d > 0.0)
        .count();
    assert!(
        road_pixels > depth_m.len() / 10,
        "only {road_pixels} road pixels"
    );
    let weights: Vec<f64> = mask.iter().map(|&m| if m { 1.0 } else { 0.0 }).collect();
    let fit = fit_plane_to_depth(depth_m, &weights, width, k, 0.0).unwrap();
    (fit.normal, fit.height_m)
}

fn assert_plane(normal: Vector3<f64>, height: f64, true_normal: Vector3<f64>, true_height: f64) {
    let rel = (height - true_height).abs() / true_height;
    let angle = normal.angle(&true_normal).to_degrees();
    println!(
        "plane: height {height:.5} m vs {true_height:.5} m ({:+.4} %), normal {angle:.4} deg off",
        100.0 * (height - true_height) / true_height
    );
    assert!(
        rel < 0.005,
        "height {height:.4} m vs {true_height:.4} m ({:.3} %)",
        100.0 * rel
    );
    assert!(angle < 0.5, "normal {normal:?} is {angle:.3} deg off");
}

#[test]
fn ground_truth_depth_of_the_road_from_files_fits_the_camera_height() {
    let dir = tempfile::tempdir().unwrap();
    for (seed, height) in [(3_u64, 1.70), (11, 1.52)] {
        let out = dir.path().join(format!("seed{seed}"));
        let options = DatasetOptions {
            out_dir: out.clone(),
            world: WorldConfig {
                camera_height_m: height,
                ..small(4)
            },
            sequences: 1,
            seed,
            force: false,
        };
        let manifest = write_dataset(&options, &|| {}).unwrap();
        let r = &manifest.intrinsics;
        let k = Intrinsics::new(r.fx, r.fy, r.cx, r.cy).unwrap();
        for i in 0..4 {
            let name = format!("{i:06}.png");
            let depth = read_depth_png(&out.join("depth/00").join(&name)).unwrap();
            let ground = image::open(out.join("ground/00").join(&name))
                .unwrap()
                .into_luma8();
            let mask: Vec<bool> = ground.pixels().map(|p| p[0] == 255).collect();
            let (normal, h) = fit_ground(&k, depth.width, &depth.depth_m, &mask);
            assert_plane(normal, h, Vector3::y(), height);
        }
    }
}

#[test]
fn ground_plane_follows_suspension_pitch_roll_and_bounce() {
    let config = WorldConfig {
        suspension: true,
        suspension_angle_rad: 2.0_f64.to_radians(),
        suspension_height_m: 0.05,
        ..small(40)
    };
    let world = World::new(&config, 5).unwrap();
    let k = world.intrinsics();
    let mut tilts = Vec::new();
    for i in (0..40).step_by(8) {
        let frame = world.render_frame(i).unwrap();
        let (normal, h) = fit_ground(&k, 320, &frame.depth_m, &frame.ground_mask);
        let truth = true_normal(&world, i);
        assert_plane(normal, h, truth, frame.camera_height_m);
        tilts.push(truth.angle(&Vector3::y()).to_degrees());
    }
    // The check is not vacuous: the camera really tilts by more than the tolerance.
    assert!(
        tilts.iter().any(|t| *t > 1.0),
        "suspension tilts {tilts:?} deg"
    );
}

/// Bilinear sample of an 8-bit RGB image in [0, 1] at `(u, v)` (inside the pixel-centre grid).
fn bilinear(frame: &RenderedFrame, u: f64, v: f64) -> [f64; 3] {
    let (u0, v0) = (u.floor() as u32, v.floor() as u32);
    let (fu, fv) = (u - f64::from(u0), v - f64::from(v0));
    let mut out = [0.0; 3];
    for (du, dv, w) in [
        (0, 0, (1.0 - fu) * (1.0 - fv)),
        (1, 0, fu * (1.0 - fv)),
        (0, 1, (1.0 - fu) * fv),
        (1, 1, fu * fv),
    ] {
        let p = frame.rgb.get_pixel(u0 + du, v0 + dv);
        for c in 0..3 {
            out[c] += w * f64::from(p[c]) / 255.0;
        }
    }
    out
}

/// Mean absolute photometric error of warping `source` into `target` with the target's depth and
/// `t_source_target`, over target pixels visible in the source (in the image, in front, and not
/// occluded: the source depth at all four bilinear neighbours agrees with the warped point's
/// depth within 3 %). Returns the error and the visible fraction.
fn warp_error(
    k: &Intrinsics,
    target: &RenderedFrame,
    source: &RenderedFrame,
    t_source_target: &Pose,
) -> (f64, f64) {
    let (w, h) = target.rgb.dimensions();
    let (mut sum, mut count) = (0.0, 0_usize);
    for v in 0..h {
        for u in 0..w {
            let d = target.depth_m[(v * w + u) as usize];
            if d <= 0.0 {
                continue;
            }
            let p = k.backproject(&Point2::new(f64::from(u), f64::from(v)), f64::from(d));
            let q = t_source_target * p;
            let Some(px) = k.project(&q) else { continue };
            if !(px.x >= 0.0 && px.y >= 0.0 && px.x < f64::from(w - 1) && px.y < f64::from(h - 1)) {
                continue;
            }
            let (u0, v0) = (px.x.floor() as u32, px.y.floor() as u32);
            let visible = [(0, 0), (1, 0), (0, 1), (1, 1)].iter().all(|(du, dv)| {
                let ds = f64::from(source.depth_m[((v0 + dv) * w + u0 + du) as usize]);
                ds > 0.0 && (ds - q.z).abs() < 0.03 * q.z
            });
            if !visible {
                continue;
            }
            let warped = bilinear(source, px.x, px.y);
            let actual = target.rgb.get_pixel(u, v);
            for c in 0..3 {
                sum += (warped[c] - f64::from(actual[c]) / 255.0).abs() / 3.0;
            }
            count += 1;
        }
    }
    assert!(count > 0, "no pixel is visible in both frames");
    (sum / count as f64, count as f64 / f64::from(w * h))
}

#[test]
fn warping_the_next_frame_with_true_depth_and_pose_reproduces_the_frame() {
    let frames = 150;
    for seed in [1_u64, 2] {
        let world = World::new(&small(frames), seed).unwrap();
        let k = world.intrinsics();
        let poses = world.trajectory();
        // Frame 0 (a straight start) and the pair with the largest rotation (a turn).
        let turn = (0..frames - 1)
            .max_by(|&a, &b| {
                let angle =
                    |i: usize| (poses[i].rotation.inverse() * poses[i + 1].rotation).angle();
                angle(a).total_cmp(&angle(b))
            })
            .unwrap();
        let turn_deg = (poses[turn].rotation.inverse() * poses[turn + 1].rotation)
            .angle()
            .to_degrees();
        assert!(turn_deg > 1.0, "seed {seed}: no turn ({turn_deg:.2} deg)");
        for t in [0, turn] {
            let target = world.render_frame(t).unwrap();
            let source = world.render_frame(t + 1).unwrap();
            assert_eq!(target.t_world_cam, poses[t]);
            let t_source_target = source.t_world_cam.inverse() * target.t_world_cam;
            let (err, visible) = warp_error(&k, &target, &source, &t_source_target);
            println!(
                "warp seed {seed} frame {t} ({turn_deg:.2} deg turn at {turn}): error {err:.4}, {:.0} % visible",
                100.0 * visible
            );
            assert!(
                visible > 0.5,
                "seed {seed} frame {t}: only {visible:.2} visible"
            );
            assert!(
                err < 0.03,
                "seed {seed} frame {t}: photometric error {err:.4}"
            );
            // The wrong convention (T_target_source) does not pass: the test can fail.
            let (wrong, _) = warp_error(&k, &target, &source, &t_source_target.inverse());
            println!("  inverted pose: error {wrong:.4}");
            assert!(
                wrong > 0.03 && wrong > 2.0 * err,
                "seed {seed} frame {t}: inverted pose gives {wrong:.4} (true {err:.4})"
            );
        }
    }
}
