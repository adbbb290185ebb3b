//! Production sweeps: durable, resumable, shardable output of a [`Sweep`].
//!
//! A sweep folder holds
//! - `sweep.toml`: the resolved configuration (it parses back as a sweep file);
//! - `manifest.json`: its hash, the shard, the number of points, version and commit;
//! - `results.jsonl`: one line per finished point (`index`, `hash`, `row`), appended and
//!   synced as each group of chains finishes. A torn last line, from a crash mid-write,
//!   is ignored and overwritten;
//! - `scatter.csv`: the finished rows in point order, rewritten atomically after each group;
//! - `series/point-<index>.csv`: the probe series behind each row (`t,v,v_twin`).
//!
//! A resumed run skips points whose line is already there (matched by index and by a
//! hash of everything that determines the point's result) and refuses a folder written
//! by a different configuration. Shard `i` of `n` runs the points whose index is `i`
//! modulo `n`; [`merge`] combines shard folders, checking that they share one
//! configuration and that no point is missing or duplicated.

use std::collections::BTreeMap;
use std::fs::{self, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::backend::Backend;
use crate::config::ResolvedConfig;
use crate::error::{Error, Result};
use crate::experiment::files::write_rows;
use crate::experiment::scatter::{ScatterRow, ScatterSetup};
use crate::experiment::sweep::{PointSeries, Sweep};
use crate::output::write_atomically;

/// Which part of a sweep a process runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// Parses "I/N" (0 <= I < N).
    pub fn parse(text: &str) -> Result<Shard> {
        let bad = || Error::invalid("shard", format!("{text:?}: write I/N with 0 <= I < N, e.g. 0/3"));
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let (index, count) = (i.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// The shard of a Slurm array task, from SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT.
    pub fn from_slurm() -> Result<Option<Shard>> {
        let (Ok(id), Ok(count)) =
            (std::env::var("SLURM_ARRAY_TASK_ID"), std::env::var("SLURM_ARRAY_TASK_COUNT"))
        else {
            return Ok(None);
        };
        let min =
            std::env::var("SLURM_ARRAY_TASK_MIN").ok().and_then(|m| m.parse::<usize>().ok()).unwrap_or(0);
        let id: usize = id
            .parse()
            .map_err(|_| Error::invalid("shard", format!("SLURM_ARRAY_TASK_ID={id} is not a number")))?;
        Shard::parse(&format!("{}/{count}", id.saturating_sub(min))).map(Some)
    }

    pub fn contains(&self, point: usize) -> bool {
        point % self.count == self.index
    }
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Manifest {
    pub config_hash: String,
    pub shard: Shard,
    pub total_points: usize,
    pub gchain_version: String,
    pub git_commit: String,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct ResultLine {
    index: usize,
    hash: String,
    row: ScatterRow,
}

/// The folder's durable state.
pub struct Production<'a> {
    pub sweep: &'a Sweep,
    pub dir: PathBuf,
    pub resume: bool,
    pub shard: Shard,
    pub stop: Option<&'a AtomicBool>,
    pub progress: bool,
}

/// What a production run ended with.
pub struct Outcome {
    pub done: usize,
    pub in_shard: usize,
    pub skipped: usize,
    pub interrupted: bool,
    pub manifest: Manifest,
}

/// A hash of everything that determines one point's row.
pub fn point_hash(sweep: &Sweep, setup: &ScatterSetup) -> String {
    let key = serde_json::json!({
        "setup": setup,
        "integration": sweep.integration,
        "noise": sweep.noise,
        "separation": sweep.separation.name(),
        "sample_dt": sweep.sample_dt,
    });
    Sha256::digest(key.to_string().as_bytes()).iter().map(|b| format!("{b:02x}")).collect()
}

/// Reads results.jsonl, ignoring a torn last line; returns the lines and the length of
/// the intact prefix.
fn read_results(path: &Path) -> Result<(Vec<ResultLine>, u64)> {
    let text = match fs::read(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((vec![], 0)),
        Err(e) => return Err(Error::io(path, e)),
    };
    let mut out = Vec::new();
    let mut intact = 0u64;
    for chunk in text.split_inclusive(|&b| b == b'\n') {
        if !chunk.ends_with(b"\n") {
            break;
        }
        match serde_json::from_slice::<ResultLine>(chunk) {
            Ok(line) => out.push(line),
            Err(_) => break,
        }
        intact += chunk.len() as u64;
    }
    Ok((out, intact))
}

fn read_manifest(dir: &Path) -> Result<Option<Manifest>> {
    let path = dir.join("manifest.json");
    match fs::read_to_string(&path) {
        Ok(t) => serde_json::from_str(&t).map(Some).map_err(|e| Error::io(&path, e.into())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(Error::io(&path, e)),
    }
}

fn write_series(dir: &Path, index: usize, s: &PointSeries) -> Result<()> {
    let path = dir.join(format!("point-{index}.csv"));
    write_atomically(&path, |w| {
        writeln!(w, "t,v,v_twin").map_err(|e| Error::io(&path, e))?;
        for (k, t) in s.times.iter().enumerate() {
            let twin = s.twin.as_ref().map(|tw| tw[k].to_string()).unwrap_or_default();
            writeln!(w, "{t},{},{twin}", s.with_impurities[k]).map_err(|e| Error::io(&path, e))?;
        }
        Ok(())
    })
}

impl Production<'_> {
    /// Runs (or resumes) the sweep into the folder.
    pub fn run(&self, backend: &Backend) -> Result<Outcome> {
        let dir = &self.dir;
        crate::output::prepare_dir(dir)?;
        let resolved = ResolvedConfig::of(self.sweep);
        let setups = self.sweep.setups()?;
        let manifest = Manifest {
            config_hash: resolved.hash(),
            shard: self.shard,
            total_points: setups.len(),
            gchain_version: env!("CARGO_PKG_VERSION").into(),
            git_commit: env!("GCHAIN_GIT_COMMIT").into(),
        };
        let results_path = dir.join("results.jsonl");
        match read_manifest(dir)? {
            Some(old) if !self.resume => {
                let _ = old;
                return Err(Error::invalid(
                    "out",
                    format!("{} already holds sweep results; pass --resume to continue them, or choose another --out", dir.display()),
                ));
            }
            Some(old) if old.config_hash != manifest.config_hash || old.shard != manifest.shard => {
                return Err(Error::invalid(
                    "resume",
                    format!(
                        "refusing to resume: {} holds results of a different configuration or shard (config {}, shard {}/{}; \
                         now config {}, shard {}/{}); use another --out",
                        dir.display(),
                        &old.config_hash[..12],
                        old.shard.index,
                        old.shard.count,
                        &manifest.config_hash[..12],
                        manifest.shard.index,
                        manifest.shard.count
                    ),
                ));
            }
            _ => {}
        }
        write_atomically(&dir.join("sweep.toml"), |w| {
            w.write_all(resolved.to_toml().as_bytes()).map_err(|e| Error::io(dir.join("sweep.toml"), e))
        })?;
        write_atomically(&dir.join("manifest.json"), |w| {
            serde_json::to_writer_pretty(&mut *w, &manifest)
                .map_err(|e| Error::io(dir.join("manifest.json"), e.into()))
        })?;
        let (existing, intact) = read_results(&results_path)?;
        let hashes: Vec<String> = setups.iter().map(|s| point_hash(self.sweep, s)).collect();
        let mut rows: BTreeMap<usize, ScatterRow> = BTreeMap::new();
        for line in existing {
            if line.index < setups.len() && hashes[line.index] == line.hash {
                rows.insert(line.index, line.row);
            }
        }
        let skipped = rows.len();
        let todo: Vec<usize> =
            (0..setups.len()).filter(|&i| self.shard.contains(i) && !rows.contains_key(&i)).collect();
        let in_shard = (0..setups.len()).filter(|&i| self.shard.contains(i)).count();
        // Cut a torn last line before appending.
        let file = OpenOptions::new()
            .create(true)
            .write(true)
            .truncate(false)
            .open(&results_path)
            .map_err(|e| Error::io(&results_path, e))?;
        file.set_len(intact).map_err(|e| Error::io(&results_path, e))?;
        drop(file);
        let mut log =
            OpenOptions::new().append(true).open(&results_path).map_err(|e| Error::io(&results_path, e))?;
        let series_dir = dir.join("series");
        fs::create_dir_all(&series_dir).map_err(|e| Error::io(&series_dir, e))?;
        let bar = if self.progress {
            indicatif::ProgressBar::new(todo.len() as u64)
        } else {
            indicatif::ProgressBar::hidden()
        };
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} points, {msg} [{elapsed} elapsed, eta {eta}]",
            )
            .expect("the progress template is valid"),
        );
        let start = std::time::Instant::now();
        let mut grain_steps = 0.0f64;
        let per_point =
            if self.sweep.separation == crate::experiment::scatter::Separation::Twin { 2.0 } else { 1.0 };
        let complete = self.sweep.run_points(backend, &setups, &todo, self.stop, |finished| {
            let mut text = String::new();
            for (i, row, series) in finished {
                write_series(&series_dir, i, &series)?;
                let s = &setups[i];
                grain_steps += per_point * s.spec.grains as f64 * (s.t_end / self.sweep.integration.dt);
                text.push_str(
                    &serde_json::to_string(&ResultLine {
                        index: i,
                        hash: hashes[i].clone(),
                        row: row.clone(),
                    })
                    .expect("rows serialise"),
                );
                text.push('\n');
                rows.insert(i, row);
                bar.inc(1);
            }
            log.write_all(text.as_bytes())
                .and_then(|()| log.sync_data())
                .map_err(|e| Error::io(&results_path, e))?;
            let ordered: Vec<&ScatterRow> = rows.values().collect();
            write_rows(&dir.join("scatter.csv"), &ordered)?;
            bar.set_message(format!("{:.2e} grain-steps/s", grain_steps / start.elapsed().as_secs_f64()));
            Ok(())
        })?;
        bar.finish_and_clear();
        let ordered: Vec<&ScatterRow> = rows.values().collect();
        write_rows(&dir.join("scatter.csv"), &ordered)?;
        Ok(Outcome { done: rows.len(), in_shard, skipped, interrupted: !complete, manifest })
    }
}

/// Combines shard folders into `out`; errors name missing and duplicated points.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<Vec<ScatterRow>> {
    if dirs.is_empty() {
        return Err(Error::invalid("merge", "name at least one shard folder"));
    }
    let mut manifests = Vec::new();
    for d in dirs {
        let m = read_manifest(d)?.ok_or_else(|| {
            Error::invalid("merge", format!("{} holds no manifest.json: not a sweep folder", d.display()))
        })?;
        manifests.push(m);
    }
    let first = &manifests[0];
    for (d, m) in dirs.iter().zip(&manifests) {
        if m.config_hash != first.config_hash || m.total_points != first.total_points {
            return Err(Error::invalid(
                "merge",
                format!(
                    "{} comes from a different configuration ({} vs {})",
                    d.display(),
                    &m.config_hash[..12],
                    &first.config_hash[..12]
                ),
            ));
        }
    }
    let mut by_index: BTreeMap<usize, (ScatterRow, PathBuf)> = BTreeMap::new();
    let mut duplicated = Vec::new();
    for d in dirs {
        let (lines, _) = read_results(&d.join("results.jsonl"))?;
        for line in lines {
            if let Some((_, other)) = by_index.get(&line.index) {
                duplicated.push(format!("point {} in {} and {}", line.index, other.display(), d.display()));
            } else {
                by_index.insert(line.index, (line.row, d.clone()));
            }
        }
    }
    if !duplicated.is_empty() {
        return Err(Error::invalid("merge", format!("duplicated points: {}", duplicated.join("; "))));
    }
    let missing: Vec<usize> = (0..first.total_points).filter(|i| !by_index.contains_key(i)).collect();
    if !missing.is_empty() {
        let shards: std::collections::BTreeSet<String> = missing
            .iter()
            .map(|&i| {
                let count = first.shard.count;
                format!("{}/{}", i % count, count)
            })
            .collect();
        return Err(Error::invalid(
            "merge",
            format!(
                "{} of {} points are missing (first: {:?}); shards without them: {}",
                missing.len(),
                first.total_points,
                &missing[..missing.len().min(8)],
                shards.into_iter().collect::<Vec<_>>().join(", ")
            ),
        ));
    }
    fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let rows: Vec<ScatterRow> = by_index.into_values().map(|(r, _)| r).collect();
    write_rows(&out.join("scatter.csv"), &rows)?;
    fs::copy(dirs[0].join("sweep.toml"), out.join("sweep.toml"))
        .map_err(|e| Error::io(out.join("sweep.toml"), e))?;
    Ok(rows)
}
