//! [`Chain`]: a validated [`ChainSpec`] resolved into masses, the exact static equilibrium
//! and per-contact constants, and [`ChainConstants`], the same in the integration precision.

use crate::error::Result;
use crate::model::forces::{ContactLaw, Law};
use crate::model::params::{Bottom, ChainSpec};
use crate::real::Real;

/// A chain ready to integrate, in f64.
#[derive(Clone, Debug)]
pub struct Chain {
    pub spec: ChainSpec,
    pub law: ContactLaw,
    /// Mass of grain j at index j-1.
    pub mass: Vec<f64>,
    /// Static load of contact k, `L_k = g sum_{j<=k} m_j`, at index k-1 (N entries; the
    /// last is the wall contact, unused with a free bottom).
    pub load: Vec<f64>,
    /// Static overlap `delta_k = (L_k / eta)^(1/p)`.
    pub delta: Vec<f64>,
}

impl Chain {
    /// Validates `spec` and computes its exact static equilibrium.
    pub fn new(spec: &ChainSpec) -> Result<Chain> {
        spec.validate()?;
        let n = spec.grains;
        let mass: Vec<f64> = (1..=n).map(|j| spec.mass_of(j)).collect();
        let mut load = Vec::with_capacity(n);
        let mut above = 0.0;
        for &m in &mass {
            above += m;
            load.push(spec.gravity * above);
        }
        let delta = load.iter().map(|&l| (l / spec.eta).powf(1.0 / spec.exponent)).collect();
        Ok(Chain { spec: spec.clone(), law: ContactLaw::for_exponent(spec.exponent), mass, load, delta })
    }

    pub fn grains(&self) -> usize {
        self.mass.len()
    }

    /// Whether contact N (grain N on the wall) exists.
    pub fn has_wall(&self) -> bool {
        self.spec.bottom == Bottom::Wall
    }

    /// Linear stiffness `p eta delta^(p-1)` of each contact at rest.
    pub fn static_stiffness(&self) -> impl Iterator<Item = f64> + '_ {
        let (p, eta) = (self.spec.exponent, self.spec.eta);
        self.delta.iter().map(move |&d| p * eta * d.powf(p - 1.0))
    }

    /// The initial state: equilibrium at rest, then the impulse grain kicked downwards.
    pub fn initial_state<T: Real>(&self) -> (Vec<T>, Vec<T>) {
        let n = self.grains();
        let mut v = vec![T::zero(); n];
        v[self.spec.impulse_grain - 1] = T::of(self.spec.impulse);
        (vec![T::zero(); n], v)
    }

    /// The chain's constants in precision `T`.
    pub fn constants<T: Real>(&self) -> ChainConstants<T> {
        ChainConstants {
            law: self.law,
            wall: self.has_wall(),
            eta: T::of(self.spec.eta),
            exponent: T::of(self.spec.exponent),
            inv_mass: self.mass.iter().map(|&m| T::of(1.0 / m)).collect(),
            delta: self.delta.iter().map(|&d| T::of(d)).collect(),
            sqrt_delta: self.delta.iter().map(|&d| T::of(d.sqrt())).collect(),
            static_force: self.load.iter().map(|&l| T::of(l)).collect(),
        }
    }
}

/// Per-grain and per-contact constants in the integration precision: what a kernel reads.
#[derive(Clone, Debug)]
pub struct ChainConstants<T> {
    pub law: ContactLaw,
    pub wall: bool,
    pub eta: T,
    pub exponent: T,
    pub inv_mass: Vec<T>,
    pub delta: Vec<T>,
    pub sqrt_delta: Vec<T>,
    /// `eta delta^p`, which equals the static load exactly; stored as the load.
    pub static_force: Vec<T>,
}

impl<T: Real> ChainConstants<T> {
    pub fn grains(&self) -> usize {
        self.inv_mass.len()
    }

    /// Dynamic contact forces into `g[1..=N]` (`g[k]` is contact k, 1-based), with
    /// `g[0] = 0` for the free top and `g[N] = 0` with a free bottom. `g` has N + 1 entries.
    #[inline(always)]
    pub fn contact_forces(&self, psi: &[T], g: &mut [T]) {
        crate::model::forces::with_law!(self, law => self.contact_forces_with(psi, g, law))
    }

    /// Slices are cut to N first so the loop carries no bounds checks and vectorises.
    #[inline(always)]
    fn contact_forces_with<L: Law<T>>(&self, psi: &[T], g: &mut [T], law: L) {
        let n = self.grains();
        let (psi, g) = (&psi[..n], &mut g[..n + 1]);
        let (d, sd, sf) = (&self.delta[..n], &self.sqrt_delta[..n], &self.static_force[..n]);
        let eta = self.eta;
        g[0] = T::zero();
        for k in 0..n - 1 {
            g[k + 1] = law.force(psi[k] - psi[k + 1], d[k], sd[k], sf[k], eta);
        }
        g[n] = if self.wall { law.force(psi[n - 1], d[n - 1], sd[n - 1], sf[n - 1], eta) } else { T::zero() };
    }

    /// Calls `then(j, a_j, &mut x[j])` for each grain j in order, with its acceleration
    /// for displacements `x`, right after the contact below j is evaluated: `then` may
    /// overwrite `x[j]`, which no later contact reads. The single-pass form of
    /// [`ChainConstants::accelerations`], with the same arithmetic: LLVM vectorises it,
    /// the force carried from grain to grain as a first-order recurrence.
    #[inline(always)]
    pub fn for_each_acceleration<L: Law<T>>(
        &self,
        x: &mut [T],
        law: L,
        mut then: impl FnMut(usize, T, &mut T),
    ) {
        let n = self.grains();
        let x = &mut x[..n];
        let (d, sd, sf, inv_mass) =
            (&self.delta[..n], &self.sqrt_delta[..n], &self.static_force[..n], &self.inv_mass[..n]);
        let eta = self.eta;
        let mut g_above = T::zero();
        for j in 0..n - 1 {
            let g = law.force(x[j] - x[j + 1], d[j], sd[j], sf[j], eta);
            then(j, (g_above - g) * inv_mass[j], &mut x[j]);
            g_above = g;
        }
        let last = n - 1;
        let g = if self.wall { law.force(x[last], d[last], sd[last], sf[last], eta) } else { T::zero() };
        then(last, (g_above - g) * inv_mass[last], &mut x[last]);
    }

    /// Accelerations `psi_j'' = (g_{j-1} - g_j) / m_j`, using `g` (N + 1 entries) as scratch.
    #[inline(always)]
    pub fn accelerations(&self, psi: &[T], g: &mut [T], acc: &mut [T]) {
        self.contact_forces(psi, g);
        let n = self.grains();
        let (g, acc, inv_mass) = (&g[..n + 1], &mut acc[..n], &self.inv_mass[..n]);
        for j in 0..n {
            acc[j] = (g[j] - g[j + 1]) * inv_mass[j];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equilibrium_load_is_the_weight_above_each_contact() {
        let chain = Chain::new(&ChainSpec { grains: 10, ..ChainSpec::default_small() }).unwrap();
        assert_eq!(chain.load[0], 1.0);
        assert_eq!(chain.load[9], 10.0);
        let d = chain.delta[9];
        assert!((5657.0 * d.powf(1.5) - 10.0).abs() < 1e-12);
    }

    #[test]
    fn rest_state_has_exactly_zero_acceleration() {
        let chain = Chain::new(&ChainSpec::default()).unwrap();
        let c = chain.constants::<f32>();
        let n = chain.grains();
        let (psi, mut g, mut a) = (vec![0.0f32; n], vec![0.0; n + 1], vec![1.0; n]);
        c.accelerations(&psi, &mut g, &mut a);
        assert!(a.iter().all(|&x| x == 0.0));
    }
}
