//! Runtime selection of wider vector instructions for the hot loops.
//!
//! The loops are plain Rust that LLVM vectorises; compiled for baseline x86-64 they use
//! 2-wide SSE2. [`dispatch!`] runs an expression inside a function compiled with AVX2
//! when the processor has it, so the inlined loops use 4-wide (f64) or 8-wide (f32)
//! vectors, or with AVX-512 (8 f64, 16 f32) where the loop gains from it on this
//! processor ([`prefers_512_bit_vectors`]). Results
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

/// Whether this processor has 512-bit vectors (AVX-512F), which `dispatch!` takes where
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

/// Whether this processor divides and takes square roots of 512-bit vectors at the
/// same rate in vectors as of 256-bit ones, so twice the values: AMD's processors from
/// Zen 5 (family 26) on, where the f64 exact loops ran 1.51x (Verlet) and 1.70x (RK4)
/// faster at 512 bits than at 256 (BENCHMARKS.md, "Zen 5: the f64 exact loops at 512
/// bits"). The AVX-512 Xeons measured before deliver no more values a cycle at 512 bits
/// (f64 Verlet 6.33e8 against 6.77e8 grain-steps/s) and Zen 4 splits each 512-bit
/// operation in two, so neither is counted. Read once (CPUID traps to the hypervisor in
/// a virtual machine).
pub fn has_full_width_512_bit_divider() -> bool {
    static FULL_WIDTH: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *FULL_WIDTH.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::__cpuid;
            let vendor = __cpuid(0);
            let vendor = [vendor.ebx, vendor.edx, vendor.ecx];
            has_512_bit_vectors() && divider_is_full_width(vendor, __cpuid(1).eax)
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            false
        }
    })
}

/// [`has_full_width_512_bit_divider`] for CPUID's vendor registers (leaf 0: ebx, edx,
/// ecx) and signature (leaf 1: eax) of a processor with AVX-512.
#[cfg(any(target_arch = "x86_64", test))]
fn divider_is_full_width(vendor: [u32; 3], signature: u32) -> bool {
    let amd = vendor.map(u32::to_le_bytes).concat() == b"AuthenticAMD";
    amd && family(signature) >= 26
}

/// The processor family of CPUID's signature: the base family, plus the extended family
/// where the base family is 15 (Intel's and AMD's rule).
#[cfg(any(target_arch = "x86_64", test))]
fn family(signature: u32) -> u32 {
    let base = (signature >> 8) & 0xf;
    if base == 0xf {
        base + ((signature >> 20) & 0xff)
    } else {
        base
    }
}

/// Whether the conservative exact loops in `precision` run in 512-bit vectors where the
/// processor has them. In f32 always: on the development machine's Xeon (criterion, one
/// 1000-grain chain) f32 Verlet ran 2.00e9 against 1.62e9 and RK4 4.74e8 against 4.27e8
/// grain-steps/s. In f64, bound by the divide and square-root unit, where that unit is
/// full-width ([`has_full_width_512_bit_divider`]).
pub(crate) fn exact_loops_prefer_512_bit_vectors(precision: crate::Precision) -> bool {
    match precision {
        crate::Precision::F32 => true,
        crate::Precision::F64 => has_full_width_512_bit_divider(),
    }
}

/// Whether the fixed-step schemes advance `chain` in 512-bit vectors where the processor
/// has them: the general path and the small-strain pass always (both are bound by their
/// multiply-adds, not by the divider: the small-strain pass gained 20% in f64 Verlet,
/// BENCHMARKS.md), the exact conservative loops as
/// [`exact_loops_prefer_512_bit_vectors`] says.
pub(crate) fn prefers_512_bit_vectors<T: crate::Real>(chain: &crate::model::ChainConstants<T>) -> bool {
    if chain.general.is_some() {
        GENERAL_PATH_PREFERS_512_BIT_VECTORS
    } else {
        exact_loops_prefer_512_bit_vectors(T::PRECISION) || chain.small_strain.is_some()
    }
}

/// Whether the general path (damping, drag, drives) runs in 512-bit vectors where the
/// processor has them, in both precisions. Unlike the conservative f64 loops it is not
/// bound by the divide and square-root unit but by its other arithmetic, which twice as
/// wide vectors halve. Measured on the development machine's Xeon (criterion, one damped
/// 1000-grain chain, f64, alternated): Verlet 1.43e8 and 1.50e8 against 1.01e8 and 1.08e8
/// grain-steps/s with AVX2, RK4 4.07e7 and 4.34e7 against 2.83e7 and 3.34e7.
pub(crate) const GENERAL_PATH_PREFERS_512_BIT_VECTORS: bool = true;

#[cfg(test)]
mod tests {
    use super::*;

    /// CPUID's vendor registers for `name`, as leaf 0 returns them (ebx, edx, ecx).
    fn vendor(name: &[u8; 12]) -> [u32; 3] {
        let word = |i: usize| u32::from_le_bytes(name[4 * i..4 * i + 4].try_into().unwrap());
        [word(0), word(1), word(2)]
    }

    #[test]
    fn the_full_width_divider_is_zen_5_and_later_only() {
        // Leaf 1 signatures (eax): Zen 5 (family 26 model 2, this project's dev machine of
        // 2026-12-24), Zen 4 (family 25 model 17), Zen 3 (25/1), Zen 1 (23/1), and an
        // Ice Lake Xeon (family 6 model 106).
        let (amd, intel) = (vendor(b"AuthenticAMD"), vendor(b"GenuineIntel"));
        assert_eq!(family(0x00B0_0F20), 26);
        assert_eq!(family(0x00A1_0F11), 25);
        assert_eq!(family(0x0006_06A6), 6);
        assert!(divider_is_full_width(amd, 0x00B0_0F20));
        for zen in [0x00A1_0F11, 0x00A0_0F11, 0x0080_0F12] {
            assert!(!divider_is_full_width(amd, zen), "{zen:#x}");
        }
        assert!(!divider_is_full_width(intel, 0x0006_06A6));
        assert!(!divider_is_full_width(intel, 0x00B0_0F20), "the family rule is AMD's");
    }
}
