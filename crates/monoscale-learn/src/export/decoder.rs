//! The depth and plane nets as ONNX graphs: the encoder ([`super::encoder`]), the shared U-Net
//! decoder body (`nets::UNetDecoder`: per level a reflection-padded 3x3 convolution + ELU,
//! nearest 2x upsampling, the encoder skip added, a second convolution + ELU) and the heads:
//! depth in metres through the sigmoid-to-disparity map, or the sigmoid ground mask.

use super::ExportError;
use super::encoder::encoder;
use super::graph::{Graph, Port};
use super::layers::{reflect_conv, upsample_nearest_x2};
use super::proto::ModelProto;
use crate::nets::{DECODER_ELU, DepthNet, PlaneNet, UNetDecoder, decoder_inputs};
use monoscale_ops::activation::Activation;

/// The image input of the depth and plane graphs.
fn image_port(size: (usize, usize)) -> Port {
    let doc = "RGB in [0, 1], float32 NCHW (normalised inside the graph)";
    Port::maps("image", 3, size, doc)
}

/// The decoder body on the encoder's maps, coarsest level first; returns the full-resolution
/// map the heads read.
fn decoder_body(
    g: &mut Graph,
    prefix: &str,
    body: &UNetDecoder,
    features: [String; 5],
) -> Result<String, ExportError> {
    let (mut x, skips) = decoder_inputs(features);
    let mut skips = skips.into_iter();
    for (k, level) in body.levels.iter().enumerate() {
        let inner = reflect_conv(
            g,
            &format!("{prefix}.levels.{k}.conv_in"),
            &level.conv_in,
            &x,
            DECODER_ELU,
        )?;
        let mut up = upsample_nearest_x2(g, &inner);
        if let Some(skip) = skips.next().flatten() {
            up = g.node("Add", &[&up, &skip], vec![]);
        }
        x = reflect_conv(
            g,
            &format!("{prefix}.levels.{k}.conv_out"),
            &level.conv_out,
            &up,
            DECODER_ELU,
        )?;
    }
    Ok(x)
}

/// The depth net at `height` x `width`: `image` → `depth_m`, exactly
/// `DepthNet::forward(image).depth_m` (`disp = 1/max + (1/min - 1/max)·sigmoid(x)`,
/// `depth = clamp(1/disp, min, max)`).
pub fn depth_model(
    net: &DepthNet,
    height: usize,
    width: usize,
) -> Result<(ModelProto, Vec<Port>, Vec<Port>), ExportError> {
    let mut g = Graph::default();
    let features = encoder(&mut g, "depth.encoder", &net.encoder, "image")?;
    let decoder = &net.decoder;
    let x = decoder_body(&mut g, "depth.decoder.body", &decoder.body, features)?;
    let head = &decoder.head;
    let s = reflect_conv(&mut g, "depth.decoder.head", head, &x, Activation::Sigmoid)?;
    let (min_m, max_m) = (decoder.min_depth_m, decoder.max_depth_m);
    let (min_disp, max_disp) = (1.0 / max_m, 1.0 / min_m);
    let range = g.scalar("disparity_range", (max_disp - min_disp) as f32);
    let offset = g.scalar("min_disparity", min_disp as f32);
    let spread = g.node("Mul", &[&s, &range], vec![]);
    let disparity = g.node("Add", &[&spread, &offset], vec![]);
    let depth = g.node("Reciprocal", &[&disparity], vec![]);
    let lo = g.scalar("min_depth_m", min_m as f32);
    let hi = g.scalar("max_depth_m", max_m as f32);
    g.node_into("Clip", &[&depth, &lo, &hi], vec![], "depth_m");
    let inputs = vec![image_port((height, width))];
    let doc = format!("metres: depth (the camera-frame z) of each pixel, in [{min_m}, {max_m}]");
    let outputs = vec![Port::maps("depth_m", 1, (height, width), &doc)];
    let model = g.finish(
        "monoscale_depth",
        "monoscale depth net: RGB in [0, 1] to metric depth",
        &inputs,
        &outputs,
    );
    Ok((model, inputs, outputs))
}

/// The plane net at `height` x `width`: `image` → `mask`, exactly `PlaneNet::forward`.
pub fn plane_model(
    net: &PlaneNet,
    height: usize,
    width: usize,
) -> Result<(ModelProto, Vec<Port>, Vec<Port>), ExportError> {
    let mut g = Graph::default();
    let features = encoder(&mut g, "plane.encoder", &net.encoder, "image")?;
    let decoder = &net.decoder;
    let x = decoder_body(&mut g, "plane.decoder.body", &decoder.body, features)?;
    let head = &decoder.head;
    let logits = reflect_conv(&mut g, "plane.decoder.head", head, &x, Activation::Identity)?;
    g.node_into("Sigmoid", &[&logits], vec![], "mask");
    let inputs = vec![image_port((height, width))];
    let doc = "ground probability in (0, 1) per pixel";
    let channels = head.conv.weight.dims()[0];
    let outputs = vec![Port::maps("mask", channels, (height, width), doc)];
    let model = g.finish(
        "monoscale_plane",
        "monoscale plane net: RGB in [0, 1] to the ground mask",
        &inputs,
        &outputs,
    );
    Ok((model, inputs, outputs))
}
