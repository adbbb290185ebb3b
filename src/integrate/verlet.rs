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
        let mut force = vec![T::zero(); n];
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
    #[inline]
    pub fn verlet_step(&mut self, chain: &ChainConstants<T>, state: &mut State<T>) {
        let n = chain.grains();
        let (psi, v, acc) = (&mut state.psi[..n], &mut state.v[..n], &mut self.acc[..n]);
        let (dt, half_dt) = (self.dt, self.half_dt);
        for j in 0..n {
            v[j] += half_dt * acc[j];
            psi[j] += dt * v[j];
        }
        chain.accelerations(psi, &mut self.force, acc);
        for j in 0..n {
            v[j] += half_dt * acc[j];
        }
    }
}

impl<T: Real> FixedStep<T> for Verlet<T> {
    fn advance(&mut self, chain: &ChainConstants<T>, state: &mut State<T>, steps: u64) {
        for _ in 0..steps {
            self.verlet_step(chain, state);
        }
        self.stats.steps += steps;
        self.stats.force_evaluations += steps;
    }

    fn stats(&self) -> Stats {
        self.stats
    }
}
