//! The floating-point switch between f32 and f64 (rapier's `Real`, made generic), and the
//! per-grain arrays of such numbers that the CPU force passes stream ([`Stream`]).
//!
//! Every integrator and force law is written once over [`Real`], so the CPU can run
//! in f32 exactly the arithmetic an f32 GPU kernel performs, and in f64 as the
//! reference.

use std::fmt::{Debug, Display};

/// A floating-point type the simulator can integrate in.
pub trait Real:
    num_traits::Float
    + num_traits::FromPrimitive
    + num_traits::ToPrimitive
    + bytemuck::Pod
    + Default
    + Send
    + Sync
    + Debug
    + Display
    + std::ops::AddAssign
    + std::ops::SubAssign
    + std::ops::MulAssign
    + 'static
{
    /// The precision, as the user names it.
    const PRECISION: Precision;

    /// The square root of the smallest normal number: 2^-63 in f32, 2^-511 in f64.
    ///
    /// The fixed-step schemes set state values smaller than this to zero after each step
    /// ([`Real::flush_tiny`]), on the CPU and in the GPU kernels alike (Verlet's general
    /// path its half kicks rather than its displacements, below). Ahead of a pulse
    /// the displacements fall off faster than exponentially with distance, so without the
    /// flush a band of grains holds subnormal numbers, which x86 processors compute
    /// through microcode assists: measured on a 1000-grain chain, Verlet ran 34% (f64) and
    /// 60% (f32) faster with the flush, RK4 30% and 65% (BENCHMARKS.md). Products of
    /// values above `TINY` are normal, so the band does not reappear. Where dampers or drag
    /// answer velocities (the general path), velocity differences carry the precursor too,
    /// falling off only geometrically, so Verlet flushes its half kicks `dt/2 a`, of which
    /// its velocities are sums, in place of its displacements, which such velocities keep
    /// normal (`verlet.rs`'s `drift_and_predict`; RK4 flushes both halves of the state on
    /// every path): without that, whole runs of a damped f64 chain ran 1.55x slower, f32 1.8x
    /// (BENCHMARKS.md, "Damped velocities flushed" and "The general pass: power tallied,
    /// half kicks flushed"). Zeroing values this far below the pulse changes results only
    /// at the level of the precision's own rounding error, as any reordering of the
    /// arithmetic would (tests/cpu_simd.rs).
    /// Measured in f64: over 10000 steps of the benchmark chain only values below 1e-130
    /// changed; over one 22500-step point of the reproduction, velocities by 1.4e-13 of
    /// their peak; over all of `gchain reproduce`, reflection ratios by at most 4e-13 and
    /// fitted exponents by 1.5e-12, relative.
    /// In f32 the error against f64 stayed the same size (6.5e-6 against 7.1e-6).
    const TINY: Self;

    /// `self`, or zero where `|self| < TINY`. NaN stays NaN.
    fn flush_tiny(self) -> Self;

    /// Converts from f64, rounding to nearest.
    #[inline(always)]
    fn of(x: f64) -> Self {
        <Self as num_traits::FromPrimitive>::from_f64(x).expect("every f64 converts to a float")
    }

    /// Converts to f64 (exact for f32 and f64).
    #[inline(always)]
    fn f64(self) -> f64 {
        <Self as num_traits::ToPrimitive>::to_f64(&self).expect("every float converts to f64")
    }
}

/// The largest magnitude in `x` (0 for none): a series' peak |v|, the scale of a
/// threshold or a floor. A NaN is passed over, as `f64::max` does.
pub fn max_abs(x: &[f64]) -> f64 {
    x.iter().fold(0.0, |m: f64, v| m.max(v.abs()))
}

/// The independent sums of [`lane_sum`].
pub const LANES: usize = 32;

/// The sum of `x` in 32 interleaved partial sums, added in a fixed order at the end.
///
/// One running sum is a chain of dependent additions (four cycles each), which in the
/// general chains' force pass cost as much as the forces; 32 independent sums vectorise
/// into two to eight independent vector accumulators (f32 or f64, 512 to 128 bits), enough
/// to hide the addition's latency. The order is fixed, so the result is the same on every
/// run.
#[inline(always)]
pub fn lane_sum<T: Real>(x: &[T]) -> T {
    let mut lanes = [T::zero(); LANES];
    let chunks = x.chunks_exact(LANES);
    let mut total = chunks.remainder().iter().fold(T::zero(), |s, &y| s + y);
    for chunk in chunks {
        for (lane, &y) in lanes.iter_mut().zip(chunk) {
            *lane += y;
        }
    }
    for lane in lanes {
        total += lane;
    }
    total
}

/// A per-grain array: the constants, the state and the integrators' scratch that the
/// force passes stream, each starting on a cache line and placed a little apart from the
/// arrays allocated before it.
///
/// Both rules are the passes' speed, not their results:
/// - The start on a 64-byte line. The allocator aligns to 16 bytes, so a 256-bit load
///   from an array that starts 16 or 48 bytes into a line straddles two lines every
///   other time (a 512-bit one whenever the start is off the line). On dev-epyc one
///   damped f64 Verlet chain of 1000 grains ran at 3.9e8-4.3e8 grain-steps/s with its
///   arrays 16 or 48 bytes into a line and at 4.4e8-5.0e8 with them 0 or 32 bytes in;
///   f32 6.4e8-7.0e8 against 7.2e8-7.8e8 (BENCHMARKS.md, "Arrays on cache lines").
///   Which of the two a chain got depended on what had been allocated before it.
/// - The page stagger. The passes stream a dozen such arrays at the same index. Where each
///   is a whole number of pages long (N a multiple of 512 grains in f64, 1024 in f32) the
///   allocator lays them out one after another at nearly the same page offset, and their
///   accesses at one index then collide in the low 12 address bits (a store holding up
///   the loads that seem to match it, or lines sharing one L1 set; the machine we measured
///   on has no counters to say which): on dev-epyc one damped f64 Verlet chain of 1024
///   grains ran at 2.5e8 grain-steps/s against 3.5e8 at 1000 and 1100 grains, and 3.5e8
///   at 1024 with the stagger (BENCHMARKS.md). Each allocation is sized so that the next
///   one starts 1088 bytes further through the page, which spreads sixteen arrays over
///   distinct offsets whatever N is.
///
/// The start is found within an ordinary allocation rather than asked of the allocator
/// (as an over-aligned `Vec` would): glibc serves over-aligned requests by splitting
/// chunks, which would undo the stagger. `Stream` dereferences to a slice.
pub struct Stream<T> {
    buf: Vec<T>,
    start: usize,
}

/// A [`Stream`] of `values`.
pub fn stream<T: Real>(values: impl IntoIterator<Item = T, IntoIter: ExactSizeIterator>) -> Stream<T> {
    let values = values.into_iter();
    let (mut buf, start) = lined::<T>(values.len());
    buf.extend(std::iter::repeat_n(T::zero(), start));
    buf.extend(values);
    Stream { buf, start }
}

/// `n` zeros as a [`Stream`].
pub fn zeros<T: Real>(n: usize) -> Stream<T> {
    stream(std::iter::repeat_n(T::zero(), n))
}

/// The cache line a [`Stream`] starts on, in bytes.
const LINE: usize = 64;

/// An empty allocation for `n` values after a lead, staggered, and the length of the lead
/// that puts the first value on a cache line.
fn lined<T>(n: usize) -> (Vec<T>, usize) {
    let size = std::mem::size_of::<T>().max(1);
    let buf = Vec::with_capacity(staggered_capacity::<T>(n + LINE / size));
    let start = (LINE - buf.as_ptr() as usize % LINE) % LINE / size;
    (buf, start)
}

/// The capacity whose allocation, with the allocator's 16-byte header, advances the next
/// allocation's page offset by 1088 bytes (17 cache lines).
fn staggered_capacity<T>(n: usize) -> usize {
    const PAGE: usize = 4096;
    const STEP: usize = 1088;
    let size = std::mem::size_of::<T>().max(1);
    let stride = n * size + 16;
    let pad = (STEP + PAGE - stride % PAGE) % PAGE;
    n + pad.div_ceil(size)
}

impl<T> std::ops::Deref for Stream<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        &self.buf[self.start..]
    }
}

impl<T> std::ops::DerefMut for Stream<T> {
    fn deref_mut(&mut self) -> &mut [T] {
        &mut self.buf[self.start..]
    }
}

/// A copy is a new stream: a copied `Vec` would start wherever its allocation fell.
impl<T: Clone> Clone for Stream<T> {
    fn clone(&self) -> Stream<T> {
        let Some(first) = self.first() else {
            return Stream::default();
        };
        let (mut buf, start) = lined::<T>(self.len());
        // The lead before the start is never read; any value fills it.
        buf.extend(std::iter::repeat_n(first.clone(), start));
        buf.extend_from_slice(self);
        Stream { buf, start }
    }
}

impl<'a, T> IntoIterator for &'a Stream<T> {
    type Item = &'a T;
    type IntoIter = std::slice::Iter<'a, T>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

impl<T> Default for Stream<T> {
    fn default() -> Stream<T> {
        Stream { buf: Vec::new(), start: 0 }
    }
}

impl<T: Debug> Debug for Stream<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

impl<T: PartialEq> PartialEq for Stream<T> {
    fn eq(&self, other: &Stream<T>) -> bool {
        **self == **other
    }
}

impl<T: Real> From<Vec<T>> for Stream<T> {
    fn from(values: Vec<T>) -> Stream<T> {
        stream(values)
    }
}

// `|x| < TINY` exactly when the two highest bits of x's exponent field are clear (TINY is
// 2^-63, biased exponent 64, in f32 and 2^-511, biased exponent 512, in f64), so the flush
// tests those bits: one bit test into a mask register where `abs` and a compare were two
// operations. The flush ends each grain's chain of dependent operations in the fixed-step
// passes, where an operation saved counts most (f32 Verlet 1.03x faster general, 1.05x
// uniform on dev-zen5: BENCHMARKS.md, "Shorter chains in the passes").

/// The bits of an f32 exponent field at least one of which is set where `|x| >= 2^-63`.
const F32_NOT_TINY: u32 = 0x6000_0000;
/// The bits of an f64 exponent field at least one of which is set where `|x| >= 2^-511`.
const F64_NOT_TINY: u64 = 0x6000_0000_0000_0000;

impl Real for f32 {
    const PRECISION: Precision = Precision::F32;
    const TINY: f32 = 1.0842022e-19;
    #[inline(always)]
    fn flush_tiny(self) -> f32 {
        if self.to_bits() & F32_NOT_TINY == 0 {
            0.0
        } else {
            self
        }
    }
}

impl Real for f64 {
    const PRECISION: Precision = Precision::F64;
    const TINY: f64 = 1.4916681462400413e-154;
    #[inline(always)]
    fn flush_tiny(self) -> f64 {
        if self.to_bits() & F64_NOT_TINY == 0 {
            0.0
        } else {
            self
        }
    }
}

/// Arithmetic precision of an integration.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    F32,
    F64,
}

impl Precision {
    /// The name used on the command line and in output files.
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F64 => "f64",
        }
    }

    /// Machine epsilon of this precision.
    pub fn epsilon(self) -> f64 {
        match self {
            Precision::F32 => f32::EPSILON as f64,
            Precision::F64 => f64::EPSILON,
        }
    }
}

/// Runs `$body` with the type alias `$T` bound to the Rust type of the precision `$p`:
/// the one place where a run-time [`Precision`] turns into a compile-time [`Real`].
///
/// ```
/// use gchain::{with_real, Precision, Real};
/// let bytes = with_real!(Precision::F32, T => std::mem::size_of::<T>());
/// assert_eq!(bytes, 4);
/// ```
#[macro_export]
macro_rules! with_real {
    ($p:expr, $T:ident => $body:expr) => {
        match $p {
            $crate::Precision::F32 => {
                type $T = f32;
                $body
            }
            $crate::Precision::F64 => {
                type $T = f64;
                $body
            }
        }
    };
}

impl std::fmt::Display for Precision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lane_sum_adds_every_element_once() {
        for n in [0usize, 1, 31, 32, 33, 63, 1000] {
            let x: Vec<f64> = (1..=n).map(|i| i as f64).collect();
            assert_eq!(lane_sum(&x), (n * (n + 1) / 2) as f64, "n = {n}");
        }
    }

    #[test]
    fn streams_hold_their_values_start_on_a_cache_line_and_step_the_next_allocation_1088_bytes_through_the_page(
    ) {
        fn check<T: Real>(n: usize) {
            let v: Stream<T> = stream((0..n).map(|i| T::of(i as f64)));
            assert_eq!(v.len(), n);
            assert!(v.iter().enumerate().all(|(i, &x)| x == T::of(i as f64)));
            assert_eq!(v.as_ptr() as usize % LINE, 0, "n = {n}");
            let size = std::mem::size_of::<T>();
            let step = (v.buf.capacity() * size + 16) % 4096;
            assert!((1088..1088 + size).contains(&step), "n = {n}: {step}");
            assert_eq!(zeros::<T>(n).buf.capacity(), v.buf.capacity());
            let copy = v.clone();
            assert_eq!(copy, v);
            // An empty copy allocates nothing, so it has no line to start on.
            assert!(n == 0 || (copy.as_ptr() as usize).is_multiple_of(LINE), "n = {n}");
            assert_eq!(copy.to_vec(), (0..n).map(|i| T::of(i as f64)).collect::<Vec<_>>());
        }
        for n in [0, 1, 100, 512, 1000, 1024, 2048, 4096, 100_000] {
            check::<f32>(n);
            check::<f64>(n);
        }
    }

    #[test]
    fn tiny_is_the_square_root_of_the_smallest_normal_number() {
        assert_eq!(f32::TINY, f32::MIN_POSITIVE.sqrt());
        assert_eq!(f64::TINY, f64::MIN_POSITIVE.sqrt());
        assert_eq!(f32::TINY, 2f32.powi(-63));
        assert_eq!(f64::TINY, 2f64.powi(-511));
        assert!((f64::TINY * f64::TINY).is_normal() && (f32::TINY * f32::TINY).is_normal());
    }

    #[test]
    fn flush_tiny_by_its_exponent_bits_zeroes_exactly_the_values_below_tiny() {
        // The rule depends on the exponent field only, so every exponent with both signs
        // and the extreme and middle mantissas covers every class of input: zeros,
        // subnormals, the normals on both sides of TINY, infinities and NaNs.
        fn check<T: Real>(bits: impl Fn(u64, u64, u64) -> T, exponents: u64, mantissas: [u64; 4]) {
            for sign in [0, 1] {
                for e in 0..exponents {
                    for m in mantissas {
                        let x = bits(sign, e, m);
                        let want = if x.abs() < T::TINY { T::zero() } else { x };
                        let got = x.flush_tiny();
                        assert!(got == want || (got.is_nan() && want.is_nan()), "{x}: {got}");
                        assert!(!(got == T::zero() && x.abs() >= T::TINY), "{x}");
                    }
                }
            }
        }
        let f32_of = |s: u64, e: u64, m: u64| f32::from_bits(((s << 31) | (e << 23) | m) as u32);
        check(f32_of, 256, [0, 1, 0x40_0000, 0x7f_ffff]);
        let f64_of = |s: u64, e: u64, m: u64| f64::from_bits((s << 63) | (e << 52) | m);
        check(f64_of, 2048, [0, 1, 1 << 51, (1 << 52) - 1]);
    }

    #[test]
    fn flush_tiny_zeroes_only_values_below_tiny_and_keeps_nan() {
        assert_eq!(1e-160f64.flush_tiny(), 0.0);
        assert_eq!((-1e-160f64).flush_tiny(), 0.0);
        assert_eq!(f64::TINY.flush_tiny(), f64::TINY);
        assert_eq!(1e-150f64.flush_tiny(), 1e-150);
        assert_eq!(1e-20f32.flush_tiny(), 0.0);
        assert_eq!(1e-18f32.flush_tiny(), 1e-18);
        assert!(f64::NAN.flush_tiny().is_nan());
        assert_eq!(f32::INFINITY.flush_tiny(), f32::INFINITY);
    }
}
