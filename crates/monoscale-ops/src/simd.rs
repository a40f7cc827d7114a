//! `simd_kernel!`: run-time instruction-set dispatch for the crate's own CPU kernels' loops
//! (`conv`, `pool`, `norm`, `upsample`, `optim`).

/// Compiles a loop-heavy kernel function once per instruction set besides the portable
/// baseline (AVX-512 and AVX2 + FMA on x86-64, NEON on AArch64) and calls the widest one the
/// CPU has, detected once at run time: a portable build would otherwise vectorise these loops
/// only 4 lanes wide (SSE2). The clones compute the same values (no fast-math), only with
/// wider vectors.
macro_rules! simd_kernel {
    ($item:item) => {
        #[multiversion::multiversion(targets(
            "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma",
            "x86_64+avx2+fma",
            "aarch64+neon",
        ))]
        $item
    };
}
