//! Zero-filled output buffers, filled on the thread pool.
//!
//! Why: `vec![0.0; n]` zero-fills on the calling thread (glibc's `calloc` has to clear heap
//! memory it reuses), and with the kernels' outputs of up to 16 MB per feature map that
//! serial fill left the second core idle for ~5 % of an inference pass. Where a kernel writes
//! its output chunk by chunk, [`filled_in_chunks`] clears each chunk in the task that writes
//! it, while it is in cache, instead of in a pass over the whole buffer first (that pass
//! took about 5 % of the egomotion net's inference).

use std::mem::MaybeUninit;

use rayon::prelude::*;

/// Elements each task clears (256 KiB): large enough to amortise the task, small enough to
/// share a feature map between the threads.
const CHUNK: usize = 64 * 1024;

/// Whether work over `len` values is too little for the thread pool. A parallel call from a
/// thread outside the pool hands its job to a pool thread and sleeps until it is done: the
/// wake-ups cost tens of microseconds, more than the work on the egomotion net's last
/// feature maps (256 channels of 6x20 down to 2x5) takes on one thread.
pub(crate) fn is_small(len: usize) -> bool {
    len <= CHUNK
}

/// `len` zeros (`T::default()`, zero for the numeric types), cleared in parallel chunks.
pub(crate) fn zeros<T: Copy + Default + Send>(len: usize) -> Vec<T> {
    if is_small(len) {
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

/// `len` values written chunk by chunk on the thread pool: chunk `i` (`chunk` values, the last
/// one shorter) is zeroed and handed to `fill(i, chunk)` in the same task. Up to [`CHUNK`]
/// values in all stay on the calling thread ([`is_small`]).
pub(crate) fn filled_in_chunks<T: Copy + Default + Send>(
    len: usize,
    chunk: usize,
    fill: impl Fn(usize, &mut [T]) + Sync + Send,
) -> Vec<T> {
    let mut values = Vec::with_capacity(len);
    let fill_one = |(i, part): (usize, &mut [MaybeUninit<T>])| {
        part.fill(MaybeUninit::new(T::default()));
        // SAFETY: every element of `part` was initialised just above, and
        // `MaybeUninit<T>` has the layout of `T`.
        let part = unsafe { &mut *(std::ptr::from_mut(part) as *mut [T]) };
        fill(i, part);
    };
    let spare = &mut values.spare_capacity_mut()[..len];
    if is_small(len) {
        spare
            .chunks_mut(chunk.max(1))
            .enumerate()
            .for_each(fill_one);
    } else {
        spare
            .par_chunks_mut(chunk.max(1))
            .enumerate()
            .for_each(fill_one);
    }
    // SAFETY: the chunks cover the first `len` elements, all initialised above.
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

    #[test]
    fn every_chunk_is_zeroed_and_handed_over_once_with_its_index() {
        // The first five stay on the calling thread, the last two go to the pool.
        let pooled = [(3 * CHUNK + 5, 1000), (CHUNK + 1, CHUNK)];
        assert!(pooled.iter().all(|&(len, _)| !is_small(len)));
        for (len, chunk) in [(0, 4), (1, 4), (10, 4), (12, 4), (7, 0)]
            .into_iter()
            .chain(pooled)
        {
            let values: Vec<u32> = filled_in_chunks(len, chunk, |i, part| {
                assert!(part.iter().all(|&v| v == 0), "chunk {i} not zeroed");
                for v in part.iter_mut() {
                    *v = i as u32 + 1;
                }
            });
            let chunk = chunk.max(1);
            let expected: Vec<u32> = (0..len).map(|j| (j / chunk) as u32 + 1).collect();
            assert_eq!(values, expected, "len {len}, chunk {chunk}");
        }
    }
}
