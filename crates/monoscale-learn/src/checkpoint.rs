//! Checkpoints of the three nets: `<name>.toml` (the net's config, every field written) beside
//! `<name>.bpk` (burnpack weights, BatchNorm running statistics included), both written to a
//! temporary file and renamed into place. Loading reads the TOML, builds the net, then applies
//! the weights (shapes and names checked by burn).

use std::fs;
use std::path::{Path, PathBuf};

use burn::config::Config;
use burn::module::Module;
use burn::tensor::Device;

use crate::nets::{
    DepthNet, DepthNetConfig, EgomotionNet, EgomotionNetConfig, NetError, PlaneNet, PlaneNetConfig,
};

/// A net that can be written to and rebuilt from a checkpoint directory.
pub trait Checkpointed: Module + Clone {
    /// The config that builds the net.
    type Config: Config;
    /// File stem inside the checkpoint directory (`depth`, `plane`, `egomotion`).
    const NAME: &'static str;
    /// Builds a net with fresh weights from its config.
    fn build(config: &Self::Config, device: &Device) -> Result<Self, NetError>;
}

impl Checkpointed for DepthNet {
    type Config = DepthNetConfig;
    const NAME: &'static str = "depth";
    fn build(config: &Self::Config, device: &Device) -> Result<Self, NetError> {
        config.init(device)
    }
}

impl Checkpointed for PlaneNet {
    type Config = PlaneNetConfig;
    const NAME: &'static str = "plane";
    fn build(config: &Self::Config, device: &Device) -> Result<Self, NetError> {
        config.init(device)
    }
}

impl Checkpointed for EgomotionNet {
    type Config = EgomotionNetConfig;
    const NAME: &'static str = "egomotion";
    fn build(config: &Self::Config, device: &Device) -> Result<Self, NetError> {
        config.init(device)
    }
}

/// Paths of a net's config and weights inside `dir`.
pub fn checkpoint_paths<N: Checkpointed>(dir: &Path) -> (PathBuf, PathBuf) {
    (
        dir.join(format!("{}.toml", N::NAME)),
        dir.join(format!("{}.bpk", N::NAME)),
    )
}

/// Writes `net` and the `config` that built it into `dir` (created if needed).
pub fn save_checkpoint<N: Checkpointed>(
    dir: &Path,
    config: &N::Config,
    net: &N,
) -> Result<(), NetError> {
    fs::create_dir_all(dir).map_err(|e| NetError::file(dir, e))?;
    let (config_path, weights_path) = checkpoint_paths::<N>(dir);
    let text = toml::to_string_pretty(config).map_err(|e| NetError::file(&config_path, e))?;
    monoscale_geom::write_atomic(&config_path, text.as_bytes())
        .map_err(|e| NetError::file(&config_path, e))?;
    let tmp = weights_path.with_extension("bpk.tmp");
    net.clone()
        .save_file(&tmp)
        .map_err(|e| NetError::file(&tmp, e))?;
    fs::rename(&tmp, &weights_path).map_err(|e| NetError::file(&weights_path, e))
}

/// Reads a net's config from `dir`, builds it on `device` and loads its weights.
pub fn load_checkpoint<N: Checkpointed>(
    dir: &Path,
    device: &Device,
) -> Result<(N::Config, N), NetError> {
    let (config_path, weights_path) = checkpoint_paths::<N>(dir);
    let text = fs::read_to_string(&config_path).map_err(|e| NetError::file(&config_path, e))?;
    let config: N::Config = toml::from_str(&text).map_err(|e| NetError::file(&config_path, e))?;
    let net = N::build(&config, device)?;
    if !weights_path.is_file() {
        let missing = std::io::Error::new(std::io::ErrorKind::NotFound, "weights file not found");
        return Err(NetError::file(&weights_path, missing));
    }
    let net = net
        .try_load_file(&weights_path)
        .map_err(|e| NetError::file(&weights_path, e))?;
    Ok((config, net))
}
