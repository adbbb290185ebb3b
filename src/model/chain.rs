//! [`Chain`]: a validated [`ChainSpec`] resolved into masses, the exact static equilibrium
//! and per-contact constants, and [`ChainConstants`], the same in the integration precision.

use crate::error::Result;
use crate::model::energy::energy_scale;
use crate::model::forces::{ContactLaw, Law};
use crate::model::general::{radii, DampingLaw, DisorderOf, DriveKind, End, Signal};
use crate::model::params::{Bottom, ChainSpec};
use crate::model::small_strain::{Forces, SmallStrain};
use crate::real::{stream, zeros, Real, Stream};

/// The contact above grain 1 of a chain whose top wall is driven in displacement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TopContact {
    pub eta: f64,
    /// Static overlap `(F0/eta)^(1/p)`: the wall carries the precompression.
    pub delta: f64,
    pub load: f64,
}

/// A chain ready to integrate, in f64.
#[derive(Clone, Debug)]
pub struct Chain {
    pub spec: ChainSpec,
    pub law: ContactLaw,
    /// Radius R_j of grain j at index j-1 \[length\].
    pub radius: Vec<f64>,
    /// Mass of grain j at index j-1.
    pub mass: Vec<f64>,
    /// Elastic constant eta_k of contact k at index k-1: eta sqrt(R*_k / (R_1/2)) between
    /// grains, eta sqrt(R_N / R_1) on the wall (PHYSICS.md); eta itself for a uniform chain.
    pub eta: Vec<f64>,
    /// Static load of contact k, `L_k = F0 + g sum_{j<=k} m_j`, at index k-1 (N entries;
    /// the last is the wall contact, unused with a free bottom).
    pub load: Vec<f64>,
    /// Static overlap `delta_k = (L_k / eta_k)^(1/p)`.
    pub delta: Vec<f64>,
    /// Each contact's energy scale `eta_k delta_k^(p+1)` (src/model/energy.rs): a power
    /// per contact, computed once here rather than at every energy of the run.
    pub energy_scale: Vec<f64>,
    /// The contact above grain 1, when a top wall is driven in displacement.
    pub top: Option<TopContact>,
}

impl Chain {
    /// Validates `spec` and computes its exact static equilibrium.
    pub fn new(spec: &ChainSpec) -> Result<Chain> {
        spec.validate()?;
        let n = spec.grains;
        let radius = radii(&spec.profile, n, spec.diameter);
        let mass = masses(spec, &radius);
        let r1 = radius[0];
        let eta: Vec<f64> = (0..n)
            .map(|k| {
                let ratio = if k + 1 < n {
                    let (a, b) = (radius[k], radius[k + 1]);
                    // Exactly 1 for equal grains, which the rounded formula need not give.
                    if a == r1 && b == r1 {
                        1.0
                    } else {
                        (a * b / (a + b)) / (r1 / 2.0)
                    }
                } else {
                    radius[k] / r1
                };
                spec.eta * ratio.sqrt()
            })
            .collect();
        let mut load = Vec::with_capacity(n);
        let mut above = 0.0;
        for &m in &mass {
            above += m;
            load.push(spec.precompression + spec.gravity * above);
        }
        let p = spec.exponent;
        let delta: Vec<f64> = load.iter().zip(&eta).map(|(&l, &e)| (l / e).powf(1.0 / p)).collect();
        let energy_scale = eta.iter().zip(&delta).map(|(&e, &d)| energy_scale(e, p, d)).collect();
        let top = spec.has_top_wall().then(|| TopContact {
            eta: spec.eta,
            delta: (spec.precompression / spec.eta).powf(1.0 / p),
            load: spec.precompression,
        });
        Ok(Chain {
            spec: spec.clone(),
            law: ContactLaw::for_exponent(p),
            radius,
            mass,
            eta,
            load,
            delta,
            energy_scale,
            top,
        })
    }

    pub fn grains(&self) -> usize {
        self.mass.len()
    }

    /// Whether contact N (grain N on the wall) exists.
    pub fn has_wall(&self) -> bool {
        self.spec.bottom == Bottom::Wall
    }

    /// Whether contact N is a force-driven piston instead of an elastic contact.
    pub fn has_bottom_piston(&self) -> bool {
        self.spec.drive.as_ref().is_some_and(|d| d.end == End::Bottom && d.kind == DriveKind::Force)
    }

    /// Linear stiffness `p eta_k delta_k^(p-1)` of each contact at rest.
    pub fn static_stiffness(&self) -> impl Iterator<Item = f64> + '_ {
        let p = self.spec.exponent;
        self.delta.iter().zip(&self.eta).map(move |(&d, &eta)| p * eta * d.powf(p - 1.0))
    }

    /// The initial state: equilibrium, with every kicked grain at its velocity.
    pub fn initial_state<T: Real>(&self) -> (Stream<T>, Stream<T>) {
        let n = self.grains();
        let mut v = zeros(n);
        for kick in self.spec.all_kicks() {
            v[kick.grain - 1] = T::of(kick.velocity);
        }
        (zeros(n), v)
    }

    /// The chain's constants in precision `T`.
    pub fn constants<T: Real>(&self) -> ChainConstants<T> {
        let general = self.spec.is_dissipative_or_driven().then(|| self.general_constants());
        ChainConstants {
            law: self.law,
            wall: self.has_wall(),
            exponent: T::of(self.spec.exponent),
            eta: stream(self.eta.iter().map(|&e| T::of(e))),
            inv_mass: stream(self.mass.iter().map(|&m| T::of(1.0 / m))),
            delta: stream(self.delta.iter().map(|&d| T::of(d))),
            sqrt_delta: stream(self.delta.iter().map(|&d| T::of(d.sqrt()))),
            inv_delta: stream(self.delta.iter().map(|&d| T::of(1.0 / d))),
            static_force: stream(self.load.iter().map(|&l| T::of(l))),
            small_strain: None,
            general,
        }
    }

    /// The chain's constants in precision `T`, its forces evaluated as `forces` says: the
    /// polynomial for [`Forces::SmallStrain`] where it serves the chain. Which forces
    /// [`Forces::Auto`] means is the backend's to decide (`simulate::cpu::forces_taken`),
    /// so here it takes the exact forms.
    pub fn constants_for<T: Real>(&self, forces: Forces) -> ChainConstants<T> {
        let mut c = self.constants();
        c.small_strain = match forces {
            Forces::SmallStrain if self.takes_small_strain() => SmallStrain::for_law(self.law),
            _ => None,
        };
        c
    }

    /// The scale of the chain's motion: its largest kick, or the speed its drive gives
    /// ([`crate::model::Drive::velocity_scale`]) if that is larger. A drive-only chain starts
    /// at rest, and this is what its tolerances and checks take as their scale.
    pub fn velocity_scale(&self) -> f64 {
        let drive = self.spec.drive.as_ref().map(|d| d.velocity_scale(self.mass[d.end.grain(self.grains())]));
        self.spec.largest_kick().max(drive.unwrap_or(0.0))
    }

    /// Whether the small-strain polynomial serves this chain: every static overlap
    /// positive (x = u / delta is defined) and a conservative chain (the damped path keeps
    /// the exact forces).
    pub fn takes_small_strain(&self) -> bool {
        self.delta.iter().all(|&d| d > 0.0) && !self.spec.is_dissipative_or_driven()
    }

    fn general_constants<T: Real>(&self) -> GeneralConstants<T> {
        let d = &self.spec.damping;
        // A contact's coefficient is this scale times its eta_k (hertz law) or the scale
        // itself (linear), each rounded to T, as the kernels and the passes form it from
        // their eta_k, so that the twins' coefficients agree bit for bit.
        let damp_scale = match d.law {
            DampingLaw::Hertz => T::of(d.coefficient * self.spec.exponent),
            DampingLaw::Linear => T::of(d.coefficient),
        };
        let drive = self.spec.drive.as_ref().map(|d| (d.end, d.kind, d.signal.clone()));
        GeneralConstants {
            damping_law: d.law,
            damp_scale,
            drag: T::of(d.drag),
            top: self.top.map(|t| Contact {
                eta: T::of(t.eta),
                delta: T::of(t.delta),
                sqrt_delta: T::of(t.delta.sqrt()),
                static_force: T::of(t.load),
                damp: damper_coefficient(d.law == DampingLaw::Hertz, damp_scale, T::of(t.eta)),
            }),
            bottom_piston: self.has_bottom_piston(),
            drive,
        }
    }
}

/// m_j: the profile's (a file's masses, or m0 (R_j/R_1)^3 times a mass disorder), then the
/// impurity blocks' in their grains.
fn masses(spec: &ChainSpec, radius: &[f64]) -> Vec<f64> {
    let n = spec.grains;
    let profile = &spec.profile;
    let mut mass: Vec<f64> = match &profile.listed {
        Some(l) if !l.mass.is_empty() => l.mass.clone(),
        _ => {
            let r1 = radius[0];
            radius
                .iter()
                .map(|&r| if r == r1 { spec.grain_mass } else { spec.grain_mass * (r / r1).powi(3) })
                .collect()
        }
    };
    if profile.disorder.of == DisorderOf::Mass && !profile.disorder.is_none() {
        for (m, f) in mass.iter_mut().zip(profile.disorder.factors(n)) {
            *m *= f;
        }
    }
    for block in spec.all_blocks() {
        for j in block.grains() {
            mass[j - 1] = block.mass;
        }
    }
    mass
}

/// Contacts per block of the small-strain pass: whole vectors in every precision and
/// width, long loops for the vectoriser, few enough that a block rarely straddles a
/// pulse's edge.
pub const BLOCK: usize = 64;

/// `a[j0 .. j0 + B]` as an array, so that loops over it carry no bounds checks.
#[inline(always)]
fn whole<T, const B: usize>(a: &[T], j0: usize) -> &[T; B] {
    a[j0..j0 + B].try_into().expect("a whole block")
}

/// Power taken out of a chain by its dampers and drag, and put in by its drive.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Power {
    pub dissipated: f64,
    pub drive: f64,
}

/// What the force passes write besides the accelerations, kept by their callers from
/// pass to pass: the contact forces, the roots a staged pass takes ahead of the contacts
/// it completes and, for a general chain, the power taken at each grain.
#[derive(Clone, Debug, Default)]
pub struct ForceScratch<T> {
    /// `g[k]`, the dynamic force of contact k (1-based), as
    /// [`ChainConstants::contact_forces`] writes them: N + 1 entries, `g[0]` the top's.
    /// A staged general pass leaves each contact's total force here, damper included (an
    /// unstaged one keeps them in registers); a staged conservative pass, those of the
    /// contacts between the grains it took.
    pub forces: Stream<T>,
    /// The power the dampers and drag take at each grain (its contact below, its drag and,
    /// for the first grain, a driven top wall's damper) at the last general pass that
    /// writes it ([`ChainConstants::for_each_general_acceleration`]); empty for a
    /// conservative chain.
    pub power: Stream<T>,
    /// The power taken at each grain summed over the passes that tally it, each counted
    /// its weight of times ([`ChainConstants::general_pass_into`]), until
    /// [`ForceScratch::take_tally`]; empty for a conservative chain.
    tally: Stream<T>,
    /// [`Law::root`] of each contact's overlap, by the grain above it.
    roots: Stream<T>,
}

impl<T: Real> ForceScratch<T> {
    /// Sizes the arrays for `chain`; the passes call it, and find them sized after the
    /// first.
    #[inline(always)]
    fn fit(&mut self, chain: &ChainConstants<T>) {
        let n = chain.grains();
        let general = if chain.general.is_some() { n } else { 0 };
        let arrays = [
            (&mut self.forces, n + 1),
            (&mut self.power, general),
            (&mut self.tally, general),
            (&mut self.roots, n),
        ];
        for (b, len) in arrays {
            if b.len() != len {
                *b = crate::real::zeros(len);
            }
        }
    }

    /// The tallied power summed over the grains, the tally then cleared.
    pub fn take_tally(&mut self) -> f64 {
        let total = crate::real::lane_sum(&self.tally).f64();
        self.tally.fill(T::zero());
        total
    }
}

/// How many passes the fixed-step schemes tally the dampers' power over before summing it
/// ([`ForceScratch::take_tally`]): rarely enough that the sums cost little (summed every
/// pass, they took an eighth of the f32 Verlet pass), often enough that each grain's f32
/// tally adds few terms, each rounding at most 2^-24 of the tally.
pub const TALLY_PASSES: u64 = 32;

/// The weight of a general pass ([`ChainConstants::general_pass_into`]) that tallies no
/// power, for runs whose dissipated work nothing reads (no energy recorded): the dampers'
/// and drag's power, the tally's load and store, took 11-14% of the damped passes' time
/// on dev-zen5 (BENCHMARKS.md, "The dissipated work where nothing reads it").
pub const UNTALLIED: u32 = u32::MAX;

/// How many contacts ahead of the grain it updates the general pass divides (and twice
/// as many, takes the root): the square root and division, tens of cycles each, are then
/// done by the time their force is needed, instead of holding up the grains' updates
/// queued behind them (BENCHMARKS.md, "Damped chains: the force ahead of the update").
/// The vectoriser takes vectors no wider than this distance, so it is the widest there
/// is (16 lanes: f32 at 512 bits); 8 ran as fast in f64 at 256 bits.
pub const AHEAD: usize = 16;

/// The staged passes' distance for f64 in 512-bit vectors on a full-width divide and
/// square-root unit ([`crate::integrate::has_full_width_512_bit_divider`]): four vectors
/// of 8 ahead where [`AHEAD`] is two, the f64 square root and division being slower
/// there than the f32 ones. On dev-zen5 f64 Verlet ran 1.05-1.08x faster so in the
/// uniform staged pass (500 to 5000 grains) and 1.03-1.05x in the general one; f32 kept
/// [`AHEAD`] (0.97-1.02x at 32). BENCHMARKS.md, "f64 stages four vectors ahead".
pub const AHEAD_F64_FULL_WIDTH: usize = 32;

/// The fewest grains a staged conservative pass takes: shorter passes take the single
/// loop, where the staged one's leading and closing loops (`2 A` contacts each) cost more
/// than its stages save. On dev-zen5 (512-bit vectors) the single loop ran 1.07-1.16x
/// faster in f64 Verlet at 40 to 300 grains, and the staged one 0.99-1.06x as fast from
/// 500 grains on (BENCHMARKS.md, "The conservative pass staged by its length").
pub const STAGED_FROM: usize = 400;

/// The arrays a general pass's `then` writes, as its pass sees them between two grains'
/// updates ([`Out::seen`]): what [`InPlace`] values read.
pub type Seen<'a, T> = [&'a [T]; 3];

/// An array a general pass's `then` writes grain by grain (`&mut [T]`), or none (`()`).
/// The pass takes each as an argument of its own and hands them to `then`, which captures
/// none of them, and its loops take the constants as arguments too: Rust marks them all
/// `noalias`, so LLVM knows that no two overlap and vectorises the loops without testing
/// at run time that they do not, as it did before each loop while `then` captured what
/// it writes (on dev-zen5 the f32 Verlet pass over 1000 grains ran 1.05-1.08x faster
/// without; BENCHMARKS.md, "The general passes' arrays as arguments"). A pointer read
/// from memory (a field of a struct) gets no such guarantee.
pub trait Out<T>: Sized {
    /// The first `n` values.
    fn first(self, n: usize) -> Self;
    /// The values, to read (none for `()`).
    fn seen(&self) -> &[T];
}

impl<T> Out<T> for &mut [T] {
    #[inline(always)]
    fn first(self, n: usize) -> Self {
        &mut self[..n]
    }
    #[inline(always)]
    fn seen(&self) -> &[T] {
        self
    }
}

impl<T> Out<T> for () {
    #[inline(always)]
    fn first(self, _: usize) -> Self {}
    #[inline(always)]
    fn seen(&self) -> &[T] {
        &[]
    }
}

/// What a pass sees of its outputs ([`Seen`]).
#[inline(always)]
fn seen_of<'a, T, O0: Out<T>, O1: Out<T>, O2: Out<T>>(o0: &'a O0, o1: &'a O1, o2: &'a O2) -> Seen<'a, T> {
    [o0.seen(), o1.seen(), o2.seen()]
}

/// The displacements or velocities a general pass reads: a slice, one of the arrays its
/// `then` writes ([`InPlace`]), or a stage of them ([`Stage`]), read through what the
/// pass sees of its outputs ([`Seen`]). The pass calls `then(j, ..)` after its last read
/// of grain j, so a scheme can write the next stage over the one being read, and keeps
/// one buffer per quantity instead of two that alternate.
pub trait Values<T>: Copy {
    fn count(self, seen: Seen<'_, T>) -> usize;
    fn at(self, seen: Seen<'_, T>, k: usize) -> T;
    /// The first `n` values.
    fn first(self, n: usize) -> Self;
}

impl<T: Copy> Values<T> for &[T] {
    #[inline(always)]
    fn count(self, _: Seen<'_, T>) -> usize {
        self.len()
    }
    #[inline(always)]
    fn at(self, _: Seen<'_, T>, k: usize) -> T {
        self[k]
    }
    #[inline(always)]
    fn first(self, n: usize) -> Self {
        &self[..n]
    }
}

/// The values of output `I` of the pass ([`Out`]), read before `then` overwrites them:
/// the pass cuts its outputs to its grains itself.
#[derive(Clone, Copy)]
pub struct InPlace<const I: usize>;

impl<T: Copy, const I: usize> Values<T> for InPlace<I> {
    #[inline(always)]
    fn count(self, seen: Seen<'_, T>) -> usize {
        seen[I].len()
    }
    #[inline(always)]
    fn at(self, seen: Seen<'_, T>, k: usize) -> T {
        seen[I][k]
    }
    #[inline(always)]
    fn first(self, _: usize) -> Self {
        self
    }
}

/// A stage's values `base + c slope`, computed grain by grain where a pass reads them
/// from arrays a scheme keeps anyway, rather than stored by the pass before (RK4's stage
/// velocities `v + c a`, and its second stage's displacements `psi + dt/2 v`), each by a
/// fused multiply-add: bit for bit the numbers a pass would store, as the kernels'
/// passes store theirs (one operation where a multiply and an add were two,
/// BENCHMARKS.md, "Shorter chains in the passes").
#[derive(Clone, Copy)]
pub struct Stage<B, S, T> {
    pub base: B,
    pub slope: S,
    pub c: T,
}

impl<T: Real, B: Values<T>, S: Values<T>> Values<T> for Stage<B, S, T> {
    #[inline(always)]
    fn count(self, seen: Seen<'_, T>) -> usize {
        self.base.count(seen)
    }
    #[inline(always)]
    fn at(self, seen: Seen<'_, T>, k: usize) -> T {
        self.c.mul_add(self.slope.at(seen, k), self.base.at(seen, k))
    }
    #[inline(always)]
    fn first(self, n: usize) -> Self {
        Stage { base: self.base.first(n), slope: self.slope.first(n), c: self.c }
    }
}

/// One contact's constants, as [`damped_force`] takes them.
#[derive(Clone, Copy, Debug)]
pub struct Contact<T> {
    pub eta: T,
    pub delta: T,
    pub sqrt_delta: T,
    pub static_force: T,
    pub damp: T,
}

/// A contact's damper coefficient from the chain's damper scale
/// ([`GeneralConstants::damp_scale`]) and its eta_k: `scale eta_k` under the hertz law
/// (`hertz`), the scale itself under the linear one. The kernels' `damp_of` is its twin.
#[inline(always)]
fn damper_coefficient<T: Real>(hertz: bool, scale: T, eta: T) -> T {
    if hertz {
        scale * eta
    } else {
        scale
    }
}

/// What only dissipative or driven chains have: their forces depend on velocity and time.
#[derive(Clone, Debug)]
pub struct GeneralConstants<T> {
    pub damping_law: DampingLaw,
    /// The chain's damper scale: gamma p (hertz law) or c (linear law). A contact's
    /// coefficient is `damp_scale eta_k` (hertz) or `damp_scale` (linear), formed where
    /// a pass reads it rather than read from an array of its own: one array fewer in the
    /// passes' loops left LLVM registers for their pointers, where it had reloaded two to
    /// four of them from the stack every vector (on dev-zen5 the general steps ran
    /// 1.09-1.12x faster in f32 RK4, 1.06-1.07x in f64 RK4 and 1.03-1.04x in f64 Verlet;
    /// BENCHMARKS.md, "The damper coefficient formed in the loop").
    pub damp_scale: T,
    pub drag: T,
    pub top: Option<Contact<T>>,
    pub bottom_piston: bool,
    pub drive: Option<(End, DriveKind, Signal)>,
}

impl<T> GeneralConstants<T> {
    /// Whether the bottom wall moves or pushes: the last grain then never rests.
    pub fn drives_bottom(&self) -> bool {
        self.bottom_piston || matches!(self.drive, Some((End::Bottom, ..)))
    }
}

/// Per-grain and per-contact constants in the integration precision: what a kernel reads.
#[derive(Clone, Debug)]
pub struct ChainConstants<T> {
    pub law: ContactLaw,
    pub wall: bool,
    pub exponent: T,
    /// eta_k of each contact.
    pub eta: Stream<T>,
    pub inv_mass: Stream<T>,
    pub delta: Stream<T>,
    pub sqrt_delta: Stream<T>,
    /// `1 / delta_k` (infinite for an unloaded contact): `x = u / delta` of the
    /// small-strain forces without a division.
    pub inv_delta: Stream<T>,
    /// `eta delta^p`, which equals the static load exactly; stored as the load.
    pub static_force: Stream<T>,
    /// The small-strain polynomial the conservative passes use where it covers a contact;
    /// `None` for exact forces everywhere ([`Chain::constants_for`]).
    pub small_strain: Option<SmallStrain<T>>,
    /// Damping, drag and drive; `None` for a conservative chain (the fast paths).
    pub general: Option<GeneralConstants<T>>,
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
        let (d, sd, sf, eta) =
            (&self.delta[..n], &self.sqrt_delta[..n], &self.static_force[..n], &self.eta[..n]);
        let force = |k: usize, u: T| match &self.small_strain {
            Some(ss) => self.small_strain_force(ss, law, k, u),
            None => law.force(u, d[k], sd[k], sf[k], eta[k]),
        };
        g[0] = T::zero();
        for k in 0..n - 1 {
            g[k + 1] = force(k, psi[k] - psi[k + 1]);
        }
        g[n] = if self.wall { force(n - 1, psi[n - 1]) } else { T::zero() };
    }

    /// Calls `then(j, a_j, &mut x[j])` for each grain j of `x` in order, with its
    /// acceleration for displacements `x`, right after the contact below j is evaluated:
    /// `then` may overwrite `x[j]`, which no later contact reads. The single-pass form of
    /// [`ChainConstants::accelerations`], with the same arithmetic: LLVM vectorises it,
    /// the force carried from grain to grain as a first-order recurrence. `x` may be the
    /// chain's first grains only, when the chain below them is at rest: the last one's
    /// contact below is then evaluated with the grain under it where it lies, at zero
    /// (`integrate::rest`).
    ///
    /// With exact forces and `A > 0`, a pass over [`STAGED_FROM`] grains or more runs in
    /// stages `A` contacts apart (`ChainConstants::for_each_acceleration_staged`), its
    /// roots and forces kept in `scratch`; `A = 0` and shorter passes take the single
    /// loop.
    #[inline(always)]
    pub fn for_each_acceleration<L: Law<T>, const A: usize>(
        &self,
        x: &mut [T],
        law: L,
        scratch: &mut ForceScratch<T>,
        then: impl FnMut(usize, T, &mut T),
    ) {
        match &self.small_strain {
            Some(ss) => self.for_each_acceleration_small_strain(x, law, ss, then),
            None if A == 0 || x.len() < STAGED_FROM => self.for_each_acceleration_exact(x, law, then),
            None => {
                scratch.fit(self);
                let n = x.len();
                let ForceScratch { forces, roots, .. } = scratch;
                self.for_each_acceleration_staged::<L, A>(x, law, &mut roots[..n], &mut forces[..n + 1], then)
            }
        }
    }

    /// Whether the last of the first `moving` grains has a contact below it.
    #[inline(always)]
    fn contact_below(&self, moving: usize) -> bool {
        self.wall || moving < self.grains()
    }

    /// The last grain of an exact pass over `x`, `g_above` the force of the contact above
    /// it: its contact below, where it has one, taken with the grain under it at rest.
    #[inline(always)]
    fn exact_last_grain<L: Law<T>>(
        &self,
        x: &mut [T],
        law: L,
        g_above: T,
        then: &mut impl FnMut(usize, T, &mut T),
    ) {
        let n = x.len();
        let last = n - 1;
        let g = if self.contact_below(n) {
            law.force(
                x[last],
                self.delta[last],
                self.sqrt_delta[last],
                self.static_force[last],
                self.eta[last],
            )
        } else {
            T::zero()
        };
        then(last, (g_above - g) * self.inv_mass[last], &mut x[last]);
    }

    #[inline(always)]
    fn for_each_acceleration_exact<L: Law<T>>(
        &self,
        x: &mut [T],
        law: L,
        mut then: impl FnMut(usize, T, &mut T),
    ) {
        let n = x.len();
        let (d, sd, sf, inv_mass) =
            (&self.delta[..n], &self.sqrt_delta[..n], &self.static_force[..n], &self.inv_mass[..n]);
        let eta = &self.eta[..n];
        let mut g_above = T::zero();
        for j in 0..n - 1 {
            let g = law.force(x[j] - x[j + 1], d[j], sd[j], sf[j], eta[j]);
            then(j, (g_above - g) * inv_mass[j], &mut x[j]);
            g_above = g;
        }
        self.exact_last_grain(x, law, g_above, &mut then);
    }

    /// The exact pass in three stages a fixed distance apart, as the general pass
    /// ([`ChainConstants::inner_contacts`]): contact `j + 2 A`'s root, contact `j + A`'s
    /// force, then grain `j`, so that a grain's update does not wait for its own
    /// contact's square root and division: the same arithmetic as
    /// [`ChainConstants::for_each_acceleration_exact`]. Measured on dev-epyc, f64 Verlet
    /// ran 1.18x faster so, f32 Verlet and f64 RK4 as fast, and f32 RK4 15% slower
    /// (BENCHMARKS.md, "The conservative pass staged").
    #[inline(always)]
    fn for_each_acceleration_staged<L: Law<T>, const A: usize>(
        &self,
        x: &mut [T],
        law: L,
        roots: &mut [T],
        forces: &mut [T],
        then: impl FnMut(usize, T, &mut T),
    ) {
        with_schedule!(A, x.len() - 1, s => self.staged_in(x, law, s, roots, forces, then))
    }

    /// [`ChainConstants::for_each_acceleration_staged`] in the stages of `s`.
    #[inline(always)]
    fn staged_in<L: Law<T>, const A: usize, const LONG: bool>(
        &self,
        x: &mut [T],
        law: L,
        s: Schedule<A, LONG>,
        roots: &mut [T],
        forces: &mut [T],
        mut then: impl FnMut(usize, T, &mut T),
    ) {
        let n = x.len();
        let (d, sd, sf, inv_mass) =
            (&self.delta[..n], &self.sqrt_delta[..n], &self.static_force[..n], &self.inv_mass[..n]);
        let eta = &self.eta[..n];
        let (roots, forces) = (&mut roots[..n], &mut forces[..n]);
        let c = Exact { delta: d, sqrt_delta: sd, static_force: sf, eta };
        for (k, root) in roots[s.first_roots()].iter_mut().enumerate() {
            *root = c.root(law, x, k);
        }
        for k in s.first_forces() {
            forces[k + 1] = c.force(law, x, k, roots[k]);
        }
        let mut g_above = T::zero();
        for j in 0..s.steady() {
            roots[j + 2 * A] = c.root(law, x, j + 2 * A);
            let k = j + A;
            forces[k + 1] = c.force(law, x, k, roots[k]);
            let g = forces[j + 1];
            then(j, (g_above - g) * inv_mass[j], &mut x[j]);
            g_above = g;
        }
        for k in s.last_forces() {
            forces[k + 1] = c.force(law, x, k, roots[k]);
        }
        for j in s.last_grains() {
            let g = forces[j + 1];
            then(j, (g_above - g) * inv_mass[j], &mut x[j]);
            g_above = g;
        }
        self.exact_last_grain(x, law, g_above, &mut then);
    }

    /// [`ChainConstants::for_each_acceleration`] with small-strain forces, [`BLOCK`]
    /// contacts at a time (the rest in blocks of 8, the last few one by one): a block
    /// whose contacts the inner tier all covers (most of a chain, most of the time)
    /// evaluates it alone; one it does not takes the outer tier too, and the exact forms
    /// if that does not cover them all either, each contact keeping the formula its own x
    /// selects. So each contact's force is the function of its own state that
    /// [`SmallStrain::force_or`] computes, whatever the blocks (tests/cpu_simd.rs).
    #[inline(always)]
    fn for_each_acceleration_small_strain<L: Law<T>>(
        &self,
        x: &mut [T],
        law: L,
        ss: &SmallStrain<T>,
        mut then: impl FnMut(usize, T, &mut T),
    ) {
        let n = x.len();
        let mut g_above = T::zero();
        let mut j0 = 0;
        // Blocks of contacts all between grains.
        while j0 + BLOCK < n {
            g_above = self.small_strain_block::<L, BLOCK>(ss, law, x, j0, g_above, &mut then);
            j0 += BLOCK;
        }
        while j0 + 8 < n {
            g_above = self.small_strain_block::<L, 8>(ss, law, x, j0, g_above, &mut then);
            j0 += 8;
        }
        let inv_mass = &self.inv_mass[..n];
        for j in j0..n - 1 {
            let g = self.small_strain_force(ss, law, j, x[j] - x[j + 1]);
            then(j, (g_above - g) * inv_mass[j], &mut x[j]);
            g_above = g;
        }
        let last = n - 1;
        let g =
            if self.contact_below(n) { self.small_strain_force(ss, law, last, x[last]) } else { T::zero() };
        then(last, (g_above - g) * inv_mass[last], &mut x[last]);
    }

    /// Contacts `j0 .. j0 + B` (all between grains) of the small-strain pass, and their
    /// upper grains' accelerations handed to `then`; returns the block's last force. Each
    /// phase is a loop over the block with no recurrence, which LLVM vectorises.
    #[inline(always)]
    fn small_strain_block<L: Law<T>, const B: usize>(
        &self,
        ss: &SmallStrain<T>,
        law: L,
        x: &mut [T],
        j0: usize,
        g_above: T,
        then: &mut impl FnMut(usize, T, &mut T),
    ) -> T {
        let (xs, below) = (whole::<T, B>(x, j0), whole::<T, B>(x, j0 + 1));
        let (inv, loads) = (whole::<T, B>(&self.inv_delta, j0), whole::<T, B>(&self.static_force, j0));
        // The inner tier for every contact with the count of those it covers, in one
        // loop (a count vectorises; a float min/max would not, for its NaN rule); the
        // outer tier where it does not cover them all, and the exact forms where that
        // does not either.
        let (mut z, mut g) = ([T::zero(); B], [T::zero(); B]);
        let mut inner = 0u32;
        for i in 0..B {
            z[i] = (xs[i] - below[i]) * inv[i];
            inner += u32::from(ss.inner_covers(z[i]));
            g[i] = ss.inner_force(z[i], loads[i]);
        }
        if inner < B as u32 {
            let mut covered = 0u32;
            for i in 0..B {
                covered += u32::from(ss.covers(z[i]));
                let outer = ss.force(z[i], loads[i]);
                g[i] = if ss.inner_covers(z[i]) { g[i] } else { outer };
            }
            if covered < B as u32 {
                let (d, sd) = (whole::<T, B>(&self.delta, j0), whole::<T, B>(&self.sqrt_delta, j0));
                let eta = whole::<T, B>(&self.eta, j0);
                for i in 0..B {
                    let exact = law.force(xs[i] - below[i], d[i], sd[i], loads[i], eta[i]);
                    g[i] = if ss.covers(z[i]) { g[i] } else { exact };
                }
            }
        }
        let inv_m = whole::<T, B>(&self.inv_mass, j0);
        // A whole-block slice, so that the loop carries no bounds checks (LLVM keeps a
        // checked scalar copy of it otherwise, and takes that one).
        let xc: &mut [T; B] = (&mut x[j0..j0 + B]).try_into().expect("a whole block");
        then(j0, (g_above - g[0]) * inv_m[0], &mut xc[0]);
        for i in 1..B {
            then(j0 + i, (g[i - 1] - g[i]) * inv_m[i], &mut xc[i]);
        }
        g[B - 1]
    }

    /// One contact's small-strain force, both forms computed (no closure: LLVM may leave
    /// one out of line, without its caller's FMA and vector width).
    #[inline(always)]
    fn small_strain_force<L: Law<T>>(&self, ss: &SmallStrain<T>, law: L, k: usize, u: T) -> T {
        let exact = law.force(u, self.delta[k], self.sqrt_delta[k], self.static_force[k], self.eta[k]);
        ss.force_or(u * self.inv_delta[k], self.static_force[k], exact)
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

    /// Accelerations for displacements `psi` and velocities `v` at time `t`, and the power
    /// the dampers and drag take and the drive gives: the right-hand side of every scheme.
    /// A conservative chain ignores `v` and `t` and takes the fast path; a general one
    /// leaves in `scratch.power` the power taken at each grain, from which the GPU engine
    /// starts the kernels' work integrals.
    #[inline(always)]
    pub fn dynamics(
        &self,
        psi: &[T],
        v: &[T],
        t: f64,
        scratch: &mut ForceScratch<T>,
        acc: &mut [T],
    ) -> Power {
        match &self.general {
            None => {
                scratch.fit(self);
                self.accelerations(psi, &mut scratch.forces, acc);
                Power::default()
            }
            Some(general) => {
                // Cut to N: the pass takes the whole chain and carries no bounds checks on it.
                let n = self.grains();
                let (psi, v, acc) = (&psi[..n], &v[..n], &mut acc[..n]);
                crate::model::forces::with_law!(self, law => {
                    self.for_each_general_acceleration::<_, AHEAD, _, _, _, _, _, 0>(general, (psi, v), (acc, (), ()), t, scratch, law, #[inline(always)] |j, a, acc, _, _| acc[j] = a)
                })
            }
        }
    }

    /// The general chain's accelerations in one pass over the grains, like
    /// [`ChainConstants::for_each_acceleration`]: `then(j, a_j, out..)` is called for each
    /// grain in order right after the contact below it, each contact's total force carried
    /// to the grain below, and after the pass's last read of grain j's displacement and
    /// velocity in `x`, which `then` may overwrite when they are its outputs `out`
    /// ([`Out`], read through [`InPlace`]). The loops have no branches (selects only) so
    /// that LLVM vectorises them; the power taken at each grain goes to `scratch.power`
    /// and is summed after, since a running sum would serialise the loop (`W = 0`), or is
    /// not taken ([`UNTALLIED`], the dissipated power then reported 0). The pass is
    /// compiled once per damping law, so callers mark `then` `#[inline(always)]`: LLVM
    /// would otherwise call it per grain. `then` writes only through the outputs it is
    /// handed and captures none of the arrays it writes ([`Out`]).
    /// Like [`ChainConstants::for_each_acceleration`], `x` may be the first grains only,
    /// the chain below them at rest; the outputs are cut to as many grains.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub fn for_each_general_acceleration<
        L: Law<T>,
        const A: usize,
        P: Values<T>,
        V: Values<T>,
        O0: Out<T>,
        O1: Out<T>,
        O2: Out<T>,
        const W: u32,
    >(
        &self,
        gen: &GeneralConstants<T>,
        x: (P, V),
        out: (O0, O1, O2),
        t: f64,
        scratch: &mut ForceScratch<T>,
        law: L,
        then: impl FnMut(usize, T, &mut O0, &mut O1, &mut O2),
    ) -> Power {
        let n = x.0.count(seen_of(&out.0, &out.1, &out.2));
        const { assert!(W == 0 || W == UNTALLIED, "the pass writes the power it sums, or takes none") };
        let drive = self.general_pass_into::<L, A, P, V, O0, O1, O2, W>(gen, x, out, t, scratch, law, then);
        if W == UNTALLIED {
            return Power { dissipated: 0.0, drive };
        }
        // Summed as the whole chain's powers would be: the resting grains' are zero, and a
        // sum over whole chunks of lanes takes them in the same order.
        let summed =
            if n == self.grains() { n } else { n.next_multiple_of(crate::real::LANES).min(self.grains()) };
        scratch.power[n..summed].fill(T::zero());
        Power { dissipated: crate::real::lane_sum(&scratch.power[..summed]).f64(), drive }
    }

    /// The pass of [`ChainConstants::for_each_general_acceleration`], the power taken at
    /// each grain written to `scratch.power` (`W = 0`), added `W` times to the scratch's
    /// tally ([`ForceScratch::take_tally`]) or not taken ([`UNTALLIED`]), and not summed: a sum over the grains at every
    /// pass cost the f32 Verlet pass an eighth of its time, and a tally is summed once for
    /// many passes. Returns the drive's power. The damping law is a constant of the loop,
    /// so that it carries no test of it.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub fn general_pass_into<
        L: Law<T>,
        const A: usize,
        P: Values<T>,
        V: Values<T>,
        O0: Out<T>,
        O1: Out<T>,
        O2: Out<T>,
        const W: u32,
    >(
        &self,
        gen: &GeneralConstants<T>,
        x: (P, V),
        (o0, o1, o2): (O0, O1, O2),
        t: f64,
        scratch: &mut ForceScratch<T>,
        law: L,
        then: impl FnMut(usize, T, &mut O0, &mut O1, &mut O2),
    ) -> f64 {
        scratch.fit(self);
        match gen.damping_law {
            DampingLaw::Hertz => self
                .general_pass::<L, true, A, P, V, O0, O1, O2, W>(gen, x, o0, o1, o2, t, scratch, law, then),
            DampingLaw::Linear => self
                .general_pass::<L, false, A, P, V, O0, O1, O2, W>(gen, x, o0, o1, o2, t, scratch, law, then),
        }
    }

    /// [`ChainConstants::general_pass_into`] for one damping law, its outputs arguments of
    /// their own ([`Out`]).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn general_pass<
        L: Law<T>,
        const HERTZ: bool,
        const A: usize,
        P: Values<T>,
        V: Values<T>,
        O0: Out<T>,
        O1: Out<T>,
        O2: Out<T>,
        const W: u32,
    >(
        &self,
        gen: &GeneralConstants<T>,
        (psi, v): (P, V),
        o0: O0,
        o1: O1,
        o2: O2,
        t: f64,
        scratch: &mut ForceScratch<T>,
        law: L,
        mut then: impl FnMut(usize, T, &mut O0, &mut O1, &mut O2),
    ) -> f64 {
        let n = psi.count(seen_of(&o0, &o1, &o2));
        let (mut o0, mut o1, mut o2) = (o0.first(n), o1.first(n), o2.first(n));
        // The whole chain, or its first n grains with an undriven contact below the last.
        let whole_chain = n == self.grains();
        let ForceScratch { forces, power, tally, roots } = scratch;
        let power = if W == 0 { power } else { tally };
        let (psi, v) = (psi.first(n), v.first(n));
        let mut top_power = T::zero();
        let mut drive = T::zero();
        let (end, kind, s, rate) = match &gen.drive {
            Some((end, kind, signal)) => {
                let (s, rate) = signal.at(t);
                (Some(*end), Some(*kind), T::of(s), T::of(rate))
            }
            None => (None, None, T::zero(), T::zero()),
        };
        let last = n - 1;
        // The last grain's displacement and velocity, read before `then` may overwrite them.
        let (g_top, below_last) = {
            let seen = seen_of(&o0, &o1, &o2);
            let g_top = match (end, kind) {
                (Some(End::Top), Some(DriveKind::Force)) => {
                    drive += s * v.at(seen, 0);
                    s
                }
                (Some(End::Top), Some(DriveKind::Displacement)) => {
                    let top = gen.top.as_ref().expect("a top wall driven in displacement has a contact");
                    let (f, power) =
                        damped_force::<T, L, HERTZ>(law, top, s - psi.at(seen, 0), rate - v.at(seen, 0));
                    top_power = power;
                    drive += f * rate;
                    f
                }
                _ => T::zero(),
            };
            (g_top, (psi.at(seen, last), v.at(seen, last)))
        };
        forces[0] = g_top;
        let c = self.contacts(gen, (psi, v), n);
        let g_above = self.inner_contacts::<L, HERTZ, A, P, V, O0, O1, O2, W>(
            &c,
            law,
            &mut roots[..n],
            &mut forces[..n + 1],
            &mut power[..n],
            &mut o0,
            &mut o1,
            &mut o2,
            &mut then,
        );
        let (g_last, wall_power) = if !self.contact_below(n) {
            (T::zero(), T::zero())
        } else if whole_chain && gen.bottom_piston {
            drive -= s * below_last.1;
            (s, T::zero())
        } else {
            let driven = whole_chain && end == Some(End::Bottom);
            let (u, du) = if driven { (below_last.0 + s, below_last.1 + rate) } else { below_last };
            let (f, power) = damped_force::<T, L, HERTZ>(law, &c.contact::<HERTZ>(last), u, du);
            if driven {
                drive += f * rate;
            }
            (f, power)
        };
        forces[n] = g_last;
        if W != UNTALLIED {
            power[last] = tallied::<T, W>(power[last], c.with_drag_power(below_last.1, wall_power));
        }
        let a_last = c.acceleration(below_last.1, g_above, g_last, self.inv_mass[last]);
        then(last, a_last, &mut o0, &mut o1, &mut o2);
        // The driven top wall's damper is the first grain's, as the kernels count it.
        // Added to the grain's own in either form: a tally counts it W times (exactly).
        if W != UNTALLIED {
            power[0] += T::of(W.max(1) as f64) * top_power;
        }
        drive.f64()
    }

    /// What a general pass over the first `n` grains reads, cut to them.
    #[inline(always)]
    fn contacts<'a, P: Values<T>, V: Values<T>>(
        &'a self,
        gen: &'a GeneralConstants<T>,
        (psi, v): (P, V),
        n: usize,
    ) -> Contacts<'a, T, P, V> {
        Contacts {
            psi,
            v: v.first(n),
            eta: &self.eta[..n],
            delta: &self.delta[..n],
            sqrt_delta: &self.sqrt_delta[..n],
            static_force: &self.static_force[..n],
            damp_scale: gen.damp_scale,
            drag: gen.drag,
        }
    }

    /// The contacts between the grains of `c`, each grain handed to `then` once the
    /// contact below it is done, as three stages a fixed distance apart: contact
    /// `j + 2 A`'s root, contact `j + A`'s force and power, then grain `j`. Returns
    /// the force of the contact below the last grain but one. The scratch arrays and the
    /// outputs come as arguments of their own so that LLVM knows they alias nothing else
    /// ([`Out`]).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn inner_contacts<
        L: Law<T>,
        const HERTZ: bool,
        const A: usize,
        P: Values<T>,
        V: Values<T>,
        O0: Out<T>,
        O1: Out<T>,
        O2: Out<T>,
        const W: u32,
    >(
        &self,
        c: &Contacts<'_, T, P, V>,
        law: L,
        roots: &mut [T],
        forces: &mut [T],
        power: &mut [T],
        o0: &mut O0,
        o1: &mut O1,
        o2: &mut O2,
        then: &mut impl FnMut(usize, T, &mut O0, &mut O1, &mut O2),
    ) -> T {
        let n = c.eta.len();
        let Contacts { psi, v, eta, delta, sqrt_delta, static_force, damp_scale, drag } = *c;
        let inv_mass = &self.inv_mass[..n];
        if A == 0 {
            return inner_contacts_unstaged::<T, L, HERTZ, P, V, O0, O1, O2, W>(
                psi,
                v,
                eta,
                delta,
                sqrt_delta,
                static_force,
                damp_scale,
                drag,
                inv_mass,
                law,
                forces[0],
                power,
                o0,
                o1,
                o2,
                then,
            );
        }
        with_schedule!(A, n - 1, s => {
            inner_contacts_in::<T, L, HERTZ, A, P, V, O0, O1, O2, W, _>(psi, v, eta, delta, sqrt_delta, static_force, damp_scale, drag, inv_mass, law, s, roots, forces, power, o0, o1, o2, then)
        })
    }
}

/// [`ChainConstants::inner_contacts`] unstaged (`A = 0`), from the force `g_top` above
/// the first grain: each contact's root and force stay in registers, where the staged
/// form stores them for the iteration `A` contacts on. On dev-zen5 the two stores a
/// vector left out made RK4's general passes 1.29x (f32) and 1.31x (f64) faster
/// (BENCHMARKS.md, "RK4's unstaged general passes without their stores"). Every array
/// comes as an argument of its own ([`Out`]).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn inner_contacts_unstaged<
    T: Real,
    L: Law<T>,
    const HERTZ: bool,
    P: Values<T>,
    V: Values<T>,
    O0: Out<T>,
    O1: Out<T>,
    O2: Out<T>,
    const W: u32,
>(
    psi: P,
    v: V,
    eta: &[T],
    delta: &[T],
    sqrt_delta: &[T],
    static_force: &[T],
    damp_scale: T,
    drag: T,
    inv_mass: &[T],
    law: L,
    g_top: T,
    power: &mut [T],
    o0: &mut O0,
    o1: &mut O1,
    o2: &mut O2,
    then: &mut impl FnMut(usize, T, &mut O0, &mut O1, &mut O2),
) -> T {
    let c = Contacts { psi, v, eta, delta, sqrt_delta, static_force, damp_scale, drag };
    let n = c.eta.len();
    let (power, inv_mass) = (&mut power[..n], &inv_mass[..n]);
    let mut g_above = g_top;
    for j in 0..n - 1 {
        let seen = seen_of(o0, o1, o2);
        let (g, p) = c.finish::<L, HERTZ>(seen, law, j, c.root(seen, law, j));
        if W != UNTALLIED {
            power[j] = tallied::<T, W>(power[j], p);
        }
        let a = c.acceleration(c.v.at(seen, j), g_above, g, inv_mass[j]);
        then(j, a, o0, o1, o2);
        g_above = g;
    }
    g_above
}

/// [`ChainConstants::inner_contacts`] in the stages of `s`, every array an argument of
/// its own ([`Out`]).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn inner_contacts_in<
    T: Real,
    L: Law<T>,
    const HERTZ: bool,
    const A: usize,
    P: Values<T>,
    V: Values<T>,
    O0: Out<T>,
    O1: Out<T>,
    O2: Out<T>,
    const W: u32,
    const LONG: bool,
>(
    psi: P,
    v: V,
    eta: &[T],
    delta: &[T],
    sqrt_delta: &[T],
    static_force: &[T],
    damp_scale: T,
    drag: T,
    inv_mass: &[T],
    law: L,
    s: Schedule<A, LONG>,
    roots: &mut [T],
    forces: &mut [T],
    power: &mut [T],
    o0: &mut O0,
    o1: &mut O1,
    o2: &mut O2,
    then: &mut impl FnMut(usize, T, &mut O0, &mut O1, &mut O2),
) -> T {
    let c = Contacts { psi, v, eta, delta, sqrt_delta, static_force, damp_scale, drag };
    let n = c.eta.len();
    let (roots, forces, power, inv_mass) =
        (&mut roots[..n], &mut forces[..n + 1], &mut power[..n], &inv_mass[..n]);
    {
        let seen = seen_of(o0, o1, o2);
        for (k, root) in roots[s.first_roots()].iter_mut().enumerate() {
            *root = c.root(seen, law, k);
        }
        for k in s.first_forces() {
            let p;
            (forces[k + 1], p) = c.finish::<L, HERTZ>(seen, law, k, roots[k]);
            if W != UNTALLIED {
                power[k] = tallied::<T, W>(power[k], p);
            }
        }
    }
    let mut g_above = forces[0];
    for j in 0..s.steady() {
        let seen = seen_of(o0, o1, o2);
        roots[j + 2 * A] = c.root(seen, law, j + 2 * A);
        let k = j + A;
        let p;
        (forces[k + 1], p) = c.finish::<L, HERTZ>(seen, law, k, roots[k]);
        if W != UNTALLIED {
            power[k] = tallied::<T, W>(power[k], p);
        }
        let g = forces[j + 1];
        let a = c.acceleration(c.v.at(seen, j), g_above, g, inv_mass[j]);
        then(j, a, o0, o1, o2);
        g_above = g;
    }
    {
        let seen = seen_of(o0, o1, o2);
        for k in s.last_forces() {
            let p;
            (forces[k + 1], p) = c.finish::<L, HERTZ>(seen, law, k, roots[k]);
            if W != UNTALLIED {
                power[k] = tallied::<T, W>(power[k], p);
            }
        }
    }
    for j in s.last_grains() {
        let seen = seen_of(o0, o1, o2);
        let g = forces[j + 1];
        let a = c.acceleration(c.v.at(seen, j), g_above, g, inv_mass[j]);
        then(j, a, o0, o1, o2);
        g_above = g;
    }
    g_above
}

/// `p` as a pass leaves it over `was`, the power at a grain: written (`W = 0`) or added
/// `W` times to the tally, with a fused multiply-add where `W > 1`. A pass with weight
/// [`UNTALLIED`] does not call it, and leaves out the operations that found `p`; the
/// test stays at each call, around the store: a helper storing through the slot as
/// `&mut T` cost energy-recording f32 RK4 runs 4-8% (BENCHMARKS.md, "The dissipated work
/// where nothing reads it").
#[inline(always)]
fn tallied<T: Real, const W: u32>(was: T, p: T) -> T {
    match W {
        0 => p,
        1 => was + p,
        _ => T::of(W as f64).mul_add(p, was),
    }
}

/// Evaluates `$body` with `$s` bound to the [`Schedule`] of a pass over `$inner`
/// contacts with stages `$a` apart, in its `LONG` form where the pass is that long.
macro_rules! with_schedule {
    ($a:expr, $inner:expr, $s:ident => $body:expr) => {{
        let inner = $inner;
        if inner >= 2 * $a {
            let $s = Schedule::<{ $a }, true> { inner };
            $body
        } else {
            let $s = Schedule::<{ $a }, false> { inner };
            $body
        }
    }};
}

use with_schedule;

/// The stages of a staged pass over `inner` contacts (each with the grain above it):
/// contact `j + 2 A`'s root, contact `j + A`'s force, then grain `j`, in a steady loop
/// that the first roots and forces lead into and the last forces and grains close.
/// `LONG` says that `inner >= 2 A`: the leading and closing loops then have `A` or `2 A`
/// iterations, a count LLVM sees, so it vectorises them whole; with counts it cannot see
/// they ran one by one, and in the general f32 Verlet pass over 1000 grains cost a sixth
/// of the time (BENCHMARKS.md, "The staged passes' ends vectorised").
#[derive(Clone, Copy)]
struct Schedule<const A: usize, const LONG: bool> {
    inner: usize,
}

impl<const A: usize, const LONG: bool> Schedule<A, LONG> {
    /// The contacts whose roots the steady loop finds taken.
    #[inline(always)]
    fn first_roots(self) -> std::ops::Range<usize> {
        0..if LONG { 2 * A } else { (2 * A).min(self.inner) }
    }

    /// The contacts whose forces the steady loop finds taken.
    #[inline(always)]
    fn first_forces(self) -> std::ops::Range<usize> {
        0..if LONG { A } else { A.min(self.inner) }
    }

    /// The grains of the steady loop, from the first.
    #[inline(always)]
    fn steady(self) -> usize {
        self.inner.saturating_sub(2 * A)
    }

    /// The contacts whose forces the steady loop leaves.
    #[inline(always)]
    fn last_forces(self) -> std::ops::Range<usize> {
        let start = if LONG { self.inner - A } else { (self.steady() + A).max(A.min(self.inner)) };
        start..self.inner
    }

    /// The grains the steady loop leaves, but the pass's last, which the caller takes
    /// with the contact below it.
    #[inline(always)]
    fn last_grains(self) -> std::ops::Range<usize> {
        (if LONG { self.inner - 2 * A } else { self.steady() })..self.inner
    }
}

/// The constants the staged exact pass reads, cut to its grains
/// ([`ChainConstants::for_each_acceleration`]).
struct Exact<'a, T> {
    delta: &'a [T],
    sqrt_delta: &'a [T],
    static_force: &'a [T],
    eta: &'a [T],
}

impl<T: Real> Exact<'_, T> {
    /// [`Law::root`] of contact `k`'s overlap for displacements `x`.
    #[inline(always)]
    fn root<L: Law<T>>(&self, law: L, x: &[T], k: usize) -> T {
        law.overlap_root(self.delta[k], x[k] - x[k + 1])
    }

    /// Contact `k`'s force given its root.
    #[inline(always)]
    fn force<L: Law<T>>(&self, law: L, x: &[T], k: usize, root: T) -> T {
        let (d, sd, sf, eta) = (self.delta[k], self.sqrt_delta[k], self.static_force[k], self.eta[k]);
        law.force_and_shape_at(x[k] - x[k + 1], root, d, sd, sf, eta).0
    }
}

/// What a general pass reads ([`ChainConstants::contacts`]), cut to the grains it takes so
/// that the loops of [`ChainConstants::inner_contacts`] carry no bounds checks.
struct Contacts<'a, T, P, V> {
    psi: P,
    v: V,
    eta: &'a [T],
    delta: &'a [T],
    sqrt_delta: &'a [T],
    static_force: &'a [T],
    damp_scale: T,
    drag: T,
}

impl<T: Real, P: Values<T>, V: Values<T>> Contacts<'_, T, P, V> {
    /// Contact `k`'s constants, by the grain above it, its damper coefficient for the
    /// hertz (`HERTZ`) or the linear law ([`GeneralConstants::damp_scale`]).
    #[inline(always)]
    fn contact<const HERTZ: bool>(&self, k: usize) -> Contact<T> {
        Contact {
            eta: self.eta[k],
            delta: self.delta[k],
            sqrt_delta: self.sqrt_delta[k],
            static_force: self.static_force[k],
            damp: damper_coefficient(HERTZ, self.damp_scale, self.eta[k]),
        }
    }

    /// [`Law::root`] of contact `k`'s `delta + u` (by the grain above it), not floored
    /// at zero as [`Law::overlap_root`] floors it: an open contact's root (a square
    /// root's NaN) is read only under the contact's closed test, which selects its force
    /// and zeroes its damper, so the floor would be an operation a grain for nothing.
    #[inline(always)]
    fn root<L: Law<T>>(&self, seen: Seen<'_, T>, law: L, k: usize) -> T {
        law.root(self.delta[k] + self.u(seen, k))
    }

    /// Contact `k`'s `u`: the grain above's displacement less the grain below's.
    #[inline(always)]
    fn u(&self, seen: Seen<'_, T>, k: usize) -> T {
        self.psi.at(seen, k) - self.psi.at(seen, k + 1)
    }

    /// Contact `k`'s total force and the power taken at grain `k` (its contact below and
    /// its drag), given the contact's root.
    #[inline(always)]
    fn finish<L: Law<T>, const HERTZ: bool>(&self, seen: Seen<'_, T>, law: L, k: usize, root: T) -> (T, T) {
        let v_k = self.v.at(seen, k);
        let du = v_k - self.v.at(seen, k + 1);
        let (g, p) =
            damped_force_at::<T, L, HERTZ>(law, &self.contact::<HERTZ>(k), self.u(seen, k), du, root);
        (g, self.with_drag_power(v_k, p))
    }

    /// `p`, the power taken by a grain's contact below, with its drag's at its velocity
    /// `v_k` added (a fused multiply-add).
    #[inline(always)]
    fn with_drag_power(&self, v_k: T, p: T) -> T {
        (self.drag * v_k).mul_add(v_k, p)
    }

    /// A grain's acceleration from its velocity `v_j`, the total forces of its contacts
    /// above and below, its drag (taken off with a fused multiply-add) and its inverse
    /// mass.
    #[inline(always)]
    fn acceleration(&self, v_j: T, g_above: T, g: T, inv_mass: T) -> T {
        (-self.drag).mul_add(v_j, g_above - g) * inv_mass
    }
}

/// The total dynamic force of a contact with damping (PHYSICS.md), and the power its
/// damper takes: the elastic force plus the damper's while the contact is closed, never
/// below -L_k (never attractive). Selects, no branches, so that a loop over the contacts
/// vectorises; the kernels' `damped_contact_force` is its twin. `HERTZ` picks the hertz
/// damping law (the damper scaled by the overlap^(p-1)) over the linear one. An open
/// contact's damper coefficient is zeroed, where the kernel selects the elastic force:
/// the same force (-L_k) for any finite `du`, one select fewer. The damper's force is
/// added with a fused multiply-add, as the drag is in `Contacts::finish` and
/// `Contacts::acceleration`: the general pass is bound by its count of operations more
/// than by the divider on processors with 128-bit units (on dev-zen1 the three a vector
/// these save gained f64 Verlet 4%; BENCHMARKS.md, "The general pass's fused
/// multiply-adds").
#[inline(always)]
pub fn damped_force<T: Real, L: Law<T>, const HERTZ: bool>(law: L, c: &Contact<T>, u: T, du: T) -> (T, T) {
    let root = law.overlap_root(c.delta, u);
    damped_force_at::<T, L, HERTZ>(law, c, u, du, root)
}

/// [`damped_force`] given [`Law::root`] of the contact's overlap.
#[inline(always)]
fn damped_force_at<T: Real, L: Law<T>, const HERTZ: bool>(
    law: L,
    c: &Contact<T>,
    u: T,
    du: T,
    root: T,
) -> (T, T) {
    let (elastic, shape) = law.force_and_shape_at(u, root, c.delta, c.sqrt_delta, c.static_force, c.eta);
    let scale = if HERTZ { shape } else { T::one() };
    let closed = c.delta + u > T::zero();
    let coefficient = std::hint::select_unpredictable(closed, c.damp * scale, T::zero());
    let floor = -c.static_force;
    // A compare and select rather than `max`, whose NaN rule costs two more instructions
    // per vector; a NaN force still comes out as NaN.
    let damped = coefficient.mul_add(du, elastic);
    let g = std::hint::select_unpredictable(damped < floor, floor, damped);
    (g, (g - elastic) * du)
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

    /// Displacements of increments up to `5 scale` of each contact's overlap, with every
    /// ninth contact opened.
    fn displacements(c: &ChainConstants<f64>, scale: f64) -> Vec<f64> {
        (0..c.grains())
            .map(|j| {
                if j % 9 == 4 {
                    -1.5 * c.delta[j]
                } else {
                    scale * ((j * 7 % 11) as f64 - 5.0) * c.delta[j]
                }
            })
            .collect()
    }

    /// Pass lengths on both sides of each stage's distance, and the whole chain.
    /// Pass lengths on both sides of each stage's distance, for both distances.
    fn stage_lengths(grains: usize) -> Vec<usize> {
        let around = |a: usize| [a, a + 1, 2 * a, 2 * a + 1, 2 * a + 2];
        [1, 2, 3]
            .into_iter()
            .chain(around(AHEAD))
            .chain(around(AHEAD_F64_FULL_WIDTH))
            .chain([grains])
            .collect()
    }

    /// Grains enough for every length of [`stage_lengths`] and a few more.
    const STAGED_TEST_GRAINS: usize = 3 * AHEAD_F64_FULL_WIDTH + 5;

    /// [`ChainConstants::inner_contacts`] over `psi` and `v` (the first grains of `c`)
    /// against the plain pass: for each contact in order, [`damped_force`] and the drag,
    /// then the grain above it, compared bit for bit.
    fn staged_equals_plain<L: Law<f64>, const HERTZ: bool, const A: usize>(
        c: &ChainConstants<f64>,
        law: L,
        psi: &[f64],
        v: &[f64],
    ) {
        let gen = c.general.as_ref().unwrap();
        let n = psi.len();
        let mut scratch = ForceScratch::default();
        scratch.fit(c);
        let ForceScratch { forces, power, roots, .. } = &mut scratch;
        forces[0] = 0.25;
        let mut staged = vec![f64::NAN; n];
        let contacts = c.contacts(gen, (psi, v), n);
        let last = c.inner_contacts::<L, HERTZ, A, &[f64], &[f64], &mut [f64], (), (), 0>(
            &contacts,
            law,
            roots,
            forces,
            power,
            &mut &mut staged[..],
            &mut (),
            &mut (),
            &mut |j, a, staged, _, _| staged[j] = a,
        );
        let mut g_above = 0.25;
        for j in 0..n - 1 {
            let (g, p) = damped_force::<f64, L, HERTZ>(
                law,
                &contacts.contact::<HERTZ>(j),
                psi[j] - psi[j + 1],
                v[j] - v[j + 1],
            );
            let drag = gen.drag * v[j];
            let what = format!("grain {j} of {n}");
            // Unstaged, the forces stay in registers.
            if A > 0 {
                assert_eq!(forces[j + 1].to_bits(), g.to_bits(), "force, {what}");
            }
            assert_eq!(power[j].to_bits(), drag.mul_add(v[j], p).to_bits(), "power, {what}");
            assert_eq!(
                staged[j].to_bits(),
                ((-gen.drag).mul_add(v[j], g_above - g) * c.inv_mass[j]).to_bits(),
                "acceleration, {what}"
            );
            g_above = g;
        }
        assert_eq!(last.to_bits(), g_above.to_bits());
    }

    /// [`staged_equals_plain`] staged at both distances and unstaged.
    fn staged_and_unstaged_equal_plain<L: Law<f64>, const HERTZ: bool>(
        c: &ChainConstants<f64>,
        law: L,
        psi: &[f64],
        v: &[f64],
    ) {
        staged_equals_plain::<L, HERTZ, AHEAD>(c, law, psi, v);
        staged_equals_plain::<L, HERTZ, AHEAD_F64_FULL_WIDTH>(c, law, psi, v);
        staged_equals_plain::<L, HERTZ, 0>(c, law, psi, v);
    }

    /// The staged pass at lengths on both sides of each stage's distance, over whole
    /// chains and first grains, both damping laws, two contact laws, and displacements
    /// that open some contacts; each case staged and unstaged (A = 0).
    #[test]
    fn staged_contacts_equal_contact_by_contact_evaluation_bit_for_bit() {
        use crate::model::forces::{HalfInteger, Hertz};
        for exponent in [1.5, 2.5] {
            for law in [DampingLaw::Hertz, DampingLaw::Linear] {
                let damping = crate::model::Damping { coefficient: 3e-3, law, drag: 2e-3 };
                let spec =
                    ChainSpec { grains: STAGED_TEST_GRAINS, exponent, damping, ..ChainSpec::default_small() };
                let c = Chain::new(&spec).unwrap().constants::<f64>();
                let grains = c.grains();
                let psi = displacements(&c, 1e-3);
                let v: Vec<f64> = (0..grains).map(|j| 0.1 * ((j * 5 % 13) as f64 - 6.0)).collect();
                for n in stage_lengths(grains) {
                    let (psi, v) = (&psi[..n], &v[..n]);
                    match (exponent == 1.5, law == DampingLaw::Hertz) {
                        (true, true) => staged_and_unstaged_equal_plain::<_, true>(&c, Hertz, psi, v),
                        (true, false) => staged_and_unstaged_equal_plain::<_, false>(&c, Hertz, psi, v),
                        (false, true) => {
                            staged_and_unstaged_equal_plain::<_, true>(&c, HalfInteger(5), psi, v)
                        }
                        (false, false) => {
                            staged_and_unstaged_equal_plain::<_, false>(&c, HalfInteger(5), psi, v)
                        }
                    }
                }
            }
        }
    }

    /// The staged exact pass against the single loop, bit for bit: each grain's
    /// acceleration, with `then` overwriting the grain's displacement as Verlet does, at
    /// lengths on both sides of each stage's distance, over whole chains (a wall below)
    /// and first grains, three contact laws, and displacements that open some contacts.
    #[test]
    fn staged_exact_pass_equals_the_single_loop_bit_for_bit() {
        use crate::model::forces::{General, HalfInteger, Hertz};
        fn spoil(j: usize) -> f64 {
            -1e3 * j as f64
        }
        // The staged pass itself: `for_each_acceleration` takes it from STAGED_FROM grains
        // only.
        fn staged<L: Law<f64>, const A: usize>(c: &ChainConstants<f64>, law: L, x: &[f64]) -> Vec<f64> {
            let n = x.len();
            let (mut x, mut out) = (x.to_vec(), vec![f64::NAN; n]);
            let mut scratch = ForceScratch::default();
            scratch.fit(c);
            let ForceScratch { forces, roots, .. } = &mut scratch;
            c.for_each_acceleration_staged::<L, A>(
                &mut x,
                law,
                &mut roots[..n],
                &mut forces[..n + 1],
                |j, a, x_j| {
                    out[j] = a;
                    *x_j = spoil(j);
                },
            );
            out
        }
        fn both<L: Law<f64>>(c: &ChainConstants<f64>, law: L, x: &[f64]) {
            let n = x.len();
            let (mut plain, mut x1) = (vec![f64::NAN; n], x.to_vec());
            c.for_each_acceleration_exact(&mut x1, law, |j, a, x_j| {
                plain[j] = a;
                *x_j = spoil(j);
            });
            let bits = |v: &[f64]| v.iter().map(|a| a.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&staged::<L, AHEAD>(c, law, x)), bits(&plain), "{n} grains, {AHEAD} apart");
            let far = staged::<L, AHEAD_F64_FULL_WIDTH>(c, law, x);
            assert_eq!(bits(&far), bits(&plain), "{n} grains, {AHEAD_F64_FULL_WIDTH} apart");
            assert!(plain.iter().all(|a| a.is_finite()));
        }
        for exponent in [1.5, 2.5, 1.3] {
            let spec = ChainSpec { grains: STAGED_TEST_GRAINS, exponent, ..ChainSpec::default_small() };
            let c = Chain::new(&spec).unwrap().constants_for::<f64>(Forces::Exact);
            assert!(c.wall && c.small_strain.is_none());
            let x = displacements(&c, 1e-2);
            for n in stage_lengths(c.grains()) {
                match exponent {
                    1.5 => both(&c, Hertz, &x[..n]),
                    2.5 => both(&c, HalfInteger(5), &x[..n]),
                    _ => both(&c, General(1.3), &x[..n]),
                }
            }
        }
    }

    /// The contract of [`Values`]: a pass reading its outputs in place ([`InPlace`])
    /// whose `then` spoils grain j's displacement and velocity there (NaN) gives the
    /// accelerations and power of a pass over slices bit for bit, so it never reads a
    /// grain after handing it over. Both damping
    /// laws, stages apart and at distance 0, whole chains and first grains.
    #[test]
    fn a_general_pass_reads_each_grain_before_handing_it_over() {
        use crate::model::forces::Hertz;
        fn spoiling<const A: usize>(c: &ChainConstants<f64>, psi: &[f64], v: &[f64]) -> (Vec<f64>, Power) {
            let (mut psi, mut v) = (psi.to_vec(), v.to_vec());
            let mut spoiled = vec![f64::NAN; psi.len()];
            let gen = c.general.as_ref().unwrap();
            let power = c.for_each_general_acceleration::<_, A, _, _, _, _, _, 0>(
                gen,
                (InPlace::<1>, InPlace::<2>),
                (&mut spoiled[..], &mut psi[..], &mut v[..]),
                0.5,
                &mut ForceScratch::default(),
                Hertz,
                |j, a, spoiled, psi, v| {
                    spoiled[j] = a;
                    psi[j] = f64::NAN;
                    v[j] = f64::NAN;
                },
            );
            (spoiled, power)
        }
        for law in [DampingLaw::Hertz, DampingLaw::Linear] {
            let damping = crate::model::Damping { coefficient: 3e-3, law, drag: 2e-3 };
            let spec = ChainSpec { grains: STAGED_TEST_GRAINS, damping, ..ChainSpec::default_small() };
            let c = Chain::new(&spec).unwrap().constants::<f64>();
            let gen = c.general.as_ref().unwrap();
            let psi = displacements(&c, 1e-3);
            let v: Vec<f64> = (0..c.grains()).map(|j| 0.1 * ((j * 5 % 13) as f64 - 6.0)).collect();
            for n in stage_lengths(c.grains()) {
                let (psi, v) = (&psi[..n], &v[..n]);
                let mut read = vec![f64::NAN; n];
                let mut scratch = ForceScratch::default();
                let p_read = c.for_each_general_acceleration::<_, AHEAD, _, _, _, _, _, 0>(
                    gen,
                    (psi, v),
                    (&mut read[..], (), ()),
                    0.5,
                    &mut scratch,
                    Hertz,
                    |j, a, read, _, _| read[j] = a,
                );
                let bits = |x: &[f64]| x.iter().map(|a| a.to_bits()).collect::<Vec<_>>();
                for (staged, (spoiled, p)) in [
                    (AHEAD, spoiling::<AHEAD>(&c, psi, v)),
                    (AHEAD_F64_FULL_WIDTH, spoiling::<AHEAD_F64_FULL_WIDTH>(&c, psi, v)),
                    (0, spoiling::<0>(&c, psi, v)),
                ] {
                    assert_eq!(bits(&spoiled), bits(&read), "{law:?}, {n} grains, staged {staged} apart");
                    assert_eq!(p.dissipated.to_bits(), p_read.dissipated.to_bits());
                }
            }
        }
    }

    /// A [`Stage`] reads what a pass would have stored, `base[k] + c * slope[k]`, bit for
    /// bit, and its first values are those of its arrays' first values.
    #[test]
    fn a_stage_reads_the_values_a_pass_would_have_stored() {
        let base: Vec<f64> = (0..7).map(|j| 0.1 * j as f64 - 0.25).collect();
        let slope: Vec<f64> = (0..7).map(|j| (j as f64).sqrt() * 1e-3).collect();
        let c = 0.5 * 1e-3;
        let stored: Vec<f64> = base.iter().zip(&slope).map(|(b, s)| b + c * s).collect();
        let stage = Stage { base: &base[..], slope: &slope[..], c };
        let first = stage.first(4);
        let none: Seen<'_, f64> = [&[]; 3];
        assert_eq!((stage.count(none), first.count(none)), (7, 4));
        for (k, x) in stored.iter().enumerate() {
            assert_eq!(stage.at(none, k).to_bits(), x.to_bits());
        }
        assert_eq!(first.at(none, 3).to_bits(), stored[3].to_bits());
        // Over an output read in place, the values the output holds.
        let seen: Seen<'_, f64> = [&[], &base, &[]];
        let in_place = Stage { base: InPlace::<1>, slope: &slope[..], c };
        assert_eq!(in_place.count(seen), 7);
        for (k, x) in stored.iter().enumerate() {
            assert_eq!(in_place.at(seen, k).to_bits(), x.to_bits());
        }
    }

    #[test]
    fn a_tallied_pass_adds_its_weight_times_the_power_a_written_pass_leaves() {
        use crate::model::forces::Hertz;
        use crate::model::general::{Drive, DriveKind, End, Signal};
        let drive = Drive {
            end: End::Top,
            kind: DriveKind::Displacement,
            signal: Signal::Gaussian { amplitude: 1e-3, center: 0.5, width: 0.2 },
        };
        let damping = crate::model::Damping { coefficient: 3e-3, law: DampingLaw::Hertz, drag: 2e-3 };
        let spec = ChainSpec {
            grains: STAGED_TEST_GRAINS,
            damping,
            drive: Some(drive),
            ..ChainSpec::default_small()
        };
        let c = Chain::new(&spec).unwrap().constants::<f64>();
        let gen = c.general.as_ref().unwrap();
        let psi = displacements(&c, 1e-3);
        let v: Vec<f64> = (0..c.grains()).map(|j| 0.1 * ((j * 5 % 13) as f64 - 6.0)).collect();
        let mut scratch = ForceScratch::default();
        let (mut written, mut tallied) = (vec![0.0; c.grains()], vec![0.0; c.grains()]);
        let power = c.for_each_general_acceleration::<_, AHEAD, _, _, _, _, _, 0>(
            gen,
            (&psi[..], &v[..]),
            (&mut written[..], (), ()),
            0.4,
            &mut scratch,
            Hertz,
            |j, a, written, _, _| written[j] = a,
        );
        assert!(power.dissipated > 0.0 && power.drive != 0.0, "{power:?}");
        for _ in 0..2 {
            let drive = c.general_pass_into::<_, AHEAD, _, _, _, _, _, 2>(
                gen,
                (&psi[..], &v[..]),
                (&mut tallied[..], (), ()),
                0.4,
                &mut scratch,
                Hertz,
                |j, a, tallied, _, _| tallied[j] = a,
            );
            assert_eq!(drive.to_bits(), power.drive.to_bits());
            assert_eq!(tallied, written);
        }
        // Twice two times each grain's power, exactly; a sum of them, four times the sum.
        assert!(scratch.tally.iter().zip(scratch.power.iter()).all(|(t, p)| *t == 4.0 * p));
        assert_eq!(scratch.take_tally().to_bits(), (4.0 * power.dissipated).to_bits());
        assert!(scratch.tally.iter().all(|&t| t == 0.0), "taking the tally clears it");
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
