//! The ResNet18 encoder as an ONNX subgraph (`nets::ResNet18Encoder` in eval mode): the input
//! normalisation, the stem (7x7 stride-2 convolution with its BatchNorm folded in, ReLU, max
//! pooling) and the four layers of basic blocks; the five feature maps the decoders read.

use super::ExportError;
use super::graph::Graph;
use super::layers::{ConvLayer, activate, max_pool, normalize_image};
use crate::nets::{BasicBlock, ResNet18Encoder, STEM_POOL};
use monoscale_ops::activation::Activation;

/// The encoder's feature maps of `image` (`[N, 3, H, W]` in [0, 1]), finest first: H/2, H/4,
/// H/8, H/16, H/32. `prefix` names the net in errors.
pub fn encoder(
    g: &mut Graph,
    prefix: &str,
    encoder: &ResNet18Encoder,
    image: &str,
) -> Result<[String; 5], ExportError> {
    let x = normalize_image(g, image);
    let stem = ConvLayer::folded(&format!("{prefix}.conv1"), &encoder.conv1, &encoder.bn1)?;
    let stem = stem.apply(g, &x);
    let f0 = activate(g, &stem, Activation::Relu);
    let mut x = max_pool(g, &f0, STEM_POOL);
    let mut features = vec![f0];
    for (index, layer) in [
        &encoder.layer1,
        &encoder.layer2,
        &encoder.layer3,
        &encoder.layer4,
    ]
    .into_iter()
    .enumerate()
    {
        for (b, block) in layer.iter().enumerate() {
            x = basic_block(g, &format!("{prefix}.layer{}.{b}", index + 1), block, &x)?;
        }
        features.push(x.clone());
    }
    Ok(features
        .try_into()
        .expect("the stem and four layers give five maps"))
}

/// `relu(bn2(conv2(relu(bn1(conv1(x))))) + shortcut(x))`, the shortcut the folded projection
/// when the block has one, else `x`.
fn basic_block(
    g: &mut Graph,
    prefix: &str,
    block: &BasicBlock,
    x: &str,
) -> Result<String, ExportError> {
    let shortcut = match &block.downsample {
        Some((conv, bn)) => {
            ConvLayer::folded(&format!("{prefix}.downsample"), conv, bn)?.apply(g, x)
        }
        None => x.to_string(),
    };
    let conv1 = ConvLayer::folded(&format!("{prefix}.conv1"), &block.conv1, &block.bn1)?;
    let y = conv1.apply(g, x);
    let y = activate(g, &y, Activation::Relu);
    let conv2 = ConvLayer::folded(&format!("{prefix}.conv2"), &block.conv2, &block.bn2)?;
    let y = conv2.apply(g, &y);
    let sum = g.node("Add", &[&y, &shortcut], vec![]);
    Ok(activate(g, &sum, Activation::Relu))
}
