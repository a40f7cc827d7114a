//! The egomotion net as an ONNX graph (`nets::EgomotionNet`): the two normalised images and
//! the flow stacked on the channels, seven blocks of weight-standardised convolution (the
//! standardised weights computed at export) + GroupNorm + ReLU, the 1x1 pose convolution, the
//! spatial mean and the translation and rotation scales.

use super::ExportError;
use super::graph::{Axis, Graph, Port, int, ints};
use super::layers::{ConvLayer, activate, group_norm, normalize_image};
use super::proto::ModelProto;
use crate::nets::{EgomotionNet, POSE_DIM};
use monoscale_ops::activation::Activation;

/// What the pose output holds (the doc string of the graph's output and of model.json).
fn pose_doc(net: &EgomotionNet) -> String {
    format!(
        "[v_x, v_y, v_z] in metres and [w_x, w_y, w_z] in radians: the SE(3) twist of \
         T_source_target (maps target-camera coordinates into the source camera; camera x \
         right, y down, z forward), T_source_target = exp([v, w]) with the SE(3) exponential \
         (rotation exp(w^), translation V(w)·v); the net's spatially averaged outputs already \
         multiplied by translation_scale = {} m and rotation_scale = {} rad per unit",
        net.translation_scale, net.rotation_scale
    )
}

/// The egomotion net at `height` x `width`: (`target`, `source`, `flow`) → `pose`, exactly
/// `EgomotionNet::forward` (before the SE(3) exponential).
pub fn egomotion_model(
    net: &EgomotionNet,
    height: usize,
    width: usize,
) -> Result<(ModelProto, Vec<Port>, Vec<Port>), ExportError> {
    let mut g = Graph::default();
    let target = normalize_image(&mut g, "target");
    let source = normalize_image(&mut g, "source");
    let mut x = g.node("Concat", &[&target, &source, "flow"], vec![int("axis", 1)]);
    for (k, block) in net.blocks.iter().enumerate() {
        let layer = format!("egomotion.blocks.{k}");
        let weight = block.standardized_weight();
        let conv = ConvLayer::with_values(&format!("{layer}.conv"), &block.conv, weight, None)?;
        let y = conv.apply(&mut g, &x);
        let y = group_norm(&mut g, &format!("{layer}.norm"), &y, &block.norm)?;
        x = activate(&mut g, &y, Activation::Relu);
    }
    let pose_map = ConvLayer::of("egomotion.pose", &net.pose)?.apply(&mut g, &x);
    let attributes = vec![ints("axes", &[2, 3]), int("keepdims", 0)];
    let mean = g.node("ReduceMean", &[&pose_map], attributes); // [N, 6]
    let (t, r) = (net.translation_scale as f32, net.rotation_scale as f32);
    let scales = g.weight("pose_scales", &[POSE_DIM], &[t, t, t, r, r, r]);
    g.node_into("Mul", &[&mean, &scales], vec![], "pose");
    let size = (height, width);
    let flow_doc = "pixels: optical flow from target to source (channel 0 u along the width, \
                    channel 1 v along the height), at this image size";
    let inputs = vec![
        Port::maps(
            "target",
            3,
            size,
            "RGB in [0, 1], float32 NCHW: the target frame",
        ),
        Port::maps(
            "source",
            3,
            size,
            "RGB in [0, 1], float32 NCHW: the source frame",
        ),
        Port::maps("flow", 2, size, flow_doc),
    ];
    let outputs = vec![Port {
        name: "pose",
        shape: vec![Axis::Batch, Axis::Fixed(POSE_DIM)],
        doc: pose_doc(net),
    }];
    let model = g.finish(
        "monoscale_egomotion",
        "monoscale egomotion net: target, source and flow to the pose 6-vector of \
         T_source_target",
        &inputs,
        &outputs,
    );
    Ok((model, inputs, outputs))
}
