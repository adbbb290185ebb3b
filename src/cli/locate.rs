//! `gchain locate`: the durable search of [`gchain::experiment::locate`] on a measured
//! record, resolved from its flags, written to `locate.json`, `candidates.csv`,
//! `fit.png`/`.svg` and `run.json`.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use gchain::experiment::figures::{figure, Mark, Panel, Series};
use gchain::experiment::locate::{Locate, Located, Record};
use gchain::model::{ChainSpec, Impurities};
use gchain::{Error, Result};

use crate::cli::args::LocateArgs;
use crate::cli::resolve::{engine, one_chain, OneChain};
use crate::cli::{summary, Bar, Ending};

/// A validated `gchain locate`.
pub struct LocateConfig {
    pub locate: Locate,
    pub resume: bool,
    pub record: Record,
    pub backend: gchain::BackendChoice,
    pub adapter: Option<String>,
    pub out: std::path::PathBuf,
}

/// Parses "A:B" into two values of `T`.
fn range<T: std::str::FromStr>(name: &str, text: &str) -> Result<(T, T)> {
    let bad = || Error::invalid(name, format!("{text:?}: write A:B, e.g. 200:900"));
    let (a, b) = text.split_once(':').ok_or_else(bad)?;
    Ok((a.trim().parse().map_err(|_| bad())?, b.trim().parse().map_err(|_| bad())?))
}

impl LocateConfig {
    pub fn from_args(a: &LocateArgs) -> Result<LocateConfig> {
        let g = &a.general;
        if !g.kick.is_empty() {
            return Err(Error::invalid(
                "kick",
                "locate's column is kicked once, by --impulse at --impulse-grain, as the record was",
            ));
        }
        if !g.impurity_block.is_empty() {
            return Err(Error::invalid(
                "impurity-block",
                "locate searches for one block in a column otherwise free of impurities; a known \
                 further block is not taken (give the column's grains with --profile instead)",
            ));
        }
        let chain = ChainSpec {
            grains: a.grains,
            impulse: a.impulse,
            impulse_grain: a.impulse_grain,
            gravity: a.gravity,
            eta: a.eta,
            exponent: a.exponent,
            grain_mass: a.grain_mass,
            bottom: a.bottom.into(),
            impurities: Impurities::NONE,
            ..one_chain(g, OneChain { command: "locate", why: "the measured column is one chain" })?
        };
        chain.validate()?;
        let count_range = match &a.count_range {
            Some(text) => range("count-range", text)?,
            None => (a.impurity_count, a.impurity_count),
        };
        let depth_range = match &a.depth_range {
            Some(text) => range("depth-range", text)?,
            None => Locate::whole_depth_range(a.grains, a.probe, count_range.1),
        };
        let locate = Locate {
            chain,
            probe: a.probe,
            depth_range,
            mass_range: range("mass-range", &a.mass_range)?,
            count_range,
            integration: engine(&a.engine),
            coarse_step: a.coarse_step,
        };
        let record = Record::read(&a.measured)?;
        locate.validate(&record)?;
        Ok(LocateConfig {
            locate,
            resume: a.resume,
            record,
            backend: a.engine.device.backend.into(),
            adapter: a.engine.device.adapter.clone(),
            out: a.out.clone(),
        })
    }
}

/// How a locate ended, for the exit code.
pub fn execute(c: &LocateConfig, quiet: bool, stop: Arc<AtomicBool>) -> Result<Ending> {
    gchain::io::prepare_dir(&c.out)?;
    let l = &c.locate;
    let chosen = l.choose_backend(c.backend, c.adapter.as_deref())?;
    crate::cli::notes(quiet, &chosen.notes);
    let info = chosen.backend.info(&l.integration);
    summary(
        quiet,
        format_args!(
            "locating a block of {}..{} grains at depth {}..{}, mass {}..{}, from grain {} ({} samples) on {}",
            l.count_range.0,
            l.count_range.1,
            l.depth_range.0,
            l.depth_range.1,
            l.mass_range.0,
            l.mass_range.1,
            l.probe,
            c.record.t.len(),
            info.describe()
        ),
    );
    let start = std::time::Instant::now();
    let found = match l.run_in(&c.record, &chosen.backend, &Bar::new(quiet), &c.out, c.resume, Some(stop)) {
        Err(Error::Interrupted) => {
            eprintln!(
                "gchain: interrupted: the candidates run so far are saved in {}; continue with:\n  {}",
                c.out.display(),
                crate::cli::resume_hint()
            );
            return Ok(Ending::Interrupted);
        }
        other => other?,
    };
    let wall = start.elapsed().as_secs_f64();
    let files = write(c, &found, &info, wall)?;
    summary(
        quiet,
        format_args!(
            "{}: depth {} [{}, {}], mass {:.4} [{:.4}, {:.4}], {} grains; misfit {:.3} (clean chain {:.3}), noise {:.3e}; \
             {} candidates in {wall:.1} s",
            if found.detected { "impurity detected" } else { "no impurity detected; the best candidate" },
            found.depth,
            found.depth_interval[0],
            found.depth_interval[1],
            found.mass,
            found.mass_interval[0],
            found.mass_interval[1],
            found.count,
            found.misfit,
            found.misfit_clean,
            found.noise,
            found.candidates.len()
        ),
    );
    for f in files {
        summary(quiet, format_args!("wrote {}", f.display()));
    }
    Ok(Ending::Done)
}

/// A locate folder's `run.json`: provenance and the search, keys as the search's fields.
#[derive(serde::Serialize)]
struct LocateJson<'a> {
    gchain_version: &'static str,
    git_commit: &'static str,
    backend: &'a gchain::backend::BackendInfo,
    #[serde(flatten)]
    search: &'a Locate,
    /// Samples in the measured record.
    measured: usize,
    wall_time_s: f64,
}

fn write(
    c: &LocateConfig,
    found: &Located,
    info: &gchain::backend::BackendInfo,
    wall: f64,
) -> Result<Vec<std::path::PathBuf>> {
    let dir = &c.out;
    let mut files = Vec::new();
    let path = dir.join("locate.json");
    gchain::io::write_json(&path, found)?;
    files.push(path);
    let path = dir.join("candidates.csv");
    gchain::io::write_rows(&path, &found.candidates)?;
    files.push(path);
    let t = &c.record.t;
    let record =
        Series::new("measured", t.iter().copied().zip(c.record.v.iter().copied()).collect(), Mark::Line);
    let fit =
        Series::new("best fit", t.iter().copied().zip(found.best_fit.iter().copied()).collect(), Mark::Line);
    let residual: Vec<(f64, f64)> =
        t.iter().zip(c.record.v.iter().zip(&found.best_fit)).map(|(&t, (v, m))| (t, v - m)).collect();
    let title = format!(
        "{}: depth {}, mass {:.3}, {} grains",
        if found.detected { "detected" } else { "not detected" },
        found.depth,
        found.mass,
        found.count
    );
    let mut misfit = Panel::new(
        "misfit against depth (best mass at each depth)",
        "impurity depth [grains]",
        "chi2 per sample",
    )
    .with(Series::new(
        "candidates",
        found.depth_profile().into_iter().map(|(d, x)| (d as f64, x)).collect(),
        Mark::Points,
    ));
    misfit.log_y = true;
    let panels =
        [
            Panel::new(title, "time t [program units]", format!("velocity of grain {}", c.locate.probe))
                .with(record)
                .with(fit),
            Panel::new("residual: measured - best fit", "time t [program units]", "velocity")
                .with(Series::new("residual", residual, Mark::Line)),
            misfit,
        ];
    files.extend(figure(&dir.join("fit"), &panels)?);
    let path = dir.join("run.json");
    let json = LocateJson {
        gchain_version: env!("CARGO_PKG_VERSION"),
        git_commit: env!("GCHAIN_GIT_COMMIT"),
        backend: info,
        search: &c.locate,
        measured: c.record.t.len(),
        wall_time_s: wall,
    };
    gchain::io::write_json(&path, &json)?;
    files.push(path);
    Ok(files)
}
