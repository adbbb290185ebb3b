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

/// Series coefficients [`PotentialShape`] keeps: enough for |x| < 0.3 to full precision.
const HEAD: usize = 32;

/// `phi` for one exponent, with the first coefficients of its power series computed once
/// (each by a division): a chain's energy evaluates it at every contact. The coefficients
/// are those of the recurrence, so every value is what the recurrence alone would give.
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

    /// `phi(x)`.
    pub fn at(&self, x: f64) -> f64 {
        let p = self.p;
        if x <= -1.0 {
            return -1.0 / (p + 1.0) - x;
        }
        if x.abs() < 0.5 {
            // phi = sum_{n>=2} c_n x^n.
            let mut c = self.head[0];
            let mut xn = x * x;
            let mut sum = 0.0;
            for n in 2..400 {
                let term = c * xn;
                sum += term;
                if term.abs() <= 1e-18 * sum.abs() {
                    break;
                }
                c = match self.head.get(n - 1) {
                    Some(&next) => next,
                    None => c * next_ratio(p, n),
                };
                xn *= x;
            }
            return sum;
        }
        ((1.0 + x).powf(p + 1.0) - 1.0) / (p + 1.0) - x
    }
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
    let phi = PotentialShape::new(p);
    let contact =
        |k: usize, u: f64| contact_potential(&phi, chain.eta[k], chain.energy_scale[k], chain.delta[k], u);
    // A driven wall's displacement into the chain at t (0 for a fixed one).
    let wall = |end: End| match &chain.spec.drive {
        Some(d) if d.end == end => d.signal.at(t).0,
        _ => 0.0,
    };
    let mut e = 0.0;
    for k in 0..n - 1 {
        e += contact(k, psi[k].f64() - psi[k + 1].f64());
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn potential_shape_table_gives_the_recurrences_values_bit_for_bit() {
        // The series with every coefficient from the recurrence, as before the table.
        fn by_recurrence(x: f64, p: f64) -> f64 {
            let (mut c, mut xn, mut sum) = (p / 2.0, x * x, 0.0);
            for n in 2..400 {
                let term = c * xn;
                sum += term;
                if term.abs() <= 1e-18 * sum.abs() {
                    break;
                }
                c *= (p - n as f64 + 1.0) / (n as f64 + 1.0);
                xn *= x;
            }
            sum
        }
        for &p in &[1.0, 1.5, 2.0, 2.5, 2.3] {
            let phi = PotentialShape::new(p);
            // Up to |x| near 0.5, which takes more terms than the table holds.
            for &x in &[1e-12, -3e-7, 1e-3, -0.01, 0.1, -0.25, 0.3, 0.49, -0.499] {
                assert_eq!(phi.at(x).to_bits(), by_recurrence(x, p).to_bits(), "p={p} x={x}");
            }
        }
    }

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
