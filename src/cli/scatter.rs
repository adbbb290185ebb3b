//! `gchain scatter` and `gchain fit`.

use std::path::Path;

use gchain::backend::Backend;
use gchain::experiment::figures::figure;
use gchain::experiment::files::{read_scatter, write_fits, write_sweep};
use gchain::experiment::fit::{fit_table, FitRow};
use gchain::experiment::reproduce::ratio_panel;
use gchain::experiment::scatter::Separation;
use gchain::experiment::sweep::{Sweep, SweepOutput};
use gchain::integrate::Method;
use gchain::model::Chain;
use gchain::simulate::{Integration, RunPlan};
use gchain::{Error, Precision, Result};

use crate::cli::args::{EngineArgs, FitArgs, FixedMethodArg, PrecisionArg, ScatterArgs, SeparationArg};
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

/// Runs a sweep and writes scatter.csv, series.csv and run.json into `dir`.
pub fn run_sweep(sweep: &Sweep, backend: &Backend, dir: &Path) -> Result<SweepOutput> {
    gchain::output::prepare_dir(dir)?;
    let start = std::time::Instant::now();
    let out = sweep.run(backend)?;
    let files = write_sweep(dir, &out)?;
    let path = dir.join("run.json");
    let json = serde_json::json!({
        "gchain_version": env!("CARGO_PKG_VERSION"),
        "backend": backend.info(),
        "sweep": sweep,
        "setups": out.setups,
        "wall_time_s": start.elapsed().as_secs_f64(),
    });
    std::fs::write(&path, serde_json::to_string_pretty(&json).expect("json serialises"))
        .map_err(|e| Error::io(&path, e))?;
    for f in files.iter().chain([&path]) {
        eprintln!("gchain: wrote {}", f.display());
    }
    Ok(out)
}

pub fn execute(a: &ScatterArgs) -> Result<()> {
    let sweep = sweep_from(a)?;
    let backend = open_backend(&a.engine, &sweep)?;
    let info = backend.info();
    eprintln!(
        "gchain: scatter sweep of {} point(s) ({} separation) on {}: {}",
        sweep.points()?.len(),
        sweep.separation.name(),
        info.backend,
        info.device
    );
    let out = run_sweep(&sweep, &backend, &a.out)?;
    let fits = fit_table(&out.rows, 0);
    write_fits(&a.out.join("fit.csv"), &fits)?;
    let mut panels = Vec::new();
    for &d in &sweep.d {
        for &v in &sweep.v_i {
            let title = format!("d = {d}, v_i = {v}, {} separation", sweep.separation.name());
            panels.push(ratio_panel(
                &title,
                &out.rows,
                &fits,
                d,
                v,
                &[("r11", "v_ref1/v_inc1"), ("r22", "v_ref2/v_inc2"), ("r21", "v_ref2/v_inc1")],
            ));
        }
    }
    for f in figure(&a.out.join("ratios"), &panels)? {
        eprintln!("gchain: wrote {}", f.display());
    }
    let flagged = out.rows.iter().filter(|r| !r.flags.is_empty()).count();
    eprintln!("gchain: {} rows, {} flagged (see the flags column)", out.rows.len(), flagged);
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

pub fn fit(a: &FitArgs) -> Result<()> {
    let rows = read_scatter(&a.scatter)?;
    let fits = fit_table(&rows, a.min_depth);
    print_fits(&fits);
    let out = a.out.clone().unwrap_or_else(|| a.scatter.with_file_name("fit.csv"));
    write_fits(&out, &fits)?;
    eprintln!("gchain: wrote {}", out.display());
    Ok(())
}
