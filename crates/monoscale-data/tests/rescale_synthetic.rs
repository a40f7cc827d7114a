//! The test-time rescaling baselines on the synthetic world's exact depth: multiplied by an
//! unknown constant, DNet's rule and the RANSAC plane both recover the camera height at that
//! scale (so `h_known / ĥ` undoes the constant).

use monoscale_data::synth::{World, WorldConfig};
use monoscale_geom::{DnetParams, RansacParams, dnet_camera_height, ransac_camera_height};

#[test]
fn dnet_and_ransac_recover_a_known_scale_within_two_percent() {
    let config = WorldConfig {
        width: 320,
        height: 96,
        frames: 40,
        ..WorldConfig::default()
    };
    let world = World::new(&config, 3).unwrap();
    let k = world.intrinsics();
    const SCALE: f32 = 0.4;
    for index in [0, 17, 39] {
        let frame = world.render_frame(index).unwrap();
        // The sky has no depth (0): it stays 0, which both baselines skip.
        let depth: Vec<f32> = frame.depth_m.iter().map(|d| d * SCALE).collect();
        let truth = config.camera_height_m;
        let dnet = dnet_camera_height(&depth, 320, &k, &DnetParams::default()).unwrap();
        let ransac = ransac_camera_height(&depth, 320, &k, &RansacParams::default()).unwrap();
        for (name, h) in [("DNet", dnet), ("RANSAC", ransac.height_m)] {
            let recovered = truth / h;
            assert!(
                (recovered * f64::from(SCALE) - 1.0).abs() < 0.02,
                "frame {index}: {name} factor {recovered}, expected {}",
                1.0 / SCALE
            );
        }
    }
}
