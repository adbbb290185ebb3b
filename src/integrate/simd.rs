//! Runtime selection of wider vector instructions for the hot loops.
//!
//! The loops are plain Rust that LLVM vectorises; compiled for baseline x86-64 they use
//! 2-wide SSE2. [`dispatch!`] runs an expression inside a function compiled with AVX2
//! when the processor has it, so the inlined loops use 4-wide (f64) or 8-wide (f32)
//! vectors, or with AVX-512 (8 f64, 16 f32) where the caller's precision gains from it
//! ([`Real::PREFERS_512_BIT_VECTORS`](crate::Real::PREFERS_512_BIT_VECTORS)). Results
//! are bit-identical: Rust never contracts `a * b + c` into a fused multiply-add, and
//! vector add, multiply, divide and square root are correctly rounded IEEE operations
//! like their scalar forms. The explicit fused multiply-adds of the small-strain forces
//! (`mul_add`) are one instruction with FMA, enabled with both widths, and a correctly
//! rounded library call without it: the same result either way.

/// Evaluates `$e` (a `()` expression) with AVX2 code generation where available, or
/// AVX-512 where available and `$wide` is true. The closure is inlined by force: left to
/// LLVM's cost model, a large body (the general chains' step) stays a separate function
/// compiled for baseline x86-64, and runs 2-wide.
macro_rules! dispatch {
    ($wide:expr, $e:expr) => {{
        #[cfg(target_arch = "x86_64")]
        {
            #[target_feature(enable = "avx2,fma")]
            fn with_avx2(f: impl FnOnce()) {
                f()
            }
            #[target_feature(enable = "avx512f,fma")]
            fn with_avx512(f: impl FnOnce()) {
                f()
            }
            if $wide && $crate::integrate::has_512_bit_vectors() {
                // SAFETY: the processor supports AVX-512F, checked just above.
                unsafe {
                    with_avx512(
                        #[inline(always)]
                        || $e,
                    )
                }
            } else if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                // SAFETY: the processor supports AVX2 and FMA, checked just above.
                unsafe {
                    with_avx2(
                        #[inline(always)]
                        || $e,
                    )
                }
            } else {
                $e
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = $wide;
            $e
        }
    }};
}

pub(crate) use dispatch;

/// Whether this processor has 512-bit vectors (AVX-512F), which [`dispatch!`] takes where
/// a loop gains from them.
pub fn has_512_bit_vectors() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Whether the fixed-step schemes advance `chain` in 512-bit vectors where the processor
/// has them: the general path and the small-strain pass always (both are bound by their
/// multiply-adds, not by the divider: the small-strain pass gained 20% in f64 Verlet,
/// BENCHMARKS.md), the exact conservative loops where the precision gains from it.
pub(crate) fn prefers_512_bit_vectors<T: crate::Real>(chain: &crate::model::ChainConstants<T>) -> bool {
    if chain.general.is_some() {
        GENERAL_PATH_PREFERS_512_BIT_VECTORS
    } else {
        T::PREFERS_512_BIT_VECTORS || chain.small_strain.is_some()
    }
}

/// Whether the general path (damping, drag, drives) runs in 512-bit vectors where the
/// processor has them, in both precisions. Unlike the conservative f64 loops it is not
/// bound by the divide and square-root unit but by its other arithmetic, which twice as
/// wide vectors halve. Measured on the development machine's Xeon (criterion, one damped
/// 1000-grain chain, f64, alternated): Verlet 1.43e8 and 1.50e8 against 1.01e8 and 1.08e8
/// grain-steps/s with AVX2, RK4 4.07e7 and 4.34e7 against 2.83e7 and 3.34e7.
pub(crate) const GENERAL_PATH_PREFERS_512_BIT_VECTORS: bool = true;
