//! Result files of a run: `probes.csv` (`chain,grain,t,v,psi`), `snapshots.csv`
//! (`chain,t,grain,v`), `energy.csv` (`chain,t,energy`), `chains.csv` (each chain's
//! parameters) and `run.json` (resolved parameters, version, integrator statistics,
//! timings). CSV files hold a header line and data only, in long format.
//!
//! Every file is written to a temporary name, synced, and renamed into place, so a
//! crash never leaves a half-written file under a final name.

use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::{Error, Result};
use crate::integrate::Stats;
use crate::model::ChainSpec;
use crate::simulate::{ChainRecord, Failure, RunPlan};

/// Which engine ran the chains.
#[derive(Clone, Debug, Serialize)]
pub struct BackendInfo {
    /// "cpu" (native integrators) or "gpu".
    pub backend: String,
    /// Adapter name and type for the GPU; the CPU description otherwise.
    pub device: String,
}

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

/// Checks that `dir` can be created and written, before any work starts.
pub fn prepare_dir(dir: &Path) -> Result<()> {
    fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let probe = dir.join(".gchain-write-test");
    File::create(&probe).and_then(|mut f| f.write_all(b"ok")).map_err(|e| Error::io(&probe, e))?;
    fs::remove_file(&probe).map_err(|e| Error::io(&probe, e))?;
    Ok(())
}

pub(crate) fn write_atomically(
    path: &Path,
    fill: impl FnOnce(&mut BufWriter<File>) -> Result<()>,
) -> Result<()> {
    let tmp = path.with_extension("tmp");
    let file = File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
    let mut w = BufWriter::new(file);
    fill(&mut w)?;
    let file = w.into_inner().map_err(|e| Error::io(&tmp, e.into_error()))?;
    file.sync_all().map_err(|e| Error::io(&tmp, e))?;
    fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

fn write_csv(
    path: &Path,
    header: &[&str],
    rows: impl FnOnce(&mut csv::Writer<&mut BufWriter<File>>) -> csv::Result<()>,
) -> Result<()> {
    let csv_err = |e| Error::Csv { path: path.to_path_buf(), source: e };
    write_atomically(path, |w| {
        let mut out = csv::Writer::from_writer(w);
        out.write_record(header).map_err(csv_err)?;
        rows(&mut out).map_err(csv_err)?;
        out.flush().map_err(|e| Error::io(path, e))
    })
}

/// Writes every result file of a run into `dir`; returns the paths written.
pub fn write_run(
    dir: &Path,
    specs: &[ChainSpec],
    plan: &RunPlan,
    records: &[ChainRecord],
    backend: &BackendInfo,
    wall_time_s: f64,
) -> Result<Vec<PathBuf>> {
    fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut files = Vec::new();

    let path = dir.join("probes.csv");
    write_csv(&path, &["chain", "grain", "t", "v", "psi"], |w| {
        for r in records {
            for (p, &grain) in r.probes.iter().enumerate() {
                for (s, &t) in r.times.iter().enumerate() {
                    w.write_record(&[
                        r.chain.to_string(),
                        grain.to_string(),
                        t.to_string(),
                        r.probe_v[p][s].to_string(),
                        r.probe_psi[p][s].to_string(),
                    ])?;
                }
            }
        }
        Ok(())
    })?;
    files.push(path);

    let path = dir.join("snapshots.csv");
    write_csv(&path, &["chain", "t", "grain", "v"], |w| {
        for r in records {
            for (t, v) in &r.snapshots {
                for (j, v) in v.iter().enumerate() {
                    w.write_record(&[
                        r.chain.to_string(),
                        t.to_string(),
                        (j + 1).to_string(),
                        v.to_string(),
                    ])?;
                }
            }
        }
        Ok(())
    })?;
    files.push(path);

    let path = dir.join("energy.csv");
    write_csv(&path, &["chain", "t", "energy"], |w| {
        for r in records {
            for (t, e) in r.energy_times.iter().zip(&r.energy) {
                w.write_record(&[r.chain.to_string(), t.to_string(), e.to_string()])?;
            }
        }
        Ok(())
    })?;
    files.push(path);

    let path = dir.join("chains.csv");
    write_csv(
        &path,
        &[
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
        ],
        |w| {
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
        },
    )?;
    files.push(path);

    let path = dir.join("run.json");
    let mut names: Vec<String> = files.iter().map(|p| p.display().to_string()).collect();
    names.push(path.display().to_string());
    let json = RunJson {
        gchain_version: env!("CARGO_PKG_VERSION"),
        git_commit: env!("GCHAIN_GIT_COMMIT"),
        complete: records.iter().all(|r| r.is_complete()),
        backend,
        plan,
        chains: specs,
        results: records
            .iter()
            .map(|r| ChainSummary {
                chain: r.chain,
                stats: r.stats,
                complete: r.is_complete(),
                failure: &r.failure,
            })
            .collect(),
        wall_time_s,
        files: names,
    };
    write_atomically(&path, |w| {
        serde_json::to_writer_pretty(&mut *w, &json).map_err(|e| Error::io(&path, e.into()))?;
        w.write_all(b"\n").map_err(|e| Error::io(&path, e))
    })?;
    files.push(path);
    Ok(files)
}

/// Writes `value` as pretty JSON to `path`, atomically.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    write_atomically(path, |w| {
        serde_json::to_writer_pretty(&mut *w, value).map_err(|e| Error::io(path, e.into()))?;
        w.write_all(b"\n").map_err(|e| Error::io(path, e))
    })
}
