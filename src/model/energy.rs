//! Energy relative to equilibrium, which every integrator must conserve:
//!
//! `E = sum_j m_j v_j^2 / 2 + sum_k eta/(p+1) [ (delta_k+u_k)_+^(p+1) - delta_k^(p+1) ]
//!      - sum_k eta delta_k^p u_k`.
//!
//! Each contact's term is second order in `u_k`; evaluated naively it would be the
//! difference of numbers 1/u larger, so it is computed as `eta delta^(p+1) phi(u/delta)`
//! with `phi(x) = ((1+x)^(p+1) - 1)/(p+1) - x`, by its power series for small |x|.
//! Energies are always computed in f64.

use crate::model::chain::Chain;
use crate::model::End;
use crate::real::Real;

/// `phi(x) = ((1+x)_+^(p+1) - 1)/(p+1) - x`, accurate to a few ulps for all x.
pub fn potential_shape(x: f64, p: f64) -> f64 {
    PotentialShape::new(p).at(x)
}

/// Series coefficients [`PotentialShape`] keeps: all that |x| < 1/2 needs (the first
/// dropped term is below `c_2 x^2 2^-64`: for p <= 4 no coefficient exceeds `c_2`).
const HEAD: usize = 64;

/// `|x| <= NEAR` needs only the first [`NEAR_TERMS`] (the first dropped term below
/// `c_2 x^2 (1/4)^32`, again under 2^-64 of the first).
const NEAR: f64 = 0.25;
const NEAR_TERMS: usize = 32;

/// `phi` for one exponent, with the first coefficients of its power series computed once
/// (each by a division): a chain's energy evaluates it at every contact.
pub struct PotentialShape {
    p: f64,
    /// `c_2, c_3, ...`: `c_2 = p/2`, `c_{n+1} = c_n (p - n + 1)/(n + 1)`.
    head: [f64; HEAD],
}

impl PotentialShape {
    pub fn new(p: f64) -> PotentialShape {
        let mut head = [p / 2.0; HEAD];
        for i in 1..HEAD {
            head[i] = head[i - 1] * next_ratio(p, i + 1);
        }
        PotentialShape { p, head }
    }

    /// `phi(x)`: the power series for |x| < 1/2 (by Horner's rule, whose rounding is a few
    /// ulps where the terms shrink this fast), the closed form beyond, where its
    /// cancellation costs no more than a few bits.
    pub fn at(&self, x: f64) -> f64 {
        let p = self.p;
        if self.covers(x) {
            self.near(x)
        } else if x <= -1.0 {
            -1.0 / (p + 1.0) - x
        } else if x.abs() < 0.5 {
            series(&self.head, x)
        } else {
            ((1.0 + x).powf(p + 1.0) - 1.0) / (p + 1.0) - x
        }
    }

    /// Whether [`PotentialShape::near`] gives `phi(x)` (false for NaN).
    #[inline(always)]
    fn covers(&self, x: f64) -> bool {
        x.abs() <= NEAR
    }

    /// `phi(x)` for `|x| <= NEAR`: a fixed number of terms and no branch, so that a loop
    /// over the contacts vectorises (a series summed until its terms stop counting does not).
    #[inline(always)]
    fn near(&self, x: f64) -> f64 {
        series(&self.head[..NEAR_TERMS], x)
    }
}

/// `sum_n c[n] x^(n+2)`: [`horner`] times `x^2`.
#[inline(always)]
fn series(c: &[f64], x: f64) -> f64 {
    horner(c, x) * (x * x)
}

/// `sum_n c[n] x^n` by Horner's rule in fused multiply-adds (one instruction where the
/// caller is compiled with FMA, a correctly rounded call otherwise: the same value).
#[inline(always)]
fn horner(c: &[f64], x: f64) -> f64 {
    c.iter().rev().fold(0.0, |h, &c| h.mul_add(x, c))
}

/// `c_{n+1} / c_n = (p - n + 1)/(n + 1)`.
fn next_ratio(p: f64, n: usize) -> f64 {
    (p - n as f64 + 1.0) / (n as f64 + 1.0)
}

/// `eta delta^(p+1)`, the energy scale of a contact with static overlap `delta`.
pub fn energy_scale(eta: f64, p: f64, delta: f64) -> f64 {
    eta * delta.powf(p + 1.0)
}

/// Potential energy stored in contact with static overlap `delta`, energy scale `scale`
/// ([`energy_scale`]) and increment `u`, relative to its equilibrium.
pub fn contact_potential(phi: &PotentialShape, eta: f64, scale: f64, delta: f64, u: f64) -> f64 {
    let p = phi.p;
    if delta == 0.0 {
        return eta / (p + 1.0) * u.max(0.0).powf(p + 1.0);
    }
    scale * phi.at(u / delta)
}

/// Total energy of the state `(psi, v)` of `chain` at time `t`, relative to equilibrium.
/// `t` places a driven wall; it is unused otherwise. Inlined by force, so that a caller
/// compiled for wider vectors runs the contacts' passes in them.
#[inline(always)]
pub fn total_energy<T: Real>(chain: &Chain, psi: &[T], v: &[T], t: f64) -> f64 {
    kinetic_energy(chain, v) + potential_energy(chain, psi, t)
}

#[inline(always)]
pub fn kinetic_energy<T: Real>(chain: &Chain, v: &[T]) -> f64 {
    chain.mass.iter().zip(v).map(|(&m, &v)| 0.5 * m * v.f64() * v.f64()).sum()
}

/// Elastic energy of every contact (each eta_k), the driven top wall's included; a
/// force-driven piston stores none.
#[inline(always)]
pub fn potential_energy<T: Real>(chain: &Chain, psi: &[T], t: f64) -> f64 {
    let p = chain.spec.exponent;
    let n = chain.grains();
    let phi = PotentialShape::new(p);
    let contact =
        |k: usize, u: f64| contact_potential(&phi, chain.eta[k], chain.energy_scale[k], chain.delta[k], u);
    // A driven wall's displacement into the chain at t (0 for a fixed one).
    let wall = |end: End| match &chain.spec.drive {
        Some(d) if d.end == end => d.signal.at(t).0,
        _ => 0.0,
    };
    let mut e = between_grains(chain, &phi, &psi[..n]);
    if chain.has_wall() && !chain.has_bottom_piston() {
        // The bottom wall sits `wall` above its rest place: u = psi_N + s.
        e += contact(n - 1, psi[n - 1].f64() + wall(End::Bottom));
    }
    if let Some(top) = &chain.top {
        let scale = energy_scale(top.eta, p, top.delta);
        e += contact_potential(&phi, top.eta, scale, top.delta, wall(End::Top) - psi[0].f64());
    }
    e
}

/// The contacts between grains: those the series' head covers (nearly all, nearly always)
/// in passes that vectorise, summed in lanes; the rest (the loosely loaded top of a
/// column, open and unloaded contacts) one by one, each contact by its own `x` either way.
/// Horner's rule runs over blocks of contacts, a block's sums in registers, since each
/// contact's own is a chain of dependent operations. Term by term the energies took 6% of
/// a weak-pulse run's time (perf).
#[inline(always)]
fn between_grains<T: Real>(chain: &Chain, phi: &PotentialShape, psi: &[T]) -> f64 {
    const B: usize = 32;
    let contacts = psi.len() - 1;
    let (delta, scale) = (&chain.delta[..contacts], &chain.energy_scale[..contacts]);
    let x: Vec<f64> = (0..contacts).map(|k| (psi[k].f64() - psi[k + 1].f64()) / delta[k]).collect();
    // [`PotentialShape::near`]'s operations in its order, so that each value is the same.
    let head = &phi.head[..NEAR_TERMS];
    let mut near = vec![0.0; contacts];
    let whole = contacts / B * B;
    for (xs, out) in x[..whole].chunks_exact(B).zip(near[..whole].chunks_exact_mut(B)) {
        let mut h = [0.0f64; B];
        for &c in head.iter().rev() {
            for i in 0..B {
                h[i] = h[i].mul_add(xs[i], c);
            }
        }
        out.copy_from_slice(&h);
    }
    for k in whole..contacts {
        near[k] = horner(head, x[k]);
    }
    for ((h, &x), &scale) in near.iter_mut().zip(&x).zip(scale) {
        *h = if phi.covers(x) { scale * (*h * (x * x)) } else { 0.0 };
    }
    let mut e = crate::real::lane_sum(&near);
    for k in (0..contacts).filter(|&k| !phi.covers(x[k])) {
        let u = psi[k].f64() - psi[k + 1].f64();
        e += contact_potential(phi, chain.eta[k], scale[k], delta[k], u);
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn potential_shape_matches_direct_form_away_from_zero() {
        for &p in &[1.0, 1.5, 2.3] {
            for &x in &[-0.49, -0.2, 0.1, 0.3, 0.49, 0.51, 2.0] {
                let direct = ((1.0f64 + x).powf(p + 1.0) - 1.0) / (p + 1.0) - x;
                let got = potential_shape(x, p);
                assert!((got - direct).abs() <= 1e-13 * direct.abs(), "p={p} x={x}");
            }
            // Small x: phi ~ p x^2 / 2.
            let x = 1e-9;
            assert!((potential_shape(x, p) / (p * x * x / 2.0) - 1.0).abs() < 1e-8);
        }
    }
}
