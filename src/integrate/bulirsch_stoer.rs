//! Adaptive Bulirsch-Stoer: Gragg's modified midpoint rule with Aitken-Neville polynomial
//! extrapolation in `h^2`, and the order and step-size control of Deuflhard as given by
//! Hairer-Norsett-Wanner (ODEX) and Numerical Recipes (3rd ed., `StepperBS`): step
//! sequence `n_k = 2, 4, 6, ..., 18`, up to 8 extrapolation columns, the order chosen to
//! minimise work per unit time.
//!
//! Errors are measured in the max norm over all grains' displacements and velocities,
//! scaled by `atol + rtol max(|y_old|, |y_new|)`: a quiet chain must not dilute the
//! error of the few grains a pulse is crossing.
//!
//! Non-smooth right-hand side: a contact that opens or closes has a force
//! `eta (delta+u)_+^p` whose derivatives jump (or, for p = 3/2, whose second derivative
//! diverges) at zero overlap. Extrapolation assumes smoothness, so across such an event
//! the high-order estimate is wrong; the controller sees it as a large error estimate and
//! rejects or shrinks the step until the local error test passes again. Accuracy is
//! therefore still controlled, at the price of extra steps near events. We do not locate
//! events exactly; for the chains of the paper, gaps open only near the free top and
//! behind strong pulses.

use crate::integrate::{State, Stats};
use crate::model::chain::Power;
use crate::model::{ChainConstants, ForceScratch};
use crate::real::{Real, Stream};

const KMAX: usize = 8;
/// Components after psi and v: the dampers' work and the drive's, integrated with the
/// chain so that they share its accuracy.
const WORK: usize = 2;
const IMAX: usize = KMAX + 1;
const STEPFAC1: f64 = 0.65;
const STEPFAC2: f64 = 0.94;
const STEPFAC3: f64 = 0.02;
const STEPFAC4: f64 = 4.0;
const KFAC1: f64 = 0.8;
const KFAC2: f64 = 0.9;

/// Requested local accuracy of an adaptive integrator.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Tolerance {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance, in the units of the state (length for psi, length/time for v).
    pub atol: f64,
}

/// Why an adaptive integration could not continue.
#[derive(Clone, Debug, PartialEq)]
pub enum BsFailure {
    /// The step size fell below what the time's resolution allows.
    StepUnderflow { time: f64, step: f64 },
    /// The state became NaN or infinite.
    NonFinite { time: f64, grain: usize },
}

/// How one try of a step size ended ([`BulirschStoer::attempt`]).
enum Attempt {
    /// With this many columns of the extrapolation table beyond the first.
    Accepted { columns: usize },
    /// To be tried again with this step.
    Rejected { retry: f64 },
}

pub struct BulirschStoer<T> {
    tol: Tolerance,
    n: usize,
    nseq: [usize; IMAX],
    cost: [f64; IMAX],
    coeff: [[f64; IMAX]; IMAX],
    k_targ: usize,
    h_next: f64,
    first_step: bool,
    prev_reject: bool,
    /// y = [psi | v] at the step start, the extrapolated result, and the table rows.
    y0: Stream<T>,
    y: Stream<T>,
    table: Vec<Stream<T>>,
    z_prev: Stream<T>,
    z_cur: Stream<T>,
    acc0: Stream<T>,
    /// Power at `y0`, the slope of the work components.
    power0: Power,
    /// Time at `y0`.
    t0: f64,
    acc: Stream<T>,
    scratch: ForceScratch<T>,
    stats: Stats,
}

impl<T: Real> BulirschStoer<T> {
    /// An integrator for chains of `grains` grains; `initial_step` is only a first guess.
    pub fn new(grains: usize, tol: Tolerance, initial_step: f64) -> BulirschStoer<T> {
        let mut nseq = [0usize; IMAX];
        let mut cost = [0.0; IMAX];
        for i in 0..IMAX {
            nseq[i] = 2 * (i + 1);
            cost[i] = if i == 0 { nseq[0] as f64 + 1.0 } else { cost[i - 1] + nseq[i] as f64 };
        }
        let mut coeff = [[0.0; IMAX]; IMAX];
        for k in 1..IMAX {
            for l in 0..k {
                let ratio = nseq[k] as f64 / nseq[l] as f64;
                coeff[k][l] = 1.0 / (ratio * ratio - 1.0);
            }
        }
        let log_fact = -tol.rtol.max(1e-12).log10() * 0.6 + 0.5;
        let k_targ = (log_fact as usize).clamp(1, KMAX - 1);
        let z = crate::real::zeros::<T>;
        BulirschStoer {
            tol,
            n: grains,
            nseq,
            cost,
            coeff,
            k_targ,
            h_next: initial_step,
            first_step: true,
            prev_reject: false,
            y0: z(2 * grains + WORK),
            y: z(2 * grains + WORK),
            table: (0..KMAX).map(|_| z(2 * grains + WORK)).collect(),
            z_prev: z(2 * grains + WORK),
            z_cur: z(2 * grains + WORK),
            acc0: z(grains),
            power0: Power::default(),
            t0: 0.0,
            acc: z(grains),
            scratch: ForceScratch::default(),
            stats: Stats::default(),
        }
    }

    pub fn stats(&self) -> Stats {
        self.stats
    }

    /// Advances `state` from `*t` to exactly `t_end`, updating `*t`.
    pub fn integrate_to(
        &mut self,
        chain: &ChainConstants<T>,
        state: &mut State<T>,
        t: &mut f64,
        t_end: f64,
    ) -> Result<(), BsFailure> {
        let mut result = Ok(());
        crate::integrate::simd::dispatch!(false, result = self.integrate_to_inner(chain, state, t, t_end));
        result
    }

    #[inline(always)]
    fn integrate_to_inner(
        &mut self,
        chain: &ChainConstants<T>,
        state: &mut State<T>,
        t: &mut f64,
        t_end: f64,
    ) -> Result<(), BsFailure> {
        let n = self.n;
        self.y0[..n].copy_from_slice(&state.psi);
        self.y0[n..2 * n].copy_from_slice(&state.v);
        self.y0[2 * n] = T::of(state.dissipated);
        self.y0[2 * n + 1] = T::of(state.work);
        while *t < t_end {
            let remaining = t_end - *t;
            let natural = self.h_next;
            let last_step = natural >= remaining;
            let h = if last_step { remaining } else { natural };
            let done = self.step(chain, h, *t, last_step)?;
            *t = if last_step && done == h { t_end } else { *t + done };
            if last_step && done == h {
                // Clipping to an output time says nothing about the step the dynamics allow.
                self.h_next = self.h_next.max(natural);
            }
            std::mem::swap(&mut self.y0, &mut self.y);
            if let Some(grain) = first_non_finite(&self.y0) {
                return Err(BsFailure::NonFinite { time: *t, grain: grain % n });
            }
        }
        state.psi.copy_from_slice(&self.y0[..n]);
        state.v.copy_from_slice(&self.y0[n..2 * n]);
        state.dissipated = self.y0[2 * n].f64();
        state.work = self.y0[2 * n + 1].f64();
        Ok(())
    }

    /// Gragg's modified midpoint over `big_h` with `steps` substeps, from `y0` into `out`.
    #[inline(always)]
    fn modified_midpoint(&mut self, chain: &ChainConstants<T>, big_h: f64, steps: usize, out: usize) {
        let n = self.n;
        let h = T::of(big_h / steps as f64);
        let two_h = T::of(2.0 * big_h / steps as f64);
        // z_0 = y0, z_1 = y0 + h f(y0).
        self.z_prev.copy_from_slice(&self.y0);
        // Slices, not the streams, in the loops: LLVM does not hoist a stream's slice out
        // of a loop that indexes the stream, and such loops ran at 0.86x the old ones.
        let (zc, y0, acc0) = (&mut self.z_cur[..], &self.y0[..], &self.acc0[..]);
        for i in 0..n {
            zc[i] = y0[i] + h * y0[n + i];
            zc[n + i] = y0[n + i] + h * acc0[i];
        }
        zc[2 * n] = y0[2 * n] + h * T::of(self.power0.dissipated);
        zc[2 * n + 1] = y0[2 * n + 1] + h * T::of(self.power0.drive);
        // z_{m+1} = z_{m-1} + 2h f(z_m).
        for m in 1..steps {
            let t = self.t0 + big_h * m as f64 / steps as f64;
            let (psi, v) = self.z_cur[..2 * n].split_at(n);
            let power = chain.dynamics(psi, v, t, &mut self.scratch, &mut self.acc);
            let (zp, zc, acc) = (&mut self.z_prev[..], &self.z_cur[..], &self.acc[..]);
            for i in 0..n {
                zp[i] += two_h * zc[n + i];
                zp[n + i] += two_h * acc[i];
            }
            zp[2 * n] += two_h * T::of(power.dissipated);
            zp[2 * n + 1] += two_h * T::of(power.drive);
            std::mem::swap(&mut self.z_prev, &mut self.z_cur);
        }
        self.stats.force_evaluations += steps as u64 - 1;
        let target = if out == usize::MAX { &mut self.y } else { &mut self.table[out] };
        target.copy_from_slice(&self.z_cur);
    }

    /// `y = T_{k,k}` from the new row `table[k-1] = T_{k,0}` and the previous best `y`.
    #[inline(always)]
    fn extrapolate(&mut self, k: usize) {
        for j in (1..k).rev() {
            let c = T::of(self.coeff[k][j]);
            let (lo, hi) = self.table.split_at_mut(j);
            for (a, &b) in lo[j - 1].iter_mut().zip(hi[0].iter()) {
                *a = b + c * (b - *a);
            }
        }
        let c = T::of(self.coeff[k][0]);
        for (y, &t0) in self.y.iter_mut().zip(self.table[0].iter()) {
            *y = t0 + c * (t0 - *y);
        }
    }

    /// Scaled max-norm difference between `y` and `table[0]`.
    #[inline(always)]
    fn error(&self) -> f64 {
        let (rtol, atol) = (self.tol.rtol, self.tol.atol);
        let mut err: f64 = 0.0;
        for ((&y0, &y), &t) in self.y0.iter().zip(&self.y).zip(&self.table[0]) {
            let scale = atol + rtol * y0.f64().abs().max(y.f64().abs());
            let e = ((y - t).f64() / scale).abs();
            err = if e.is_nan() { f64::INFINITY } else { err.max(e) };
        }
        err
    }

    /// One accepted step of at most `h`; returns the step actually taken.
    #[inline(always)]
    fn step(
        &mut self,
        chain: &ChainConstants<T>,
        mut h: f64,
        t: f64,
        last_step: bool,
    ) -> Result<f64, BsFailure> {
        let n = self.n;
        let (psi, v) = self.y0[..2 * n].split_at(n);
        self.power0 = chain.dynamics(psi, v, t, &mut self.scratch, &mut self.acc0);
        self.t0 = t;
        self.stats.force_evaluations += 1;
        let mut hopt = [0.0f64; IMAX];
        let mut work = [0.0f64; IMAX];
        let mut last_step = last_step;
        loop {
            if h.is_nan() || h.abs() <= 8.0 * f64::EPSILON * t.abs().max(1.0) {
                return Err(BsFailure::StepUnderflow { time: t, step: h });
            }
            match self.attempt(chain, h, last_step, &mut hopt, &mut work) {
                Attempt::Accepted { columns } => {
                    self.accept(columns, h, &hopt, &work);
                    return Ok(h);
                }
                Attempt::Rejected { retry } => {
                    self.prev_reject = true;
                    self.stats.rejected += 1;
                    // A rejected step is no longer the clipped last step of a segment.
                    h = retry;
                    last_step = false;
                }
            }
        }
    }

    /// The extrapolation table of a step `h`, column by column, until the error estimate
    /// accepts the step or rejects it within the order window around the target order
    /// (the convergence monitor of Numerical Recipes' `StepperBS`); `hopt` and `work`
    /// receive each column's optimal step and its cost.
    #[inline(always)]
    fn attempt(
        &mut self,
        chain: &ChainConstants<T>,
        h: f64,
        last_step: bool,
        hopt: &mut [f64; IMAX],
        work: &mut [f64; IMAX],
    ) -> Attempt {
        self.modified_midpoint(chain, h, self.nseq[0], usize::MAX);
        let kt = self.k_targ;
        for k in 1..=kt + 1 {
            self.modified_midpoint(chain, h, self.nseq[k], k - 1);
            self.extrapolate(k);
            let err = self.error();
            let expo = 1.0 / (2 * k + 1) as f64;
            let facmin = STEPFAC3.powf(expo);
            let fac = if err == 0.0 {
                1.0 / facmin
            } else {
                (STEPFAC2 / (err / STEPFAC1).powf(expo)).clamp(facmin / STEPFAC4, 1.0 / facmin)
            };
            hopt[k] = (h * fac).abs();
            work[k] = self.cost[k] / hopt[k];
            if (self.first_step || last_step || k >= kt) && err <= 1.0 {
                return Attempt::Accepted { columns: k };
            }
            if k + 1 == kt && !self.prev_reject && !self.first_step && !last_step {
                if err <= 1.0 {
                    return Attempt::Accepted { columns: k };
                }
                let r = (self.nseq[kt] * self.nseq[kt + 1]) as f64 / (self.nseq[0] * self.nseq[0]) as f64;
                if err > r * r {
                    self.k_targ = k;
                    return self.rejected(hopt, work);
                }
            }
            if k == kt {
                let r = self.nseq[k + 1] as f64 / self.nseq[0] as f64;
                if err > r * r {
                    return self.rejected(hopt, work);
                }
            }
            if k == kt + 1 {
                return self.rejected(hopt, work);
            }
        }
        unreachable!("the last column accepts or rejects")
    }

    /// A rejected step: the target order lowered where the one below costs less, and
    /// that order's optimal step to try next.
    fn rejected(&mut self, hopt: &[f64; IMAX], work: &[f64; IMAX]) -> Attempt {
        if self.k_targ > 1 && work[self.k_targ - 1] < KFAC1 * work[self.k_targ] {
            self.k_targ -= 1;
        }
        Attempt::Rejected { retry: hopt[self.k_targ] }
    }

    /// Order and step-size selection after an accepted step with `k` columns.
    fn accept(&mut self, k: usize, h: f64, hopt: &[f64; IMAX], work: &[f64; IMAX]) {
        self.stats.steps += 1;
        self.first_step = false;
        if k == 0 {
            // Only possible with a zero-length step; keep the controller as it is.
            return;
        }
        let kopt = if k == 1 {
            2
        } else if k <= self.k_targ {
            if work[k - 1] < KFAC1 * work[k] {
                k - 1
            } else if work[k] < KFAC2 * work[k - 1] {
                (k + 1).min(KMAX - 1)
            } else {
                k
            }
        } else {
            let mut kopt = k - 1;
            if k > 2 && work[k - 2] < KFAC1 * work[k - 1] {
                kopt = k - 2;
            }
            if work[k] < KFAC2 * work[kopt] {
                kopt = k.min(KMAX - 1);
            }
            kopt
        };
        let hnew = if self.prev_reject {
            self.k_targ = kopt.min(k);
            self.prev_reject = false;
            h.abs().min(hopt[self.k_targ])
        } else {
            let hnew = if kopt <= k {
                hopt[kopt]
            } else if k < self.k_targ && work[k] < KFAC2 * work[k - 1] {
                hopt[k] * self.cost[kopt + 1] / self.cost[k]
            } else {
                hopt[k] * self.cost[kopt] / self.cost[k]
            };
            self.k_targ = kopt;
            hnew
        };
        self.h_next = hnew;
    }
}

fn first_non_finite<T: Real>(y: &[T]) -> Option<usize> {
    y.iter().position(|x| !x.is_finite())
}
