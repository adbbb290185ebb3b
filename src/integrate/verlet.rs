//! Fixed-step velocity Verlet (kick-drift-kick). CPU twin of the `verlet` kernel.

use crate::integrate::{FixedStep, State, Stats};
use crate::model::ChainConstants;
use crate::real::Real;

/// Velocity Verlet with step `dt`. It keeps the accelerations of the current state, so
/// each step costs one force evaluation.
pub struct Verlet<T> {
    dt: T,
    half_dt: T,
    acc: Vec<T>,
    force: Vec<T>,
    stats: Stats,
}

impl<T: Real> Verlet<T> {
    pub fn new(chain: &ChainConstants<T>, state: &State<T>, dt: f64) -> Verlet<T> {
        let n = chain.grains();
        let mut acc = vec![T::zero(); n];
        let mut force = vec![T::zero(); n + 1];
        chain.accelerations(&state.psi, &mut force, &mut acc);
        Verlet {
            dt: T::of(dt),
            half_dt: T::of(0.5 * dt),
            acc,
            force,
            stats: Stats { force_evaluations: 1, ..Stats::default() },
        }
    }

    /// One step: `v += dt/2 a; psi += dt v; a = F(psi)/m; v += dt/2 a`.
    pub fn verlet_step(&mut self, chain: &ChainConstants<T>, state: &mut State<T>) {
        self.run(chain, state, 1);
    }

    /// `steps` steps. Between two steps the closing half kick of one and the opening
    /// half kick and drift of the next share one pass over the grains with the force
    /// evaluation ([`fused_steps`]); the arithmetic, and so every rounding, is that of
    /// separate velocity Verlet steps (tests/cpu_simd.rs). One pass keeps the divide and
    /// square-root unit busy while the kicks and drifts run beside it: f64 went from
    /// 5.4e8 to 6.7e8 grain-steps/s per core (BENCHMARKS.md).
    #[inline(always)]
    fn run(&mut self, chain: &ChainConstants<T>, state: &mut State<T>, steps: u64) {
        if steps == 0 {
            return;
        }
        let n = chain.grains();
        let (psi, v, acc) = (&mut state.psi[..n], &mut state.v[..n], &mut self.acc[..n]);
        let (dt, h) = (self.dt, self.half_dt);
        for j in 0..n {
            v[j] += h * acc[j];
            psi[j] = (psi[j] + dt * v[j]).flush_tiny();
        }
        let inv_mass = &chain.inv_mass[..n];
        if steps > 1 {
            use crate::model::forces::{General, HalfInteger, Hertz};
            use crate::model::ContactLaw;
            match chain.law {
                ContactLaw::Hertz => fused_steps(chain, psi, v, steps - 1, (dt, h), Hertz),
                ContactLaw::HalfInteger { twice_p } => {
                    fused_steps(chain, psi, v, steps - 1, (dt, h), HalfInteger(twice_p))
                }
                ContactLaw::General { .. } => {
                    fused_steps(chain, psi, v, steps - 1, (dt, h), General(chain.exponent))
                }
            }
        }
        chain.contact_forces(psi, &mut self.force);
        let g = &self.force[..n + 1];
        for j in 0..n {
            let a = (g[j] - g[j + 1]) * inv_mass[j];
            acc[j] = a;
            v[j] += h * a;
        }
    }
}

impl<T: Real> FixedStep<T> for Verlet<T> {
    fn advance(&mut self, chain: &ChainConstants<T>, state: &mut State<T>, steps: u64) {
        crate::integrate::simd::dispatch!(T::PREFERS_512_BIT_VECTORS, self.run(chain, state, steps));
        self.stats.steps += steps;
        self.stats.force_evaluations += steps;
    }

    fn stats(&self) -> Stats {
        self.stats
    }
}

/// `steps` times: the closing half kick of one step, then the opening half kick and
/// drift of the next, in one pass that computes each contact force just before the grain
/// above it moves (its displacement and the one below are then still the step's).
#[inline(always)]
fn fused_steps<T: Real, L: crate::model::forces::Law<T>>(
    chain: &ChainConstants<T>,
    psi: &mut [T],
    v: &mut [T],
    steps: u64,
    (dt, h): (T, T),
    law: L,
) {
    let n = chain.grains();
    let (psi, v) = (&mut psi[..n], &mut v[..n]);
    let (d, sd, sf, inv_mass) =
        (&chain.delta[..n], &chain.sqrt_delta[..n], &chain.static_force[..n], &chain.inv_mass[..n]);
    let eta = chain.eta;
    for _ in 0..steps {
        let mut g_above = T::zero();
        for j in 0..n - 1 {
            let g = law.force(psi[j] - psi[j + 1], d[j], sd[j], sf[j], eta);
            let a = (g_above - g) * inv_mass[j];
            let closing = v[j] + h * a;
            v[j] = closing + h * a;
            psi[j] = (psi[j] + dt * v[j]).flush_tiny();
            g_above = g;
        }
        let last = n - 1;
        let g = if chain.wall { law.force(psi[last], d[last], sd[last], sf[last], eta) } else { T::zero() };
        let a = (g_above - g) * inv_mass[last];
        let closing = v[last] + h * a;
        v[last] = closing + h * a;
        psi[last] = (psi[last] + dt * v[last]).flush_tiny();
    }
}
