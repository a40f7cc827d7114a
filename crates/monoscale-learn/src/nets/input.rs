//! The one place where images are normalised for the networks (docs/architecture.md,
//! "Units and frames": images are f32 in [0, 1]; `(x - 0.45) / 0.22` happens at the net input
//! only), the egomotion net's stacked input, and the shape check every net runs on its inputs.

use burn::tensor::Tensor;
use monoscale_ops::stack::normalize_two_and_concat;

use super::NetError;

/// Mean subtracted from every image channel at the network input.
pub const IMAGE_MEAN: f64 = 0.45;
/// Standard deviation the centred image is divided by at the network input.
pub const IMAGE_STD: f64 = 0.22;

/// Maps an image in [0, 1] to the network's input range: `(x - 0.45) / 0.22`.
///
/// # Shapes
/// `image`: `[B, C, H, W]`; returns the same shape.
pub fn normalize_image(image: Tensor<4>) -> Tensor<4> {
    image.sub_scalar(IMAGE_MEAN).div_scalar(IMAGE_STD)
}

/// The egomotion net's input: the normalised target and source images and the flow between
/// them, stacked on the channels (one parallel pass on Flex, `monoscale_ops::stack`).
///
/// # Shapes
/// `target`, `source`: `[B, 3, H, W]`, `flow`: `[B, 2, H, W]` (checked by the caller);
/// returns `[B, 8, H, W]`.
pub fn stack_egomotion_input(target: Tensor<4>, source: Tensor<4>, flow: Tensor<4>) -> Tensor<4> {
    normalize_two_and_concat(target, source, flow, IMAGE_MEAN, IMAGE_STD)
}

/// Checks that `tensor` is `[B, channels, height, width]` for some batch size B ≥ 1.
pub fn check_shape(
    input: &'static str,
    tensor: &Tensor<4>,
    channels: usize,
    height: usize,
    width: usize,
) -> Result<(), NetError> {
    let found = tensor.dims();
    let expected = [found[0].max(1), channels, height, width];
    if found == expected {
        Ok(())
    } else {
        Err(NetError::BadInputShape {
            input,
            expected,
            found,
        })
    }
}

/// Scales a reference channel count by a width multiplier, keeping at least one channel.
pub fn scaled_width(channels: usize, width_multiplier: f64) -> usize {
    ((channels as f64 * width_multiplier).round() as usize).max(1)
}

/// Checks a width multiplier: finite and positive.
pub fn check_width_multiplier(field: &'static str, value: f64) -> Result<(), NetError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(NetError::BadConfig {
            field,
            value: value.to_string(),
            expected: "a finite number > 0",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Device;

    /// The one-pass stack equals burn's normalisations and concatenation bit for bit.
    #[test]
    fn stacked_egomotion_input_equals_burns_ops() {
        let device = Device::flex();
        let random =
            |c| Tensor::<4>::random([2, c, 5, 7], burn::tensor::Distribution::Default, &device);
        let (target, source, flow) = (random(3), random(3), random(2));
        let ours = stack_egomotion_input(target.clone(), source.clone(), flow.clone());
        let burns = Tensor::cat(
            vec![normalize_image(target), normalize_image(source), flow],
            1,
        );
        assert_eq!(ours.dims(), [2, 8, 5, 7]);
        let values = |t: Tensor<4>| t.into_data().try_to_vec::<f32>().unwrap();
        assert_eq!(values(ours), values(burns));
    }

    #[test]
    fn normalisation_maps_mean_to_zero_and_one_to_its_z_score() {
        let device = Device::flex();
        let image = Tensor::<4>::from_floats([[[[0.45, 1.0]]]], &device);
        let out: Vec<f32> = normalize_image(image)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        assert!(out[0].abs() < 1e-6);
        assert!((out[1] - 0.55 / 0.22).abs() < 1e-5);
    }

    #[test]
    fn shape_check_names_the_input_and_both_shapes() {
        let device = Device::flex();
        let t = Tensor::<4>::zeros([2, 3, 8, 16], &device);
        assert!(check_shape("image", &t, 3, 8, 16).is_ok());
        let err = check_shape("image", &t, 3, 8, 32).unwrap_err().to_string();
        assert!(
            err.contains("image") && err.contains("[2, 3, 8, 32]") && err.contains("[2, 3, 8, 16]")
        );
    }

    #[test]
    fn widths_scale_and_never_reach_zero() {
        assert_eq!(scaled_width(64, 1.0), 64);
        assert_eq!(scaled_width(64, 0.125), 8);
        assert_eq!(scaled_width(16, 0.01), 1);
        assert!(check_width_multiplier("w", 0.0).is_err());
        assert!(check_width_multiplier("w", f64::NAN).is_err());
    }
}
