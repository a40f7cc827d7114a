//! Loads ImageNet weights into [`ResNet18Encoder`] from a torchvision `resnet18` file the user
//! supplies (`.pth`/`.pt` via burn-store's PyTorch reader, or `.safetensors`). Names map one to
//! one (BatchNorm `weight`/`bias` are burn's `gamma`/`beta`); every tensor's name and shape is
//! checked, and one error lists everything missing, unexpected or mis-shaped. The classifier
//! (`fc.*`) and BatchNorm's `num_batches_tracked` counters are ignored.

use std::path::Path;

use burn_store::{
    ApplyError, ApplyResult, ModuleSnapshot, PyTorchToBurnAdapter, PytorchStore, SafetensorsStore,
};

use super::NetError;
use super::resnet::ResNet18Encoder;

/// Whether a tensor in the file is one the encoder deliberately does without.
fn is_ignored(torch_name: &str) -> bool {
    torch_name.starts_with("fc.") || torch_name.ends_with(".num_batches_tracked")
}

/// The torchvision name of an encoder parameter path (BatchNorm `gamma`/`beta` → `weight`/`bias`).
fn torch_name(burn_path: &str) -> String {
    if let Some(prefix) = burn_path.strip_suffix(".gamma") {
        format!("{prefix}.weight")
    } else if let Some(prefix) = burn_path.strip_suffix(".beta") {
        format!("{prefix}.bias")
    } else {
        burn_path.to_string()
    }
}

/// Loads the weights in `path` into `encoder`, checking that the file holds exactly the
/// encoder's tensors (plus the ignored `fc.*` and `num_batches_tracked`) with its shapes.
/// On error the partly loaded encoder is dropped.
pub fn load_imagenet_weights(
    mut encoder: ResNet18Encoder,
    path: &Path,
) -> Result<ResNet18Encoder, NetError> {
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let result = match extension.as_deref() {
        Some("safetensors") => {
            let mut store = SafetensorsStore::from_file(path)
                .with_from_adapter(PyTorchToBurnAdapter)
                .validate(false)
                .allow_partial(true);
            encoder
                .load_from(&mut store)
                .map_err(|e| NetError::file(path, e))?
        }
        Some("pth") | Some("pt") => {
            let mut store = PytorchStore::from_file(path)
                .map_indices_contiguous(false)
                .validate(false)
                .allow_partial(true);
            encoder
                .load_from(&mut store)
                .map_err(|e| NetError::file(path, e))?
        }
        _ => {
            return Err(NetError::UnknownWeightFormat {
                path: path.to_path_buf(),
            });
        }
    };
    let problems = describe_problems(&result);
    if problems.is_empty() {
        Ok(encoder)
    } else {
        Err(NetError::WeightMismatch {
            path: path.to_path_buf(),
            details: problems.join("\n"),
        })
    }
}

/// One line per tensor that did not load cleanly, in torchvision's names.
fn describe_problems(result: &ApplyResult) -> Vec<String> {
    let mut lines = Vec::new();
    for (path, _) in &result.missing {
        lines.push(format!("  missing: {}", torch_name(path)));
    }
    for name in result.unused.iter().filter(|n| !is_ignored(n)) {
        lines.push(format!("  unexpected: {name}"));
    }
    for error in &result.errors {
        lines.push(match error {
            ApplyError::ShapeMismatch {
                path,
                expected,
                found,
            } => format!(
                "  wrong shape: {}: expected {:?}, found {:?}",
                torch_name(path),
                expected.as_slice(),
                found.as_slice()
            ),
            other => format!("  {other}"),
        });
    }
    lines.sort();
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_map_back_to_torchvision() {
        assert_eq!(torch_name("layer1.0.bn1.gamma"), "layer1.0.bn1.weight");
        assert_eq!(
            torch_name("layer2.0.downsample.1.beta"),
            "layer2.0.downsample.1.bias"
        );
        assert_eq!(torch_name("conv1.weight"), "conv1.weight");
        assert!(is_ignored("fc.weight") && is_ignored("bn1.num_batches_tracked"));
        assert!(!is_ignored("layer4.1.conv2.weight"));
    }
}
