//! Helpers the kernels' tests share when they compare the crate's ops with burn's.

use burn::tensor::Tensor;

/// The tensor's `f32` values in row-major order.
pub(crate) fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap()
}

/// Asserts `ours` equals `burns` value by value within 1e-4 relative (absolute below 1),
/// naming `what` and the first index that differs.
pub(crate) fn assert_close(ours: &[f32], burns: &[f32], what: &str) {
    assert_eq!(ours.len(), burns.len(), "{what}");
    for (i, (a, b)) in ours.iter().zip(burns).enumerate() {
        assert!(
            (a - b).abs() <= 1e-4 * b.abs().max(1.0),
            "{what}[{i}]: {a} vs {b}"
        );
    }
}
