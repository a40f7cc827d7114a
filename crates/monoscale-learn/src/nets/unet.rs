//! The decoder body shared by the depth and plane nets (docs/architecture.md, "Networks"): five
//! levels, coarsest first; each applies a 3x3 reflection-padded conv + ELU, nearest x2
//! upsampling, adds the encoder skip of the same resolution (H/16 .. H/2), and a second
//! conv + ELU. Widths come from the encoder's published channels (512-256-128-64-64-32 for the
//! standard encoder), so no width is written twice.

use burn::module::Module;
use burn::nn::PaddingConfig2d;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::tensor::{Device, Tensor};

use super::resnet::EncoderFeatures;
use monoscale_ops::activation::Activation;
use monoscale_ops::conv::{self, Border, ConvSpec};

/// The decoder's activation: ELU with PyTorch's default alpha, as in the reference decoder.
pub const DECODER_ELU: Activation = Activation::Elu { alpha: 1.0 };

/// Width of the decoder's last, full-resolution level for given encoder widths: half the H/2
/// skip width (32 for the standard encoder).
pub fn last_level_width(encoder_channels: [usize; 5]) -> usize {
    (encoder_channels[0] / 2).max(1)
}

/// The decoder's input and the skip each level adds after its upsampling, coarsest level
/// first: of the encoder's maps (H/2 .. H/32) the H/32 one enters, the levels add the H/16,
/// H/8, H/4 and H/2 maps, the last level none.
pub fn decoder_inputs<T>(features: [T; 5]) -> (T, [Option<T>; 5]) {
    let [f0, f1, f2, f3, f4] = features;
    (f4, [Some(f3), Some(f2), Some(f1), Some(f0), None])
}

/// 3x3 convolution on a reflection-padded input, no activation: the building block of the
/// decoder levels and of the output heads.
#[derive(Module, Debug)]
pub struct ReflectConv3x3 {
    /// The convolution (with bias), applied after 1-pixel reflection padding.
    pub conv: Conv2d,
}

impl ReflectConv3x3 {
    /// A `in_ch → out_ch` 3x3 convolution with bias.
    pub fn new(in_ch: usize, out_ch: usize, device: &Device) -> Self {
        Self {
            conv: Conv2dConfig::new([in_ch, out_ch], [3, 3])
                .with_padding(PaddingConfig2d::Valid)
                .init(device),
        }
    }

    /// `activation(conv(reflect_pad(x)))`, the padding and activation fused into the
    /// convolution kernel on Flex (`conv::conv2d_fused`).
    ///
    /// # Shapes
    /// `x`: `[B, C_in, H, W]` with H, W ≥ 2; returns `[B, C_out, H, W]`.
    pub fn forward(&self, x: Tensor<4>, activation: Activation) -> Tensor<4> {
        let bias = self.conv.bias.as_ref().map(|bias| bias.val());
        conv::conv2d_fused(x, self.conv.weight.val(), bias, reflect_spec(activation))
    }

    /// [`Self::forward`] of `up2(x) [+ skip]`, `up2` the nearest 2x upsampling, without
    /// writing the upsampled map out where the kernels allow ([`conv::conv2d_upsampled`]).
    ///
    /// # Shapes
    /// `x`: `[B, C_in, H, W]`, `skip`: `[B, C_in, 2H, 2W]`; returns `[B, C_out, 2H, 2W]`.
    pub fn forward_upsampled(
        &self,
        x: Tensor<4>,
        skip: Option<Tensor<4>>,
        activation: Activation,
    ) -> Tensor<4> {
        let bias = self.conv.bias.as_ref().map(|bias| bias.val());
        let weight = self.conv.weight.val();
        conv::conv2d_upsampled(x, skip, weight, bias, reflect_spec(activation))
    }
}

/// Pixels of reflection padding on each side before a [`ReflectConv3x3`] (its module's own
/// padding is `Valid`).
pub const REFLECT_PADDING: usize = 1;

/// A 3x3 stride-1 convolution with [`REFLECT_PADDING`] pixels of reflection padding and
/// `activation`.
fn reflect_spec(activation: Activation) -> ConvSpec {
    ConvSpec {
        stride: [1, 1],
        padding: [REFLECT_PADDING; 2],
        border: Border::Reflect,
        activation,
    }
}

/// One decoder level: conv + ELU, upsample, add skip, conv + ELU.
#[derive(Module, Debug)]
pub struct DecoderLevel {
    /// Conv applied before upsampling.
    pub conv_in: ReflectConv3x3,
    /// Conv applied after the skip is added.
    pub conv_out: ReflectConv3x3,
}

/// The shared decoder body; heads (depth, plane) sit on its full-resolution output.
#[derive(Module, Debug)]
pub struct UNetDecoder {
    /// Levels from H/32 → H/16 up to H/2 → H.
    pub levels: Vec<DecoderLevel>,
}

impl UNetDecoder {
    /// Sizes the five levels from the encoder's widths `[c0 (H/2), .., c4 (H/32)]`: level k
    /// (k = 4 .. 0) ends with `c_{k-1}` channels so the H/2^k skip can be added; level 0 ends
    /// with [`last_level_width`].
    pub fn new(encoder_channels: [usize; 5], device: &Device) -> Self {
        let mut levels = Vec::with_capacity(5);
        let mut in_ch = encoder_channels[4];
        for k in (0..5).rev() {
            let out_ch = if k > 0 {
                encoder_channels[k - 1]
            } else {
                last_level_width(encoder_channels)
            };
            levels.push(DecoderLevel {
                conv_in: ReflectConv3x3::new(in_ch, out_ch, device),
                conv_out: ReflectConv3x3::new(out_ch, out_ch, device),
            });
            in_ch = out_ch;
        }
        Self { levels }
    }

    /// Width of [`forward`](Self::forward)'s output.
    pub fn out_channels(&self) -> usize {
        self.levels
            .last()
            .map_or(0, |level| level.conv_out.conv.weight.dims()[0])
    }

    /// # Shapes
    /// `features`: the encoder's maps (H/2 .. H/32); returns `[B, out_channels, H, W]`.
    pub fn forward(&self, features: EncoderFeatures) -> Tensor<4> {
        let (mut x, skips) = decoder_inputs(features); // x: [B, c4, H/32, W/32]
        let mut skips = skips.into_iter();
        for level in &self.levels {
            x = level.conv_in.forward(x, DECODER_ELU); // [B, c_out, h, w]
            // Upsampled, the skip added (not concatenated), and convolved in one op.
            let skip = skips.next().flatten(); // [B, c_out, 2h, 2w]
            x = level.conv_out.forward_upsampled(x, skip, DECODER_ELU); // [B, c_out, 2h, 2w]
        }
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reflection_padding_keeps_the_size_and_reflects_the_border() {
        let device = Device::flex();
        let mut conv = ReflectConv3x3::new(1, 1, &device);
        // A kernel picking the top-left neighbour reads the reflected pixel at the corner.
        let mut k = [[[[0.0f32; 3]; 3]; 1]; 1];
        k[0][0][0][0] = 1.0;
        conv.conv.weight = burn::module::Param::from_tensor(Tensor::from_floats(k, &device));
        conv.conv.bias = None;
        let x = Tensor::<4>::from_floats([[[[1.0, 2.0], [3.0, 4.0]]]], &device);
        let y: Vec<f32> = conv
            .forward(x, Activation::Identity)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        // Reflected: row -1 is row 1, column -1 is column 1.
        assert_eq!(y, [4.0, 3.0, 2.0, 1.0]);
    }

    #[test]
    fn level_widths_come_from_the_encoder() {
        let device = Device::flex();
        let dec = UNetDecoder::new([64, 64, 128, 256, 512], &device);
        let widths: Vec<[usize; 2]> = dec
            .levels
            .iter()
            .map(|l| {
                let d = l.conv_in.conv.weight.dims();
                [d[1], d[0]]
            })
            .collect();
        assert_eq!(
            widths,
            [[512, 256], [256, 128], [128, 64], [64, 64], [64, 32]]
        );
        assert_eq!(dec.out_channels(), 32);
    }
}
