//! Zero-filled output buffers, filled on the thread pool.
//!
//! Why: `vec![0.0; n]` zero-fills on the calling thread (glibc's `calloc` has to clear heap
//! memory it reuses), and with the kernels' outputs of up to 16 MB per feature map that
//! serial fill left the second core idle for ~5 % of an inference pass.

use std::mem::MaybeUninit;

use rayon::prelude::*;

/// Elements each task clears (256 KiB): large enough to amortise the task, small enough to
/// share a feature map between the threads.
const CHUNK: usize = 64 * 1024;

/// `len` zeros (`T::default()`, zero for the numeric types), cleared in parallel chunks.
pub(crate) fn zeros<T: Copy + Default + Send>(len: usize) -> Vec<T> {
    if len <= CHUNK {
        return vec![T::default(); len];
    }
    let mut values = Vec::with_capacity(len);
    values.spare_capacity_mut()[..len]
        .par_chunks_mut(CHUNK)
        .for_each(|chunk| chunk.fill(MaybeUninit::new(T::default())));
    // SAFETY: the first `len` elements were all written just above.
    unsafe { values.set_len(len) };
    values
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_element_is_zero_at_every_size() {
        for len in [0, 1, CHUNK - 1, CHUNK, CHUNK + 1, 5 * CHUNK + 3] {
            let values: Vec<f32> = zeros(len);
            assert_eq!(values.len(), len);
            assert!(values.iter().all(|v| v.to_bits() == 0), "len {len}");
            let indices: Vec<u32> = zeros(len);
            assert!(indices.iter().all(|&i| i == 0), "len {len}");
        }
    }
}
