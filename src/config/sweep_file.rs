//! Sweep files (`gchain scatter --config`): sections `[sweep]`, `[chain]`, `[measure]`,
//! `[integrator]` and `[run]`, applied on top of a [`Sweep`].

use std::path::Path;

use serde::Deserialize;
use toml::Spanned;

use crate::config::general::GeneralSection;
use crate::config::{parse, Axis, RunSection, Source};
use crate::error::{Error, Result};
use crate::experiment::scatter::Separation;
use crate::experiment::sweep::{Sweep, AXES};
use crate::integrate::Method;

#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSection {
    pub impurity_depth: Option<Spanned<Axis>>,
    pub probe_distance: Option<Spanned<Axis>>,
    pub impulse: Option<Spanned<Axis>>,
    pub impurity_mass: Option<Spanned<Axis>>,
    pub impurity_count: Option<Spanned<Axis>>,
    pub exponent: Option<Spanned<Axis>>,
    pub zip: Option<Spanned<Vec<Vec<String>>>>,
}

#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChainSection {
    pub eta: Option<Spanned<f64>>,
    pub gravity: Option<Spanned<f64>>,
    pub grain_mass: Option<Spanned<f64>>,
    pub grains: Option<Spanned<i64>>,
    pub t_end: Option<Spanned<f64>>,
}

#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasureSection {
    pub separation: Option<Spanned<String>>,
    pub noise: Option<Spanned<f64>>,
    pub sample_dt: Option<Spanned<f64>>,
}

#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntegratorSection {
    pub method: Option<Spanned<String>>,
    pub dt: Option<Spanned<f64>>,
    pub precision: Option<Spanned<String>>,
    pub forces: Option<Spanned<String>>,
}

/// A sweep file as written.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    #[serde(default)]
    pub sweep: SweepSection,
    #[serde(default)]
    pub chain: ChainSection,
    #[serde(default)]
    pub measure: MeasureSection,
    #[serde(default)]
    pub integrator: IntegratorSection,
    #[serde(default)]
    pub run: RunSection,
    #[serde(default)]
    pub general: GeneralSection,
}
/// Reads `path`, parses it and applies it on top of `base`.
pub fn load(path: &Path, base: Sweep) -> Result<(Sweep, RunSection)> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let file = parse(path, &text)?;
    apply(&file, path, &text, base)
}

/// Applies a parsed file on top of `base`; impossible values name key, file and line.
pub fn apply(file: &SweepFile, path: &Path, text: &str, sweep: Sweep) -> Result<(Sweep, RunSection)> {
    let src = Source { path, text };
    let sweep = apply_sweep_axes(&src, &file.sweep, sweep)?;
    let sweep = apply_sweep_chain(&src, &file.chain, sweep)?;
    let sweep = apply_sweep_general(&src, &file.general, path, sweep)?;
    let sweep = apply_measure(&src, &file.measure, sweep)?;
    let sweep = apply_sweep_integrator(&src, &file.integrator, sweep)?;
    Ok((sweep, file.run.clone()))
}

/// `[sweep]`: the axes of the scattering sweep and how they are zipped.
fn apply_sweep_axes(src: &Source, s: &SweepSection, mut sweep: Sweep) -> Result<Sweep> {
    let axis = |key: &str, a: &Option<Spanned<Axis>>| src.axis(key, a);
    let whole =
        |key: &str, (v, span): (Vec<f64>, std::ops::Range<usize>), min: usize| -> Result<Vec<usize>> {
            v.iter()
                .map(|&x| {
                    if x.fract() == 0.0 && x >= min as f64 && x <= u32::MAX as f64 {
                        Ok(x as usize)
                    } else {
                        src.err(key, span.clone(), format!("{x} is not a whole number >= {min}"))
                    }
                })
                .collect()
        };
    if let Some(v) = axis("impurity_depth", &s.impurity_depth)? {
        sweep.impurity_depth = whole("impurity_depth", v, 1)?;
    }
    if let Some(v) = axis("probe_distance", &s.probe_distance)? {
        sweep.probe_distance = whole("probe_distance", v, 1)?;
    }
    if let Some(v) = axis("impurity_count", &s.impurity_count)? {
        sweep.impurity_count = whole("impurity_count", v, 1)?;
    }
    if let Some((v, _)) = axis("impulse", &s.impulse)? {
        sweep.impulse = v;
    }
    if let Some((v, span)) = axis("impurity_mass", &s.impurity_mass)? {
        if let Some(bad) = v.iter().find(|&&m| m <= 0.0) {
            return src.err("impurity_mass", span, format!("{bad}: masses must be > 0"));
        }
        sweep.impurity_mass = v;
    }
    if let Some((v, span)) = axis("exponent", &s.exponent)? {
        if let Some(bad) = v.iter().find(|&&p| p < 1.0) {
            return src.err("exponent", span, format!("{bad}: the contact exponent must be >= 1"));
        }
        sweep.exponent = v;
    }
    if let Some(z) = &s.zip {
        for group in z.get_ref() {
            for name in group {
                if !AXES.contains(&name.as_str()) {
                    return src.err("zip", z.span(), format!("{name:?} is not an axis; axes are {AXES:?}"));
                }
            }
        }
        sweep.zip = z.get_ref().clone();
        // The product's error, said at the zip's line under the name it gives.
        match sweep.combinations() {
            Err(Error::InvalidParameter { name, message }) => return src.err(&name, z.span(), message),
            Err(e) => return Err(e),
            Ok(_) => {}
        }
    }
    Ok(sweep)
}

/// `[chain]`: the column every point shares.
fn apply_sweep_chain(src: &Source, c: &ChainSection, mut sweep: Sweep) -> Result<Sweep> {
    let positive = |key: &str, v: &Option<Spanned<f64>>, zero_ok: bool| src.positive(key, v, zero_ok);
    if let Some(x) = positive("eta", &c.eta, false)? {
        sweep.base.eta = x;
    }
    if let Some(x) = positive("gravity", &c.gravity, true)? {
        sweep.base.gravity = x;
    }
    if let Some(x) = positive("grain_mass", &c.grain_mass, false)? {
        sweep.base.grain_mass = x;
    }
    if let Some(n) = &c.grains {
        if *n.get_ref() < 2 {
            return src.err("grains", n.span(), format!("{} grains: a chain needs at least 2", n.get_ref()));
        }
        sweep.grains = Some(*n.get_ref() as usize);
    }
    if let Some(x) = positive("t_end", &c.t_end, false)? {
        sweep.t_end = Some(x);
    }
    Ok(sweep)
}

/// `[general]`: one value of each of its numbers (a sweep's axes are its own) and one
/// profile, on every point's chain.
fn apply_sweep_general(src: &Source, s: &GeneralSection, path: &Path, mut sweep: Sweep) -> Result<Sweep> {
    let g = s.read(src, path.parent().unwrap_or(Path::new(".")))?;
    for (key, x) in g.single_values(src)? {
        let b = &mut sweep.base;
        match key {
            "taper" => b.profile.taper = x,
            "decoration" => b.profile.decoration = x,
            "disorder" => b.profile.disorder.spread = x,
            "disorder_seed" => b.profile.disorder.seed = x as u64,
            "precompression" => b.precompression = x,
            "damping" => b.damping.coefficient = x,
            "drag" => b.damping.drag = x,
            other => unreachable!("{other} is one of GeneralSection's axes"),
        }
    }
    if let Some(p) = &g.profile {
        match &p[..] {
            [one] => sweep.base.profile.listed = Some(one.clone()),
            _ => {
                return Err(Error::invalid(
                    "profile",
                    format!("{}: a sweep file takes one profile", path.display()),
                ))
            }
        }
    }
    g.apply_base(&mut sweep.base);
    Ok(sweep)
}

/// `[measure]`: how the scattered waves are separated and sampled.
fn apply_measure(src: &Source, m: &MeasureSection, mut sweep: Sweep) -> Result<Sweep> {
    let positive = |key: &str, v: &Option<Spanned<f64>>| src.positive(key, v, false);
    if let Some(sep) = &m.separation {
        sweep.separation = match sep.get_ref().as_str() {
            "twin" => Separation::Twin,
            "raw" => Separation::Raw,
            other => return src.err("separation", sep.span(), format!("{other:?}: use \"twin\" or \"raw\"")),
        };
    }
    if let (Some(x), Some(noise)) = (positive("noise", &m.noise)?, &m.noise) {
        if x >= 1.0 {
            return src.err("noise", noise.span(), format!("{x} must be below 1"));
        }
        sweep.noise = x;
    }
    if let Some(x) = positive("sample_dt", &m.sample_dt)? {
        sweep.sample_dt = x;
    }
    Ok(sweep)
}

/// `[integrator]`: the scheme, step, precision and forces of every point.
fn apply_sweep_integrator(src: &Source, i: &IntegratorSection, mut sweep: Sweep) -> Result<Sweep> {
    if let Some(method) = &i.method {
        sweep.integration.method = match method.get_ref().as_str() {
            "verlet" => Method::Verlet,
            "rk4" => Method::Rk4,
            other => {
                return src.err(
                    "method",
                    method.span(),
                    format!("{other:?}: sweeps use \"verlet\" or \"rk4\""),
                )
            }
        };
    }
    if let Some(x) = src.positive("dt", &i.dt, false)? {
        sweep.integration.dt = x;
    }
    if let Some(p) = &i.precision {
        sweep.integration.precision = src.precision(p)?;
    }
    if let Some(f) = &i.forces {
        sweep.integration.forces = src.forces(f)?;
    }
    Ok(sweep)
}
