//! Sweep files: TOML whose keys mirror `gchain scatter`'s flags.
//!
//! ```toml
//! [sweep]                                  # axes: a number, a list, or a range
//! impurity_depth = { start = 300, stop = 1100, step = 100 }
//! probe_distance = [100, 200]
//! impulse = { start = 0.01, stop = 20, points = 12, log = true }
//! impurity_mass = 0.1
//! impurity_count = 5
//! exponent = 1.5
//! zip = [["impulse", "probe_distance"]]    # axes that vary together (equal lengths)
//!
//! [chain]                                  # eta, gravity, grain_mass; grains, t_end override
//! [measure]                                # separation ("twin" | "raw"), noise, sample_dt
//! [integrator]                             # method ("verlet" | "rk4"), dt, precision
//! [run]                                    # backend, adapter, out
//! ```
//!
//! Unknown keys, wrong types and impossible values are errors naming the key, the file
//! and the line. The fully expanded configuration a sweep writes next to its results
//! (`experiment::sweep::ResolvedConfig`) parses back as a sweep file. Run files
//! (`gchain run --config`) are read by [`load_run`].

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use toml::Spanned;

use crate::ensemble::EnsembleSpec;
use crate::error::{Error, Result};
use crate::experiment::scatter::Separation;
use crate::experiment::sweep::{Sweep, AXES};
use crate::integrate::Method;
use crate::model::Bottom;
use crate::real::Precision;
use crate::simulate::RunPlan;

/// One sweep axis as written in a file.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(
    untagged,
    expecting = "a number, a list of numbers, {start, stop, step} or {start, stop, points, log}"
)]
pub enum Axis {
    One(f64),
    List(Vec<f64>),
    Step {
        start: f64,
        stop: f64,
        step: f64,
    },
    Points {
        start: f64,
        stop: f64,
        points: usize,
        #[serde(default)]
        log: bool,
    },
}

impl Axis {
    /// The values, or why there are none.
    pub fn values(&self) -> std::result::Result<Vec<f64>, String> {
        let finite = |x: f64| if x.is_finite() { Ok(x) } else { Err(format!("{x} is not a finite number")) };
        match *self {
            Axis::One(x) => Ok(vec![finite(x)?]),
            Axis::List(ref v) if v.is_empty() => Err("the list is empty; give at least one value".into()),
            Axis::List(ref v) => v.iter().map(|&x| finite(x)).collect(),
            Axis::Step { start, stop, step } => {
                let (start, stop, step) = (finite(start)?, finite(stop)?, finite(step)?);
                if step <= 0.0 || stop < start {
                    return Err(format!(
                        "range {start}..{stop} by {step} is empty; need step > 0 and stop >= start"
                    ));
                }
                let n = ((stop - start) / step * (1.0 + 1e-12)).floor() as usize + 1;
                if n > 1_000_000 {
                    return Err(format!("range has {n} values; at most 1000000"));
                }
                Ok((0..n).map(|k| start + k as f64 * step).collect())
            }
            Axis::Points { start, stop, points, log } => {
                let (start, stop) = (finite(start)?, finite(stop)?);
                if points == 0 || points > 1_000_000 {
                    return Err(format!("points = {points}; need 1 to 1000000"));
                }
                if log && !(start > 0.0 && stop > 0.0) {
                    return Err("a log range needs start > 0 and stop > 0".into());
                }
                let at = |k: usize| {
                    let f = if points == 1 { 0.0 } else { k as f64 / (points - 1) as f64 };
                    if log {
                        (start.ln() + f * (stop.ln() - start.ln())).exp()
                    } else {
                        start + f * (stop - start)
                    }
                };
                Ok((0..points).map(at).collect())
            }
        }
    }
}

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
}

#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RunSection {
    pub backend: Option<String>,
    pub adapter: Option<String>,
    pub out: Option<PathBuf>,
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
}

/// Where in the file a value stood, for messages.
struct Source<'a> {
    path: &'a Path,
    text: &'a str,
}

impl Source<'_> {
    fn line(&self, offset: usize) -> usize {
        self.text[..offset.min(self.text.len())].matches('\n').count() + 1
    }

    fn err<T>(&self, key: &str, span: std::ops::Range<usize>, why: impl std::fmt::Display) -> Result<T> {
        Err(Error::invalid(key, format!("{}:{}: {why}", self.path.display(), self.line(span.start))))
    }

    /// The values of an axis, with its span.
    fn axis(
        &self,
        key: &str,
        a: &Option<Spanned<Axis>>,
    ) -> Result<Option<(Vec<f64>, std::ops::Range<usize>)>> {
        match a {
            None => Ok(None),
            Some(s) => match s.get_ref().values() {
                Ok(v) => Ok(Some((v, s.span()))),
                Err(why) => self.err(key, s.span(), why),
            },
        }
    }

    /// A precision named "f32" or "f64".
    fn precision(&self, p: &Spanned<String>) -> Result<Precision> {
        match p.get_ref().as_str() {
            "f32" => Ok(Precision::F32),
            "f64" => Ok(Precision::F64),
            other => self.err("precision", p.span(), format!("{other:?}: use \"f32\" or \"f64\"")),
        }
    }

    /// A finite number > 0 (or >= 0 with `zero_ok`).
    fn positive(&self, key: &str, v: &Option<Spanned<f64>>, zero_ok: bool) -> Result<Option<f64>> {
        match v {
            None => Ok(None),
            Some(x) => {
                let val = *x.get_ref();
                if val.is_finite() && (val > 0.0 || (zero_ok && val == 0.0)) {
                    Ok(Some(val))
                } else {
                    self.err(key, x.span(), format!("{val} must be {} 0", if zero_ok { ">=" } else { ">" }))
                }
            }
        }
    }
}

/// Parses a sweep file; syntax and type errors name the file, the line and (quoting the
/// line) the key.
pub fn parse(path: &Path, text: &str) -> Result<SweepFile> {
    parse_as(path, text)
}

/// Parses any of the file kinds, with errors that name file, line and the line's text.
fn parse_as<F: serde::de::DeserializeOwned>(path: &Path, text: &str) -> Result<F> {
    toml::from_str(text).map_err(|e| {
        let (line, quoted) = match e.span() {
            Some(span) => {
                let start = span.start.min(text.len());
                let line = text[..start].matches('\n').count() + 1;
                let content = text.lines().nth(line - 1).unwrap_or("").trim();
                (line.to_string(), format!(" in `{content}`"))
            }
            None => ("?".into(), String::new()),
        };
        Error::invalid("config", format!("{}:{line}: {}{quoted}", path.display(), e.message().trim()))
    })
}

/// Reads `path`, parses it and applies it on top of `base`.
pub fn load(path: &Path, base: Sweep) -> Result<(Sweep, RunSection)> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let file = parse(path, &text)?;
    apply(&file, path, &text, base)
}

/// Applies a parsed file on top of `base`; impossible values name key, file and line.
pub fn apply(file: &SweepFile, path: &Path, text: &str, mut sweep: Sweep) -> Result<(Sweep, RunSection)> {
    let src = Source { path, text };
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
    let s = &file.sweep;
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
        if let Err(why) = sweep.points() {
            return src.err("zip", z.span(), why);
        }
    }
    let positive = |key: &str, v: &Option<Spanned<f64>>, zero_ok: bool| src.positive(key, v, zero_ok);
    let c = &file.chain;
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
    let m = &file.measure;
    if let Some(sep) = &m.separation {
        sweep.separation = match sep.get_ref().as_str() {
            "twin" => Separation::Twin,
            "raw" => Separation::Raw,
            other => return src.err("separation", sep.span(), format!("{other:?}: use \"twin\" or \"raw\"")),
        };
    }
    if let Some(x) = positive("noise", &m.noise, false)? {
        if x >= 1.0 {
            return src.err("noise", m.noise.as_ref().unwrap().span(), format!("{x} must be below 1"));
        }
        sweep.noise = x;
    }
    if let Some(x) = positive("sample_dt", &m.sample_dt, false)? {
        sweep.sample_dt = x;
    }
    let i = &file.integrator;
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
    if let Some(x) = positive("dt", &i.dt, false)? {
        sweep.integration.dt = x;
    }
    if let Some(p) = &i.precision {
        sweep.integration.precision = src.precision(p)?;
    }
    Ok((sweep, file.run.clone()))
}

// ---- Run files -------------------------------------------------------------------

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
    pub allow_unstable: Option<bool>,
}

#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObserveSection {
    pub probe: Option<Spanned<Axis>>,
    pub sample_dt: Option<Spanned<f64>>,
    pub energy_dt: Option<Spanned<f64>>,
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
    pub run: RunSection,
}

/// Reads a run file and applies it on top of `ensemble` and `plan`.
pub fn load_run(
    path: &Path,
    ensemble: EnsembleSpec,
    plan: RunPlan,
) -> Result<(EnsembleSpec, RunPlan, RunSection)> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let file: RunFile = parse_as(path, &text)?;
    let src = Source { path, text: &text };
    let ensemble = apply_run_axes(&src, &file.sweep, ensemble)?;
    let ensemble = apply_run_chain(&src, &file.chain, ensemble)?;
    let plan = apply_run_integrator(&src, &file.integrator, plan)?;
    let plan = apply_run_observe(&src, &file.observe, plan)?;
    if let Err(e) = plan.validate() {
        return Err(Error::invalid("config", format!("{}: {e}", path.display())));
    }
    Ok((ensemble, plan, file.run))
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
    // An empty list means no snapshots.
    if o.snapshot_at.as_ref().is_some_and(|s| matches!(s.get_ref(), Axis::List(v) if v.is_empty())) {
        plan.observation.snapshot_times.clear();
    } else if let Some(v) = src.checked("snapshot_at", &o.snapshot_at, &|x| x >= 0.0, "times must be >= 0")? {
        plan.observation.snapshot_times = v;
    }
    Ok(plan)
}
