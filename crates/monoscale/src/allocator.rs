//! Process-wide allocator policy for the networks' tensors.
//!
//! glibc's malloc serves every block above its mmap threshold (128 KiB, sliding up to 32 MiB)
//! with its own `mmap` and gives it back on free; it also trims the heap top back to the
//! system. A training step allocates and frees hundreds of feature maps of 1–50 MB, so the
//! process keeps mapping fresh pages (a page fault per 4 KiB) and unmapping them (a TLB
//! shootdown across the thread pool each time). Measured with `monoscale bench nets` on the
//! 2-core CI machine: training step 2.30 s → 1.96 s, inference unchanged. The cost is that
//! freed memory stays with the process until it exits, and without `mmap` a fragmented heap
//! can hold more resident memory than the peak in use.

/// Makes glibc's malloc serve large blocks from its heap and never trim it. A no-op on other
/// C libraries and systems.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only changes malloc parameters; called before any thread starts.
        let ok = unsafe {
            libc::mallopt(libc::M_MMAP_MAX, 0) == 1
                && libc::mallopt(libc::M_TRIM_THRESHOLD, libc::c_int::MAX) == 1
        };
        if !ok {
            log::warn!("glibc refused the malloc settings; tensors are allocated the default way");
        }
    }
}
