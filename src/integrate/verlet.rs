//! Fixed-step velocity Verlet (kick-drift-kick). CPU twin of the `verlet` kernel.

use crate::integrate::{rest, FixedStep, State, Stats};
use crate::model::chain::{InPlace, Power, AHEAD, AHEAD_F64_FULL_WIDTH, TALLY_PASSES, UNTALLIED};
use crate::model::{ChainConstants, ForceScratch};
use crate::real::{Precision, Real, Stream};

/// Velocity Verlet with step `dt`. It keeps the accelerations of the current state, so
/// each step costs one force evaluation.
///
/// Where forces depend on velocity (damping, drag) the new accelerations need the new
/// velocities, which they determine; the scheme evaluates them with the Euler-predicted
/// `v + dt a` instead (the half-kicked velocity plus another half kick), so the error is
/// still O(dt^3) per step: second order, measured in tests/general_chains.rs. The work
/// of dampers and drive is summed by the trapezoidal rule over the same evaluations.
/// There the half kicks `dt/2 a` are flushed below [`Real::TINY`] instead of the
/// displacements: dampers and drag spread velocity ahead of a pulse, where nothing else
/// would keep it out of subnormal range, and velocities made of flushed kicks keep the
/// displacements out of it too (`drift_and_predict`).
pub struct Verlet<T> {
    dt: T,
    half_dt: T,
    acc: Stream<T>,
    /// The general path's: power at the last evaluation, and the passes' arrays.
    power: Power,
    scratch: ForceScratch<T>,
    /// The general path's predicted velocities `v + dt a`; empty until a general chain is
    /// advanced.
    pred: Stream<T>,
    /// Whether the general path sums the dampers' and drag's work into
    /// [`State::dissipated`] ([`Verlet::with_dissipated_work`]).
    tallies: bool,
    stats: Stats,
}

impl<T: Real> Verlet<T> {
    pub fn new(chain: &ChainConstants<T>, state: &State<T>, dt: f64) -> Verlet<T> {
        let n = chain.grains();
        let mut acc = crate::real::zeros(n);
        let mut scratch = ForceScratch::default();
        let power = chain.dynamics(&state.psi, &state.v, 0.0, &mut scratch, &mut acc);
        Verlet {
            dt: T::of(dt),
            half_dt: T::of(0.5 * dt),
            acc,
            power,
            scratch,
            pred: Stream::default(),
            tallies: true,
            stats: Stats { force_evaluations: 1, ..Stats::default() },
        }
    }

    /// The same scheme summing the dampers' and drag's work into [`State::dissipated`]
    /// (`on`, the default) or not, for a run that records no energy: the general path
    /// then leaves their power out of its passes and [`State::dissipated`] stays as it
    /// was; the states it steps are the same bit for bit. The drive's work is summed
    /// either way.
    pub fn with_dissipated_work(mut self, on: bool) -> Verlet<T> {
        self.tallies = on;
        self
    }

    /// The general path, for chains whose forces depend on velocity or time, fused like
    /// [`Verlet::run`]: each force pass closes one step and opens the next for every
    /// grain once the contact below it is done, `v_half = v + dt/2 a; psi += dt v_half;
    /// a = A(psi, v_half + dt/2 a, t + dt); v = v_half + dt/2 a`. The pass hands each grain
    /// over once it has read the grain's displacement and predicted velocity, so the next
    /// step's overwrite them in place (the arithmetic is that of separate steps, which the
    /// GPU twin checks). Each pass takes the moving grains and the first resting one
    /// ([`rest`]).
    /// Its passes are staged `A` contacts apart ([`FixedStep::advance`] chooses), and
    /// take the dampers' power with weights `W` (passes within the steps) and `W_CLOSE`
    /// (the closing one), 1 and 0, or neither ([`UNTALLIED`]).
    #[inline(always)]
    fn run_general<const A: usize, const W: u32, const W_CLOSE: u32>(
        &mut self,
        chain: &ChainConstants<T>,
        state: &mut State<T>,
        steps: u64,
    ) {
        let Some(general) = chain.general.as_ref() else { return };
        if steps == 0 {
            return;
        }
        let n = chain.grains();
        let (dt, h) = (self.dt, self.half_dt);
        if self.pred.len() != n {
            self.pred = crate::real::zeros(n);
        }
        let mut r = rest::resting_from(chain, &[&state.psi, &state.v, &self.acc]);
        {
            // The resting grains' entries stay as these write them, zero, until a pass takes
            // them, as a pass over them would.
            let (psi, v, acc, pred) =
                (&mut state.psi[..n], &mut state.v[..n], &self.acc[..n], &mut self.pred[..n]);
            for j in 0..n {
                (v[j], psi[j], pred[j]) = drift_and_predict(v[j], psi[j], half_kick(h, acc[j]), dt);
            }
        }
        let t0 = self.stats.steps;
        // The dampers' work by the trapezoidal rule, h (P_0 + 2 (P_1 + .. + P_{steps-1}) +
        // P_steps): the passes between the first and last evaluations tally their power
        // per grain, summed every TALLY_PASSES passes and after the last of them.
        let h64 = h.f64();
        let tallied = W != UNTALLIED;
        if tallied {
            state.dissipated += h64 * self.power.dissipated;
        }
        crate::model::forces::with_law!(chain, law => {
            for s in 1..=steps {
                let t = (t0 + s) as f64 * dt.f64();
                let moving = rest::moving(r, rest::VERLET_REACH, n);
                let (psi, pred) = (&mut state.psi[..moving], &mut self.pred[..moving]);
                let v = &mut state.v[..moving];
                if s < steps {
                    let drive = chain.general_pass_into::<_, A, _, _, _, _, _, W>(general, (InPlace::<1>, InPlace::<2>), (v, psi, pred), t, &mut self.scratch, law, #[inline(always)] |j, a, v, psi, pred| {
                        let kick = half_kick(h, a);
                        (v[j], psi[j], pred[j]) = drift_and_predict(v[j] + kick, psi[j], kick, dt);
                    });
                    r = rest::advanced(r, rest::VERLET_REACH, n, &state.psi, &state.v);
                    if tallied && (s % TALLY_PASSES == 0 || s + 1 == steps) {
                        state.dissipated += 2.0 * h64 * self.scratch.take_tally();
                    }
                    state.work += h64 * (self.power.drive + drive);
                    self.power.drive = drive;
                } else {
                    let acc = &mut self.acc[..moving];
                    let power = chain.for_each_general_acceleration::<_, A, _, _, _, _, _, W_CLOSE>(general, (&*psi, &*pred), (acc, v, ()), t, &mut self.scratch, law, #[inline(always)] |j, a, acc, v, _| {
                        acc[j] = a;
                        v[j] += half_kick(h, a);
                    });
                    state.dissipated += h64 * power.dissipated;
                    state.work += h64 * (self.power.drive + power.drive);
                    self.power = power;
                }
            }
        });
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
    /// Each pass takes the moving grains and the first resting one ([`rest`]).
    #[inline(always)]
    fn run(&mut self, chain: &ChainConstants<T>, state: &mut State<T>, steps: u64) {
        // Staged in f64 only, where a pass is long enough (`chain::STAGED_FROM`):
        // measured on dev-epyc, f64 ran 1.18x faster staged, f32 as fast (BENCHMARKS.md,
        // "The conservative pass staged"; dev-zen5 gave f32 staged no steady gain).
        // On a full-width divider f64 takes `AHEAD_F64_FULL_WIDTH` instead
        // (`FixedStep::advance`).
        if T::PRECISION == Precision::F64 {
            self.run_with::<AHEAD>(chain, state, steps);
        } else {
            self.run_with::<0>(chain, state, steps);
        }
    }

    /// [`Verlet::run`] with exact forces evaluated in stages `A` contacts apart
    /// ([`ChainConstants::for_each_acceleration`]).
    #[inline(always)]
    fn run_with<const A: usize>(&mut self, chain: &ChainConstants<T>, state: &mut State<T>, steps: u64) {
        if steps == 0 {
            return;
        }
        let n = chain.grains();
        let (psi, v, acc) = (&mut state.psi[..n], &mut state.v[..n], &mut self.acc[..n]);
        let scratch = &mut self.scratch;
        let (dt, h) = (self.dt, self.half_dt);
        let mut r = rest::resting_from(chain, &[psi, v, acc]);
        for j in 0..r {
            v[j] += h * acc[j];
            psi[j] = (psi[j] + dt * v[j]).flush_tiny();
        }
        crate::model::forces::with_law!(chain, law => {
            for _ in 1..steps {
                chain.for_each_acceleration::<_, A>(&mut psi[..rest::moving(r, rest::VERLET_REACH, n)], law, scratch, |j, a, psi_j| {
                    let closing = v[j] + h * a;
                    v[j] = closing + h * a;
                    *psi_j = (*psi_j + dt * v[j]).flush_tiny();
                });
                r = rest::advanced(r, rest::VERLET_REACH, n, psi, v);
            }
            // The last step's closing half kick, keeping the accelerations for the next call.
            chain.for_each_acceleration::<_, A>(&mut psi[..rest::moving(r, rest::VERLET_REACH, n)], law, scratch, |j, a, _| {
                acc[j] = a;
                v[j] += h * a;
            });
        });
    }
}

/// Whether the staged passes take [`AHEAD_F64_FULL_WIDTH`] rather than [`AHEAD`]: f64 in
/// 512-bit vectors on a full-width divider, where both paths' passes run at that width.
fn stages_far_ahead<T: Real>() -> bool {
    T::PRECISION == Precision::F64 && crate::integrate::has_full_width_512_bit_divider()
}

/// The general path's half kick `dt/2 a`, flushed below [`Real::TINY`]: the velocities
/// are sums of these and so never subnormal (each kick a multiple of its ulp, at least
/// 2^-23 `TINY` in f32, 2^-52 `TINY` in f64), and a kick this small is dropped as the
/// flush of the velocities dropped it before (BENCHMARKS.md, "The general pass: power
/// tallied, half kicks flushed").
#[inline(always)]
fn half_kick<T: Real>(h: T, a: T) -> T {
    (h * a).flush_tiny()
}

/// The general path's opening of a step for one grain, given its velocity `v` at the
/// start of the step and its half kick: the half-kicked velocity, the drifted
/// displacement (the drift a fused multiply-add as the general pass's damper and drag
/// are) and the predicted velocity `v_half + kick`.
///
/// The displacement is not flushed, as the conservative path's is: it cannot become
/// subnormal. A flushed half kick is zero or at least [`Real::TINY`], so a multiple of
/// `ulp(TINY)` (2^-86 in f32, 2^-563 in f64), and so are the velocities, its sums (and
/// any initial kick of at least `TINY`): rounded sums of multiples of a power of two stay
/// multiples of it. Then every drift `dt v` is a multiple of `q = ulp(dt) ulp(TINY)`, and
/// by the same rule so is every displacement, zero or at least `q`: a normal number for
/// any `dt` in f64, and for `dt >= 2^-17` in f32 (below that subnormals could appear,
/// which are slow, never wrong). Grains ahead of a pulse keep zero displacements while
/// their velocities are zero, as [`rest`] needs. Without the flush each grain's chain of
/// dependent operations in the fused pass is two shorter: f32 general Verlet ran
/// 1.06-1.11x faster on dev-zen5 (BENCHMARKS.md, "Shorter chains in the passes").
#[inline(always)]
fn drift_and_predict<T: Real>(v: T, psi: T, kick: T, dt: T) -> (T, T, T) {
    let v_half = v + kick;
    (v_half, dt.mul_add(v_half, psi), v_half + kick)
}

impl<T: Real> FixedStep<T> for Verlet<T> {
    fn advance(&mut self, chain: &ChainConstants<T>, state: &mut State<T>, steps: u64) {
        let wide = crate::integrate::simd::prefers_512_bit_vectors(chain);
        // Each choice in a function of its own (each `dispatch!` is one): with the far
        // stages beside the others in `run`, the f64 single loop (short chains) ran 3-6%
        // slower on dev-zen5, the same instructions laid out otherwise.
        match (chain.general.is_some(), stages_far_ahead::<T>(), self.tallies) {
            (true, true, true) => {
                crate::integrate::simd::dispatch!(
                    wide,
                    self.run_general::<AHEAD_F64_FULL_WIDTH, 1, 0>(chain, state, steps)
                )
            }
            (true, true, false) => {
                crate::integrate::simd::dispatch!(
                    wide,
                    self.run_general::<AHEAD_F64_FULL_WIDTH, UNTALLIED, UNTALLIED>(chain, state, steps)
                )
            }
            (true, false, true) => {
                crate::integrate::simd::dispatch!(wide, self.run_general::<AHEAD, 1, 0>(chain, state, steps))
            }
            (true, false, false) => {
                crate::integrate::simd::dispatch!(
                    wide,
                    self.run_general::<AHEAD, UNTALLIED, UNTALLIED>(chain, state, steps)
                )
            }
            (false, true, _) => {
                crate::integrate::simd::dispatch!(
                    wide,
                    self.run_with::<AHEAD_F64_FULL_WIDTH>(chain, state, steps)
                )
            }
            (false, false, _) => crate::integrate::simd::dispatch!(wide, self.run(chain, state, steps)),
        }
        self.stats.steps += steps;
        self.stats.force_evaluations += steps;
    }

    fn stats(&self) -> Stats {
        self.stats
    }
}
