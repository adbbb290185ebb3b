//! The files of an ensemble's [`Results`]: `probes.csv` (`chain,grain,t,v,psi`),
//! `snapshots.csv` (`chain,t,grain,v`), `energy.csv` (`chain,t,energy`) (or the same
//! tables as `.parquet`, [`Format`]), `chains.csv`
//! (each chain's parameters), `verify.csv` (when chains were verified) and `run.json`
//! (resolved parameters, version, backend, integrator statistics, timings).

use std::io::Write;
use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::backend::BackendInfo;
use crate::ensemble::{ChainResult, Results};
use crate::error::{Error, Result};
use crate::integrate::Stats;
use crate::io::parquet::{write_table, Column};
use crate::io::{write_atomically, write_csv, write_rows, Format};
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

/// Writes every file of `results` into `dir`, the large tables (probes, snapshots,
/// energy) in `format`; returns the paths written.
pub fn write_run(dir: &Path, results: &Results, format: Format) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut files = vec![
        write_table(
            dir,
            "probes",
            grouped(probe_pieces(results), |p| p.samples.len()).iter().map(|part| probes(results, part)),
            format,
        )?,
        write_table(
            dir,
            "snapshots",
            chain_parts(results, |c| c.snapshots.iter().map(|(_, values)| values.len()).sum())
                .iter()
                .map(|rows| snapshot_table(results, rows)),
            format,
        )?,
        write_table(
            dir,
            "energy",
            chain_parts(results, |c| c.energy.len())
                .iter()
                .map(|rows| energy_table(results, rows, results.specs.iter().any(|s| s.drive.is_some()))),
            format,
        )?,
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

/// How many table rows a part of a run's table holds, about: enough that a part costs
/// little to write, few enough that it is small beside the results.
const PART_ROWS: usize = 1 << 16;

/// `pieces` (of `rows` table rows each) in consecutive groups of about [`PART_ROWS`]
/// rows, the parts a table is written in; one empty group for no pieces, so that a table
/// of none still has its header.
fn grouped<P>(pieces: impl IntoIterator<Item = P>, rows: impl Fn(&P) -> usize) -> Vec<Vec<P>> {
    let mut groups = vec![Vec::new()];
    let mut in_last = 0;
    for piece in pieces {
        if in_last >= PART_ROWS {
            groups.push(Vec::new());
            in_last = 0;
        }
        in_last += rows(&piece);
        let last = groups.len() - 1;
        groups[last].push(piece);
    }
    groups
}

/// A run of probes.csv's rows: samples `samples` of probe `probe` (its index) of the
/// results' row `row`.
struct ProbePiece {
    row: usize,
    probe: usize,
    samples: Range<usize>,
}

/// probes.csv's rows in pieces of at most [`PART_ROWS`], in the table's order, so that a
/// long series too is written in parts.
fn probe_pieces(r: &Results) -> impl Iterator<Item = ProbePiece> + '_ {
    r.chains.iter().enumerate().flat_map(move |(row, c)| {
        (0..r.probes.len()).flat_map(move |probe| {
            (0..c.samples).step_by(PART_ROWS).map(move |s| ProbePiece {
                row,
                probe,
                samples: s..(s + PART_ROWS).min(c.samples),
            })
        })
    })
}

/// The results' rows in parts, `rows_of` a chain's rows in the table.
fn chain_parts(r: &Results, rows_of: impl Fn(&ChainResult) -> usize) -> Vec<Vec<usize>> {
    grouped(0..r.chains.len(), |&row| rows_of(&r.chains[row]))
}

/// probes.csv's columns for `pieces`: every recorded sample of every probe of every chain,
/// the pieces taken together.
fn probes(r: &Results, pieces: &[ProbePiece]) -> Vec<Column> {
    let (mut chain, mut grain, mut t, mut v, mut psi) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for ProbePiece { row, probe, samples } in pieces {
        let (row, probe, n) = (*row, *probe, samples.len());
        chain.extend(std::iter::repeat_n(r.chains[row].chain as u64, n));
        grain.extend(std::iter::repeat_n(r.probes[probe] as u64, n));
        t.extend_from_slice(&r.t[samples.clone()]);
        v.extend_from_slice(&r.v.series(row, probe)[samples.clone()]);
        psi.extend_from_slice(&r.psi.series(row, probe)[samples.clone()]);
    }
    vec![
        Column::Whole("chain", chain),
        Column::Whole("grain", grain),
        Column::Real("t", t),
        Column::Real("v", v),
        Column::Real("psi", psi),
    ]
}

/// snapshots.csv's columns for the results' rows `rows`: the velocity of every grain at
/// each snapshot.
pub fn snapshot_table(r: &Results, rows: &[usize]) -> Vec<Column> {
    let (mut chain, mut t, mut grain, mut v) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for c in rows.iter().map(|&row| &r.chains[row]) {
        for (time, values) in &c.snapshots {
            chain.extend(std::iter::repeat_n(c.chain as u64, values.len()));
            t.extend(std::iter::repeat_n(*time, values.len()));
            grain.extend(1..=values.len() as u64);
            v.extend_from_slice(values);
        }
    }
    vec![
        Column::Whole("chain", chain),
        Column::Real("t", t),
        Column::Whole("grain", grain),
        Column::Real("v", v),
    ]
}

/// energy.csv's columns for the results' rows `rows`.
/// `dissipated` is the work taken by dampers and drag so far, `work` (with `work`: the
/// file has it for driven ensembles, Python's table always) the drive's: E + dissipated -
/// work stays E(0).
pub fn energy_table(r: &Results, rows: &[usize], work: bool) -> Vec<Column> {
    let (mut chain, mut t, mut e, mut w, mut d) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for c in rows.iter().map(|&row| &r.chains[row]) {
        chain.extend(std::iter::repeat_n(c.chain as u64, c.energy.len()));
        t.extend_from_slice(&c.energy_times);
        e.extend_from_slice(&c.energy);
        let zeros = || std::iter::repeat_n(0.0, c.energy.len());
        if c.dissipated.len() == c.energy.len() {
            w.extend_from_slice(&c.dissipated);
        } else {
            w.extend(zeros());
        }
        if c.work.len() == c.energy.len() {
            d.extend_from_slice(&c.work);
        } else {
            d.extend(zeros());
        }
    }
    let mut columns = vec![
        Column::Whole("chain", chain),
        Column::Real("t", t),
        Column::Real("energy", e),
        Column::Real("dissipated", w),
    ];
    if work {
        columns.push(Column::Real("work", d));
    }
    columns
}

/// `chains.csv`: one row per chain of the ensemble, finished or not. An ensemble with a
/// general chain also gets the general parameters (each an axis or a list), in the
/// flags' own notation, so that every row says which chain it is.
fn write_chains(dir: &Path, specs: &[ChainSpec]) -> Result<PathBuf> {
    let path = dir.join("chains.csv");
    let general = specs.iter().any(ChainSpec::is_general);
    let mut header = vec![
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
    if general {
        header.extend(GENERAL_COLUMNS);
    }
    write_csv(&path, &header, |w| {
        for (i, s) in specs.iter().enumerate() {
            let mut row = vec![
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
            ];
            if general {
                row.extend(general_cells(s));
            }
            w.write_record(&row)?;
        }
        Ok(())
    })?;
    Ok(path)
}

const GENERAL_COLUMNS: [&str; 14] = [
    "taper",
    "decoration",
    "disorder",
    "disorder_of",
    "disorder_law",
    "disorder_seed",
    "profile",
    "precompression",
    "damping",
    "damping_law",
    "drag",
    "kicks",
    "impurity_blocks",
    "drive",
];

/// A chain's cells under [`GENERAL_COLUMNS`]; lists as the flags take them.
fn general_cells(s: &ChainSpec) -> [String; 14] {
    let list = |items: Vec<String>| items.join(",");
    let p = &s.profile;
    [
        p.taper.to_string(),
        p.decoration.to_string(),
        p.disorder.spread.to_string(),
        p.disorder.of.name().to_string(),
        p.disorder.law.name().to_string(),
        p.disorder.seed.to_string(),
        p.listed.as_ref().map(|l| l.source.clone()).unwrap_or_default(),
        s.precompression.to_string(),
        s.damping.coefficient.to_string(),
        s.damping.law.name().to_string(),
        s.damping.drag.to_string(),
        list(s.kicks.iter().map(ToString::to_string).collect()),
        list(s.blocks.iter().map(ToString::to_string).collect()),
        s.drive.as_ref().map(ToString::to_string).unwrap_or_default(),
    ]
}
