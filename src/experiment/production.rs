//! Production scatter sweeps: a [`Sweep`] run into a durable folder ([`crate::durable`]):
//! `sweep.toml` (the resolved configuration; it parses back as a sweep file),
//! `manifest.json`, `results.jsonl` (one line per finished point), `scatter.csv` (the
//! finished rows in point order, rewritten atomically after each group) and
//! `series/point-<index>.csv` (the probe series behind each row: `t,v,v_twin`).
//!
//! Each point's line carries a hash of everything that determines its row, so a resumed
//! run recomputes nothing that is already known and nothing that has changed.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use crate::backend::Backend;
use crate::config::ResolvedConfig;
use crate::durable::{hash_hex, Folder, Line, Manifest, Shard};
use crate::error::{Error, Result};
use crate::experiment::files::write_rows;
use crate::experiment::scatter::{ScatterRow, ScatterSetup, Separation};
use crate::experiment::sweep::{PointSeries, Sweep};
use crate::output::write_atomically;

/// A scatter sweep run into a folder.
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
    hash_hex(key.to_string().as_bytes())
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

/// A progress bar on stderr when `shown`, else a hidden one.
pub fn progress_bar(shown: bool, len: usize, unit: &str) -> indicatif::ProgressBar {
    let bar = if shown { indicatif::ProgressBar::new(len as u64) } else { indicatif::ProgressBar::hidden() };
    bar.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{{bar:40}} {{pos}}/{{len}} {unit}, {{msg}} [{{elapsed}} elapsed, eta {{eta}}]"
        ))
        .expect("the progress template is valid"),
    );
    bar
}

impl Production<'_> {
    /// Runs (or resumes) the sweep into the folder.
    pub fn run(&self, backend: &Backend) -> Result<Outcome> {
        let resolved = ResolvedConfig::of(self.sweep).to_toml();
        let setups = self.sweep.setups()?;
        let manifest = Manifest::new("scatter", &resolved, self.shard, setups.len());
        let (folder, existing) =
            Folder::open::<ScatterRow>(&self.dir, manifest, "sweep.toml", &resolved, self.resume)?;
        let hashes: Vec<String> = setups.iter().map(|s| point_hash(self.sweep, s)).collect();
        let mut rows: BTreeMap<usize, ScatterRow> = BTreeMap::new();
        for line in existing {
            if line.index < setups.len() && hashes[line.index] == line.hash {
                rows.insert(line.index, line.item);
            }
        }
        let skipped = rows.len();
        let todo: Vec<usize> =
            (0..setups.len()).filter(|&i| self.shard.contains(i) && !rows.contains_key(&i)).collect();
        let in_shard = (0..setups.len()).filter(|&i| self.shard.contains(i)).count();
        let series_dir = self.dir.join("series");
        std::fs::create_dir_all(&series_dir).map_err(|e| Error::io(&series_dir, e))?;
        let bar = progress_bar(self.progress, todo.len(), "points");
        let start = std::time::Instant::now();
        let mut grain_steps = 0.0f64;
        let per_point = if self.sweep.separation == Separation::Twin { 2.0 } else { 1.0 };
        let complete = self.sweep.run_points(backend, &setups, &todo, self.stop, |finished| {
            let mut lines = Vec::new();
            for (i, row, series) in finished {
                write_series(&series_dir, i, &series)?;
                let s = &setups[i];
                grain_steps += per_point * s.spec.grains as f64 * (s.t_end / self.sweep.integration.dt);
                lines.push(Line { index: i, hash: hashes[i].clone(), item: row.clone() });
                rows.insert(i, row);
                bar.inc(1);
            }
            folder.append(&lines)?;
            write_rows(&self.dir.join("scatter.csv"), &rows.values().collect::<Vec<_>>())?;
            bar.set_message(format!("{:.2e} grain-steps/s", grain_steps / start.elapsed().as_secs_f64()));
            Ok(())
        })?;
        bar.finish_and_clear();
        write_rows(&self.dir.join("scatter.csv"), &rows.values().collect::<Vec<_>>())?;
        Ok(Outcome { done: rows.len(), in_shard, skipped, interrupted: !complete, manifest: folder.manifest })
    }
}

/// Combines scatter shard folders into `out` (scatter.csv, sweep.toml).
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<Vec<ScatterRow>> {
    let (_, rows) = crate::durable::merge::<ScatterRow>(dirs, "scatter")?;
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let rows: Vec<ScatterRow> = rows.into_values().collect();
    write_rows(&out.join("scatter.csv"), &rows)?;
    std::fs::copy(dirs[0].join("sweep.toml"), out.join("sweep.toml"))
        .map_err(|e| Error::io(out.join("sweep.toml"), e))?;
    Ok(rows)
}
