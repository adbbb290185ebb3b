//! `gchain scatter` and `gchain fit`.

use std::io::IsTerminal;
use std::sync::atomic::AtomicBool;

use gchain::backend::Backend;
use gchain::config;
use gchain::durable::Shard;
use gchain::experiment::figures::figure;
use gchain::experiment::files::{read_scatter, write_fits};
use gchain::experiment::fit::{fit_table, FitRow};
use gchain::experiment::production::{self, Production};
use gchain::experiment::reproduce::ratio_panel;
use gchain::experiment::scatter::Separation;
use gchain::experiment::sweep::Sweep;
use gchain::integrate::Method;
use gchain::model::Chain;
use gchain::simulate::{Integration, RunPlan};
use gchain::{Error, Precision, Result};

use crate::cli::args::{
    EngineArgs, FitArgs, FixedMethodArg, MergeArgs, PrecisionArg, ScatterArgs, SeparationArg,
};
use crate::cli::config::backend_choice;

/// Parses "300,500" and "300:1100:100" (inclusive) lists of grain numbers.
pub fn parse_grains(name: &str, text: &str) -> Result<Vec<usize>> {
    let bad = |why: String| {
        Error::invalid(
            name,
            format!("{why} in {text:?}; write values and START:STOP:STEP ranges, e.g. 300:1100:100"),
        )
    };
    let mut out = Vec::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let nums: Vec<&str> = part.split(':').collect();
        let num = |s: &str| s.parse::<usize>().map_err(|_| bad(format!("{s:?} is not a whole number")));
        match nums.as_slice() {
            [v] => out.push(num(v)?),
            [a, b, step] => {
                let (a, b, step) = (num(a)?, num(b)?, num(step)?);
                if step == 0 || b < a {
                    return Err(bad(format!("range {part} is empty")));
                }
                out.extend((a..=b).step_by(step));
            }
            _ => return Err(bad(format!("{part:?} is neither a value nor a range"))),
        }
    }
    if out.is_empty() {
        return Err(bad("no values".into()));
    }
    Ok(out)
}

pub fn integration(e: &EngineArgs) -> Integration {
    Integration {
        method: match e.method {
            FixedMethodArg::Verlet => Method::Verlet,
            FixedMethodArg::Rk4 => Method::Rk4,
        },
        precision: match e.precision {
            PrecisionArg::F32 => Precision::F32,
            PrecisionArg::F64 => Precision::F64,
        },
        dt: e.dt,
        ..Integration::default()
    }
}

pub fn sweep_from(a: &ScatterArgs) -> Result<Sweep> {
    Ok(Sweep {
        d_imp: parse_grains("impurity-depth", &a.impurity_depth)?,
        d: parse_grains("probe-distance", &a.probe_distance)?,
        v_i: a.impulse.clone(),
        m_imp: a.impurity_mass.clone(),
        n_imp: a.impurity_count.clone(),
        exponent: a.exponent.clone(),
        separation: match a.separation {
            SeparationArg::Twin => Separation::Twin,
            SeparationArg::Raw => Separation::Raw,
        },
        grains: a.grains,
        t_end: a.t_end,
        noise: a.noise,
        integration: integration(&a.engine),
        sample_dt: a.sample_dt,
        ..Sweep::default()
    })
}

/// Opens the backend for a sweep, checking it can run the sweep's chains.
pub fn open_backend(e: &EngineArgs, sweep: &Sweep) -> Result<Backend> {
    let setups = sweep.setups()?;
    let chains: Vec<Chain> = setups.iter().map(|s| Chain::new(&s.spec)).collect::<Result<_>>()?;
    let mut plan = RunPlan { integration: sweep.integration.clone(), ..RunPlan::default() };
    plan.observation.sample_dt = sweep.sample_dt;
    plan.validate()?;
    for c in &chains {
        plan.validate_for_stability(c)?;
    }
    Backend::choose(backend_choice(e.backend), e.adapter.as_deref(), false, &chains, &mut plan)
}

/// What `gchain scatter` ended with.
pub enum ScatterOutcome {
    Done,
    /// Stopped by a signal after saving every finished group.
    Interrupted,
}

/// The sweep of `a`: the config file (if any) with the flags given on the command line
/// on top, or the flags alone.
pub fn resolve_sweep(
    a: &ScatterArgs,
    explicit: &dyn Fn(&str) -> bool,
) -> Result<(Sweep, EngineArgs, std::path::PathBuf)> {
    let from_flags = sweep_from(a)?;
    let Some(path) = &a.config else {
        return Ok((from_flags, a.engine.clone(), a.out.clone()));
    };
    let (mut sweep, run) = config::load(path, Sweep::default())?;
    macro_rules! flag {
        ($id:literal, $field:ident) => {
            if explicit($id) {
                sweep.$field = from_flags.$field.clone();
            }
        };
    }
    flag!("impurity_depth", d_imp);
    flag!("probe_distance", d);
    flag!("impulse", v_i);
    flag!("impurity_mass", m_imp);
    flag!("impurity_count", n_imp);
    flag!("exponent", exponent);
    flag!("separation", separation);
    flag!("grains", grains);
    flag!("t_end", t_end);
    flag!("noise", noise);
    flag!("sample_dt", sample_dt);
    if explicit("method") {
        sweep.integration.method = from_flags.integration.method;
    }
    if explicit("dt") {
        sweep.integration.dt = from_flags.integration.dt;
    }
    if explicit("precision") {
        sweep.integration.precision = from_flags.integration.precision;
    }
    let mut engine = a.engine.clone();
    if !explicit("backend") {
        if let Some(b) = &run.backend {
            engine.backend = crate::cli::config::backend_named(path, b)?;
        }
    }
    if !explicit("adapter") && run.adapter.is_some() {
        engine.adapter = run.adapter.clone();
    }
    let out = if explicit("out") { a.out.clone() } else { run.out.clone().unwrap_or_else(|| a.out.clone()) };
    Ok((sweep, engine, out))
}

pub fn execute(
    a: &ScatterArgs,
    explicit: &dyn Fn(&str) -> bool,
    quiet: bool,
    stop: &AtomicBool,
) -> Result<ScatterOutcome> {
    let (sweep, engine, out) = resolve_sweep(a, explicit)?;
    let shard = Shard::resolve(a.shard.as_deref())?;
    let backend = open_backend(&engine, &sweep)?;
    let info = backend.info();
    let points = sweep.points()?.len();
    if !quiet {
        eprintln!(
            "gchain: scatter sweep of {points} point(s){} ({} separation) on {}: {}",
            if shard == Shard::WHOLE {
                String::new()
            } else {
                format!(", shard {}/{}", shard.index, shard.count)
            },
            sweep.separation.name(),
            info.backend,
            info.device
        );
    }
    let start = std::time::Instant::now();
    let production = Production {
        sweep: &sweep,
        dir: out.clone(),
        resume: a.resume,
        shard,
        stop: Some(stop),
        progress: !quiet && std::io::stderr().is_terminal(),
    };
    let outcome = production.run(&backend)?;
    let path = out.join("run.json");
    let json = serde_json::json!({
        "gchain_version": env!("CARGO_PKG_VERSION"),
        "git_commit": env!("GCHAIN_GIT_COMMIT"),
        "backend": info,
        "precision": sweep.integration.precision,
        "manifest": outcome.manifest,
        "sweep": sweep,
        "points_done": outcome.done,
        "points_in_shard": outcome.in_shard,
        "points_resumed": outcome.skipped,
        "complete": !outcome.interrupted,
        "wall_time_s": start.elapsed().as_secs_f64(),
    });
    gchain::output::write_json(&path, &json)?;
    if outcome.interrupted {
        let mut resume: Vec<String> = std::env::args().collect();
        if !resume.iter().any(|a| a == "--resume") {
            resume.push("--resume".into());
        }
        eprintln!(
            "gchain: interrupted: {} of {} point(s) of this shard are saved in {}; continue with:\n  {}",
            outcome.done,
            outcome.in_shard,
            out.display(),
            resume.join(" ")
        );
        return Ok(ScatterOutcome::Interrupted);
    }
    if shard == Shard::WHOLE {
        let rows = gchain::experiment::files::read_scatter(&out.join("scatter.csv"))?;
        let fits = fit_table(&rows, 0);
        write_fits(&out.join("fit.csv"), &fits)?;
        let mut panels = Vec::new();
        for &d in &sweep.d {
            for &v in &sweep.v_i {
                let title = format!("d = {d}, v_i = {v}, {} separation", sweep.separation.name());
                panels.push(ratio_panel(
                    &title,
                    &rows,
                    &fits,
                    d,
                    v,
                    &[("r11", "v_ref1/v_inc1"), ("r22", "v_ref2/v_inc2"), ("r21", "v_ref2/v_inc1")],
                ));
            }
        }
        if panels.len() <= 12 {
            figure(&out.join("ratios"), &panels)?;
        }
        let flagged = rows.iter().filter(|r| !r.flags.is_empty()).count();
        if !quiet {
            eprintln!(
                "gchain: {} rows ({} resumed), {} flagged (see the flags column); wrote {}",
                rows.len(),
                outcome.skipped,
                flagged,
                out.display()
            );
        }
    } else if !quiet {
        eprintln!(
            "gchain: shard {}/{} done: {} point(s) in {}; combine shards with `gchain merge`",
            shard.index,
            shard.count,
            outcome.done,
            out.display()
        );
    }
    Ok(ScatterOutcome::Done)
}

/// `gchain merge`: scatter sweeps and run ensembles alike, by what the folders hold.
pub fn merge(a: &MergeArgs, quiet: bool) -> Result<()> {
    let first = a.shards.first().ok_or_else(|| Error::invalid("merge", "name at least one shard folder"))?;
    if gchain::durable::kind_of(first)? == "run" {
        let files = gchain::ensemble::merge(&a.shards, &a.out)?;
        crate::cli::summary(
            quiet,
            format_args!(
                "merged {} shard(s) of a run into {} ({} files)",
                a.shards.len(),
                a.out.display(),
                files.len()
            ),
        );
    } else {
        let rows = production::merge(&a.shards, &a.out)?;
        crate::cli::summary(
            quiet,
            format_args!(
                "merged {} shard(s), {} rows, into {}",
                a.shards.len(),
                rows.len(),
                a.out.join("scatter.csv").display()
            ),
        );
    }
    Ok(())
}

pub fn print_fits(fits: &[FitRow]) {
    println!(
        "{:5} {:>5} {:>8} {:>6} {:>5} {:>8} {:>6} {:>7} {:>7}",
        "ratio", "d", "v_i", "m_imp", "n_imp", "beta", "+-", "points", "d_imp"
    );
    for f in fits {
        println!(
            "{:5} {:>5} {:>8} {:>6} {:>5} {:>8.4} {:>6.4} {:>7} {:>3}-{}",
            f.ratio, f.d, f.v_i, f.m_imp, f.n_imp, f.beta, f.beta_error, f.points, f.d_imp_min, f.d_imp_max
        );
    }
}

pub fn fit(a: &FitArgs, quiet: bool) -> Result<()> {
    let rows = read_scatter(&a.scatter)?;
    let fits = fit_table(&rows, a.min_depth);
    print_fits(&fits);
    let out = a.out.clone().unwrap_or_else(|| a.scatter.with_file_name("fit.csv"));
    write_fits(&out, &fits)?;
    crate::cli::summary(quiet, format_args!("wrote {}", out.display()));
    Ok(())
}
