//! Fixed-step velocity Verlet (kick-drift-kick). CPU twin of the `verlet` kernel.

use crate::integrate::{FixedStep, State, Stats};
use crate::model::chain::Power;
use crate::model::ChainConstants;
use crate::real::Real;

/// Velocity Verlet with step `dt`. It keeps the accelerations of the current state, so
/// each step costs one force evaluation.
///
/// Where forces depend on velocity (damping, drag) the new accelerations need the new
/// velocities, which they determine; the scheme evaluates them with the Euler-predicted
/// `v + dt a` instead (the half-kicked velocity plus another half kick), so the error is
/// still O(dt^3) per step: second order, measured in tests/general_chains.rs. The work
/// of dampers and drive is summed by the trapezoidal rule over the same evaluations.
pub struct Verlet<T> {
    dt: T,
    half_dt: T,
    acc: Vec<T>,
    /// The general path's: power at the last evaluation, and force scratch.
    power: Power,
    force: Vec<T>,
    stats: Stats,
}

impl<T: Real> Verlet<T> {
    pub fn new(chain: &ChainConstants<T>, state: &State<T>, dt: f64) -> Verlet<T> {
        let n = chain.grains();
        let mut acc = vec![T::zero(); n];
        let mut force = vec![T::zero(); n + 1];
        let power = chain.dynamics(&state.psi, &state.v, 0.0, &mut force, &mut acc);
        Verlet {
            dt: T::of(dt),
            half_dt: T::of(0.5 * dt),
            acc,
            power,
            force,
            stats: Stats { force_evaluations: 1, ..Stats::default() },
        }
    }

    /// The general path: one step at a time, for chains whose forces depend on velocity
    /// or time. `v_half = v + dt/2 a; psi += dt v_half; a = A(psi, v_half + dt/2 a, t + dt);
    /// v = v_half + dt/2 a`.
    #[inline(always)]
    fn run_general(&mut self, chain: &ChainConstants<T>, state: &mut State<T>, steps: u64) {
        let n = chain.grains();
        let (dt, h) = (self.dt, self.half_dt);
        let mut predicted = vec![T::zero(); n];
        for s in 1..=steps {
            let t = (self.stats.steps + s) as f64 * dt.f64();
            for (((v, psi), &a), pred) in
                state.v.iter_mut().zip(&mut state.psi).zip(&self.acc).zip(&mut predicted)
            {
                *v += h * a;
                *psi = (*psi + dt * *v).flush_tiny();
                *pred = *v + h * a;
            }
            let power = chain.dynamics(&state.psi, &predicted, t, &mut self.force, &mut self.acc);
            for j in 0..n {
                state.v[j] += h * self.acc[j];
            }
            state.dissipated += h.f64() * (self.power.dissipated + power.dissipated);
            state.drive_work += h.f64() * (self.power.drive + power.drive);
            self.power = power;
        }
    }

    /// One step: `v += dt/2 a; psi += dt v; a = F(psi)/m; v += dt/2 a`.
    pub fn verlet_step(&mut self, chain: &ChainConstants<T>, state: &mut State<T>) {
        self.run(chain, state, 1);
    }

    /// `steps` steps. Between two steps the closing half kick of one and the opening
    /// half kick and drift of the next share one pass over the grains with the force
    /// evaluation ([`ChainConstants::for_each_acceleration`]); the arithmetic, and so
    /// every rounding, is that of separate velocity Verlet steps (tests/cpu_simd.rs). One
    /// pass keeps the divide and square-root unit busy while the kicks and drifts run
    /// beside it: f64 went from 5.4e8 to 6.7e8 grain-steps/s per core (BENCHMARKS.md).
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
        crate::model::forces::with_law!(chain, law => {
            for _ in 1..steps {
                chain.for_each_acceleration(psi, law, |j, a, psi_j| {
                    let closing = v[j] + h * a;
                    v[j] = closing + h * a;
                    *psi_j = (*psi_j + dt * v[j]).flush_tiny();
                });
            }
            // The last step's closing half kick, keeping the accelerations for the next call.
            chain.for_each_acceleration(psi, law, |j, a, _| {
                acc[j] = a;
                v[j] += h * a;
            });
        });
    }
}

impl<T: Real> FixedStep<T> for Verlet<T> {
    fn advance(&mut self, chain: &ChainConstants<T>, state: &mut State<T>, steps: u64) {
        if chain.general.is_some() {
            crate::integrate::simd::dispatch!(
                T::PREFERS_512_BIT_VECTORS,
                self.run_general(chain, state, steps)
            );
        } else {
            crate::integrate::simd::dispatch!(T::PREFERS_512_BIT_VECTORS, self.run(chain, state, steps));
        }
        self.stats.steps += steps;
        self.stats.force_evaluations += steps;
    }

    fn stats(&self) -> Stats {
        self.stats
    }
}
