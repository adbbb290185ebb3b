//! Fixed-step classical fourth-order Runge-Kutta for `psi'' = a(psi)`. CPU twin of the
//! `rk4` kernel: the stage arithmetic below is the kernel's, term for term (the general
//! step computes its stage velocities where it reads them, the kernel where it stores
//! them).

use crate::integrate::{rest, FixedStep, State, Stats};
use crate::model::chain::{InPlace, Stage, AHEAD, TALLY_PASSES, UNTALLIED};
use crate::model::forces::Law;
use crate::model::{ChainConstants, ForceScratch};
use crate::real::{Real, Stream};

pub struct Rk4<T> {
    dt: T,
    half_dt: T,
    sixth_dt: T,
    stage_psi: Stream<T>,
    a: [Stream<T>; 3],
    /// The general path's passes' arrays.
    scratch: ForceScratch<T>,
    /// Whether the general path sums the dampers' and drag's work into
    /// [`State::dissipated`] ([`Rk4::with_dissipated_work`]).
    tallies: bool,
    stats: Stats,
}

impl<T: Real> Rk4<T> {
    pub fn new(chain: &ChainConstants<T>, dt: f64) -> Rk4<T> {
        let n = chain.grains();
        let z = || crate::real::zeros(n);
        Rk4 {
            dt: T::of(dt),
            half_dt: T::of(0.5 * dt),
            sixth_dt: T::of(dt / 6.0),
            stage_psi: z(),
            a: [z(), z(), z()],
            scratch: ForceScratch::default(),
            tallies: true,
            stats: Stats::default(),
        }
    }

    /// The same scheme summing the dampers' and drag's work into [`State::dissipated`]
    /// (`on`, the default) or not, for a run that records no energy: the general path
    /// then leaves their power out of its passes and [`State::dissipated`] stays as it
    /// was; the states it steps are the same bit for bit. The drive's work is summed
    /// either way.
    pub fn with_dissipated_work(mut self, on: bool) -> Rk4<T> {
        self.tallies = on;
        self
    }

    /// One step. With `k_i = (x_i, a_i)` the stage slopes,
    /// `x_1 = v, x_2 = v + dt/2 a_1, x_3 = v + dt/2 a_2, x_4 = v + dt a_3`, and
    /// `psi += dt/6 (x_1 + 2 x_2 + 2 x_3 + x_4)`, `v += dt/6 (a_1 + 2 a_2 + 2 a_3 + a_4)`
    /// (`rk4_update` writes the stage velocities out of the first).
    #[inline(always)]
    pub fn rk4_step(&mut self, chain: &ChainConstants<T>, state: &mut State<T>) {
        self.rk4_step_of(chain.grains(), chain, state);
    }

    /// [`Rk4::rk4_step`] over the first `moving` grains, the rest at rest
    /// ([`crate::integrate::rest`]).
    #[inline(always)]
    fn rk4_step_of(&mut self, moving: usize, chain: &ChainConstants<T>, state: &mut State<T>) {
        let n = chain.grains();
        let (h, h2, h6) = (self.dt, self.half_dt, self.sixth_dt);
        let two = T::of(2.0);
        let (psi, v) = (&mut state.psi[..n], &mut state.v[..n]);
        let [a1, a2, a3] = &mut self.a;
        let sp = &mut self.stage_psi[..n];

        let (a1, a2, a3) = (&mut a1[..n], &mut a2[..n], &mut a3[..n]);

        let coefficients = (h, h2, h6, two);
        let scratch = &mut self.scratch;
        crate::model::forces::with_law!(chain, law => fused_step(chain, moving, (psi, v), (a1, a2, a3, sp), scratch, coefficients, law))
    }
}

impl<T: Real> Rk4<T> {
    /// `steps` steps, each over the moving grains and the resting ones below them that its
    /// four evaluations can reach ([`rest`]).
    #[inline(always)]
    fn run(&mut self, chain: &ChainConstants<T>, state: &mut State<T>, steps: u64) {
        let n = chain.grains();
        let mut r = rest::resting_from(chain, &[&state.psi, &state.v]);
        for _ in 0..steps {
            self.rk4_step_of(rest::moving(r, rest::RK4_REACH, n), chain, state);
            r = rest::advanced(r, rest::RK4_REACH, n, &state.psi, &state.v);
        }
    }

    /// `steps` steps of [`Rk4::rk4_general_step`], its passes staged `A` apart, tallying
    /// the dampers' power with the stages' weights (`W1`, `W2` = 1, 2) or not at all
    /// ([`UNTALLIED`]).
    #[inline(always)]
    fn run_general<const A: usize, const W1: u32, const W2: u32>(
        &mut self,
        chain: &ChainConstants<T>,
        state: &mut State<T>,
        steps: u64,
    ) {
        let n = chain.grains();
        let mut r = rest::resting_from(chain, &[&state.psi, &state.v]);
        let reach = rest::RK4_GENERAL_REACH;
        crate::model::forces::with_law!(chain, law => {
            for s in 0..steps {
                let t = (self.stats.steps + s) as f64 * self.dt.f64();
                let moving = rest::moving(r, reach, n);
                self.rk4_general_step::<_, A, W1, W2>(chain, moving, state, t, law);
                r = rest::advanced(r, reach, n, &state.psi, &state.v);
                // Four passes a step, their power tallied with the weights of the stages.
                if W1 != UNTALLIED && ((s + 1) % (TALLY_PASSES / 4) == 0 || s + 1 == steps) {
                    state.dissipated += self.sixth_dt.f64() * self.scratch.take_tally();
                }
            }
        })
    }

    /// One step of the same scheme for chains whose forces depend on velocity or time
    /// (damping, drag, a drive), from time `t`; the dampers' and drive's work is a fifth
    /// and sixth component of the state, integrated by the same stages (the dampers'
    /// power tallied per grain, stage 2 and 3 twice, [`ForceScratch::take_tally`]). Fused like
    /// [`fused_step`]: each pass computes its stage's accelerations and, once the contact
    /// below a grain is done, the grain's displacement in the next stage (passes 2 and 3;
    /// pass 3 writes it over the stage it reads: [`crate::model::chain::Values`]) or the
    /// step's update (pass 4). The stage velocities `v + c a` and the second stage's
    /// displacements `psi + dt/2 v` are not stored: the pass that reads them computes them
    /// from `psi`, `v` and the accelerations the step keeps anyway ([`Stage`]), and so do
    /// the next stage's displacements, bit for bit the numbers the kernel stores. On dev-zen5 that made damped whole runs 2-3% faster (BENCHMARKS.md,
    /// "RK4's stage velocities where they are read"). The passes are staged `A` apart
    /// ([`FixedStep::advance`] chooses by the vectors' width): in 256-bit vectors on
    /// dev-zen1 f32 ran 1.13x faster staged than unstaged (BENCHMARKS.md, "The general
    /// chain on Zen 1"), where dev-epyc had measured it 0.97x before the staged ends were
    /// vectorised.
    #[inline(always)]
    fn rk4_general_step<L: Law<T>, const A: usize, const W1: u32, const W2: u32>(
        &mut self,
        chain: &ChainConstants<T>,
        moving: usize,
        state: &mut State<T>,
        t: f64,
        law: L,
    ) {
        let Some(general) = chain.general.as_ref() else { return };
        let n = moving;
        let (h, h2, h6) = (self.dt, self.half_dt, self.sixth_dt);
        let two = T::of(2.0);
        let [a1, a2, a3] = &mut self.a;
        let (a1, a2, a3) = (&mut a1[..n], &mut a2[..n], &mut a3[..n]);
        let sp = &mut self.stage_psi[..n];
        let scratch = &mut self.scratch;
        let (psi, v) = (&state.psi[..n], &state.v[..n]);
        let drive1 = chain.general_pass_into::<_, A, _, _, _, _, _, W1>(
            general,
            (psi, v),
            (&mut *a1, (), ()),
            t,
            scratch,
            law,
            #[inline(always)]
            |j, a, a1, _, _| a1[j] = a,
        );
        let drive2 = {
            let (psi2, x2) = (Stage { base: psi, slope: v, c: h2 }, Stage { base: v, slope: &*a1, c: h2 });
            chain.general_pass_into::<_, A, _, _, _, _, _, W2>(
                general,
                (psi2, x2),
                (&mut *a2, &mut *sp, ()),
                t + h2.f64(),
                scratch,
                law,
                #[inline(always)]
                |j, a, a2, sp, _| {
                    // x2 at j read before the store to a2, which LLVM cannot tell from a1
                    // and v: then it is the pass's own x2, not computed again (2% faster,
                    // f32 and f64 on dev-zen5; BENCHMARKS.md).
                    let x2_j = h2.mul_add(a1[j], v[j]);
                    a2[j] = a;
                    sp[j] = h2.mul_add(x2_j, psi[j]);
                },
            )
        };
        let drive3 = {
            let x3 = Stage { base: v, slope: &*a2, c: h2 };
            chain.general_pass_into::<_, A, _, _, _, _, _, W2>(
                general,
                (InPlace::<1>, x3),
                (&mut *a3, &mut *sp, ()),
                t + h2.f64(),
                scratch,
                law,
                #[inline(always)]
                |j, a, a3, sp, _| {
                    // Before the store, as in pass 2.
                    let x3_j = h2.mul_add(a2[j], v[j]);
                    a3[j] = a;
                    sp[j] = h.mul_add(x3_j, psi[j]);
                },
            )
        };
        let sp = &self.stage_psi[..n];
        let (psi, v) = (&mut state.psi[..n], &mut state.v[..n]);
        let x4 = Stage { base: InPlace::<1>, slope: &*a3, c: h };
        let drive4 = chain.general_pass_into::<_, A, _, _, _, _, _, W1>(
            general,
            (sp, x4),
            (psi, v, ()),
            t + h.f64(),
            scratch,
            law,
            #[inline(always)]
            |j, a4, psi, v, _| {
                (psi[j], v[j]) = rk4_update(psi[j], v[j], [a1[j], a2[j], a3[j], a4], (h, h6, two));
            },
        );
        state.work += h6.f64() * (drive1 + 2.0 * (drive2 + drive3) + drive4);
    }
}

/// The step's update of one grain from its stage accelerations, each half flushed below
/// [`Real::TINY`]: `psi + dt (v + dt/6 (a1 + a2 + a3))`, the textbook's
/// `psi + dt/6 (v + 2 (x2 + x3) + x4)` with the stage velocities `x_i` written out, and
/// `v + dt/6 (a1 + 2 (a2 + a3)) + dt/6 a4`, the last stage's term added last by a fused
/// multiply-add. The kernels' `rk4_update` is its twin. The displacement's update takes
/// five operations where the textbook's took ten, and the velocity's, which waits on the
/// last pass's accelerations, two after them where it took three (BENCHMARKS.md,
/// "Shorter chains in the passes").
#[inline(always)]
fn rk4_update<T: Real>(psi: T, v: T, [a1, a2, a3, a4]: [T; 4], (h, h6, two): (T, T, T)) -> (T, T) {
    let a23 = a2 + a3;
    ((psi + h * (v + h6 * (a1 + a23))).flush_tiny(), h6.mul_add(a4, v + h6 * (a1 + two * a23)).flush_tiny())
}

type Rows<'a, T> = (&'a mut [T], &'a mut [T], &'a mut [T], &'a mut [T]);

/// One RK4 step in four passes, one per force evaluation: each pass computes the
/// accelerations of its stage and, for every grain once the contact below it is done,
/// the displacement the next stage sees (or the step's update in the last pass).
#[inline(always)]
fn fused_step<T: Real, L: Law<T>>(
    chain: &ChainConstants<T>,
    moving: usize,
    (psi, v): (&mut [T], &mut [T]),
    (a1, a2, a3, sp): Rows<'_, T>,
    scratch: &mut ForceScratch<T>,
    (h, h2, h6, two): (T, T, T, T),
    law: L,
) {
    let n = moving;
    let (psi, v, a1, a2, a3, sp) =
        (&mut psi[..n], &mut v[..n], &mut a1[..n], &mut a2[..n], &mut a3[..n], &mut sp[..n]);
    // Each pass is compiled twice (the small-strain and the exact forces), and LLVM would
    // then leave its closure out of line, called per grain without the caller's vector
    // width: the exact f32 RK4 ran 4.7x slower so. Unstaged (A = 0): staged, f64 ran as
    // fast and f32 15% slower on dev-epyc (BENCHMARKS.md, "The conservative pass staged").
    chain.for_each_acceleration::<_, 0>(
        psi,
        law,
        scratch,
        #[inline(always)]
        |j, a, psi_j| {
            a1[j] = a;
            sp[j] = *psi_j + h2 * v[j];
        },
    );
    chain.for_each_acceleration::<_, 0>(
        sp,
        law,
        scratch,
        #[inline(always)]
        |j, a, sp_j| {
            a2[j] = a;
            *sp_j = psi[j] + h2 * (v[j] + h2 * a1[j]);
        },
    );
    chain.for_each_acceleration::<_, 0>(
        sp,
        law,
        scratch,
        #[inline(always)]
        |j, a, sp_j| {
            a3[j] = a;
            *sp_j = psi[j] + h * (v[j] + h2 * a2[j]);
        },
    );
    chain.for_each_acceleration::<_, 0>(
        sp,
        law,
        scratch,
        #[inline(always)]
        |j, a4, _| {
            (psi[j], v[j]) = rk4_update(psi[j], v[j], [a1[j], a2[j], a3[j], a4], (h, h6, two));
        },
    );
}

impl<T: Real> FixedStep<T> for Rk4<T> {
    fn advance(&mut self, chain: &ChainConstants<T>, state: &mut State<T>, steps: u64) {
        let wide = crate::integrate::simd::prefers_512_bit_vectors(chain);
        if chain.general.is_some() {
            // Unstaged in 512-bit vectors, staged `AHEAD` apart in narrower ones: on
            // dev-zen5 (AVX-512) the unstaged passes ran 1.04-1.47x faster from 64 grains on,
            // where on dev-epyc (AVX2) they lost 8-14% (BENCHMARKS.md, "RK4's general passes
            // by the vectors' width").
            match (wide && crate::integrate::has_512_bit_vectors(), self.tallies) {
                (true, true) => {
                    crate::integrate::simd::dispatch!(true, self.run_general::<0, 1, 2>(chain, state, steps))
                }
                (true, false) => crate::integrate::simd::dispatch!(
                    true,
                    self.run_general::<0, UNTALLIED, UNTALLIED>(chain, state, steps)
                ),
                (false, true) => {
                    crate::integrate::simd::dispatch!(
                        false,
                        self.run_general::<AHEAD, 1, 2>(chain, state, steps)
                    )
                }
                (false, false) => crate::integrate::simd::dispatch!(
                    false,
                    self.run_general::<AHEAD, UNTALLIED, UNTALLIED>(chain, state, steps)
                ),
            }
        } else {
            crate::integrate::simd::dispatch!(wide, self.run(chain, state, steps));
        }
        self.stats.steps += steps;
        self.stats.force_evaluations += 4 * steps;
    }

    fn stats(&self) -> Stats {
        self.stats
    }
}
