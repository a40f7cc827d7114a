//! The egomotion net (docs/architecture.md, "Networks"): target RGB, source RGB and the
//! optical flow between them (8 channels) through 7 blocks of weight-standardised conv +
//! GroupNorm + ReLU (stride 2), a 1x1 conv to 6, the spatial mean and a scale per half
//! (translation, rotation). Called
//! with (target, source) it returns `[v, w]` of `T_source_target` (translation first; through
//! the SE(3) exponential, docs/architecture.md "Units and frames").

use burn::config::Config;
use burn::module::Module;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{GroupNorm, GroupNormConfig, PaddingConfig2d};
use burn::tensor::{Device, Tensor};

use super::NetError;
use super::input::{check_shape, check_width_multiplier, scaled_width, stack_egomotion_input};
use monoscale_ops::activation::Activation;
use monoscale_ops::conv;
use monoscale_ops::norm;

/// Kernel sizes of the 7 blocks.
const KERNELS: [usize; 7] = [7, 5, 3, 3, 3, 3, 3];
/// Output widths of the 7 blocks at width multiplier 1.
const WIDTHS: [usize; 7] = [16, 32, 64, 128, 256, 256, 256];
/// Input channels: target RGB, source RGB, flow (u, v).
pub const EGOMOTION_IN_CHANNELS: usize = 8;
/// Size of the pose vector `[v_x, v_y, v_z, w_x, w_y, w_z]`.
pub const POSE_DIM: usize = 6;
/// Added to the weight variance before the square root: a constant filter stays finite.
const WS_EPSILON: f64 = 1e-5;

/// Configuration of [`EgomotionNet`].
#[derive(Config, Debug)]
pub struct EgomotionNetConfig {
    /// Channel multiplier on every block (1.0 is the paper's 16 .. 256).
    #[config(default = 1.0)]
    pub width_multiplier: f64,
    /// GroupNorm group count; block widths are rounded up to a multiple of it.
    #[config(default = 16)]
    pub group_count: usize,
    /// Scale on the translation half `v` of the averaged 6-vector, metres per unit of net
    /// output. The reference scales all six outputs by 0.01 in its 30 m depth unit, i.e. 0.3 m
    /// of translation per unit; in metres 0.01 gives starting motions about 50 times too small
    /// to learn from (docs/architecture.md, "Networks"), so the default is the reference's
    /// factor restated in metres.
    #[config(default = 0.3)]
    pub translation_scale: f64,
    /// Scale on the rotation half `w` (radians per unit of net output; unit-free, so the
    /// reference's 0.01 carries over unchanged).
    #[config(default = 0.01)]
    pub rotation_scale: f64,
    /// Input image height in pixels.
    #[config(default = 192)]
    pub image_height: usize,
    /// Input image width in pixels.
    #[config(default = 640)]
    pub image_width: usize,
}

impl EgomotionNetConfig {
    /// Block output widths after the multiplier and the rounding to `group_count`.
    pub fn channels(&self) -> [usize; 7] {
        let groups = self.group_count.max(1);
        WIDTHS.map(|c| scaled_width(c, self.width_multiplier).div_ceil(groups) * groups)
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), NetError> {
        check_width_multiplier("egomotion.width_multiplier", self.width_multiplier)?;
        let bad = |field, value: String, expected| {
            Err(NetError::BadConfig {
                field,
                value,
                expected,
            })
        };
        if self.group_count == 0 {
            return bad("egomotion.group_count", "0".into(), "at least 1");
        }
        for (field, scale) in [
            ("egomotion.translation_scale", self.translation_scale),
            ("egomotion.rotation_scale", self.rotation_scale),
        ] {
            if !(scale.is_finite() && scale > 0.0) {
                return bad(field, scale.to_string(), "a finite number > 0");
            }
        }
        for (field, side) in [
            ("egomotion.image_height", self.image_height),
            ("egomotion.image_width", self.image_width),
        ] {
            if side == 0 {
                return bad(field, "0".into(), "at least 1 pixel");
            }
        }
        Ok(())
    }

    /// Builds the net with fresh weights.
    pub fn init(&self, device: &Device) -> Result<EgomotionNet, NetError> {
        self.validate()?;
        let mut in_ch = EGOMOTION_IN_CHANNELS;
        let blocks = KERNELS
            .iter()
            .zip(self.channels())
            .map(|(&k, out_ch)| {
                let block = WsConvBlock {
                    conv: Conv2dConfig::new([in_ch, out_ch], [k, k])
                        .with_stride([2, 2])
                        .with_padding(PaddingConfig2d::Explicit(k / 2, k / 2, k / 2, k / 2))
                        .with_bias(false)
                        .init(device),
                    norm: GroupNormConfig::new(self.group_count, out_ch).init(device),
                };
                in_ch = out_ch;
                block
            })
            .collect();
        Ok(EgomotionNet {
            blocks,
            pose: Conv2dConfig::new([in_ch, POSE_DIM], [1, 1]).init(device),
            translation_scale: self.translation_scale,
            rotation_scale: self.rotation_scale,
            image_height: self.image_height,
            image_width: self.image_width,
        })
    }
}

/// Weight-standardised conv (Qiao et al. 2019: each filter centred and scaled to unit
/// variance before use) + GroupNorm + ReLU.
#[derive(Module, Debug)]
pub struct WsConvBlock {
    /// The convolution whose raw weights are standardised at every forward (no bias).
    pub conv: Conv2d,
    /// GroupNorm after the convolution.
    pub norm: GroupNorm,
}

impl WsConvBlock {
    /// The weights the convolution applies: its raw weights with each filter standardised
    /// (the forward pass computes them on every call; the ONNX export stores them).
    ///
    /// # Shapes
    /// Returns `[O, I, k, k]`.
    pub fn standardized_weight(&self) -> Tensor<4> {
        standardize_weight(self.conv.weight.val())
    }

    /// With `weight` the block's standardised filters computed before (inference), else
    /// standardising them now (training, where the weights change every step).
    ///
    /// # Shapes
    /// `x`: `[B, C_in, H, W]`; returns `[B, C_out, ceil(H/2), ceil(W/2)]`.
    fn forward(&self, x: Tensor<4>, weight: Option<Tensor<4>>) -> Tensor<4> {
        let weight = weight.unwrap_or_else(|| self.standardized_weight()); // [O, I, k, k]
        let y = conv::forward_with(&self.conv, x, weight, None, Activation::Identity); // [B, O, H/2, W/2]
        norm::group_norm(&self.norm, y, Activation::Relu)
    }
}

/// Centres each output filter and divides it by its standard deviation.
///
/// # Shapes
/// `weight`: `[O, I, kh, kw]`; returns the same shape.
fn standardize_weight(weight: Tensor<4>) -> Tensor<4> {
    norm::standardize_filters(weight, WS_EPSILON)
}

/// The egomotion net: (target, source, flow) → pose 6-vector of `T_source_target`.
#[derive(Module, Debug)]
pub struct EgomotionNet {
    /// The 7 strided blocks.
    pub blocks: Vec<WsConvBlock>,
    /// 1x1 conv to the 6 pose channels.
    pub pose: Conv2d,
    /// Scale on the translation half of the averaged output (metres per unit).
    pub translation_scale: f64,
    /// Scale on the rotation half of the averaged output (radians per unit).
    pub rotation_scale: f64,
    /// Configured input height (pixels).
    pub image_height: usize,
    /// Configured input width (pixels).
    pub image_width: usize,
}

/// Every block's standardised filters, computed once for a net that only infers: its weights
/// do not change between calls, so standardising them at each call (what training must do)
/// is wasted work there. Take them again after the weights change.
#[derive(Debug, Clone)]
pub struct StandardizedWeights(Vec<Tensor<4>>);

impl EgomotionNet {
    /// The standardised filters of every block, for [`EgomotionNet::forward_with`].
    pub fn standardized_weights(&self) -> StandardizedWeights {
        StandardizedWeights(
            self.blocks
                .iter()
                .map(WsConvBlock::standardized_weight)
                .collect(),
        )
    }

    /// Predicts `[v_x, v_y, v_z, w_x, w_y, w_z]` of `T_source_target`. Images are in [0, 1]
    /// (normalised here); the flow (u, v) from target to source is in pixels and enters as is.
    ///
    /// # Shapes
    /// `target`, `source`: `[B, 3, H, W]`; `flow`: `[B, 2, H, W]`; returns `[B, 6]`.
    pub fn forward(
        &self,
        target: Tensor<4>,
        source: Tensor<4>,
        flow: Tensor<4>,
    ) -> Result<Tensor<2>, NetError> {
        self.forward_with(None, target, source, flow)
    }

    /// [`EgomotionNet::forward`] with the blocks' standardised filters taken from `weights`
    /// (computed by [`EgomotionNet::standardized_weights`] for these weights) instead of
    /// standardised anew.
    pub fn forward_with(
        &self,
        weights: Option<&StandardizedWeights>,
        target: Tensor<4>,
        source: Tensor<4>,
        flow: Tensor<4>,
    ) -> Result<Tensor<2>, NetError> {
        if let Some(w) = weights
            && w.0.len() != self.blocks.len()
        {
            return Err(NetError::BadConfig {
                field: "standardized weights",
                value: format!("{} for {} blocks", w.0.len(), self.blocks.len()),
                expected: "one per block, from this net's standardized_weights",
            });
        }
        let (h, w) = (self.image_height, self.image_width);
        check_shape("target", &target, 3, h, w)?;
        check_shape("source", &source, 3, h, w)?;
        check_shape("flow", &flow, 2, h, w)?;
        let batch = target.dims()[0];
        for (input, t) in [("source", &source), ("flow", &flow)] {
            if t.dims()[0] != batch {
                let [_, c, _, _] = t.dims();
                return Err(NetError::BadInputShape {
                    input,
                    expected: [batch, c, h, w],
                    found: t.dims(),
                });
            }
        }
        let x = stack_egomotion_input(target, source, flow); // [B, 8, H, W]
        let x = self.blocks.iter().enumerate().fold(x, |x, (i, block)| {
            block.forward(x, weights.map(|w| w.0[i].clone()))
        }); // [B, C, H/128, W/128]
        let x = conv::forward(&self.pose, x, Activation::Identity); // [B, 6, h, w]
        let pose = x.mean_dim(3).mean_dim(2).reshape([batch, POSE_DIM]); // [B, 6]
        let translation = pose
            .clone()
            .narrow(1, 0, 3)
            .mul_scalar(self.translation_scale);
        let rotation = pose.narrow(1, 3, 3).mul_scalar(self.rotation_scale);
        Ok(Tensor::cat(vec![translation, rotation], 1)) // [B, 6]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standardised_filters_have_zero_mean_and_unit_variance() {
        let device = Device::flex();
        let w = Tensor::<4>::from_floats(
            [[[[1.0, 2.0], [3.0, 10.0]]], [[[-4.0, 0.0], [0.5, 0.5]]]],
            &device,
        );
        let s = standardize_weight(w).reshape([2, 4]);
        let mean: Vec<f32> = s
            .clone()
            .mean_dim(1)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let var: Vec<f32> = s
            .square()
            .mean_dim(1)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        for (m, v) in mean.iter().zip(&var) {
            assert!(m.abs() < 1e-5, "{m}");
            assert!((v - 1.0).abs() < 1e-3, "{v}");
        }
    }

    use burn::tensor::Distribution;

    #[test]
    fn weights_standardised_once_give_the_same_pose() {
        let device = Device::flex();
        let net = EgomotionNetConfig::new()
            .with_width_multiplier(0.25)
            .with_image_height(64)
            .with_image_width(64)
            .init(&device)
            .unwrap();
        let image =
            || Tensor::<4>::random([2, 3, 64, 64], Distribution::Uniform(0.0, 1.0), &device);
        let (t, s) = (image(), image());
        let flow = Tensor::<4>::random([2, 2, 64, 64], Distribution::Normal(0.0, 2.0), &device);
        let fresh = net.forward(t.clone(), s.clone(), flow.clone()).unwrap();
        let weights = net.standardized_weights();
        let cached = net.forward_with(Some(&weights), t, s, flow).unwrap();
        let diff: f32 = (fresh - cached).abs().max().into_scalar();
        assert!(diff == 0.0, "{diff}");
    }

    #[test]
    fn widths_round_up_to_the_group_count() {
        let cfg = EgomotionNetConfig::new().with_width_multiplier(0.25);
        assert_eq!(cfg.channels(), [16, 16, 16, 32, 64, 64, 64]);
        assert_eq!(
            EgomotionNetConfig::new().channels(),
            [16, 32, 64, 128, 256, 256, 256]
        );
        assert!(
            EgomotionNetConfig::new()
                .with_group_count(0)
                .validate()
                .is_err()
        );
    }
}
