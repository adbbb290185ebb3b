//! The resting tail: the grains below a pulse that have not moved yet, which the
//! fixed-step passes leave out.
//!
//! Displacements are measured from the static equilibrium, where every contact's dynamic
//! force is exactly zero in any precision ([`crate::model::forces`]), and ahead of a pulse
//! they fall off faster than exponentially until the flush of tiny values
//! ([`Real::flush_tiny`]) makes them exactly zero. So a grain whose displacement,
//! velocity and acceleration are zero, with every grain below it the same, stays so
//! through a force evaluation unless the grain above it moved: the pulse reaches at most
//! one grain further per evaluation. A pass over the moving grains and the resting ones a
//! step can reach therefore computes what a pass over the whole chain computes, bit for
//! bit, for a fraction of the work: a weak pulse in the paper's 1000-grain chain leaves a third of
//! the grain-steps of a 20-unit run at rest (BENCHMARKS.md).
//!
//! A chain whose bottom wall is driven is never at rest at its bottom, and takes whole
//! passes.

use crate::model::ChainConstants;
use crate::real::Real;

/// Index of the first grain of the resting tail: every grain from it on has zero in each
/// of `rows` (displacement, velocity and whatever the scheme carries between calls);
/// the chain's length if the bottom is driven or the last grain moves.
pub fn resting_from<T: Real>(chain: &ChainConstants<T>, rows: &[&[T]]) -> usize {
    let n = chain.grains();
    if chain.general.as_ref().is_some_and(|g| g.drives_bottom()) {
        return n;
    }
    const CHUNK: usize = 32;
    let moves = |j: usize| rows.iter().any(|row| row[j] != T::zero());
    let mut r = n;
    // Whole chunks by a count (which vectorises), then grain by grain.
    while r >= CHUNK {
        let moving: u32 = rows
            .iter()
            .map(|row| row[r - CHUNK..r].iter().map(|&x| u32::from(x != T::zero())).sum::<u32>())
            .sum();
        if moving != 0 {
            break;
        }
        r -= CHUNK;
    }
    while r > 0 && !moves(r - 1) {
        r -= 1;
    }
    r
}

/// How many grains further a Verlet step can set moving: its one force evaluation's.
pub const VERLET_REACH: usize = 1;

/// How many grains further an RK4 step of a conservative chain can set moving: its stage
/// displacements move a grain further every other stage.
pub const RK4_REACH: usize = 2;

/// The same where dampers or drag answer the stage velocities, which move a grain further
/// every stage.
pub const RK4_GENERAL_REACH: usize = 4;

/// The resting tail's first grain after a step that began with it at `r` and in which
/// the pulse could reach `reach` grains further: one past the last of those grains that
/// moved.
#[inline(always)]
pub fn advanced<T: Real>(r: usize, reach: usize, n: usize, psi: &[T], v: &[T]) -> usize {
    (r..(r + reach).min(n)).rev().find(|&j| psi[j] != T::zero() || v[j] != T::zero()).map_or(r, |j| j + 1)
}

/// Grains a pass takes when the resting tail starts at `r`: the moving ones and `reach`
/// resting ones below them, whose contacts the pulse may close within the step.
#[inline(always)]
pub fn moving(r: usize, reach: usize, n: usize) -> usize {
    (r + reach).min(n)
}
