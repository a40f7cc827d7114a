//! The depth net (docs/architecture.md, "Networks"): ResNet18 encoder, the shared U-Net
//! decoder, a 3x3 conv to one channel and a sigmoid at full resolution, mapped to metres by
//! `disp = 1/max + (1/min - 1/max) * sigmoid(x)`, `depth = 1/disp` (docs/architecture.md,
//! "Units and frames").

use burn::config::Config;
use burn::module::Module;
use burn::tensor::{Device, Tensor};

use super::NetError;
use super::resnet::{EncoderFeatures, ResNet18Encoder, ResNet18EncoderConfig};
use super::unet::{ReflectConv3x3, UNetDecoder};
use monoscale_ops::activation::Activation;

/// Configuration of [`DepthDecoder`].
#[derive(Config, Debug)]
pub struct DepthDecoderConfig {
    /// Smallest depth the net can output, metres (KITTI: 1.8).
    #[config(default = 1.8)]
    pub min_depth_m: f64,
    /// Largest depth the net can output, metres (KITTI: 80).
    #[config(default = 80.0)]
    pub max_depth_m: f64,
}

impl DepthDecoderConfig {
    /// Checks `0 < min_depth_m < max_depth_m < ∞`.
    pub fn validate(&self) -> Result<(), NetError> {
        if !(self.min_depth_m.is_finite() && self.min_depth_m > 0.0) {
            return Err(NetError::BadConfig {
                field: "decoder.min_depth_m",
                value: self.min_depth_m.to_string(),
                expected: "a finite depth > 0 m",
            });
        }
        if !(self.max_depth_m.is_finite() && self.max_depth_m > self.min_depth_m) {
            return Err(NetError::BadConfig {
                field: "decoder.max_depth_m",
                value: self.max_depth_m.to_string(),
                expected: "a finite depth greater than decoder.min_depth_m",
            });
        }
        Ok(())
    }

    /// Builds the decoder for an encoder with the given published widths.
    pub fn init(
        &self,
        encoder_channels: [usize; 5],
        device: &Device,
    ) -> Result<DepthDecoder, NetError> {
        self.validate()?;
        let body = UNetDecoder::new(encoder_channels, device);
        let head = ReflectConv3x3::new(body.out_channels(), 1, device);
        Ok(DepthDecoder {
            body,
            head,
            min_depth_m: self.min_depth_m,
            max_depth_m: self.max_depth_m,
        })
    }
}

/// What the depth decoder returns: the sigmoid-mapped disparity and the depth in metres.
#[derive(Debug, Clone)]
pub struct DepthOutput {
    /// Disparity `1/depth` in 1/m, inside `[1/max_depth_m, 1/min_depth_m]`; `[B, 1, H, W]`.
    pub disparity: Tensor<4>,
    /// Depth (the camera-frame z) in metres, inside `[min_depth_m, max_depth_m]`; `[B, 1, H, W]`.
    pub depth_m: Tensor<4>,
}

/// Decoder + depth head.
#[derive(Module, Debug)]
pub struct DepthDecoder {
    /// The shared U-Net body.
    pub body: UNetDecoder,
    /// 3x3 conv to one channel at full resolution (its sigmoid fused).
    pub head: ReflectConv3x3,
    /// Smallest output depth, metres.
    pub min_depth_m: f64,
    /// Largest output depth, metres.
    pub max_depth_m: f64,
}

impl DepthDecoder {
    /// # Shapes
    /// `features`: the encoder's maps of a `[B, 3, H, W]` image; returns `[B, 1, H, W]` maps.
    pub fn forward(&self, features: EncoderFeatures) -> DepthOutput {
        let x = self.body.forward(features); // [B, 32, H, W]
        let s = self.head.forward(x, Activation::Sigmoid); // [B, 1, H, W] in (0, 1)
        let min_disp = 1.0 / self.max_depth_m;
        let max_disp = 1.0 / self.min_depth_m;
        let disparity = s.mul_scalar(max_disp - min_disp).add_scalar(min_disp); // [B, 1, H, W]
        // disparity ≥ 1/max > 0, so the division is safe; the clamp removes f32 round-off
        // at the ends of the range.
        let depth_m = disparity
            .clone()
            .recip()
            .clamp(self.min_depth_m, self.max_depth_m); // [B, 1, H, W]
        DepthOutput { disparity, depth_m }
    }
}

/// Configuration of [`DepthNet`]: the encoder and the depth decoder.
#[derive(Config, Debug)]
pub struct DepthNetConfig {
    /// Encoder (width multiplier, input size).
    #[config(default = "ResNet18EncoderConfig::new()")]
    pub encoder: ResNet18EncoderConfig,
    /// Depth decoder (depth range).
    #[config(default = "DepthDecoderConfig::new()")]
    pub decoder: DepthDecoderConfig,
}

impl DepthNetConfig {
    /// Builds the net with fresh weights.
    pub fn init(&self, device: &Device) -> Result<DepthNet, NetError> {
        let encoder = self.encoder.init(device)?;
        let decoder = self.decoder.init(self.encoder.channels(), device)?;
        Ok(DepthNet { encoder, decoder })
    }
}

/// The depth net: image in [0, 1] → metric depth.
#[derive(Module, Debug)]
pub struct DepthNet {
    /// ResNet18 encoder.
    pub encoder: ResNet18Encoder,
    /// Depth decoder.
    pub decoder: DepthDecoder,
}

impl DepthNet {
    /// # Shapes
    /// `image`: `[B, 3, H, W]` in [0, 1], H and W as configured; returns `[B, 1, H, W]` maps.
    pub fn forward(&self, image: Tensor<4>) -> Result<DepthOutput, NetError> {
        let features = self.encoder.forward(image)?;
        Ok(self.decoder.forward(features))
    }

    /// The net with its encoder's BatchNorm on batch or running statistics while it trains
    /// ([`ResNet18Encoder::with_batch_statistics`]).
    pub fn with_batch_statistics(self, batch_statistics: bool) -> Self {
        Self {
            encoder: self.encoder.with_batch_statistics(batch_statistics),
            ..self
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_range_is_checked() {
        let bad = [
            (0.0, 80.0),
            (10.0, 5.0),
            (1.8, f64::INFINITY),
            (f64::NAN, 80.0),
        ];
        for (min, max) in bad {
            let cfg = DepthDecoderConfig::new()
                .with_min_depth_m(min)
                .with_max_depth_m(max);
            assert!(cfg.validate().is_err(), "{min} {max}");
        }
        assert!(DepthDecoderConfig::new().validate().is_ok());
    }
}
