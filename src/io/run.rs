//! The files of an ensemble's [`Results`]: `probes.csv` (`chain,grain,t,v,psi`),
//! `snapshots.csv` (`chain,t,grain,v`), `energy.csv` (`chain,t,energy`), `chains.csv`
//! (each chain's parameters), `verify.csv` (when chains were verified) and `run.json`
//! (resolved parameters, version, backend, integrator statistics, timings).

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::backend::BackendInfo;
use crate::ensemble::Results;
use crate::error::{Error, Result};
use crate::integrate::Stats;
use crate::io::{write_atomically, write_csv, write_rows};
use crate::model::ChainSpec;
use crate::simulate::{Failure, RunPlan};

#[derive(Serialize)]
struct ChainSummary<'a> {
    chain: usize,
    stats: Stats,
    complete: bool,
    failure: &'a Option<Failure>,
}

#[derive(Serialize)]
struct RunJson<'a> {
    gchain_version: &'static str,
    git_commit: &'static str,
    complete: bool,
    backend: &'a BackendInfo,
    plan: &'a RunPlan,
    chains: &'a [ChainSpec],
    results: Vec<ChainSummary<'a>>,
    wall_time_s: f64,
    files: Vec<String>,
}

/// Writes every file of `results` into `dir`; returns the paths written.
pub fn write_run(dir: &Path, results: &Results) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut files = vec![
        write_probes(dir, results)?,
        write_snapshots(dir, results)?,
        write_energy(dir, results)?,
        write_chains(dir, &results.specs)?,
    ];
    if !results.verification.is_empty() {
        let path = dir.join("verify.csv");
        write_rows(&path, &results.verification)?;
        files.push(path);
    }
    let path = dir.join("run.json");
    let mut names: Vec<String> = files.iter().map(|p| p.display().to_string()).collect();
    names.push(path.display().to_string());
    let text = run_json(results, names);
    write_atomically(&path, |w| writeln!(w, "{text}").map_err(|e| Error::io(&path, e)))?;
    files.push(path);
    Ok(files)
}

/// The text of `run.json` for `results` (the files written listed as `files`).
pub fn run_json(results: &Results, files: Vec<String>) -> String {
    let json = RunJson {
        gchain_version: results.provenance.gchain_version,
        git_commit: results.provenance.git_commit,
        complete: results.is_complete(),
        backend: &results.provenance.backend,
        plan: &results.plan,
        chains: &results.specs,
        results: results
            .chains
            .iter()
            .map(|c| ChainSummary {
                chain: c.chain,
                stats: c.stats,
                complete: c.is_complete(),
                failure: &c.failure,
            })
            .collect(),
        wall_time_s: results.provenance.wall_time_s,
        files,
    };
    serde_json::to_string_pretty(&json).expect("run.json serialises")
}

fn write_probes(dir: &Path, r: &Results) -> Result<PathBuf> {
    let path = dir.join("probes.csv");
    write_csv(&path, &["chain", "grain", "t", "v", "psi"], |w| {
        for (row, c) in r.chains.iter().enumerate() {
            for (p, &grain) in r.probes.iter().enumerate() {
                let (v, psi) = (r.v.series(row, p), r.psi.series(row, p));
                for s in 0..c.samples {
                    w.write_record(&[
                        c.chain.to_string(),
                        grain.to_string(),
                        r.t[s].to_string(),
                        v[s].to_string(),
                        psi[s].to_string(),
                    ])?;
                }
            }
        }
        Ok(())
    })?;
    Ok(path)
}

fn write_snapshots(dir: &Path, r: &Results) -> Result<PathBuf> {
    let path = dir.join("snapshots.csv");
    write_csv(&path, &["chain", "t", "grain", "v"], |w| {
        for c in &r.chains {
            for (t, v) in &c.snapshots {
                for (j, v) in v.iter().enumerate() {
                    w.write_record(&[
                        c.chain.to_string(),
                        t.to_string(),
                        (j + 1).to_string(),
                        v.to_string(),
                    ])?;
                }
            }
        }
        Ok(())
    })?;
    Ok(path)
}

fn write_energy(dir: &Path, r: &Results) -> Result<PathBuf> {
    let path = dir.join("energy.csv");
    write_csv(&path, &["chain", "t", "energy"], |w| {
        for c in &r.chains {
            for (t, e) in c.energy_times.iter().zip(&c.energy) {
                w.write_record(&[c.chain.to_string(), t.to_string(), e.to_string()])?;
            }
        }
        Ok(())
    })?;
    Ok(path)
}

/// `chains.csv`: one row per chain of the ensemble, finished or not.
fn write_chains(dir: &Path, specs: &[ChainSpec]) -> Result<PathBuf> {
    let path = dir.join("chains.csv");
    let header = [
        "chain",
        "grains",
        "exponent",
        "eta",
        "gravity",
        "grain_mass",
        "impurity_count",
        "impurity_mass",
        "impurity_depth",
        "bottom",
        "impulse_grain",
        "impulse",
    ];
    write_csv(&path, &header, |w| {
        for (i, s) in specs.iter().enumerate() {
            w.write_record(&[
                i.to_string(),
                s.grains.to_string(),
                s.exponent.to_string(),
                s.eta.to_string(),
                s.gravity.to_string(),
                s.grain_mass.to_string(),
                s.impurities.count.to_string(),
                s.impurities.mass.to_string(),
                s.impurities.depth.to_string(),
                s.bottom.name().to_string(),
                s.impulse_grain.to_string(),
                s.impulse.to_string(),
            ])?;
        }
        Ok(())
    })?;
    Ok(path)
}
