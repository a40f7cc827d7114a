//! Checkpoints of all three nets: save, load on a fresh device, identical outputs (BatchNorm
//! running statistics included), configs read back field for field, and clear errors for a
//! config that does not match its weights or a missing file.

use burn::module::Module;
use burn::tensor::{Device, Distribution, Tensor};
use monoscale_learn::checkpoint::{checkpoint_paths, load_checkpoint, save_checkpoint};
use monoscale_learn::nets::{
    DepthDecoderConfig, DepthNet, DepthNetConfig, EgomotionNet, EgomotionNetConfig, PlaneNet,
    PlaneNetConfig, ResNet18EncoderConfig,
};

const H: usize = 64;
const W: usize = 96;

/// The error and its sources, `: `-separated (what anyhow's `{:#}` prints).
fn chain(err: &dyn std::error::Error) -> String {
    let mut text = err.to_string();
    let mut source = err.source();
    while let Some(cause) = source {
        text += &format!(": {cause}");
        source = cause.source();
    }
    text
}

fn encoder() -> ResNet18EncoderConfig {
    ResNet18EncoderConfig::new()
        .with_width_multiplier(0.125)
        .with_image_height(H)
        .with_image_width(W)
}

fn to_vec(t: Tensor<4>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap()
}

#[test]
fn all_three_nets_round_trip_with_their_configs() {
    let dir = tempfile::tempdir().unwrap();
    let train_device = Device::flex().autodiff();
    let device = Device::flex();
    let image = Tensor::<4>::random([2, 3, H, W], Distribution::Uniform(0.0, 1.0), &device);

    let depth_cfg = DepthNetConfig::new().with_encoder(encoder()).with_decoder(
        DepthDecoderConfig::new()
            .with_min_depth_m(0.7)
            .with_max_depth_m(55.0),
    );
    let depth = depth_cfg.init(&train_device).unwrap();
    // A training-mode forward moves the BatchNorm running statistics off their init values.
    let _ = depth
        .forward(image.clone().to_device(&train_device))
        .unwrap();
    let depth = depth.valid();
    let expected = to_vec(depth.forward(image.clone()).unwrap().depth_m);
    save_checkpoint(dir.path(), &depth_cfg, &depth).unwrap();
    let (cfg, loaded): (DepthNetConfig, DepthNet) = load_checkpoint(dir.path(), &device).unwrap();
    assert_eq!(cfg.decoder.max_depth_m, 55.0);
    assert_eq!(cfg.encoder.width_multiplier, 0.125);
    assert_eq!(
        to_vec(loaded.forward(image.clone()).unwrap().depth_m),
        expected
    );
    let fresh = depth_cfg.init(&device).unwrap();
    assert_ne!(
        to_vec(fresh.forward(image.clone()).unwrap().depth_m),
        expected
    );

    let plane_cfg = PlaneNetConfig::new().with_encoder(encoder());
    let plane = plane_cfg.init(&device).unwrap();
    save_checkpoint(dir.path(), &plane_cfg, &plane).unwrap();
    let (_, loaded): (_, PlaneNet) = load_checkpoint(dir.path(), &device).unwrap();
    assert_eq!(
        to_vec(loaded.forward(image.clone()).unwrap()),
        to_vec(plane.forward(image.clone()).unwrap())
    );

    let ego_cfg = EgomotionNetConfig::new()
        .with_width_multiplier(0.25)
        .with_translation_scale(0.02)
        .with_image_height(H)
        .with_image_width(W);
    let ego = ego_cfg.init(&device).unwrap();
    save_checkpoint(dir.path(), &ego_cfg, &ego).unwrap();
    let (cfg, loaded): (EgomotionNetConfig, EgomotionNet) =
        load_checkpoint(dir.path(), &device).unwrap();
    assert_eq!(cfg.translation_scale, 0.02);
    let t = image.clone().narrow(0, 0, 1);
    let s = image.narrow(0, 1, 1);
    let flow = Tensor::<4>::ones([1, 2, H, W], &device);
    let a: Vec<f32> = ego
        .forward(t.clone(), s.clone(), flow.clone())
        .unwrap()
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    let b: Vec<f32> = loaded
        .forward(t, s, flow)
        .unwrap()
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    assert_eq!(a, b);

    // Only the final files remain (no temporaries).
    let mut names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "depth.bpk",
            "depth.toml",
            "egomotion.bpk",
            "egomotion.toml",
            "plane.bpk",
            "plane.toml"
        ]
    );
}

#[test]
fn a_config_that_does_not_match_the_weights_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let device = Device::flex();
    let cfg = DepthNetConfig::new().with_encoder(encoder());
    save_checkpoint(dir.path(), &cfg, &cfg.init(&device).unwrap()).unwrap();
    let (config_path, weights_path) = checkpoint_paths::<DepthNet>(dir.path());
    let text = std::fs::read_to_string(&config_path).unwrap();
    assert!(text.contains("width_multiplier = 0.125"), "{text}");
    std::fs::write(
        &config_path,
        text.replace("width_multiplier = 0.125", "width_multiplier = 0.25"),
    )
    .unwrap();
    let err = chain(&load_checkpoint::<DepthNet>(dir.path(), &device).unwrap_err());
    assert!(err.contains("depth.bpk"), "{err}");

    std::fs::write(&config_path, "encoder = 3").unwrap();
    let err = chain(&load_checkpoint::<DepthNet>(dir.path(), &device).unwrap_err());
    assert!(err.contains("depth.toml"), "{err}");

    std::fs::write(&config_path, text).unwrap();
    std::fs::remove_file(&weights_path).unwrap();
    let err = chain(&load_checkpoint::<DepthNet>(dir.path(), &device).unwrap_err());
    assert!(
        err.contains("depth.bpk") && err.contains("not found"),
        "{err}"
    );
    // The cause is kept as the error's source, not flattened into its message.
    let err = load_checkpoint::<DepthNet>(dir.path(), &device).unwrap_err();
    let source = std::error::Error::source(&err).expect("a source");
    let io = source
        .downcast_ref::<std::io::Error>()
        .expect("an I/O error");
    assert_eq!(io.kind(), std::io::ErrorKind::NotFound);
}
