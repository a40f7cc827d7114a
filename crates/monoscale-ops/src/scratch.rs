//! Scratch buffers that each thread keeps from one kernel call to the next.
//!
//! Why: the kernels' bands used fresh `Vec`s on every call, so every layer zero-filled the
//! megabytes of transform and im2col space it was about to overwrite. A buffer taken here
//! comes back with its old contents and only grows (zero-filled) past its previous length.

use std::cell::RefCell;

/// Buffers a thread keeps; the kernels hold at most three at once per thread.
const MAX_KEPT: usize = 8;

thread_local! {
    static KEPT: RefCell<Vec<Vec<f32>>> = const { RefCell::new(Vec::new()) };
}

/// A scratch buffer of this thread, handed back to it when dropped.
#[derive(Debug, Default)]
pub(crate) struct Scratch(Vec<f32>);

impl Scratch {
    /// One of this thread's kept buffers (an empty one when it has none).
    pub(crate) fn take() -> Self {
        let kept = KEPT.try_with(|kept| kept.borrow_mut().pop()).ok().flatten();
        Self(kept.unwrap_or_default())
    }

    /// The first `len` values, grown with zeros when the buffer is shorter; the contents are
    /// whatever the last user left, so callers overwrite what they read.
    pub(crate) fn slice(&mut self, len: usize) -> &mut [f32] {
        if self.0.len() < len {
            self.0.resize(len, 0.0);
        }
        &mut self.0[..len]
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let buffer = std::mem::take(&mut self.0);
        // At thread exit the list may already be gone; the buffer is then just freed.
        let _ = KEPT.try_with(|kept| {
            let mut kept = kept.borrow_mut();
            if kept.len() < MAX_KEPT {
                kept.push(buffer);
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dropped_buffer_is_reused_and_grows_with_zeros() {
        let mut first = Scratch::take();
        first.slice(4).copy_from_slice(&[1.0, 2.0, 3.0, 4.0]);
        let address = first.0.as_ptr();
        drop(first);
        let mut again = Scratch::take();
        assert_eq!(again.0.as_ptr(), address, "the kept buffer comes back");
        assert_eq!(again.slice(2), [1.0, 2.0], "old contents stay");
        assert_eq!(
            again.slice(6),
            [1.0, 2.0, 3.0, 4.0, 0.0, 0.0],
            "growth is zeros"
        );
    }
}
