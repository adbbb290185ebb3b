//! Displacement-form contact forces.
//!
//! For contact `k` with static overlap `delta_k` and compression increment
//! `u_k = psi_k - psi_{k+1}`, the *dynamic* force is
//! `g_k = eta * max(0, delta_k + u_k)^p - eta * delta_k^p`; gravity and the static part
//! cancel exactly, so at rest every `g_k` is exactly zero in any precision.
//!
//! Subtracting two nearly equal powers would lose all the signal (u is often 1e-6 of
//! delta), so each law computes the difference directly:
//! - Hertz, p = 3/2: `a^(3/2) - b^(3/2) = u (a + sqrt(ab) + b) / (sqrt a + sqrt b)`, one
//!   square root per contact;
//! - half-integer p = k/2 (p = 1, 2, 5/2, ...): with `s = sqrt a`, `t = sqrt b`,
//!   `s^k - t^k = u/(s + t) * sum_{i<k} s^i t^(k-1-i)`, also square roots only, so it runs
//!   in f64 on GPUs whose f64 has no pow/exp/log;
//! - any other p >= 1: `b^p * expm1(p * ln1p(u/b))`, accurate for small `u/b`.
//!
//! A contact whose overlap would be negative is open (no tension): its dynamic force is
//! `-eta delta^p`, which cancels the static load it carried.

use crate::real::Real;

/// How the dynamic force of a contact is evaluated; chosen once from the exponent p.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ContactLaw {
    /// p = 3/2.
    Hertz,
    /// p = twice_p / 2 for an integer twice_p >= 2 other than 3.
    HalfInteger { twice_p: u32 },
    /// Any other p >= 1.
    General { p: f64 },
}

impl ContactLaw {
    /// The cheapest exact form for exponent `p`.
    pub fn for_exponent(p: f64) -> ContactLaw {
        let twice = 2.0 * p;
        if twice == 3.0 {
            ContactLaw::Hertz
        } else if twice.fract() == 0.0 && (2.0..=64.0).contains(&twice) {
            ContactLaw::HalfInteger { twice_p: twice as u32 }
        } else {
            ContactLaw::General { p }
        }
    }

    /// Whether the law needs only square roots (so an f64 GPU kernel can evaluate it).
    pub fn is_sqrt_only(self) -> bool {
        !matches!(self, ContactLaw::General { .. })
    }
}

/// Dynamic force of a Hertz contact: `eta [(delta+u)_+^(3/2) - delta^(3/2)]`.
///
/// `static_force` is `eta delta^(3/2)`, the load the contact carries at rest.
#[inline(always)]
pub fn hertz_force<T: Real>(u: T, delta: T, sqrt_delta: T, static_force: T, eta: T) -> T {
    hertz_force_at(u, (delta + u).max(T::zero()).sqrt(), delta, sqrt_delta, static_force, eta)
}

/// [`hertz_force`] given `s = sqrt(max(0, delta + u))`.
#[inline(always)]
fn hertz_force_at<T: Real>(u: T, s: T, delta: T, sqrt_delta: T, static_force: T, eta: T) -> T {
    let a = delta + u;
    let increment = eta * u * (a + s * sqrt_delta + delta) / (s + sqrt_delta);
    // A select, never a branch: LLVM would otherwise load eta and sqrt_delta under a mask.
    std::hint::select_unpredictable(a > T::zero(), increment, -static_force)
}

/// Dynamic force for p = twice_p / 2 with square roots only.
#[inline(always)]
pub fn half_integer_force<T: Real>(
    u: T,
    delta: T,
    sqrt_delta: T,
    static_force: T,
    eta: T,
    twice_p: u32,
) -> T {
    let s = (delta + u).max(T::zero()).sqrt();
    half_integer_force_at(u, s, delta, sqrt_delta, static_force, eta, twice_p)
}

/// [`half_integer_force`] given `s = sqrt(max(0, delta + u))`.
#[inline(always)]
fn half_integer_force_at<T: Real>(u: T, s: T, delta: T, t: T, static_force: T, eta: T, twice_p: u32) -> T {
    let a = delta + u;
    // S_k = sum_{i<k} s^i t^(k-1-i) by S_1 = 1, S_{m+1} = s^m + t S_m.
    let mut sum = T::one();
    let mut s_pow = s;
    for _ in 1..twice_p {
        sum = s_pow + t * sum;
        s_pow *= s;
    }
    let increment = eta * u * sum / (s + t);
    std::hint::select_unpredictable(a > T::zero(), increment, -static_force)
}

/// Dynamic force for any p >= 1 through `expm1(p ln1p(u/delta))`.
#[inline(always)]
pub fn general_force<T: Real>(u: T, delta: T, static_force: T, eta: T, p: T) -> T {
    if delta == T::zero() {
        return eta * u.max(T::zero()).powf(p);
    }
    let x = u / delta;
    if x <= -T::one() {
        -static_force
    } else {
        static_force * (p * x.ln_1p()).exp_m1()
    }
}

/// Evaluates `$body` with `$law` bound to the [`Law`] of `$chain` (a `ChainConstants`),
/// so that hot loops are compiled once per law.
macro_rules! with_law {
    ($chain:expr, $law:ident => $body:expr) => {
        match $chain.law {
            $crate::model::ContactLaw::Hertz => {
                let $law = $crate::model::forces::Hertz;
                $body
            }
            $crate::model::ContactLaw::HalfInteger { twice_p } => {
                let $law = $crate::model::forces::HalfInteger(twice_p);
                $body
            }
            $crate::model::ContactLaw::General { .. } => {
                let $law = $crate::model::forces::General($chain.exponent);
                $body
            }
        }
    };
}

pub(crate) use with_law;

/// A force law as the hot loops see it: `force(u, delta, sqrt(delta), eta delta^p, eta)`.
pub trait Law<T: Real>: Copy {
    fn force(self, u: T, delta: T, sqrt_delta: T, static_force: T, eta: T) -> T;
    /// The part of [`Law::force_and_shape_at`] that takes longest, for an overlap
    /// `a >= 0`: `sqrt(a)` for the square-root laws, `a` itself for the general law. The
    /// general pass takes it some contacts ahead of the rest of the force.
    fn root(self, a: T) -> T;
    /// [`Law::root`] of the overlap `max(0, delta + u)` of a contact compressed by `u`
    /// beyond its static overlap `delta`.
    #[inline(always)]
    fn overlap_root(self, delta: T, u: T) -> T {
        self.root((delta + u).max(T::zero()))
    }
    /// The force and `max(0, delta + u)^(p-1)` (the elastic stiffness over `p eta`, which
    /// the hertz damping law scales), given `root` of `max(0, delta + u)`.
    fn force_and_shape_at(self, u: T, root: T, delta: T, sqrt_delta: T, static_force: T, eta: T) -> (T, T);
}

/// p = 3/2, see [`hertz_force`].
#[derive(Clone, Copy)]
pub struct Hertz;

/// p = k/2, see [`half_integer_force`].
#[derive(Clone, Copy)]
pub struct HalfInteger(pub u32);

/// Any p, see [`general_force`].
#[derive(Clone, Copy)]
pub struct General<T>(pub T);

impl<T: Real> Law<T> for Hertz {
    #[inline(always)]
    fn force(self, u: T, delta: T, sqrt_delta: T, static_force: T, eta: T) -> T {
        hertz_force(u, delta, sqrt_delta, static_force, eta)
    }
    #[inline(always)]
    fn root(self, a: T) -> T {
        a.sqrt()
    }
    /// The shape is the root: `sqrt(delta + u)` is the hertz force's own.
    #[inline(always)]
    fn force_and_shape_at(self, u: T, s: T, delta: T, sqrt_delta: T, static_force: T, eta: T) -> (T, T) {
        (hertz_force_at(u, s, delta, sqrt_delta, static_force, eta), s)
    }
}

impl<T: Real> Law<T> for HalfInteger {
    #[inline(always)]
    fn force(self, u: T, delta: T, sqrt_delta: T, static_force: T, eta: T) -> T {
        half_integer_force(u, delta, sqrt_delta, static_force, eta, self.0)
    }
    #[inline(always)]
    fn root(self, a: T) -> T {
        a.sqrt()
    }
    #[inline(always)]
    fn force_and_shape_at(self, u: T, s: T, delta: T, sqrt_delta: T, static_force: T, eta: T) -> (T, T) {
        let mut shape = T::one();
        for _ in 2..self.0 {
            shape *= s;
        }
        (half_integer_force_at(u, s, delta, sqrt_delta, static_force, eta, self.0), shape)
    }
}

impl<T: Real> Law<T> for General<T> {
    #[inline(always)]
    fn force(self, u: T, delta: T, _sqrt_delta: T, static_force: T, eta: T) -> T {
        general_force(u, delta, static_force, eta, self.0)
    }
    #[inline(always)]
    fn root(self, a: T) -> T {
        a
    }
    #[inline(always)]
    fn force_and_shape_at(self, u: T, a: T, delta: T, _sqrt_delta: T, static_force: T, eta: T) -> (T, T) {
        (general_force(u, delta, static_force, eta, self.0), a.powf(self.0 - T::one()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn direct(u: f64, delta: f64, p: f64, eta: f64) -> f64 {
        eta * ((delta + u).max(0.0).powf(p) - delta.powf(p))
    }

    #[test]
    fn laws_agree_with_the_direct_difference_where_it_is_accurate() {
        let eta = 5657.0;
        for &p in &[1.0, 1.5, 2.0, 2.5, 1.3, 3.7] {
            let law = ContactLaw::for_exponent(p);
            for &delta in &[0.0, 3e-3, 0.3, 0.9] {
                for &u in &[-2.0, -0.5, -1e-3, 1e-3, 0.2, 1.5] {
                    let sf = eta * f64::powf(delta, p);
                    let sd = f64::sqrt(delta);
                    let got = match law {
                        ContactLaw::Hertz => hertz_force(u, delta, sd, sf, eta),
                        ContactLaw::HalfInteger { twice_p } => {
                            half_integer_force(u, delta, sd, sf, eta, twice_p)
                        }
                        ContactLaw::General { p } => general_force(u, delta, sf, eta, p),
                    };
                    let want = direct(u, delta, p, eta);
                    assert!(
                        (got - want).abs() <= 1e-12 * (1.0 + want.abs()),
                        "p={p} delta={delta} u={u}: {got} vs {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn hertz_force_of_tiny_increment_keeps_full_relative_accuracy() {
        // delta^(3/2) differences lose ~9 digits for u = 1e-9 delta; the factored form must not.
        let delta = 0.3_f64;
        let u = 1e-9 * delta;
        let got = hertz_force(u, delta, delta.sqrt(), delta.powf(1.5), 1.0);
        let linear = 1.5 * delta.sqrt() * u; // first order; second order is 1e-9 smaller
        assert!((got / linear - 1.0).abs() < 1e-8);
        let got32 = hertz_force(u as f32, delta as f32, (delta as f32).sqrt(), 0.0, 1.0f32);
        assert!((got32 as f64 / linear - 1.0).abs() < 1e-6);
    }

    #[test]
    fn zero_increment_gives_exactly_zero_force() {
        for &delta in &[0.0f32, 1e-3, 0.5] {
            assert_eq!(hertz_force(0.0, delta, delta.sqrt(), delta.powf(1.5), 5657.0), 0.0);
            assert_eq!(half_integer_force(0.0, delta, delta.sqrt(), delta, 5657.0, 2), 0.0);
        }
    }
}
