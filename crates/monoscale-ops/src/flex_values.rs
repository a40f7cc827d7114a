//! The `f32` values of Flex tensors for the crate's own CPU kernels (`conv`, `pool`, `norm`,
//! `upsample`, `box_mean`, `optim`), and Flex tensors built from the kernels' outputs.

use burn::tensor::TensorData;
use burn_flex::FlexTensor;

/// The tensor's values in row-major order (borrowed from the storage when contiguous).
pub(crate) fn f32_values(tensor: &FlexTensor) -> std::borrow::Cow<'_, [f32]> {
    match tensor.as_slice::<f32>() {
        Some(values) => std::borrow::Cow::Borrowed(values),
        None => std::borrow::Cow::Owned(
            tensor
                .to_contiguous()
                .as_slice::<f32>()
                .expect("a contiguous f32 tensor")
                .to_vec(),
        ),
    }
}

/// A Flex tensor of shape `shape` holding `values` in row-major order.
pub(crate) fn from_values<const D: usize>(values: Vec<f32>, shape: [usize; D]) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(values, shape))
}

/// `tensor` with its values contiguous from the start of its storage (itself when they
/// already are), for kernels that write into its storage.
pub(crate) fn contiguous(tensor: FlexTensor) -> FlexTensor {
    let layout = tensor.layout();
    if layout.is_contiguous() && layout.start_offset() == 0 {
        tensor
    } else {
        tensor.to_contiguous()
    }
}
