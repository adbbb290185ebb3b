//! When a pulse reaches a grain, from the physics, to size scattering runs.
//!
//! Weak pulses travel at the local long-wavelength sound speed of the precompressed chain,
//! `c(h) = sqrt(k_h / m)` grains per time unit with contact stiffness
//! `k_h = p eta delta_h^(p-1)` and static overlap `delta_h = (L_h / eta)^(1/p)` under the
//! load `L_h = F0 + m g h` (the precompression and the weight of the grains above): with
//! gravity alone and Hertz `c = 21.8 h^(1/6)` in program units, Hong's
//! `h^((1/2)(1-1/p))`; a precompression F0 dominates down to `h = F0 / (m g)`, and a
//! horizontal chain (g = 0) has the one speed of its F0. A chain with a radius or mass
//! profile (taper, decoration, disorder) takes each step's speed from its impurity-free
//! twin's own static stiffness and the mean mass of the step's two grains,
//! `c = sqrt(k_h / m_h)`, which follows a taper slowly varying on the wavelength's scale
//! and is the long-wavelength speed of an alternating chain; a profile file's chain
//! likewise, down to its last grain.
//!
//! Strong pulses are quasisolitary and move at least at Nesterenko's
//! `V_s = (2/sqrt5)^(4/5) (eta/m)^(2/5) v_m^(1/5)` (= 28.99 v_m^(1/5)), with
//! `v_m = 0.68 v_i`. A pulse's front is taken to move at `max(c(h), V_s)`, the
//! earliest it can arrive; a weak reflected pulse returns at `c(h)`.
//!
//! The estimates are checked against simulated arrivals in the tests (leading-peak times
//! within a few per cent for weak pulses).

use crate::model::{Chain, ChainSpec, Impurities};

/// Travel times along a chain like a spec (its load and profile, not its impurities),
/// kicked at its `impulse`.
#[derive(Clone, Debug)]
pub struct Arrivals {
    /// `linear[h]`: time for a weak pulse to reach grain h (h = 0 is the kick).
    linear: Vec<f64>,
    /// `fastest[h]`: the same at `max(c, V_s)`.
    fastest: Vec<f64>,
}

/// Whether weak pulses travel along a chain like `spec` at all: one with neither gravity
/// nor precompression is unloaded, its sound speed zero, so no weak pulse or reflection
/// ever arrives and no window or length can be sized from the estimates.
pub fn carries_linear_waves(spec: &ChainSpec) -> bool {
    spec.gravity > 0.0 || spec.precompression > 0.0
}

/// Local sound speed at depth `h` grains [grains per time unit].
pub fn sound_speed(spec: &ChainSpec, h: f64) -> f64 {
    let (p, eta, m, g) = (spec.exponent, spec.eta, spec.grain_mass, spec.gravity);
    let delta = ((spec.precompression + g * m * h) / eta).powf(1.0 / p);
    (p * eta * delta.powf(p - 1.0) / m).sqrt()
}

/// Nesterenko's solitary-wave speed for a top kick `v0` [grains per time unit].
pub fn solitary_speed(spec: &ChainSpec, v0: f64) -> f64 {
    let p = spec.exponent;
    // For p = 3/2 the prefactor is (2/sqrt 5)^(4/5); for other p the scaling
    // v^((p-1)/(p+1)) (eta/m)^(1/(p+1)) keeps the dimensions, with the Hertz prefactor.
    let v_m = 0.68 * v0.abs();
    (2.0 / 5f64.sqrt()).powf(0.8)
        * (spec.eta / spec.grain_mass).powf(1.0 / (p + 1.0))
        * v_m.powf((p - 1.0) / (p + 1.0))
}

/// The weak-pulse speed of each step from grain h - 1 to grain h, h = 1 ..= `max_depth`
/// (grain 0 is the top one). A profile file fixes its twin's length: steps deeper than
/// it, which no such chain has, are estimated as ordinary grains, as is a profiled twin
/// the model refuses (a taper shrinking a radius to nothing before `max_depth`).
fn step_speeds(spec: &ChainSpec, max_depth: usize) -> Vec<f64> {
    // Midpoint rule on dt/dh = 1/c(h); c(h) ~ h^(1/6) is integrable at 0.
    let ordinary = |h: usize| sound_speed(spec, h as f64 - 0.5);
    if spec.profile.is_uniform() {
        return (1..=max_depth).map(ordinary).collect();
    }
    let grains = spec.profile.listed.as_ref().map_or(max_depth + 1, |l| l.radius.len());
    let twin = ChainSpec {
        grains,
        impurities: Impurities::NONE,
        blocks: Vec::new(),
        kicks: Vec::new(),
        drive: None,
        ..spec.clone()
    };
    let Ok(chain) = Chain::new(&twin) else {
        return (1..=max_depth).map(ordinary).collect();
    };
    let k: Vec<f64> = chain.static_stiffness().collect();
    let m = &chain.mass;
    (1..=max_depth)
        .map(|h| if h < grains { (2.0 * k[h - 1] / (m[h - 1] + m[h])).sqrt() } else { ordinary(h) })
        .collect()
}

impl Arrivals {
    /// Travel times to every grain up to `max_depth` of a chain like `spec`.
    pub fn new(spec: &ChainSpec, max_depth: usize) -> Arrivals {
        let vs = solitary_speed(spec, spec.impulse);
        let mut linear = vec![0.0; max_depth + 1];
        let mut fastest = vec![0.0; max_depth + 1];
        for (h, c) in (1..=max_depth).zip(step_speeds(spec, max_depth)) {
            let c = c.max(1e-9);
            linear[h] = linear[h - 1] + 1.0 / c;
            fastest[h] = fastest[h - 1] + 1.0 / c.max(vs);
        }
        Arrivals { linear, fastest }
    }

    pub fn max_depth(&self) -> usize {
        self.linear.len() - 1
    }

    /// Earliest arrival of the kicked pulse at grain `h`.
    pub fn incident(&self, h: usize) -> f64 {
        self.fastest[h.min(self.max_depth())]
    }

    /// Arrival of a weak pulse at grain `h`.
    pub fn linear(&self, h: usize) -> f64 {
        self.linear[h.min(self.max_depth())]
    }

    /// Earliest time a pulse reflected at grain `at` reaches grain `h < at`.
    pub fn reflected(&self, at: usize, h: usize) -> f64 {
        self.incident(at) + self.linear(at) - self.linear(h)
    }
}
