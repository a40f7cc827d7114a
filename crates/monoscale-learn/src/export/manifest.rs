//! `model.json`: what an export folder holds, for whoever loads the files: each file's inputs
//! and outputs with shapes, dtypes and units, the image size, the camera the run knows of,
//! and the opset.

use serde_json::{Value, json};

use super::graph::{Axis, BATCH_AXIS, IR_VERSION, OPSET, Port};
use crate::infer::RunModel;
use crate::nets::{IMAGE_MEAN, IMAGE_STD};

/// One written net: its name, file and declared ports, and net-specific facts.
pub struct NetEntry {
    /// `depth`, `plane` or `egomotion`.
    pub net: &'static str,
    /// The file name inside the export folder.
    pub file: &'static str,
    /// The graph's inputs.
    pub inputs: Vec<Port>,
    /// The graph's outputs.
    pub outputs: Vec<Port>,
    /// Extra keys of the net's entry (depth range, pose scales).
    pub facts: Value,
}

/// A port as JSON: name, shape (the batch axis by name), dtype, units.
fn port_json(port: &Port) -> Value {
    let shape: Vec<Value> = port
        .shape
        .iter()
        .map(|axis| match axis {
            Axis::Batch => json!(BATCH_AXIS),
            Axis::Fixed(size) => json!(size),
        })
        .collect();
    json!({
        "name": port.name,
        "shape": shape,
        "dtype": "float32",
        "units": port.doc,
    })
}

/// The `model.json` of an export of `model` (the run at `run`, shown as given) at
/// `height` x `width` holding `nets`.
pub fn manifest(
    run: &str,
    model: &RunModel,
    (height, width): (usize, usize),
    nets: &[NetEntry],
) -> Value {
    let (trained_height, trained_width) = model.size();
    let camera_height = match model.info.camera_height_m {
        Some(h) => json!({
            "metres": h,
            "source": "the run's camera-height override (run.toml)",
        }),
        None => json!({
            "metres": null,
            "source": "not recorded in the run: use the known height of the camera that \
                       filmed the footage, in metres",
        }),
    };
    let mut entries = serde_json::Map::new();
    for net in nets {
        let mut entry = json!({
            "file": net.file,
            "inputs": net.inputs.iter().map(port_json).collect::<Vec<_>>(),
            "outputs": net.outputs.iter().map(port_json).collect::<Vec<_>>(),
        });
        if let (Some(entry), Some(facts)) = (entry.as_object_mut(), net.facts.as_object()) {
            entry.extend(facts.clone());
        }
        entries.insert(net.net.into(), entry);
    }
    json!({
        "producer": format!("monoscale {}", env!("CARGO_PKG_VERSION")),
        "opset": OPSET,
        "ir_version": IR_VERSION,
        "run": run,
        "stage": model.info.stage.name(),
        "image": {
            "height": height,
            "width": width,
            "trained_height": trained_height,
            "trained_width": trained_width,
            "layout": "NCHW",
            "dtype": "float32",
            "channels": "RGB",
            "range": [0.0, 1.0],
            "normalisation": format!(
                "(x - {IMAGE_MEAN}) / {IMAGE_STD}, inside the graphs"
            ),
        },
        "camera": {
            "height": camera_height,
            "intrinsics": null,
            "intrinsics_source": "not recorded in the run: use the camera's fx, fy, cx, cy \
                                  scaled to the export size (a resize by s maps f to f·s \
                                  and c to (c + 0.5)·s - 0.5)",
        },
        "batch_axis": BATCH_AXIS,
        "nets": entries,
    })
}
