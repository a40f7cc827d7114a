//! Backend selection: the one place that names a backend. Maps `--device cpu|cuda:N|wgpu` to a burn
//! `Device`; everything else takes a `&Device` (docs/architecture.md, "Devices"). GPU backends
//! exist only when built with the `cuda` / `wgpu` cargo features.

use std::fmt;
use std::str::FromStr;

use burn::tensor::Device;

/// Runs `draw` with `device`'s random generator seeded from `seed`, under one process-wide
/// lock: the generator is shared by everything in the process, so two callers at once (two
/// runs started together, tests side by side) would otherwise interleave their draws and
/// neither get the values of its seed. burn draws a parameter lazily, at its first use, so
/// `draw` must use (or save) every parameter it creates before it returns.
pub fn with_seeded<T>(device: &Device, seed: u64, draw: impl FnOnce() -> T) -> T {
    static SEEDED: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _guard = SEEDED
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    device.seed(seed);
    draw()
}

/// A compute device as the user names it on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeviceSpec {
    /// The pure-Rust CPU backend (Flex).
    Cpu,
    /// CUDA GPU with the given index (`cuda` feature).
    Cuda(usize),
    /// The default GPU through wgpu (`wgpu` feature).
    Wgpu,
}

/// Errors from parsing or opening a device.
#[derive(Debug, thiserror::Error)]
pub enum DeviceError {
    /// The text names no device.
    #[error("unknown device `{0}`: expected cpu, cuda, cuda:N or wgpu")]
    Unknown(String),
    /// The device needs a cargo feature this binary was built without.
    #[error("device `{device}` needs a build with `--features {feature}`")]
    NotBuilt {
        /// The device asked for.
        device: DeviceSpec,
        /// The cargo feature that enables it.
        feature: &'static str,
    },
}

impl fmt::Display for DeviceSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Cpu => write!(f, "cpu"),
            Self::Cuda(index) => write!(f, "cuda:{index}"),
            Self::Wgpu => write!(f, "wgpu"),
        }
    }
}

impl FromStr for DeviceSpec {
    type Err = DeviceError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let lower = text.trim().to_ascii_lowercase();
        match lower.as_str() {
            "cpu" | "flex" => Ok(Self::Cpu),
            "cuda" => Ok(Self::Cuda(0)),
            "wgpu" => Ok(Self::Wgpu),
            other => other
                .strip_prefix("cuda:")
                .and_then(|index| index.parse().ok())
                .map(Self::Cuda)
                .ok_or_else(|| DeviceError::Unknown(text.to_string())),
        }
    }
}

impl DeviceSpec {
    /// Opens the device for inference (no autodiff).
    pub fn device(self) -> Result<Device, DeviceError> {
        match self {
            Self::Cpu => Ok(Device::flex()),
            Self::Cuda(index) => cuda_device(index),
            Self::Wgpu => wgpu_device(),
        }
    }

    /// Opens the device with gradients enabled (training).
    pub fn autodiff_device(self) -> Result<Device, DeviceError> {
        self.device().map(Device::autodiff)
    }
}

#[cfg(feature = "cuda")]
fn cuda_device(index: usize) -> Result<Device, DeviceError> {
    Ok(Device::cuda(index))
}

#[cfg(not(feature = "cuda"))]
fn cuda_device(index: usize) -> Result<Device, DeviceError> {
    Err(DeviceError::NotBuilt {
        device: DeviceSpec::Cuda(index),
        feature: "cuda",
    })
}

#[cfg(feature = "wgpu")]
fn wgpu_device() -> Result<Device, DeviceError> {
    Ok(Device::wgpu(burn::tensor::DeviceKind::DefaultDevice))
}

#[cfg(not(feature = "wgpu"))]
fn wgpu_device() -> Result<Device, DeviceError> {
    Err(DeviceError::NotBuilt {
        device: DeviceSpec::Wgpu,
        feature: "wgpu",
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_documented_spelling() {
        assert_eq!("cpu".parse::<DeviceSpec>().unwrap(), DeviceSpec::Cpu);
        assert_eq!("CUDA".parse::<DeviceSpec>().unwrap(), DeviceSpec::Cuda(0));
        assert_eq!("cuda:3".parse::<DeviceSpec>().unwrap(), DeviceSpec::Cuda(3));
        assert_eq!("wgpu".parse::<DeviceSpec>().unwrap(), DeviceSpec::Wgpu);
        for bad in ["gpu", "cuda:", "cuda:x", ""] {
            let err = bad.parse::<DeviceSpec>().unwrap_err().to_string();
            assert!(err.contains("expected cpu"), "{err}");
        }
    }

    #[test]
    fn cpu_opens_and_gpu_without_its_feature_says_which_feature() {
        assert!(DeviceSpec::Cpu.device().is_ok());
        assert!(DeviceSpec::Cpu.autodiff_device().unwrap().is_autodiff());
        #[cfg(not(feature = "cuda"))]
        assert!(
            DeviceSpec::Cuda(0)
                .device()
                .unwrap_err()
                .to_string()
                .contains("--features cuda")
        );
    }
}
