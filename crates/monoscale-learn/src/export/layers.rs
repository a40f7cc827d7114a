//! The nets' layers as standard ONNX operators: convolutions with their weights (BatchNorm
//! folded in, or weight-standardised, at export), the activations the fused kernels apply,
//! the input normalisation, reflection padding, nearest 2x upsampling, max pooling and group
//! normalisation.

use burn::nn::conv::Conv2d;
use burn::nn::{BatchNorm, GroupNorm, PaddingConfig2d};
use burn::tensor::Tensor;
use monoscale_ops::activation::Activation;
use monoscale_ops::pool::PoolSpec;

use super::ExportError;
use super::graph::{Graph, float, int, ints, string};
use crate::nets::{IMAGE_MEAN, IMAGE_STD, REFLECT_PADDING, ReflectConv3x3, batch_norm_affine};

/// A tensor's values as `f32`, or an error naming the layer.
fn values<const D: usize>(layer: &str, tensor: Tensor<D>) -> Result<Vec<f32>, ExportError> {
    tensor
        .into_data()
        .try_into_vec::<f32>()
        .map_err(|e| ExportError::Layer {
            layer: layer.into(),
            message: format!("weights are not f32 values ({e:?})"),
        })
}

/// A convolution as the graph applies it: its values and its geometry.
pub struct ConvLayer {
    weight: Vec<f32>,
    dims: [usize; 4],
    bias: Option<Vec<f32>>,
    stride: [usize; 2],
    /// `[top, left, bottom, right]`, ONNX's `[x1_begin, x2_begin, x1_end, x2_end]`.
    pads: [usize; 4],
    dilation: [usize; 2],
    groups: usize,
}

impl ConvLayer {
    /// The module `conv` (named `layer` in errors) as it is.
    pub fn of(layer: &str, conv: &Conv2d) -> Result<Self, ExportError> {
        let bias = conv.bias.as_ref().map(|b| b.val());
        Self::with_values(layer, conv, conv.weight.val(), bias)
    }

    /// `conv` followed by `bn` with its running statistics, as one convolution: weights
    /// scaled by γ/σ per output channel and the bias `b·γ/σ + β − μ·γ/σ`
    /// ([`batch_norm_affine`], the map the inference kernels apply in their epilogue).
    pub fn folded(layer: &str, conv: &Conv2d, bn: &BatchNorm) -> Result<Self, ExportError> {
        let (scale, shift) = batch_norm_affine(bn); // [C_out]
        let c_out = scale.dims()[0];
        let weight = conv.weight.val() * scale.clone().reshape([c_out, 1, 1, 1]);
        let bias = match &conv.bias {
            Some(own) => own.val() * scale + shift,
            None => shift,
        };
        Self::with_values(layer, conv, weight, Some(bias))
    }

    /// The geometry of `conv` with the given weight (`[O, I, kh, kw]`) and bias (`[O]`).
    pub fn with_values(
        layer: &str,
        conv: &Conv2d,
        weight: Tensor<4>,
        bias: Option<Tensor<1>>,
    ) -> Result<Self, ExportError> {
        let pads = match conv.padding {
            PaddingConfig2d::Valid => [0; 4],
            PaddingConfig2d::Explicit(top, left, bottom, right) => [top, left, bottom, right],
            PaddingConfig2d::Same => {
                return Err(ExportError::Layer {
                    layer: layer.into(),
                    message: "`Same` padding is not exported (the nets use explicit padding)"
                        .into(),
                });
            }
        };
        let dims = weight.dims();
        Ok(Self {
            weight: values(layer, weight)?,
            dims,
            bias: bias.map(|b| values(layer, b)).transpose()?,
            stride: conv.stride,
            pads,
            dilation: conv.dilation,
            groups: conv.groups,
        })
    }

    /// Appends the convolution of `x`; returns its output.
    pub fn apply(&self, g: &mut Graph, x: &str) -> String {
        let weight = g.weight("weight", &self.dims, &self.weight);
        let bias = self.bias.as_ref().map(|b| g.weight("bias", &[b.len()], b));
        let mut inputs = vec![x, weight.as_str()];
        if let Some(bias) = &bias {
            inputs.push(bias);
        }
        let attributes = vec![
            ints("kernel_shape", &self.dims[2..]),
            ints("strides", &self.stride),
            ints("pads", &self.pads),
            ints("dilations", &self.dilation),
            int("group", self.groups as i64),
        ];
        g.node("Conv", &inputs, attributes)
    }
}

/// `activation(x)` with the ONNX operator of the same formula.
pub fn activate(g: &mut Graph, x: &str, activation: Activation) -> String {
    match activation {
        Activation::Identity => x.to_string(),
        Activation::Relu => g.node("Relu", &[x], vec![]),
        Activation::Elu { alpha } => g.node("Elu", &[x], vec![float("alpha", alpha)]),
        Activation::Sigmoid => g.node("Sigmoid", &[x], vec![]),
    }
}

/// `(x - IMAGE_MEAN) / IMAGE_STD`: the nets' input normalisation (`nets::normalize_image`).
pub fn normalize_image(g: &mut Graph, image: &str) -> String {
    let mean = g.scalar("image_mean", IMAGE_MEAN as f32);
    let std = g.scalar("image_std", IMAGE_STD as f32);
    let centred = g.node("Sub", &[image, &mean], vec![]);
    g.node("Div", &[&centred, &std], vec![])
}

/// `activation(conv(reflect_pad(x)))`: a [`ReflectConv3x3`] (`layer` names it in errors).
pub fn reflect_conv(
    g: &mut Graph,
    layer: &str,
    conv: &ReflectConv3x3,
    x: &str,
    activation: Activation,
) -> Result<String, ExportError> {
    let p = REFLECT_PADDING as i64;
    let pads = g.int64s("pads", &[0, 0, p, p, 0, 0, p, p]); // [N, C, H, W] begins, then ends
    let padded = g.node("Pad", &[x, &pads], vec![string("mode", "reflect")]);
    let y = ConvLayer::of(layer, &conv.conv)?.apply(g, &padded);
    Ok(activate(g, &y, activation))
}

/// Nearest-neighbour 2x upsampling: every pixel repeated into a 2x2 block
/// (`out[i] = in[floor(i / 2)]`).
pub fn upsample_nearest_x2(g: &mut Graph, x: &str) -> String {
    let scales = g.weight("scales", &[4], &[1.0, 1.0, 2.0, 2.0]);
    let attributes = vec![
        string("mode", "nearest"),
        string("coordinate_transformation_mode", "asymmetric"),
        string("nearest_mode", "floor"),
    ];
    g.node("Resize", &[x, "", &scales], attributes)
}

/// Max pooling as `spec` says (padding never wins, as in burn).
pub fn max_pool(g: &mut Graph, x: &str, spec: PoolSpec) -> String {
    let [ph, pw] = spec.padding;
    let attributes = vec![
        ints("kernel_shape", &spec.kernel),
        ints("strides", &spec.stride),
        ints("pads", &[ph, pw, ph, pw]),
    ];
    g.node("MaxPool", &[x], attributes)
}

/// Group normalisation with its per-channel affine: the `[N, C, H, W]` map viewed as
/// `[N, G, C/G·H·W]`, each row normalised by its mean and biased variance
/// (`InstanceNormalization` with unit scale and zero bias), viewed back, then `γ_c·x + β_c`.
pub fn group_norm(
    g: &mut Graph,
    layer: &str,
    x: &str,
    norm: &GroupNorm,
) -> Result<String, ExportError> {
    let groups = norm.num_groups;
    let channels = norm.num_channels;
    if groups == 0 || !channels.is_multiple_of(groups) {
        return Err(ExportError::Layer {
            layer: layer.into(),
            message: format!("{channels} channels in {groups} groups"),
        });
    }
    let shape = g.node("Shape", &[x], vec![]);
    let grouped_shape = g.int64s("grouped_shape", &[0, groups as i64, -1]);
    let grouped = g.node("Reshape", &[x, &grouped_shape], vec![]);
    let ones = g.weight("ones", &[groups], &vec![1.0; groups]);
    let zeros = g.weight("zeros", &[groups], &vec![0.0; groups]);
    let normalized = g.node(
        "InstanceNormalization",
        &[&grouped, &ones, &zeros],
        vec![float("epsilon", norm.epsilon as f32)],
    );
    let y = g.node("Reshape", &[&normalized, &shape], vec![]);
    let (Some(gamma), Some(beta)) = (&norm.gamma, &norm.beta) else {
        return Ok(y);
    };
    let gamma = g.weight("gamma", &[channels, 1, 1], &values(layer, gamma.val())?);
    let beta = g.weight("beta", &[channels, 1, 1], &values(layer, beta.val())?);
    let scaled = g.node("Mul", &[&y, &gamma], vec![]);
    Ok(g.node("Add", &[&scaled, &beta], vec![]))
}
