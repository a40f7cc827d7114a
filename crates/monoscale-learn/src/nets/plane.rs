//! The ground-plane net (docs/architecture.md, "Networks"): the depth net's encoder and decoder
//! body, a 3x3 conv 32 → 1 and a sigmoid, giving a per-pixel ground probability.

use burn::config::Config;
use burn::module::Module;
use burn::tensor::{Device, Tensor};

use super::NetError;
use super::resnet::{EncoderFeatures, ResNet18Encoder, ResNet18EncoderConfig};
use super::unet::{ReflectConv3x3, UNetDecoder};
use monoscale_ops::activation::Activation;

/// Configuration of [`PlaneDecoder`]; its widths all come from the encoder.
#[derive(Config, Debug)]
pub struct PlaneDecoderConfig {
    /// Output channels of the mask head (one ground-probability map).
    #[config(default = 1)]
    pub mask_channels: usize,
}

impl PlaneDecoderConfig {
    /// Builds the decoder for an encoder with the given published widths.
    pub fn init(
        &self,
        encoder_channels: [usize; 5],
        device: &Device,
    ) -> Result<PlaneDecoder, NetError> {
        if self.mask_channels == 0 {
            return Err(NetError::BadConfig {
                field: "decoder.mask_channels",
                value: "0".into(),
                expected: "at least 1",
            });
        }
        let body = UNetDecoder::new(encoder_channels, device);
        let head = ReflectConv3x3::new(body.out_channels(), self.mask_channels, device);
        Ok(PlaneDecoder { body, head })
    }
}

/// Decoder + sigmoid mask head.
#[derive(Module, Debug)]
pub struct PlaneDecoder {
    /// The shared U-Net body.
    pub body: UNetDecoder,
    /// 3x3 conv to the mask at full resolution (its sigmoid fused).
    pub head: ReflectConv3x3,
}

impl PlaneDecoder {
    /// # Shapes
    /// `features`: the encoder's maps of a `[B, 3, H, W]` image; returns `[B, 1, H, W]` in (0, 1).
    pub fn forward(&self, features: EncoderFeatures) -> Tensor<4> {
        let x = self.body.forward(features); // [B, 32, H, W]
        self.head.forward(x, Activation::Sigmoid) // [B, 1, H, W]
    }
}

/// Configuration of [`PlaneNet`].
#[derive(Config, Debug)]
pub struct PlaneNetConfig {
    /// Encoder (width multiplier, input size).
    #[config(default = "ResNet18EncoderConfig::new()")]
    pub encoder: ResNet18EncoderConfig,
    /// Mask decoder.
    #[config(default = "PlaneDecoderConfig::new()")]
    pub decoder: PlaneDecoderConfig,
}

impl PlaneNetConfig {
    /// Builds the net with fresh weights.
    pub fn init(&self, device: &Device) -> Result<PlaneNet, NetError> {
        let encoder = self.encoder.init(device)?;
        let decoder = self.decoder.init(self.encoder.channels(), device)?;
        Ok(PlaneNet { encoder, decoder })
    }
}

/// The plane net: image in [0, 1] → ground mask.
#[derive(Module, Debug)]
pub struct PlaneNet {
    /// ResNet18 encoder.
    pub encoder: ResNet18Encoder,
    /// Mask decoder.
    pub decoder: PlaneDecoder,
}

impl PlaneNet {
    /// # Shapes
    /// `image`: `[B, 3, H, W]` in [0, 1], H and W as configured; returns `[B, 1, H, W]` in (0, 1).
    pub fn forward(&self, image: Tensor<4>) -> Result<Tensor<4>, NetError> {
        let features = self.encoder.forward(image)?;
        Ok(self.decoder.forward(features))
    }
}
