//! Normalise-and-concatenate on the channels in one pass: a network input built from images
//! (mapped to `(x − mean) / std`) and maps taken as they are (for example optical flow).

use burn::backend::TensorMetadata;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, Dispatch, DispatchDevice, Flex, backend_extension};
use burn::tensor::{DType, Tensor};
use burn_flex::FlexTensor;

use crate::flex_values::{f32_values, from_values};
use crate::zeros::filled_in_chunks;

/// `cat([(first − mean) / std, (second − mean) / std, raw], channels)`: two images
/// normalised and a map taken as it is. On Flex without autodiff one parallel pass writes the
/// stack (burn's normalisations and concatenation run one after the other on the calling
/// thread); elsewhere burn's `sub_scalar`, `div_scalar` and `cat`, with the same values bit
/// for bit.
///
/// # Shapes
/// `first`, `second`, `raw`: `[B, C_i, H, W]` with the same `B`, `H`, `W` (checked by the
/// caller), any channel counts; returns `[B, C_first + C_second + C_raw, H, W]`.
pub fn normalize_two_and_concat(
    first: Tensor<4>,
    second: Tensor<4>,
    raw: Tensor<4>,
    mean: f64,
    std: f64,
) -> Tensor<4> {
    let inputs = [&first, &second, &raw];
    let on_flex = matches!(
        first.device().inner().as_dispatch(),
        DispatchDevice::Flex(_)
    );
    let plain = inputs
        .iter()
        .all(|t| t.dtype() == DType::F32 && !t.device().is_autodiff());
    if on_flex && plain {
        let out = <Dispatch as StackBackend>::normalize_two_and_concat(
            first.into_dispatch(),
            second.into_dispatch(),
            raw.into_dispatch(),
            mean,
            std,
        );
        return Tensor::from_dispatch(out);
    }
    let normalize = |t: Tensor<4>| t.sub_scalar(mean).div_scalar(std);
    Tensor::cat(vec![normalize(first), normalize(second), raw], 1)
}

/// Backends that stack in one pass ([`normalize_two_and_concat`]). Flex only: the op has no
/// backward step (its inputs are data), and the caller takes burn's ops on autodiff devices.
#[backend_extension(Flex)]
pub trait StackBackend: Backend {
    /// `[normalise(first), normalise(second), raw]` on the channels.
    ///
    /// # Shapes
    /// Every input `[B, C_i, H, W]`; returns `[B, Σ C_i, H, W]`.
    fn normalize_two_and_concat(
        first: FloatTensor<Self>,
        second: FloatTensor<Self>,
        raw: FloatTensor<Self>,
        mean: f64,
        std: f64,
    ) -> FloatTensor<Self>;
}

impl StackBackend for Flex {
    fn normalize_two_and_concat(
        first: FlexTensor,
        second: FlexTensor,
        raw: FlexTensor,
        mean: f64,
        std: f64,
    ) -> FlexTensor {
        let [batch, _, h, w] = raw.shape().dims();
        let plane = h * w;
        let parts = [(&first, true), (&second, true), (&raw, false)];
        let channels = parts.map(|(t, _)| t.shape().dims::<4>()[1]);
        let total: usize = channels.iter().sum();
        let values = parts.map(|(t, _)| f32_values(t));
        // Output channel → (part, channel within the part).
        let sources: Vec<(usize, usize)> = channels
            .iter()
            .enumerate()
            .flat_map(|(part, &c)| (0..c).map(move |channel| (part, channel)))
            .collect();
        let out = filled_in_chunks(batch * total * plane, plane, |index, dst| {
            let (b, (part, channel)) = (index / total, sources[index % total]);
            let src = &values[part][(channels[part] * b + channel) * plane..][..plane];
            match parts[part].1 {
                true => normalize_plane(src, dst, mean as f32, std as f32),
                false => dst.copy_from_slice(src),
            }
        });
        from_values(out, [batch, total, h, w])
    }
}

simd_kernel! {
    /// `dst = (src − mean) / std`, the same two f32 operations as burn's `sub_scalar` and
    /// `div_scalar`.
    fn normalize_plane(src: &[f32], dst: &mut [f32], mean: f32, std: f32) {
        for (d, s) in dst.iter_mut().zip(src) {
            *d = (*s - mean) / std;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::values;
    use burn::tensor::{Device, Distribution};

    /// The one-pass stack equals burn's normalisations and concatenation bit for bit, for
    /// the egomotion input's layout (two RGB images and a 2-channel map) and another one.
    #[test]
    fn one_pass_stack_equals_burns_ops() {
        let device = Device::flex();
        let random = |c| Tensor::<4>::random([2, c, 5, 7], Distribution::Default, &device);
        let (mean, std) = (0.45, 0.22);
        for [a, b, c] in [[3, 3, 2], [1, 4, 3]] {
            let (first, second, raw) = (random(a), random(b), random(c));
            let ours =
                normalize_two_and_concat(first.clone(), second.clone(), raw.clone(), mean, std);
            let normalize = |t: Tensor<4>| t.sub_scalar(mean).div_scalar(std);
            let burns = Tensor::cat(vec![normalize(first), normalize(second), raw], 1);
            assert_eq!(ours.dims(), [2, a + b + c, 5, 7]);
            assert_eq!(values(ours), values(burns));
        }
    }
}
