//! Run files (`gchain run --config`): sections `[sweep]` (the ensemble's axes, with
//! `zip`), `[chain]`, `[integrator]`, `[observe]` and `[run]`, applied on top of an
//! [`EnsembleSpec`] and a [`RunPlan`]. A run's own record (`run.toml`) is read as a run
//! file too.

use std::path::Path;

use serde::Deserialize;
use toml::Spanned;

use crate::config::general::GeneralSection;
use crate::config::{parse, Axis, RunSection, Source};
use crate::ensemble::{EnsembleSpec, ResolvedRun};
use crate::error::{Error, Result};
use crate::integrate::Method;
use crate::model::Bottom;
use crate::simulate::RunPlan;

#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSweepSection {
    pub grains: Option<Spanned<Axis>>,
    pub exponent: Option<Spanned<Axis>>,
    pub eta: Option<Spanned<Axis>>,
    pub gravity: Option<Spanned<Axis>>,
    pub impurity_count: Option<Spanned<Axis>>,
    pub impurity_mass: Option<Spanned<Axis>>,
    pub impurity_depth: Option<Spanned<Axis>>,
    pub impulse: Option<Spanned<Axis>>,
    pub zip: Option<Spanned<Vec<Vec<String>>>>,
}

#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunChainSection {
    pub grain_mass: Option<Spanned<f64>>,
    pub diameter: Option<Spanned<f64>>,
    pub impulse_grain: Option<Spanned<i64>>,
    pub bottom: Option<Spanned<String>>,
}

#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunIntegratorSection {
    pub method: Option<Spanned<String>>,
    pub dt: Option<Spanned<f64>>,
    pub rtol: Option<Spanned<f64>>,
    pub atol: Option<Spanned<f64>>,
    pub t_end: Option<Spanned<f64>>,
    pub precision: Option<Spanned<String>>,
    pub forces: Option<Spanned<String>>,
    pub allow_unstable: Option<bool>,
}

#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObserveSection {
    pub probe: Option<Spanned<Axis>>,
    pub sample_dt: Option<Spanned<f64>>,
    pub energy_dt: Option<Spanned<f64>>,
    /// `false`: no energy series, as `--no-energy`.
    pub energy: Option<Spanned<bool>>,
    pub snapshot_at: Option<Spanned<Axis>>,
}

/// A run file: an ensemble (`[sweep]` axes as for `gchain run`'s list flags, with `zip`),
/// its chains, integrator, observations and where to run.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunFile {
    #[serde(default)]
    pub sweep: RunSweepSection,
    #[serde(default)]
    pub chain: RunChainSection,
    #[serde(default)]
    pub integrator: RunIntegratorSection,
    #[serde(default)]
    pub observe: ObserveSection,
    #[serde(default)]
    pub general: GeneralSection,
    #[serde(default)]
    pub run: RunSection,
}

/// Reads a run file and applies it on top of `ensemble` and `plan`.
pub fn load_run(
    path: &Path,
    ensemble: EnsembleSpec,
    plan: RunPlan,
) -> Result<(EnsembleSpec, RunPlan, RunSection)> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    if is_run_record(&text) {
        return record_as_run_file(path, &text);
    }
    let file: RunFile = parse(path, &text)?;
    let src = Source { path, text: &text };
    let ensemble = apply_run_axes(&src, &file.sweep, ensemble)?;
    let ensemble = apply_run_chain(&src, &file.chain, ensemble)?;
    let ensemble = apply_run_general(&src, &file.general, path, ensemble)?;
    let plan = apply_run_integrator(&src, &file.integrator, plan)?;
    let plan = apply_run_observe(&src, &file.observe, plan)?;
    if let Err(e) = plan.validate() {
        return Err(Error::invalid("config", format!("{}: {e}", path.display())));
    }
    Ok((ensemble, plan, file.run))
}

/// Whether `text` is a run's own record (`run.toml`: `[ensemble]` and `[plan]`, the
/// resolved axes and plan) rather than a run file, so that a recorded run can be run
/// again, or varied by flags, from the file it left.
fn is_run_record(text: &str) -> bool {
    text.parse::<toml::Table>().is_ok_and(|t| t.contains_key("ensemble") && t.contains_key("plan"))
}

/// A run's record as a run file: its ensemble and plan exactly; where to run and the
/// output folder are not part of the record, so they come from the flags.
fn record_as_run_file(path: &Path, text: &str) -> Result<(EnsembleSpec, RunPlan, RunSection)> {
    let record: ResolvedRun = parse(path, text)?;
    if let Err(e) = record.plan.validate() {
        return Err(Error::invalid("config", format!("{}: {e}", path.display())));
    }
    Ok((record.ensemble, record.plan, RunSection::default()))
}

fn whole(x: f64) -> bool {
    x.fract() == 0.0 && x >= 0.0 && x <= u32::MAX as f64
}

impl Source<'_> {
    /// The values of an axis, each of which must pass `ok` (else the message says `need`).
    fn checked(
        &self,
        key: &str,
        v: &Option<Spanned<Axis>>,
        ok: &dyn Fn(f64) -> bool,
        need: &str,
    ) -> Result<Option<Vec<f64>>> {
        match self.axis(key, v)? {
            None => Ok(None),
            Some((vals, span)) => match vals.iter().find(|&&x| !ok(x)) {
                Some(bad) => self.err(key, span, format!("{bad}: {need}")),
                None => Ok(Some(vals)),
            },
        }
    }
}

fn apply_run_axes(src: &Source, s: &RunSweepSection, mut ensemble: EnsembleSpec) -> Result<EnsembleSpec> {
    let whole_list = |v: Vec<f64>| v.iter().map(|&x| x as usize).collect::<Vec<usize>>();
    if let Some(v) =
        src.checked("grains", &s.grains, &|x| whole(x) && x >= 2.0, "must be a whole number >= 2")?
    {
        ensemble.grains = whole_list(v);
    }
    if let Some(v) =
        src.checked("exponent", &s.exponent, &|x| x >= 1.0, "the contact exponent must be >= 1")?
    {
        ensemble.exponent = v;
    }
    if let Some(v) = src.checked("eta", &s.eta, &|x| x > 0.0, "must be > 0")? {
        ensemble.eta = v;
    }
    if let Some(v) = src.checked("gravity", &s.gravity, &|x| x >= 0.0, "must be >= 0")? {
        ensemble.gravity = v;
    }
    if let Some(v) =
        src.checked("impurity_count", &s.impurity_count, &whole, "must be a whole number >= 0")?
    {
        ensemble.impurity_count = whole_list(v);
    }
    if let Some(v) = src.checked("impurity_mass", &s.impurity_mass, &|x| x > 0.0, "masses must be > 0")? {
        ensemble.impurity_mass = v;
    }
    let grain = |x: f64| whole(x) && x >= 1.0;
    if let Some(v) =
        src.checked("impurity_depth", &s.impurity_depth, &grain, "must be a grain number >= 1")?
    {
        ensemble.impurity_depth = whole_list(v);
    }
    if let Some(v) = src.checked("impulse", &s.impulse, &|_| true, "")? {
        ensemble.impulse = v;
    }
    if let Some(z) = &s.zip {
        ensemble.zip = z.get_ref().clone();
        if let Err(e) = ensemble.chains() {
            return src.err("zip", z.span(), e);
        }
    }
    Ok(ensemble)
}

fn apply_run_chain(src: &Source, c: &RunChainSection, mut ensemble: EnsembleSpec) -> Result<EnsembleSpec> {
    if let Some(x) = src.positive("grain_mass", &c.grain_mass, false)? {
        ensemble.base.grain_mass = x;
    }
    if let Some(x) = src.positive("diameter", &c.diameter, false)? {
        ensemble.base.diameter = x;
    }
    if let Some(g) = &c.impulse_grain {
        if *g.get_ref() < 1 {
            return src.err("impulse_grain", g.span(), "grains are numbered from 1");
        }
        ensemble.base.impulse_grain = *g.get_ref() as usize;
    }
    if let Some(b) = &c.bottom {
        ensemble.base.bottom = match b.get_ref().as_str() {
            "wall" => Bottom::Wall,
            "free" => Bottom::Free,
            other => return src.err("bottom", b.span(), format!("{other:?}: use \"wall\" or \"free\"")),
        };
    }
    Ok(ensemble)
}

/// `[general]`: its numbers are axes of the ensemble, the rest goes to every chain.
fn apply_run_general(
    src: &Source,
    s: &GeneralSection,
    path: &Path,
    mut e: EnsembleSpec,
) -> Result<EnsembleSpec> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let g = s.read(src, dir)?;
    for (key, values, _) in &g.axes {
        match *key {
            "taper" => e.taper = values.clone(),
            "decoration" => e.decoration = values.clone(),
            "disorder" => e.disorder = values.clone(),
            "disorder_seed" => e.disorder_seed = values.iter().map(|&x| x as u64).collect(),
            "precompression" => e.precompression = values.clone(),
            "damping" => e.damping = values.clone(),
            "drag" => e.drag = values.clone(),
            other => unreachable!("{other} is one of GeneralSection's axes"),
        }
    }
    if let Some(p) = &g.profile {
        e.profile = p.clone();
    }
    g.apply_base(&mut e.base);
    Ok(e)
}

fn apply_run_integrator(src: &Source, i: &RunIntegratorSection, mut plan: RunPlan) -> Result<RunPlan> {
    let positive = |key: &str, v: &Option<Spanned<f64>>| src.positive(key, v, false);
    if let Some(m) = &i.method {
        plan.integration.method = match m.get_ref().as_str() {
            "verlet" => Method::Verlet,
            "rk4" => Method::Rk4,
            "bs" => Method::Bs,
            other => {
                return src.err("method", m.span(), format!("{other:?}: use \"verlet\", \"rk4\" or \"bs\""))
            }
        };
    }
    if let Some(x) = positive("dt", &i.dt)? {
        plan.integration.dt = x;
    }
    if let Some(x) = positive("rtol", &i.rtol)? {
        plan.integration.rtol = x;
    }
    if let Some(x) = positive("atol", &i.atol)? {
        plan.integration.atol = Some(x);
    }
    if let Some(x) = positive("t_end", &i.t_end)? {
        plan.integration.t_end = x;
    }
    if let Some(p) = &i.precision {
        plan.integration.precision = src.precision(p)?;
    }
    if let Some(f) = &i.forces {
        plan.integration.forces = src.forces(f)?;
    }
    if let Some(a) = i.allow_unstable {
        plan.integration.allow_unstable = a;
    }
    Ok(plan)
}

fn apply_run_observe(src: &Source, o: &ObserveSection, mut plan: RunPlan) -> Result<RunPlan> {
    let grain = |x: f64| whole(x) && x >= 1.0;
    if let Some(v) = src.checked("probe", &o.probe, &grain, "probes are grain numbers >= 1")? {
        plan.observation.probes = v.iter().map(|&x| x as usize).collect();
    }
    if let Some(x) = src.positive("sample_dt", &o.sample_dt, false)? {
        plan.observation.sample_dt = x;
    }
    if let Some(x) = src.positive("energy_dt", &o.energy_dt, false)? {
        plan.observation.energy_dt = Some(x);
    }
    if let Some(energy) = o.energy.as_ref().filter(|e| !*e.get_ref()) {
        if o.energy_dt.is_some() {
            return src.err(
                "energy",
                energy.span(),
                "energy = false records no series: drop energy_dt, or energy",
            );
        }
        plan.observation.energy_dt = None;
    }
    // An empty list means no snapshots.
    if o.snapshot_at.as_ref().is_some_and(|s| matches!(s.get_ref(), Axis::List(v) if v.is_empty())) {
        plan.observation.snapshot_times.clear();
    } else if let Some(v) = src.checked("snapshot_at", &o.snapshot_at, &|x| x >= 0.0, "times must be >= 0")? {
        plan.observation.snapshot_times = v;
    }
    Ok(plan)
}
