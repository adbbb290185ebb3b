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
use crate::real::Real;

/// `phi(x) = ((1+x)_+^(p+1) - 1)/(p+1) - x`, accurate to a few ulps for all x.
pub fn potential_shape(x: f64, p: f64) -> f64 {
    if x <= -1.0 {
        return -1.0 / (p + 1.0) - x;
    }
    if x.abs() < 0.5 {
        // phi = sum_{n>=2} c_n x^n, c_2 = p/2, c_{n+1} = c_n (p - n + 1)/(n + 1).
        let mut c = p / 2.0;
        let mut xn = x * x;
        let mut sum = 0.0;
        for n in 2..400 {
            let term = c * xn;
            sum += term;
            if term.abs() <= 1e-18 * sum.abs() {
                break;
            }
            c *= (p - n as f64 + 1.0) / (n as f64 + 1.0);
            xn *= x;
        }
        return sum;
    }
    ((1.0 + x).powf(p + 1.0) - 1.0) / (p + 1.0) - x
}

/// Potential energy stored in contact with static overlap `delta` and increment `u`,
/// relative to its equilibrium.
pub fn contact_potential(eta: f64, p: f64, delta: f64, u: f64) -> f64 {
    if delta == 0.0 {
        return eta / (p + 1.0) * u.max(0.0).powf(p + 1.0);
    }
    eta * delta.powf(p + 1.0) * potential_shape(u / delta, p)
}

/// Total energy of the state `(psi, v)` of `chain` at time `t`, relative to equilibrium.
/// `t` places a driven wall; it is unused otherwise.
pub fn total_energy<T: Real>(chain: &Chain, psi: &[T], v: &[T], t: f64) -> f64 {
    kinetic_energy(chain, v) + potential_energy(chain, psi, t)
}

pub fn kinetic_energy<T: Real>(chain: &Chain, v: &[T]) -> f64 {
    chain.mass.iter().zip(v).map(|(&m, &v)| 0.5 * m * v.f64() * v.f64()).sum()
}

/// Elastic energy of every contact (each eta_k), the driven top wall's included; a
/// force-driven piston stores none.
pub fn potential_energy<T: Real>(chain: &Chain, psi: &[T], t: f64) -> f64 {
    let p = chain.spec.exponent;
    let n = chain.grains();
    let wall = chain.spec.drive.as_ref().map(|d| d.signal.at(t).0).unwrap_or(0.0);
    let mut e = 0.0;
    for k in 0..n {
        let below = if k + 1 < n {
            psi[k + 1].f64()
        } else if chain.has_wall() && !chain.has_bottom_piston() {
            let driven = chain.spec.drive.as_ref().is_some_and(|d| d.end == crate::model::End::Bottom);
            if driven {
                -wall
            } else {
                0.0
            }
        } else {
            break;
        };
        e += contact_potential(chain.eta[k], p, chain.delta[k], psi[k].f64() - below);
    }
    if let Some(top) = &chain.top {
        e += contact_potential(top.eta, p, top.delta, wall - psi[0].f64());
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
