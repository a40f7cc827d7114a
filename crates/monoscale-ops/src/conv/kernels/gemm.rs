//! The raw-pointer corner of the convolution kernels: `gemm`'s matrix product behind one
//! unsafe wrapper ([`matmul`], single-threaded: the kernels parallelise over bands), and the
//! pointer that worker threads write through at disjoint offsets ([`SharedMut`]).

/// A raw row-major-or-strided matrix operand: base pointer, row stride, column stride.
#[derive(Clone, Copy)]
pub(super) struct Mat {
    ptr: *mut f32,
    row_stride: usize,
    col_stride: usize,
}

impl Mat {
    #[inline]
    pub(super) fn new(ptr: *mut f32, row_stride: usize, col_stride: usize) -> Self {
        Self {
            ptr,
            row_stride,
            col_stride,
        }
    }
}

/// `dst (m × n) = [dst +] lhs (m × k) · rhs (k × n)`, single-threaded.
///
/// # Safety
/// Every operand must address `m × k`, `k × n` and `m × n` valid elements through its
/// strides, and `dst` must not alias `lhs` or `rhs`.
pub(super) unsafe fn matmul(dst: Mat, accumulate: bool, [m, n, k]: [usize; 3], lhs: Mat, rhs: Mat) {
    let stride = |s: usize| s as isize;
    // SAFETY: forwarded from the caller.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.ptr,
            stride(dst.col_stride),
            stride(dst.row_stride),
            accumulate,
            lhs.ptr,
            stride(lhs.col_stride),
            stride(lhs.row_stride),
            rhs.ptr,
            stride(rhs.col_stride),
            stride(rhs.row_stride),
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// A pointer that worker threads write through at disjoint offsets.
#[derive(Clone, Copy)]
pub(super) struct SharedMut(pub(super) *mut f32);

// SAFETY: every user writes disjoint ranges (documented at each use).
unsafe impl Send for SharedMut {}
// SAFETY: as above.
unsafe impl Sync for SharedMut {}

impl SharedMut {
    #[inline]
    pub(super) fn get(self) -> *mut f32 {
        self.0
    }
}
