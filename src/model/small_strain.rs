//! Small-strain contact forces: the dynamic force of a contact whose compression increment
//! is a small fraction of its static overlap, as a polynomial with no square root and no
//! division.
//!
//! With `x = u / delta_k` and `L_k = eta_k delta_k^p` (the static load),
//!
//! ```text
//! eta_k ((delta_k + u)^p - delta_k^p) = L_k x P(x),   P(x) = ((1 + x)^p - 1) / x
//!                                                          = sum_{n>=1} C(p, n) x^(n-1).
//! ```
//!
//! For `|x| <= r` [`SmallStrain::new`] replaces the series by a polynomial of low degree,
//! `P(x) = p + x S(x)`: the constant term is exact, and S is the binomial series
//! economised on `[-r, r]` (its Chebyshev expansion cut where the dropped terms fall below a
//! quarter of the precision's rounding unit, then turned back into monomials). The
//! coefficients come from this routine, at run time, never from a table typed by hand;
//! tests/small_strain.rs checks the result against a double-double evaluation of the series
//! (at most 4 ulps over the interval) and the runs against the exact forces.
//!
//! Two tiers: an inner polynomial of lower degree ([`inner_degree`]) on a narrower interval
//! `|x| <= r_inner`, where weak pulses, precursors and tails keep nearly every contact, and
//! the outer one ([`degree`]) on `|x| <= r`; the exact forms beyond. Each radius is a power
//! of two, so `|x| <= r` is decided the same way in every precision and on the GPU; which
//! formula a contact takes depends on its own `x` only, so the result of a force
//! evaluation does not depend on how the contacts are grouped into vectors.

use crate::model::ContactLaw;
use crate::real::Real;
use serde::{Deserialize, Serialize};

/// How the fixed-step schemes evaluate contact forces. Both forms give the same results
/// to rounding; they differ in speed, and which is faster depends on the processor.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Forces {
    /// Whichever of the two was measured faster on hardware like this: the native CPU
    /// path takes the polynomial in f64 where the processor has 512-bit vectors and the
    /// exact forms otherwise (`simulate::cpu::forces_taken`), the GPU kernels take it on
    /// adapters that skip a branch side no lane takes: hardware GPUs, lavapipe from Mesa 25
    /// (`GpuRun::small_strain_kernels`).
    #[default]
    Auto,
    /// The polynomial for contacts with `|u/delta| <= r`, the exact form for the rest
    /// (same error: rounding only), on any backend and adapter. p = k/2 and every static
    /// overlap positive; other chains take the exact forces, and so does Bulirsch-Stoer.
    SmallStrain,
    /// The exact, cancellation-free forms of [`crate::model::forces`] for every contact.
    Exact,
}

impl Forces {
    /// Every choice, in the order the flag lists them.
    pub const ALL: [Forces; 3] = [Forces::Auto, Forces::SmallStrain, Forces::Exact];

    /// The choice's name, as the flag, the files and the Python keyword spell it.
    pub fn name(self) -> &'static str {
        match self {
            Forces::Auto => "auto",
            Forces::SmallStrain => "small-strain",
            Forces::Exact => "exact",
        }
    }
}

/// Degree of P in precision `T`: every force evaluation runs exactly this many fused
/// multiply-adds (a constant of the loop, so it unrolls), and [`SmallStrain::for_law`]
/// picks the widest interval that this degree serves to full precision.
pub const fn degree<T: Real>() -> usize {
    match T::PRECISION {
        crate::real::Precision::F32 => 4,
        crate::real::Precision::F64 => 9,
    }
}

/// Degree of the inner tier's polynomial in precision `T` (see [`degree`]): in f64 it
/// serves Hertz on |x| <= 2^-8, and it costs about half the outer one.
pub const fn inner_degree<T: Real>() -> usize {
    match T::PRECISION {
        crate::real::Precision::F32 => 2,
        crate::real::Precision::F64 => 5,
    }
}

/// The largest [`degree`].
pub const MAX_DEGREE: usize = 9;

/// The narrowest inner interval tried: `|x| <= 2^-30`.
const NARROWEST_INNER: i32 = 30;

/// The widest interval tried: `|x| <= 1/8`.
const WIDEST: f64 = 0.125;

/// Terms of the binomial series economised; for `r <= 1/8` the rest are below 2^-110.
const SERIES_TERMS: usize = 40;

/// The polynomial form of one law in precision `T`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SmallStrain<T> {
    /// Contacts with `|x| <= radius` take the polynomial; a power of two.
    pub radius: T,
    /// P's coefficients by ascending power, `coefficients[0] = p`; zero above the degree
    /// the interval needs (a zero leading coefficient changes no result: `fma(0, x, c) = c`).
    pub coefficients: [T; MAX_DEGREE + 1],
    /// The inner tier: contacts with `|x| <= inner_radius` (a power of two, at most
    /// `radius`) take these coefficients, [`inner_degree`] of them past the constant.
    pub inner_radius: T,
    pub inner_coefficients: [T; MAX_DEGREE + 1],
}

impl<T: Real> SmallStrain<T> {
    /// The polynomial of `law` on the widest interval `|x| <= 2^-k` (at most 1/8) that
    /// [`degree::<T>()`](degree) serves to full precision, or `None` where the law is not
    /// p = k/2 (or an integer p above the degree + 1, whose P is longer). Found once per
    /// law and precision: every chain's constants and every GPU batch ask for it, and each
    /// search economises several series.
    pub fn for_law(law: ContactLaw) -> Option<SmallStrain<T>> {
        type Found = ((u32, crate::real::Precision), Option<SmallStrain<f64>>);
        static FOUND: std::sync::Mutex<Vec<Found>> = std::sync::Mutex::new(Vec::new());
        let twice_p = match law {
            ContactLaw::Hertz => 3,
            ContactLaw::HalfInteger { twice_p } => twice_p,
            ContactLaw::General { .. } => return None,
        };
        let key = (twice_p, T::PRECISION);
        // A poisoned lock still holds whole entries: each is pushed complete.
        let mut found = FOUND.lock().unwrap_or_else(|e| e.into_inner());
        let ss = match found.iter().find(|(k, _)| *k == key) {
            Some((_, ss)) => *ss,
            None => {
                let p = f64::from(twice_p) / 2.0;
                let ss = (3..=12).map(|k| 2f64.powi(-k)).find_map(|r| SmallStrain::<T>::new(p, r));
                let ss = ss.map(|s| s.convert::<f64>());
                found.push((key, ss));
                ss
            }
        };
        ss.map(|s| s.convert::<T>())
    }

    /// The same numbers in precision `U` (exact between f32 and f64 when `U` holds `T`'s
    /// values, as the cache of [`SmallStrain::for_law`] uses it).
    fn convert<U: Real>(&self) -> SmallStrain<U> {
        SmallStrain {
            radius: U::of(self.radius.f64()),
            coefficients: self.coefficients.map(|c| U::of(c.f64())),
            inner_radius: U::of(self.inner_radius.f64()),
            inner_coefficients: self.inner_coefficients.map(|c| U::of(c.f64())),
        }
    }

    /// Economises P for exponent `p` on `[-radius, radius]` (`radius` a power of two, at
    /// most 1/8) to the least degree whose dropped terms are at most a quarter of `T`'s
    /// rounding unit relative to P; `None` if that needs more than [`degree::<T>()`](degree).
    /// The inner tier is the same on the widest `2^-k <= radius` that
    /// [`inner_degree::<T>()`](inner_degree) serves (none, radius 0, if even 2^-30 needs more).
    pub fn new(p: f64, radius: f64) -> Option<SmallStrain<T>> {
        let coefficients = economise::<T>(p, radius, degree::<T>())?;
        let (inner_radius, inner_coefficients) = (-radius.log2() as i32..=NARROWEST_INNER)
            .map(|k| 2f64.powi(-k))
            .find_map(|r| Some((r, economise::<T>(p, r, inner_degree::<T>())?)))
            .unwrap_or((0.0, [T::zero(); MAX_DEGREE + 1]));
        Some(SmallStrain {
            radius: T::of(radius),
            coefficients,
            inner_radius: T::of(inner_radius),
            inner_coefficients,
        })
    }

    /// The degree the interval needs (the highest non-zero coefficient).
    pub fn needed_degree(&self) -> usize {
        (0..=MAX_DEGREE).rev().find(|&k| self.coefficients[k] != T::zero()).unwrap_or(0)
    }

    /// `P(x)` by Horner's rule in [`degree::<T>()`](degree) fused multiply-adds.
    #[inline(always)]
    pub fn p_of(&self, x: T) -> T {
        horner::<T>(&self.coefficients, degree::<T>(), x)
    }

    /// The inner tier's `P(x)`, in [`inner_degree::<T>()`](inner_degree) fused multiply-adds.
    #[inline(always)]
    pub fn inner_p_of(&self, x: T) -> T {
        horner::<T>(&self.inner_coefficients, inner_degree::<T>(), x)
    }

    /// The inner tier's force `L x P(x)`.
    #[inline(always)]
    pub fn inner_force(&self, x: T, static_force: T) -> T {
        static_force * (x * self.inner_p_of(x))
    }

    /// Whether a contact with ratio `x` takes the inner tier (false for NaN).
    #[inline(always)]
    pub fn inner_covers(&self, x: T) -> bool {
        x.abs() <= self.inner_radius
    }

    /// The inner tier's `x P(x)` for `W` ratios at once, lanes innermost (so that the loop
    /// vectorises): the force over the static load, as [`SmallStrain::inner_force`]
    /// computes it, and the least work any contact's polynomial takes.
    #[inline(always)]
    pub fn inner_forces<const W: usize>(&self, x: &[T; W], out: &mut [T; W]) {
        for i in 0..W {
            out[i] = x[i] * self.inner_p_of(x[i]);
        }
    }

    /// The dynamic force `L x P(x)` of a contact with static load `static_force`.
    #[inline(always)]
    pub fn force(&self, x: T, static_force: T) -> T {
        static_force * (x * self.p_of(x))
    }

    /// Whether a contact with increment ratio `x` takes the polynomial (false for NaN).
    #[inline(always)]
    pub fn covers(&self, x: T) -> bool {
        x.abs() <= self.radius
    }

    /// The force of a contact with ratio `x`: the inner tier's where it covers `x`, else
    /// the outer one's where that does, else `exact`, the exact form's.
    #[inline(always)]
    pub fn force_or(&self, x: T, static_force: T, exact: T) -> T {
        if self.inner_covers(x) {
            self.inner_force(x, static_force)
        } else if self.covers(x) {
            self.force(x, static_force)
        } else {
            exact
        }
    }
}

/// `c_0 + x (c_1 + x (... c_degree))` in `degree` fused multiply-adds.
#[inline(always)]
fn horner<T: Real>(c: &[T; MAX_DEGREE + 1], degree: usize, x: T) -> T {
    let mut acc = c[degree];
    for k in (0..degree).rev() {
        acc = acc.mul_add(x, c[k]);
    }
    acc
}

/// P for exponent `p` on `[-radius, radius]` economised to the least degree (at most
/// `max_degree`) whose dropped terms are at most a quarter of `T`'s rounding unit relative
/// to P, by ascending power; `None` if `max_degree` does not suffice.
fn economise<T: Real>(p: f64, radius: f64, max_degree: usize) -> Option<[T; MAX_DEGREE + 1]> {
    assert!(radius > 0.0 && radius <= WIDEST && radius.log2().fract() == 0.0, "radius {radius}");
    let unit = T::epsilon().f64() / 2.0;
    let cheb = to_chebyshev(&scaled_series(p, radius));
    // S keeps Chebyshev terms below `terms`; P = p + x S has degree `terms`.
    let terms = (0..=max_degree).find(|&terms| {
        let dropped: f64 = cheb[terms..].iter().map(|a| a.abs()).sum();
        radius * dropped <= 0.25 * unit * p
    })?;
    let kept = from_chebyshev(&cheb[..terms]);
    let mut coefficients = [T::zero(); MAX_DEGREE + 1];
    coefficients[0] = T::of(p);
    let mut scale = 1.0;
    for (k, &c) in kept.iter().enumerate() {
        coefficients[k + 1] = T::of(c / scale);
        scale *= radius;
    }
    Some(coefficients)
}

/// `s_k r^k` for `S(x) = sum_k s_k x^k = sum_k C(p, k + 2) x^k`, the series of S in
/// `t = x / r`.
fn scaled_series(p: f64, radius: f64) -> Vec<f64> {
    // C(p, n + 1) = C(p, n) (p - n) / (n + 1), from C(p, 2) = p (p - 1) / 2.
    let mut c = p * (p - 1.0) / 2.0;
    let mut scale = 1.0;
    (0..SERIES_TERMS)
        .map(|k| {
            let term = c * scale;
            let n = (k + 2) as f64;
            c *= (p - n) / (n + 1.0);
            scale *= radius;
            term
        })
        .collect()
}

/// Chebyshev coefficients `a_j` of `sum_k s_k t^k = sum_j a_j T_j(t)`, by
/// `t T_0 = T_1`, `t T_j = (T_{j+1} + T_{j-1}) / 2` (dyadic, so each power is exact).
fn to_chebyshev(s: &[f64]) -> Vec<f64> {
    let m = s.len();
    let mut power = vec![0.0; m + 1];
    power[0] = 1.0;
    let mut a = vec![0.0; m];
    for (k, &sk) in s.iter().enumerate() {
        for j in 0..=k {
            a[j] += sk * power[j];
        }
        let mut next = vec![0.0; m + 1];
        for j in 0..=k {
            if j == 0 {
                next[1] += power[0];
            } else {
                next[j + 1] += 0.5 * power[j];
                next[j - 1] += 0.5 * power[j];
            }
        }
        power = next;
    }
    a
}

/// Monomial coefficients of `sum_j a_j T_j(t)`, by `T_1 = t`, `T_{j+1} = 2 t T_j - T_{j-1}`
/// (integer coefficients, exact in f64 at these degrees).
fn from_chebyshev(a: &[f64]) -> Vec<f64> {
    let m = a.len();
    let mut out = vec![0.0; m];
    let (mut prev, mut cur) = (vec![0.0; m + 1], vec![0.0; m + 1]);
    cur[0] = 1.0;
    for (j, &aj) in a.iter().enumerate() {
        for k in 0..m {
            out[k] += aj * cur[k];
        }
        let mut next = vec![0.0; m + 1];
        if j == 0 {
            next[1] = 1.0;
        } else {
            for k in 0..m {
                next[k + 1] = 2.0 * cur[k] - prev[k + 1];
            }
            next[0] = -prev[0];
        }
        prev = std::mem::replace(&mut cur, next);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hertz_intervals_are_the_widest_each_degree_serves() {
        // Least degrees with the dropped Chebyshev terms below a quarter unit, worked out
        // in exact rational arithmetic (Python fractions) when the routine was written:
        // Hertz needs 9 on |x| <= 1/16 in f64 and 4 in f32; p = 5/2 needs 6 on 1/64.
        let f64_hertz = SmallStrain::<f64>::for_law(ContactLaw::Hertz).unwrap();
        assert_eq!((f64_hertz.radius, f64_hertz.needed_degree()), (1.0 / 16.0, 9));
        assert_eq!(f64_hertz.inner_radius, 1.0 / 256.0);
        let f32_hertz = SmallStrain::<f32>::for_law(ContactLaw::Hertz).unwrap();
        assert_eq!(f32_hertz.inner_radius, 1.0 / 128.0);
        assert_eq!((f32_hertz.radius, f32_hertz.needed_degree()), (1.0 / 16.0, 4));
        assert_eq!(SmallStrain::<f64>::new(1.5, 1.0 / 32.0).unwrap().needed_degree(), 7);
        assert_eq!(SmallStrain::<f64>::new(2.5, 1.0 / 64.0).unwrap().needed_degree(), 6);
        assert!(SmallStrain::<f64>::new(1.5, 1.0 / 8.0).is_none());
    }

    #[test]
    fn integer_exponents_give_their_exact_polynomial() {
        // p = 2: P(x) = 2 + x; p = 1: P = 1 (the force is linear in u).
        let two = SmallStrain::<f64>::new(2.0, 1.0 / 8.0).unwrap();
        assert_eq!((two.needed_degree(), two.coefficients[0], two.coefficients[1]), (1, 2.0, 1.0));
        assert_eq!(SmallStrain::<f64>::new(1.0, 1.0 / 8.0).unwrap().needed_degree(), 0);
        // p = 6 has P of degree 5, above f32's 4: a narrower interval, where x^5 is below
        // the rounding.
        let six = SmallStrain::<f32>::for_law(ContactLaw::HalfInteger { twice_p: 12 }).unwrap();
        assert!(six.radius < 1.0 / 8.0 && six.needed_degree() == 4, "{six:?}");
    }

    #[test]
    fn chebyshev_round_trip_is_exact_for_a_short_polynomial() {
        let s = [0.25, -0.5, 0.125, 1.0, -2.0];
        assert_eq!(from_chebyshev(&to_chebyshev(&s)), s);
    }
}
