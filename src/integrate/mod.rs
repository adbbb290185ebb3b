//! CPU time integrators of the displacement-form equations, generic over [`Real`]:
//! fixed-step velocity Verlet and classical RK4 (the same arithmetic, in the same order,
//! as the GPU kernels, so the CPU in f32 reproduces an f32 kernel), and the adaptive
//! Bulirsch-Stoer reference integrator.

pub mod bulirsch_stoer;
pub(crate) mod rest;
pub mod rk4;
pub(crate) mod simd;
pub mod stability;
pub mod verlet;

use serde::{Deserialize, Serialize};

use crate::model::ChainConstants;
use crate::real::{Real, Stream};

pub use bulirsch_stoer::{BulirschStoer, Tolerance};
pub use rk4::Rk4;
pub use simd::{has_512_bit_vectors, has_full_width_512_bit_divider};
pub use verlet::Verlet;

/// The state of one chain: displacements from equilibrium and velocities, by grain.
#[derive(Clone, Debug, PartialEq)]
pub struct State<T> {
    pub psi: Stream<T>,
    pub v: Stream<T>,
    /// Work W taken by dampers and drag since t = 0 (zero for a conservative chain).
    pub dissipated: f64,
    /// Work done on the chain by its drive since t = 0.
    pub work: f64,
}

impl<T: Real> State<T> {
    /// The state `(psi, v)` at t = 0, before any work.
    pub fn new(psi: impl Into<Stream<T>>, v: impl Into<Stream<T>>) -> State<T> {
        State { psi: psi.into(), v: v.into(), dissipated: 0.0, work: 0.0 }
    }

    /// Index of the first grain whose displacement or velocity is not finite.
    pub fn first_non_finite(&self) -> Option<usize> {
        // A count vectorises where a search (a branch per grain) does not, and runs at
        // every sample: it found none in 12% of an f32 Verlet run's time. At baseline
        // width it still took 3% of a weak-pulse f64 run (perf), hence the wide vectors.
        let mut bad = 0u32;
        crate::integrate::simd::dispatch!(true, {
            bad =
                self.psi.iter().zip(&self.v).map(|(p, v)| u32::from(!(p.is_finite() & v.is_finite()))).sum();
        });
        if bad == 0 {
            return None;
        }
        self.psi.iter().zip(&self.v).position(|(p, v)| !(p.is_finite() && v.is_finite()))
    }
}

/// The integration scheme.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Velocity Verlet: symplectic, second order, one force evaluation per step.
    Verlet,
    /// Classical fourth-order Runge-Kutta: four force evaluations per step.
    Rk4,
    /// Adaptive Bulirsch-Stoer (modified midpoint + extrapolation): the reference.
    Bs,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Verlet => "verlet",
            Method::Rk4 => "rk4",
            Method::Bs => "bs",
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Work done by an integrator.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Stats {
    /// Accepted steps.
    pub steps: u64,
    /// Rejected steps (adaptive methods only).
    pub rejected: u64,
    /// Evaluations of all the chain's contact forces.
    pub force_evaluations: u64,
}

impl std::ops::AddAssign for Stats {
    fn add_assign(&mut self, o: Stats) {
        self.steps += o.steps;
        self.rejected += o.rejected;
        self.force_evaluations += o.force_evaluations;
    }
}

/// A fixed-step scheme that advances a chain's state by whole steps.
pub trait FixedStep<T: Real> {
    /// Advances `state` by `steps` steps of the step size the scheme was built with.
    fn advance(&mut self, chain: &ChainConstants<T>, state: &mut State<T>, steps: u64);
    fn stats(&self) -> Stats;
}
