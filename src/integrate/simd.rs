//! Runtime selection of wider vector instructions for the hot loops.
//!
//! The loops are plain Rust that LLVM vectorises; compiled for baseline x86-64 they use
//! 2-wide SSE2. [`dispatch!`] runs an expression inside a function compiled with AVX2
//! when the processor has it, so the inlined loops use 4-wide (f64) or 8-wide (f32)
//! vectors. Results are bit-identical: Rust never contracts `a * b + c` into a fused
//! multiply-add, and vector add, multiply, divide and square root are correctly rounded
//! IEEE operations like their scalar forms.

/// Evaluates `$e` (a `()` expression) with AVX2 code generation where available.
macro_rules! dispatch {
    ($e:expr) => {{
        #[cfg(target_arch = "x86_64")]
        {
            #[target_feature(enable = "avx2")]
            fn with_avx2(f: impl FnOnce()) {
                f()
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the processor supports AVX2, checked just above.
                unsafe { with_avx2(|| $e) }
            } else {
                $e
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            $e
        }
    }};
}

pub(crate) use dispatch;
