//! ONNX export of a training run's nets (docs/architecture.md, "Export"): `depth.onnx`,
//! `plane.onnx` and `egomotion.onnx` (those the run has), each a self-contained model in
//! standard operators (opset [`OPSET`], weights as initializers) with the input
//! normalisation and the output heads inside the graph, and `model.json` describing them.
//! BatchNorm is folded into the convolutions (eval mode) and the egomotion net's weight
//! standardisation is computed at export; the protobuf is written with `prost` from the
//! message declarations in `proto.rs`.

mod decoder;
mod egomotion;
mod encoder;
mod error;
mod graph;
mod layers;
mod manifest;
mod proto;

pub use error::ExportError;
pub use graph::{IR_VERSION, OPSET};

use std::path::{Path, PathBuf};

use burn::tensor::Device;
use prost::Message as _;
use serde_json::json;

use crate::infer::RunModel;
use manifest::{NetEntry, manifest};

/// The depth net's file in an export folder.
pub const DEPTH_FILE: &str = "depth.onnx";
/// The plane net's file.
pub const PLANE_FILE: &str = "plane.onnx";
/// The egomotion net's file.
pub const EGOMOTION_FILE: &str = "egomotion.onnx";
/// The description of the folder's files, written last.
pub const MANIFEST_FILE: &str = "model.json";
/// Every name an export writes; a folder holding anything else is not replaced.
const EXPORT_FILES: [&str; 4] = [DEPTH_FILE, PLANE_FILE, EGOMOTION_FILE, MANIFEST_FILE];

/// What an export wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Exported {
    /// The files written, `model.json` last.
    pub files: Vec<PathBuf>,
    /// The image size of the graphs, `(height, width)`.
    pub size: (usize, usize),
}

/// Exports the nets of the run at `run` (its `best` nets, else its newest checkpoint, as
/// `RunModel::load` picks them) into the folder `out` at `height` x `width` (each defaults to
/// the run's training size). `out` may be new, empty or an earlier export; net files of an
/// earlier export that this run lacks are removed.
pub fn export_run(
    run: &Path,
    out: &Path,
    height: Option<usize>,
    width: Option<usize>,
) -> Result<Exported, ExportError> {
    let model = RunModel::load(run, &Device::flex())?;
    let (trained_height, trained_width) = model.size();
    let size = (
        height.unwrap_or(trained_height),
        width.unwrap_or(trained_width),
    );
    export_model(&model, &run.display().to_string(), out, size)
}

/// Exports the nets of `model` (named `source` in `model.json`) into the folder `out` at
/// `size` = `(height, width)`, as [`export_run`] does for a run folder; for nets held in
/// memory, such as a benchmark's.
pub fn export_model(
    model: &RunModel,
    source: &str,
    out: &Path,
    size: (usize, usize),
) -> Result<Exported, ExportError> {
    check_size(model, size)?;
    prepare_folder(out)?;
    let (h, w) = size;
    let mut written = Vec::new();
    let mut entries = Vec::new();
    let depth = model.depth_net();
    let (graph, inputs, outputs) = decoder::depth_model(depth, h, w)?;
    let facts = json!({
        "min_depth_m": depth.decoder.min_depth_m,
        "max_depth_m": depth.decoder.max_depth_m,
    });
    written.push(write_model(out, DEPTH_FILE, &graph)?);
    entries.push(NetEntry {
        net: "depth",
        file: DEPTH_FILE,
        inputs,
        outputs,
        facts,
    });
    match model.plane_net() {
        Some(plane) => {
            let (graph, inputs, outputs) = decoder::plane_model(plane, h, w)?;
            written.push(write_model(out, PLANE_FILE, &graph)?);
            entries.push(NetEntry {
                net: "plane",
                file: PLANE_FILE,
                inputs,
                outputs,
                facts: json!({}),
            });
        }
        None => remove_if_present(&out.join(PLANE_FILE))?,
    }
    match model.egomotion_net() {
        Some(net) => {
            let (graph, inputs, outputs) = egomotion::egomotion_model(net, h, w)?;
            let facts = json!({
                "translation_scale_m_per_unit": net.translation_scale,
                "rotation_scale_rad_per_unit": net.rotation_scale,
                "pose_order": ["v_x", "v_y", "v_z", "w_x", "w_y", "w_z"],
            });
            written.push(write_model(out, EGOMOTION_FILE, &graph)?);
            entries.push(NetEntry {
                net: "egomotion",
                file: EGOMOTION_FILE,
                inputs,
                outputs,
                facts,
            });
        }
        None => remove_if_present(&out.join(EGOMOTION_FILE))?,
    }
    let json = manifest(source, model, size, &entries);
    let text = serde_json::to_string_pretty(&json).expect("a JSON value always serialises");
    let path = out.join(MANIFEST_FILE);
    monoscale_geom::write_atomic(&path, format!("{text}\n").as_bytes())?;
    written.push(path);
    Ok(Exported {
        files: written,
        size,
    })
}

/// Checks that the nets take `height` x `width` images (the encoder's rule: multiples of 32,
/// at least 64).
fn check_size(model: &RunModel, (height, width): (usize, usize)) -> Result<(), ExportError> {
    let encoder = model
        .config
        .depth_net()
        .encoder
        .with_image_height(height)
        .with_image_width(width);
    encoder.validate().map_err(|source| ExportError::Size {
        height,
        width,
        source,
    })
}

/// Creates `out`, or checks that it holds nothing but an earlier export's files.
fn prepare_folder(out: &Path) -> Result<(), ExportError> {
    if out.exists() && !out.is_dir() {
        return Err(ExportError::OutFolder {
            path: out.to_path_buf(),
            message: "exists and is not a folder".into(),
        });
    }
    std::fs::create_dir_all(out).map_err(|source| ExportError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    let entries = std::fs::read_dir(out).map_err(|source| ExportError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().to_string();
        let ours = EXPORT_FILES
            .iter()
            .any(|file| name == *file || name == format!("{file}.tmp"));
        if !ours {
            return Err(ExportError::OutFolder {
                path: out.to_path_buf(),
                message: format!(
                    "holds `{name}`, which no export writes: give a new or empty folder, or \
                     an earlier export"
                ),
            });
        }
    }
    Ok(())
}

/// Writes `model` to `out/file` atomically; returns the path.
fn write_model(out: &Path, file: &str, model: &proto::ModelProto) -> Result<PathBuf, ExportError> {
    let path = out.join(file);
    monoscale_geom::write_atomic(&path, &model.encode_to_vec())?;
    Ok(path)
}

/// Removes `path` if it exists (a net file an earlier export wrote and this one does not).
fn remove_if_present(path: &Path) -> Result<(), ExportError> {
    match std::fs::remove_file(path) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(source) => Err(ExportError::Io {
            path: path.to_path_buf(),
            source,
        }),
    }
}
