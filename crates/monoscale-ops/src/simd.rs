//! `simd_kernel!`: run-time instruction-set dispatch for the crate's own CPU kernels' loops
//! (`conv`, `pool`, `norm`, `upsample`, `box_mean`, `optim`).

/// Compiles a loop-heavy kernel function once per instruction set besides the portable
/// baseline (AVX-512 and AVX2 + FMA on x86-64, NEON on AArch64) and calls the widest one the
/// CPU has, detected once at run time: a portable build would otherwise vectorise these loops
/// only 4 lanes wide (SSE2). The clones compute the same values (no fast-math), only with
/// wider vectors. The AVX-512 clone is there with the `avx512` feature (the default).
#[cfg(feature = "avx512")]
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

/// The widest instruction set the kernels use on this CPU in this build ("avx512",
/// "avx2" for AVX2 + FMA, "neon" or "portable"), so that a benchmark names what it measured:
/// the CPU's features detected at run time, AVX-512 only with the `avx512` feature.
pub fn instruction_set() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        if avx512_in_use() {
            return "avx512";
        }
        if avx2_fma_on_cpu() {
            return "avx2";
        }
    }
    #[cfg(target_arch = "aarch64")]
    if std::arch::is_aarch64_feature_detected!("neon") {
        return "neon";
    }
    "portable"
}

/// True where the CPU has AVX-512F and the build has the AVX-512 kernels (the `avx512`
/// feature): when those kernels run.
#[cfg(target_arch = "x86_64")]
pub(crate) fn avx512_in_use() -> bool {
    cfg!(feature = "avx512") && std::arch::is_x86_feature_detected!("avx512f")
}

/// True where the CPU has AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
pub(crate) fn avx2_fma_on_cpu() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

/// [`simd_kernel!`] without the AVX-512 clone (a build without the `avx512` feature).
#[cfg(not(feature = "avx512"))]
macro_rules! simd_kernel {
    ($item:item) => {
        #[multiversion::multiversion(targets("x86_64+avx2+fma", "aarch64+neon",))]
        $item
    };
}
