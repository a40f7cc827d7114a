//! The ResNet18 encoder (He et al. 2016) in torchvision's layout: every parameter sits at the
//! path torchvision's `resnet18().state_dict()` gives it (`conv1`, `bn1`, `layer1.0.conv1`,
//! `layer2.0.downsample.0`, ...), BatchNorm `weight`/`bias` being burn's `gamma`/`beta`, so
//! ImageNet weights load one to one (`nets::imagenet`). The `fc` head is left out.

use burn::config::Config;
use burn::module::{Module, Param};
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, PaddingConfig2d};
use burn::tensor::{Device, Tensor};

use super::NetError;
use super::input::{check_shape, check_width_multiplier, normalize_image, scaled_width};
use monoscale_ops::activation::{Activation, activate};
use monoscale_ops::conv;
use monoscale_ops::norm;
use monoscale_ops::pool::{PoolSpec, max_pool2d};

/// Output widths of the stem and of `layer1..4` in torchvision's resnet18.
const RESNET18_WIDTHS: [usize; 5] = [64, 64, 128, 256, 512];
/// The encoder's total downsampling (stem stride 2, max pool 2, three strided layers).
pub const ENCODER_STRIDE: usize = 32;
/// The max pooling after the stem (torchvision's): 3x3 window, stride 2, padding 1.
pub const STEM_POOL: PoolSpec = PoolSpec {
    kernel: [3, 3],
    stride: [2, 2],
    padding: [1, 1],
};
/// Smallest input side: the decoder's reflection padding needs ≥ 2 pixels at H/32.
const MIN_INPUT_SIDE: usize = 2 * ENCODER_STRIDE;

/// Configuration of [`ResNet18Encoder`].
#[derive(Config, Debug)]
pub struct ResNet18EncoderConfig {
    /// Channel multiplier applied to every layer (1.0 is torchvision's resnet18; tests use less).
    #[config(default = 1.0)]
    pub width_multiplier: f64,
    /// Input image height in pixels (a multiple of 32, at least 64).
    #[config(default = 192)]
    pub image_height: usize,
    /// Input image width in pixels (a multiple of 32, at least 64).
    #[config(default = 640)]
    pub image_width: usize,
}

impl ResNet18EncoderConfig {
    /// The encoder's published widths: channels of the features at H/2, H/4, H/8, H/16, H/32.
    /// Decoders size themselves from these.
    pub fn channels(&self) -> [usize; 5] {
        RESNET18_WIDTHS.map(|c| scaled_width(c, self.width_multiplier))
    }

    /// Checks the multiplier and the input size.
    pub fn validate(&self) -> Result<(), NetError> {
        check_width_multiplier("encoder.width_multiplier", self.width_multiplier)?;
        for (field, side) in [
            ("encoder.image_height", self.image_height),
            ("encoder.image_width", self.image_width),
        ] {
            if side < MIN_INPUT_SIDE || side % ENCODER_STRIDE != 0 {
                return Err(NetError::BadConfig {
                    field,
                    value: side.to_string(),
                    expected: "a multiple of 32, at least 64",
                });
            }
        }
        Ok(())
    }

    /// Builds the encoder with freshly initialised weights (torchvision-like Kaiming init).
    pub fn init(&self, device: &Device) -> Result<ResNet18Encoder, NetError> {
        self.validate()?;
        let [stem, w1, w2, w3, w4] = self.channels();
        Ok(ResNet18Encoder {
            conv1: Conv2dConfig::new([3, stem], [7, 7])
                .with_stride([2, 2])
                .with_padding(PaddingConfig2d::Explicit(3, 3, 3, 3))
                .with_bias(false)
                .init(device),
            bn1: BatchNormConfig::new(stem).init(device),
            layer1: resnet_layer(stem, w1, 1, device),
            layer2: resnet_layer(w1, w2, 2, device),
            layer3: resnet_layer(w2, w3, 2, device),
            layer4: resnet_layer(w3, w4, 2, device),
            image_height: self.image_height,
            image_width: self.image_width,
        })
    }
}

/// Two basic blocks, the first one strided (torchvision's `_make_layer` for resnet18).
fn resnet_layer(in_ch: usize, out_ch: usize, stride: usize, device: &Device) -> Vec<BasicBlock> {
    vec![
        BasicBlock::new(in_ch, out_ch, stride, device),
        BasicBlock::new(out_ch, out_ch, 1, device),
    ]
}

/// A 3x3 convolution without bias (BatchNorm follows), padding 1.
fn conv3x3(in_ch: usize, out_ch: usize, stride: usize, device: &Device) -> Conv2d {
    Conv2dConfig::new([in_ch, out_ch], [3, 3])
        .with_stride([stride, stride])
        .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
        .with_bias(false)
        .init(device)
}

/// torchvision's `BasicBlock`: conv-bn-relu-conv-bn plus the (projected) input, then relu.
#[derive(Module, Debug)]
pub struct BasicBlock {
    /// First 3x3 convolution (carries the block's stride).
    pub conv1: Conv2d,
    /// BatchNorm after `conv1`.
    pub bn1: BatchNorm,
    /// Second 3x3 convolution.
    pub conv2: Conv2d,
    /// BatchNorm after `conv2`.
    pub bn2: BatchNorm,
    /// 1x1 strided projection + BatchNorm of the shortcut (torchvision's `downsample.0/.1`),
    /// present when the block changes resolution or width.
    pub downsample: Option<(Conv2d, BatchNorm)>,
}

impl BasicBlock {
    fn new(in_ch: usize, out_ch: usize, stride: usize, device: &Device) -> Self {
        let downsample = (stride != 1 || in_ch != out_ch).then(|| {
            (
                Conv2dConfig::new([in_ch, out_ch], [1, 1])
                    .with_stride([stride, stride])
                    .with_bias(false)
                    .init(device),
                BatchNormConfig::new(out_ch).init(device),
            )
        });
        Self {
            conv1: conv3x3(in_ch, out_ch, stride, device),
            bn1: BatchNormConfig::new(out_ch).init(device),
            conv2: conv3x3(out_ch, out_ch, 1, device),
            bn2: BatchNormConfig::new(out_ch).init(device),
            downsample,
        }
    }

    /// # Shapes
    /// `x`: `[B, C_in, H, W]`; returns `[B, C_out, H / stride, W / stride]`.
    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let shortcut = match &self.downsample {
            Some((conv, bn)) => conv_bn(conv, bn, x.clone(), None, Activation::Identity), // [B, C_out, H/s, W/s]
            None => x.clone(),
        };
        let y = conv_bn(&self.conv1, &self.bn1, x, None, Activation::Relu); // [B, C_out, H/s, W/s]
        conv_bn(&self.conv2, &self.bn2, y, Some(shortcut), Activation::Relu) // [B, C_out, H/s, W/s]
    }
}

/// ResNet18 feature extractor; `forward` returns the five feature maps the decoders use.
#[derive(Module, Debug)]
pub struct ResNet18Encoder {
    /// Stem: 7x7 stride-2 convolution, 3 → 64 channels.
    pub conv1: Conv2d,
    /// BatchNorm after the stem.
    pub bn1: BatchNorm,
    /// Two blocks at H/4, 64 channels.
    pub layer1: Vec<BasicBlock>,
    /// Two blocks at H/8, 128 channels.
    pub layer2: Vec<BasicBlock>,
    /// Two blocks at H/16, 256 channels.
    pub layer3: Vec<BasicBlock>,
    /// Two blocks at H/32, 512 channels.
    pub layer4: Vec<BasicBlock>,
    /// Configured input height (pixels).
    pub image_height: usize,
    /// Configured input width (pixels).
    pub image_width: usize,
}

/// The encoder's five feature maps, finest first: H/2, H/4, H/8, H/16, H/32.
pub type EncoderFeatures = [Tensor<4>; 5];

impl ResNet18Encoder {
    /// Runs the encoder on images in [0, 1] (normalised here, see `nets::input`).
    ///
    /// # Shapes
    /// `image`: `[B, 3, H, W]` with H, W as configured; returns
    /// `[[B, c0, H/2, W/2], [B, c1, H/4, W/4], [B, c2, H/8, W/8], [B, c3, H/16, W/16],
    /// [B, c4, H/32, W/32]]` with `c = config.channels()`.
    pub fn forward(&self, image: Tensor<4>) -> Result<EncoderFeatures, NetError> {
        check_shape("image", &image, 3, self.image_height, self.image_width)?;
        let x = normalize_image(image); // [B, 3, H, W]
        let f0 = conv_bn(&self.conv1, &self.bn1, x, None, Activation::Relu); // [B, c0, H/2, W/2]
        let x = max_pool2d(f0.clone(), STEM_POOL); // [B, c0, H/4, W/4]
        let f1 = run_layer(&self.layer1, x); // [B, c1, H/4, W/4]
        let f2 = run_layer(&self.layer2, f1.clone()); // [B, c2, H/8, W/8]
        let f3 = run_layer(&self.layer3, f2.clone()); // [B, c3, H/16, W/16]
        let f4 = run_layer(&self.layer4, f3.clone()); // [B, c4, H/32, W/32]
        Ok([f0, f1, f2, f3, f4])
    }

    /// The encoder with every BatchNorm normalising by each batch's statistics while it
    /// trains (`batch_statistics`, burn's default) or by its running statistics, as at test
    /// time (frozen statistics; γ and β still learn). Fine-tuning from a trained encoder
    /// with frozen statistics keeps the depth it trains on equal to the depth it predicts
    /// at test time (docs/architecture.md, "Stage 3 and BatchNorm").
    pub fn with_batch_statistics(mut self, batch_statistics: bool) -> Self {
        let flag = || Param::from_bool(batch_statistics);
        self.bn1.training = flag();
        for block in self
            .layer1
            .iter_mut()
            .chain(&mut self.layer2)
            .chain(&mut self.layer3)
            .chain(&mut self.layer4)
        {
            block.bn1.training = flag();
            block.bn2.training = flag();
            if let Some((_, bn)) = block.downsample.as_mut() {
                bn.training = flag();
            }
        }
        self
    }
}

/// `activation(bn(conv(x)) [+ residual])` (the residual is a block's shortcut). When the
/// BatchNorm uses its running statistics (no autodiff, or the layer frozen: burn's own rule in
/// `BatchNorm::forward`) it is an affine map per channel, scale γ/σ and bias β − μ·γ/σ with
/// σ = √(running_var + ε), applied by the convolution's epilogue with the residual and the
/// activation ([`conv::forward_affine`]): one kernel pass instead of four. Training with
/// batch statistics goes through `norm::batch_norm` (the activation fused when there is no
/// residual).
///
/// # Shapes
/// `x`: `[B, C_in, H, W]`, `residual`: the output's shape; returns `[B, C_out, H_out, W_out]`.
fn conv_bn(
    conv: &Conv2d,
    bn: &BatchNorm,
    x: Tensor<4>,
    residual: Option<Tensor<4>>,
    activation: Activation,
) -> Tensor<4> {
    let batch_statistics = x.device().is_autodiff() && bn.training.val().is_enabled();
    if batch_statistics {
        let y = conv::forward(conv, x, Activation::Identity);
        return match residual {
            None => norm::batch_norm(bn, y, activation),
            Some(residual) => activate(
                norm::batch_norm(bn, y, Activation::Identity) + residual,
                activation,
            ),
        };
    }
    let (scale, bias) = batch_norm_affine(bn);
    conv::forward_affine(conv, x, scale, bias, residual, activation)
}

/// A BatchNorm with its running statistics as the affine map per channel it is at inference:
/// `(scale, bias)` = `(γ/σ, β − μ·γ/σ)` with σ = √(running_var + ε). The inference path
/// applies it in the convolution's epilogue; the ONNX export folds it into the weights.
///
/// # Shapes
/// Returns two `[C]` tensors.
pub fn batch_norm_affine(bn: &BatchNorm) -> (Tensor<1>, Tensor<1>) {
    let scale = bn.gamma.val() / bn.running_var.value().add_scalar(bn.epsilon).sqrt(); // [C]
    let bias = bn.beta.val() - bn.running_mean.value() * scale.clone(); // [C]
    (scale, bias)
}

fn run_layer(blocks: &[BasicBlock], x: Tensor<4>) -> Tensor<4> {
    blocks.iter().fold(x, |x, block| block.forward(x))
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::module::RunningState;
    use burn::tensor::Distribution;
    use burn::tensor::activation::relu;

    /// The inference path (BatchNorm, shortcut and ReLU in the convolutions' epilogues) equals
    /// burn's conv → BatchNorm (running statistics) → ReLU → shortcut add → ReLU, with
    /// statistics, scale and shift far from the identity.
    #[test]
    fn batch_norm_in_the_epilogue_equals_conv_then_batch_norm() {
        let device = Device::flex();
        let mut block = BasicBlock::new(4, 6, 2, &device);
        let random = |n, lo, hi| Tensor::<1>::random([n], Distribution::Uniform(lo, hi), &device);
        for bn in [
            &mut block.bn1,
            &mut block.bn2,
            &mut block.downsample.as_mut().unwrap().1,
        ] {
            bn.running_mean = RunningState::new(random(6, -1.0, 1.0));
            bn.running_var = RunningState::new(random(6, 0.2, 3.0));
            bn.gamma = burn::module::Param::from_tensor(random(6, 0.5, 2.0));
            bn.beta = burn::module::Param::from_tensor(random(6, -1.0, 1.0));
        }
        // A convolution with a bias too (the folding adds γ/σ·b).
        block.conv1.bias = Some(burn::module::Param::from_tensor(random(6, -1.0, 1.0)));
        let x = Tensor::<4>::random([2, 4, 10, 12], Distribution::Default, &device);
        let ours = block.forward(x.clone());
        let (conv, bn) = block.downsample.as_ref().unwrap();
        let shortcut = bn.forward(conv.forward(x.clone()));
        let y = relu(block.bn1.forward(block.conv1.forward(x)));
        let reference = relu(block.bn2.forward(block.conv2.forward(y)) + shortcut);
        let (ours, reference): (Vec<f32>, Vec<f32>) = (
            ours.into_data().try_to_vec().unwrap(),
            reference.into_data().try_to_vec().unwrap(),
        );
        for (a, b) in ours.iter().zip(&reference) {
            assert!((a - b).abs() < 1e-4 * b.abs().max(1.0), "{a} vs {b}");
        }
    }

    /// With frozen statistics an encoder on an autodiff device computes what it computes at
    /// inference, leaves its running statistics alone and still gives γ a gradient; with
    /// batch statistics it normalises by the batch instead (a different output).
    #[test]
    fn frozen_batch_statistics_train_with_the_inference_normalisation() {
        let device = Device::flex();
        let train_device = device.clone().autodiff();
        let config = ResNet18EncoderConfig::new()
            .with_width_multiplier(0.125)
            .with_image_height(64)
            .with_image_width(64);
        let mut encoder = config.init(&train_device).unwrap();
        let random =
            |n, lo, hi| Tensor::<1>::random([n], Distribution::Uniform(lo, hi), &train_device);
        let c = encoder.bn1.gamma.dims()[0];
        encoder.bn1.running_mean = RunningState::new(random(c, -0.5, 0.5));
        encoder.bn1.running_var = RunningState::new(random(c, 0.5, 2.0));
        let image = Tensor::<4>::random([2, 3, 64, 64], Distribution::Default, &train_device);
        let last = |features: EncoderFeatures| features[4].clone();
        let inference = last(encoder.valid().forward(image.clone().inner()).unwrap());
        let running_mean = |e: &ResNet18Encoder| -> Vec<f32> {
            e.bn1.running_mean.value().into_data().try_to_vec().unwrap()
        };
        let running_before = running_mean(&encoder);

        let frozen = encoder.with_batch_statistics(false);
        let out = last(frozen.forward(image.clone()).unwrap());
        let grads = out.clone().sum().backward();
        let (a, b): (Vec<f32>, Vec<f32>) = (
            out.inner().into_data().try_to_vec().unwrap(),
            inference.into_data().try_to_vec().unwrap(),
        );
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() < 1e-4 * y.abs().max(1.0), "{x} vs {y}");
        }
        assert_eq!(running_before, running_mean(&frozen));
        assert!(frozen.bn1.gamma.grad(&grads).is_some());

        let batch = frozen.with_batch_statistics(true);
        let out: Vec<f32> = last(batch.forward(image).unwrap())
            .inner()
            .into_data()
            .try_to_vec()
            .unwrap();
        let largest = out
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0f32, f32::max);
        assert!(
            largest > 1e-3,
            "batch statistics changed nothing ({largest})"
        );
    }

    #[test]
    fn config_rejects_sizes_the_decoder_cannot_pad() {
        for (h, w) in [(32, 64), (64, 100), (0, 64)] {
            let cfg = ResNet18EncoderConfig::new()
                .with_image_height(h)
                .with_image_width(w);
            let err = cfg.validate().unwrap_err().to_string();
            assert!(err.contains("multiple of 32"), "{err}");
        }
        assert!(ResNet18EncoderConfig::new().validate().is_ok());
    }

    #[test]
    fn widths_follow_the_multiplier() {
        let cfg = ResNet18EncoderConfig::new().with_width_multiplier(0.125);
        assert_eq!(cfg.channels(), [8, 8, 16, 32, 64]);
        assert_eq!(
            ResNet18EncoderConfig::new().channels(),
            [64, 64, 128, 256, 512]
        );
    }
}
