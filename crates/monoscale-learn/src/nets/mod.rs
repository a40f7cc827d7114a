//! The paper's three networks (docs/architecture.md, "Networks"): the depth net and the plane
//! net (ResNet18 encoder + U-Net decoder) and the egomotion net, each a burn `Module` built
//! by its `Config`, with a width multiplier and input size for tiny test versions; ImageNet weight
//! import for the encoder; a trainable-parameter count.

mod depth;
mod egomotion;
mod error;
mod imagenet;
mod input;
mod params;
mod plane;
mod resnet;
mod unet;

pub use depth::{DepthDecoder, DepthDecoderConfig, DepthNet, DepthNetConfig, DepthOutput};
pub use egomotion::{
    EGOMOTION_IN_CHANNELS, EgomotionNet, EgomotionNetConfig, POSE_DIM, StandardizedWeights,
    WsConvBlock,
};
pub use error::NetError;
pub use imagenet::load_imagenet_weights;
pub(crate) use input::check_width_multiplier;
pub use input::{IMAGE_MEAN, IMAGE_STD, normalize_image, stack_egomotion_input};
pub use params::trainable_param_count;
pub use plane::{PlaneDecoder, PlaneDecoderConfig, PlaneNet, PlaneNetConfig};
pub use resnet::{
    BasicBlock, ENCODER_STRIDE, EncoderFeatures, ResNet18Encoder, ResNet18EncoderConfig, STEM_POOL,
    batch_norm_affine,
};
pub use unet::{
    DECODER_ELU, DecoderLevel, REFLECT_PADDING, ReflectConv3x3, UNetDecoder, decoder_inputs,
    last_level_width,
};
