//! Run and sweep files (TOML), with what both share: axes ([`Axis`]), the `[run]`
//! section, and errors that name the key, the file and the line. Sweep files
//! ([`sweep_file`]) mirror `gchain scatter`'s flags:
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
//! [integrator]                             # method ("verlet" | "rk4"), dt, precision, forces
//! [run]                                    # backend, adapter, out
//! ```
//!
//! Unknown keys, wrong types and impossible values are errors naming the key, the file
//! and the line. The fully expanded configuration a sweep writes next to its results
//! (`experiment::sweep::ResolvedConfig`) parses back as a sweep file. Run files
//! (`gchain run --config`) are read by [`load_run`], which takes a run's own `run.toml`
//! as well.

pub mod general;
pub mod run_file;
pub mod sweep_file;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use toml::Spanned;

use crate::error::{Error, Result};
use crate::model::Forces;
use crate::real::Precision;

pub use run_file::{
    load_run, ObserveSection, RunChainSection, RunFile, RunIntegratorSection, RunSweepSection,
};
pub use sweep_file::{apply, load, ChainSection, IntegratorSection, MeasureSection, SweepFile, SweepSection};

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

#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RunSection {
    pub backend: Option<String>,
    pub adapter: Option<String>,
    pub out: Option<PathBuf>,
}

/// Where in the file a value stood, for messages.
pub(crate) struct Source<'a> {
    path: &'a Path,
    text: &'a str,
}

impl Source<'_> {
    pub(crate) fn line(&self, offset: usize) -> usize {
        self.text[..offset.min(self.text.len())].matches('\n').count() + 1
    }

    pub(crate) fn err<T>(
        &self,
        key: &str,
        span: std::ops::Range<usize>,
        why: impl std::fmt::Display,
    ) -> Result<T> {
        Err(Error::invalid(key, format!("{}:{}: {why}", self.path.display(), self.line(span.start))))
    }

    /// The values of an axis, with its span.
    pub(crate) fn axis(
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
    pub(crate) fn precision(&self, p: &Spanned<String>) -> Result<Precision> {
        match p.get_ref().as_str() {
            "f32" => Ok(Precision::F32),
            "f64" => Ok(Precision::F64),
            other => self.err("precision", p.span(), format!("{other:?}: use \"f32\" or \"f64\"")),
        }
    }

    /// `forces`, spelled as the flag takes it.
    pub(crate) fn forces(&self, f: &Spanned<String>) -> Result<Forces> {
        match Forces::ALL.into_iter().find(|x| x.name() == f.get_ref()) {
            Some(forces) => Ok(forces),
            None => {
                let names: Vec<String> = Forces::ALL.iter().map(|x| format!("{:?}", x.name())).collect();
                self.err("forces", f.span(), format!("{:?}: use {}", f.get_ref(), names.join(", ")))
            }
        }
    }

    /// A finite number > 0 (or >= 0 with `zero_ok`).
    pub(crate) fn positive(&self, key: &str, v: &Option<Spanned<f64>>, zero_ok: bool) -> Result<Option<f64>> {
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

/// Parses a sweep or run file; syntax and type errors name the file, the line and (quoting
/// the line) the key.
pub fn parse<F: serde::de::DeserializeOwned>(path: &Path, text: &str) -> Result<F> {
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
