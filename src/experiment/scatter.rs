//! Scattering experiments: an impulse meets a block of impurities at depth `d_imp`, and a
//! probe grain `n = d_imp - d` above it records the incident and the reflected pulse.
//!
//! Sizing ([`ScatterSetup::new`]): from the arrival estimates of [`super::arrival`],
//! - `t_inc`: the incident pulse reaches the probe; `t_hit`: it reaches the first
//!   impurity; `t_ref`: the reflected pulse is back at the probe (at the local sound speed);
//! - the end time is `t_ref + 0.6 (t_ref - t_inc) + 2`: the reflected pulse spreads as the
//!   incident one did between probe and impurities, plus two time units for its first
//!   two peaks;
//! - the chain length N is the smallest multiple of 50 (at least `d_imp + 50`) whose
//!   bottom-wall echo reaches the probe after `1.2 t_end` even at the fastest
//!   (solitary-wave) speed, so the wall never enters the measured window.
//!
//! Separation of incident and reflected pulses at the probe:
//! - `raw`, the paper's: split the probe series of the chain with impurities at
//!   `t_split = t_ref - 0.15 (t_ref - t_inc)`; incident peaks before, reflected after. Where
//!   the probe is not quiet around `t_split` (the incident tail still above the noise
//!   threshold), the windows overlap and the row is flagged `overlap`;
//! - `twin` (default): the same chain without impurities runs beside it; its probe series
//!   is the incident signal, and the difference of the two series is the scattered wave.
//!   In the linear regime this removes the incident tail exactly (superposition). In the
//!   nonlinear regime the difference also holds the change the impurities make to the
//!   incident pulse's own tail where both pulses overlap; it is still exactly zero until
//!   any signal from the impurities can arrive, so it never mistakes incident tail for
//!   reflection.
//!
//! Peaks: first and second extrema in time, alternating in sign, above a noise threshold
//! of `noise` (default 5%) of the largest magnitude in the window considered.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::experiment::arrival::{carries_linear_waves, Arrivals};
use crate::experiment::peaks::{extrema, Peak};
use crate::model::{ChainSpec, Impurities};
use crate::real::max_abs;

/// How incident and reflected pulses are told apart.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Separation {
    Twin,
    Raw,
}

impl Separation {
    pub fn name(self) -> &'static str {
        match self {
            Separation::Twin => "twin",
            Separation::Raw => "raw",
        }
    }
}

/// One parameter set of a sweep. Serialised under the paper's symbols (as in
/// scatter.csv), which also key the durable folders' point hashes.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScatterPoint {
    /// Grain number of the impurity block's centre (d_imp).
    #[serde(rename = "d_imp")]
    pub impurity_depth: usize,
    /// Probe distance d above the impurity centre; the probe grain is `d_imp - d`.
    #[serde(rename = "d")]
    pub probe_distance: usize,
    /// Initial velocity v_i of the kicked grain.
    #[serde(rename = "v_i")]
    pub impulse: f64,
    /// Mass of each impurity grain (m_imp).
    #[serde(rename = "m_imp")]
    pub impurity_mass: f64,
    /// Number of impurity grains (n_imp).
    #[serde(rename = "n_imp")]
    pub impurity_count: usize,
    pub exponent: f64,
}

impl ScatterPoint {
    /// The point's impurity block.
    pub fn impurities(&self) -> Impurities {
        Impurities { count: self.impurity_count, mass: self.impurity_mass, depth: self.impurity_depth }
    }
}

/// A parameter set made into a run: the chain, its probe, its end time and windows.
#[derive(Clone, Debug, Serialize)]
pub struct ScatterSetup {
    pub point: ScatterPoint,
    pub spec: ChainSpec,
    pub probe: usize,
    pub t_end: f64,
    pub t_inc: f64,
    pub t_hit: f64,
    pub t_ref: f64,
    pub t_split: f64,
}

/// What a scattering run measured: one row of scatter.csv, whose published column
/// names (the paper's symbols) its fields carry.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct ScatterRow {
    pub d_imp: usize,
    pub d: usize,
    pub v_i: f64,
    pub m_imp: f64,
    pub n_imp: usize,
    pub exponent: f64,
    pub grains: usize,
    pub t_end: f64,
    pub method: String,
    pub inc1: Option<f64>,
    pub inc1_t: Option<f64>,
    pub inc2: Option<f64>,
    pub inc2_t: Option<f64>,
    pub ref1: Option<f64>,
    pub ref1_t: Option<f64>,
    pub ref2: Option<f64>,
    pub ref2_t: Option<f64>,
    pub r11: Option<f64>,
    pub r22: Option<f64>,
    pub r21: Option<f64>,
    pub flags: String,
    pub probe: usize,
    pub t_ref_estimate: f64,
    pub t_split: f64,
}

/// The probe's grain and the block's first grain for `point`: the probe must lie between
/// grain 1 and the block, which must leave a grain above it.
fn probe_and_first_impurity(point: &ScatterPoint) -> Result<(usize, usize)> {
    let (first_impurity, _) = point.impurities().span();
    // The block's grains above its centre.
    let half = point.impurity_depth as i64 - first_impurity;
    if first_impurity < 2 {
        return Err(Error::invalid(
            "impurity-depth",
            format!(
                "a block of {} around grain {} starts at grain {first_impurity}, leaving no grain above it for \
                 the probe; choose a depth of at least {}",
                point.impurity_count,
                point.impurity_depth,
                half + 2
            ),
        ));
    }
    let probe = point.impurity_depth as i64 - point.probe_distance as i64;
    if probe < 1 || probe >= first_impurity {
        return Err(Error::invalid(
            "probe-distance",
            format!(
                "d = {} puts the probe at grain {probe}, which must lie between grain 1 and the first impurity \
                 (grain {first_impurity}); choose {} <= d <= {}",
                point.probe_distance,
                half + 1,
                point.impurity_depth - 1,
            ),
        ));
    }
    Ok((probe as usize, first_impurity as usize))
}

/// The shortest chain, in steps of 50 grains past the block, whose bottom's echo reaches
/// the probe after 1.2 `t_end`: the run then ends before the bottom is heard.
fn echo_free_length(
    arrivals: &mut Arrivals,
    spec0: &ChainSpec,
    point: &ScatterPoint,
    probe: usize,
    t_end: f64,
) -> usize {
    let mut n = (point.impurity_depth + 50).div_ceil(50) * 50;
    loop {
        if n > arrivals.max_depth() {
            *arrivals = Arrivals::new(spec0, 2 * n);
        }
        let echo = arrivals.incident(n) + arrivals.linear(n) - arrivals.linear(probe);
        if echo > 1.2 * t_end {
            return n;
        }
        n += 50;
    }
}

impl ScatterSetup {
    /// Sizes the run for `point` on a chain otherwise like `base`; `grains` and `t_end`
    /// override the physics-based choices.
    pub fn new(
        point: ScatterPoint,
        base: &ChainSpec,
        grains: Option<usize>,
        t_end: Option<f64>,
    ) -> Result<ScatterSetup> {
        let (probe, first) = probe_and_first_impurity(&point)?;
        if !carries_linear_waves(base) {
            return Err(Error::invalid(
                "precompression",
                "a horizontal chain (gravity 0) with no precompression carries no linear waves, so the \
                 reflected pulse has no arrival to time the windows by; give --precompression F0 > 0",
            ));
        }
        let spec0 = ChainSpec { exponent: point.exponent, impulse: point.impulse, ..base.clone() };
        let mut arrivals = Arrivals::new(&spec0, 4 * point.impurity_depth + 2000);
        let t_inc = arrivals.incident(probe);
        let t_hit = arrivals.incident(first);
        let t_ref = arrivals.reflected(first, probe);
        let t_end = t_end.unwrap_or(t_ref + 0.6 * (t_ref - t_inc) + 2.0);
        let grains = grains.unwrap_or_else(|| echo_free_length(&mut arrivals, &spec0, &point, probe, t_end));
        let spec = ChainSpec { grains, impurities: point.impurities(), ..spec0 };
        spec.validate()?;
        Ok(ScatterSetup {
            point,
            spec,
            probe,
            t_end,
            t_inc,
            t_hit,
            t_ref,
            t_split: t_ref - 0.15 * (t_ref - t_inc),
        })
    }

    /// The impurity-free twin of the chain.
    pub fn twin(&self) -> ChainSpec {
        self.spec.without_impurities()
    }
}

/// First and second extrema of `v` over `range` above `noise` of its largest magnitude there.
pub fn first_two_peaks(
    times: &[f64],
    v: &[f64],
    range: std::ops::Range<usize>,
    noise: f64,
) -> (Option<Peak>, Option<Peak>) {
    let scale = max_abs(&v[range.clone()]);
    if scale == 0.0 {
        return (None, None);
    }
    let mut p = extrema(times, v, range, noise * scale).into_iter();
    (p.next(), p.next())
}

/// Incident and reflected peaks of a probe series, and flags.
pub struct Separated {
    pub inc: (Option<Peak>, Option<Peak>),
    pub reflected: (Option<Peak>, Option<Peak>),
    pub flags: Vec<&'static str>,
}

/// Twin separation: incident from the impurity-free twin, reflection from the difference.
pub fn separate_twin(times: &[f64], with_impurities: &[f64], twin: &[f64], noise: f64) -> Separated {
    let n = times.len().min(with_impurities.len()).min(twin.len());
    let diff: Vec<f64> = (0..n).map(|i| with_impurities[i] - twin[i]).collect();
    Separated {
        inc: first_two_peaks(times, twin, 0..n, noise),
        reflected: first_two_peaks(times, &diff, 0..n, noise),
        flags: Vec::new(),
    }
}

/// The paper's raw separation at `t_split`, flagging overlapping windows.
pub fn separate_raw(times: &[f64], v: &[f64], t_split: f64, quiet_width: f64, noise: f64) -> Separated {
    let n = times.len().min(v.len());
    let split = times[..n].partition_point(|&t| t < t_split);
    let inc = first_two_peaks(times, v, 0..split, noise);
    let reflected = first_two_peaks(times, v, split..n, noise);
    let mut flags = Vec::new();
    let lo = times[..n].partition_point(|&t| t < t_split - quiet_width);
    let hi = times[..n].partition_point(|&t| t <= t_split + quiet_width);
    let inc_scale = inc.0.map(|p| p.value.abs()).unwrap_or(0.0);
    if lo < hi && max_abs(&v[lo..hi]) > noise * inc_scale {
        flags.push("overlap");
    }
    Separated { inc, reflected, flags }
}

impl ScatterRow {
    pub fn new(setup: &ScatterSetup, method: Separation, s: Separated) -> ScatterRow {
        let mut flags = s.flags;
        let ratio = |a: Option<Peak>, b: Option<Peak>| match (a, b) {
            (Some(a), Some(b)) if b.value != 0.0 => Some((a.value / b.value).abs()),
            _ => None,
        };
        for (peak, name) in [
            (s.inc.0, "no-inc1"),
            (s.inc.1, "no-inc2"),
            (s.reflected.0, "no-ref1"),
            (s.reflected.1, "no-ref2"),
        ] {
            if peak.is_none() {
                flags.push(name);
            }
        }
        let p = &setup.point;
        ScatterRow {
            d_imp: p.impurity_depth,
            d: p.probe_distance,
            v_i: p.impulse,
            m_imp: p.impurity_mass,
            n_imp: p.impurity_count,
            exponent: p.exponent,
            grains: setup.spec.grains,
            t_end: setup.t_end,
            method: method.name().to_string(),
            inc1: s.inc.0.map(|p| p.value),
            inc1_t: s.inc.0.map(|p| p.time),
            inc2: s.inc.1.map(|p| p.value),
            inc2_t: s.inc.1.map(|p| p.time),
            ref1: s.reflected.0.map(|p| p.value),
            ref1_t: s.reflected.0.map(|p| p.time),
            ref2: s.reflected.1.map(|p| p.value),
            ref2_t: s.reflected.1.map(|p| p.time),
            r11: ratio(s.reflected.0, s.inc.0),
            r22: ratio(s.reflected.1, s.inc.1),
            r21: ratio(s.reflected.1, s.inc.0),
            flags: flags.join(";"),
            probe: setup.probe,
            t_ref_estimate: setup.t_ref,
            t_split: setup.t_split,
        }
    }
}
