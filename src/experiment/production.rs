//! Production scatter sweeps: a [`Sweep`] run by the durable driver ([`Durable::drive`])
//! into a folder: `sweep.toml` (the resolved configuration; it parses back as a sweep
//! file), `manifest.json`, `results.jsonl` (one line per finished point), `scatter.csv`
//! (the finished rows in point order, rewritten atomically after each group) and
//! `series/point-<index>.csv` (the probe series behind each row), and `run.json` (version,
//! backend, manifest, the sweep, how many points are done) at the end.
//!
//! Each point's line carries a hash of everything that determines its row, so a resumed
//! run recomputes nothing that is already known and nothing that has changed.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::backend::{Backend, BackendInfo};
use crate::durable::{hash_hex, merge, Done, Durable, Finished, Job, Manifest};
use crate::error::Result;
use crate::experiment::files::{write_point_series, write_scatter};
use crate::experiment::scatter::{ScatterRow, ScatterSetup, Separation};
use crate::experiment::sweep::{ResolvedConfig, Sweep};
use crate::progress::Watch;
use crate::real::Precision;

/// A sweep folder's `run.json`.
#[derive(Serialize)]
struct SweepJson<'a> {
    gchain_version: &'static str,
    git_commit: &'static str,
    backend: BackendInfo,
    precision: Precision,
    manifest: &'a Manifest,
    sweep: &'a Sweep,
    points_done: usize,
    points_in_shard: usize,
    points_resumed: usize,
    complete: bool,
    wall_time_s: f64,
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

/// Runs (or resumes) `sweep` into `durable`'s folder on `backend`.
pub fn run(sweep: &Sweep, durable: &Durable, backend: &Backend) -> Result<Finished<ScatterRow>> {
    let start = std::time::Instant::now();
    let config = ResolvedConfig::of(sweep).to_toml();
    let setups = sweep.setups()?;
    let job = Job { kind: "scatter", config_file: "sweep.toml", config: &config, items: setups.len() };
    let series_dir = durable.dir.join("series");
    let per_point = if sweep.separation == Separation::Twin { 2.0 } else { 1.0 };
    let scatter = durable.dir.join("scatter.csv");
    let finished = durable.drive(
        &job,
        "points",
        |i| point_hash(sweep, &setups[i]),
        |todo| sweep.groups(&setups, todo),
        // The group in flight runs to its end once the durable stop flag is set (it is
        // checked between groups), counted as it goes.
        |group, under_way| {
            // Made here, once the durable folder is open (and checked, and not refused):
            // before it, an --out that is a file failed as `series: Not a directory`.
            std::fs::create_dir_all(&series_dir).map_err(|e| crate::Error::io(&series_dir, e))?;
            let mut items = Vec::new();
            let mut grain_steps = 0.0;
            let watch = Watch { stop: None, under_way: Some(under_way) };
            for (i, row, series) in sweep.run_group(backend, &setups, group, watch)? {
                write_point_series(&series_dir, i, &series, durable.format)?;
                let s = &setups[i];
                grain_steps += per_point * s.spec.grains as f64 * (s.t_end / sweep.integration.dt);
                items.push((i, row));
            }
            Ok(Done { items, grain_steps })
        },
        |rows| write_scatter(&scatter, rows.values()),
    )?;
    write_scatter(&scatter, finished.items.values())?;
    let json = SweepJson {
        gchain_version: env!("CARGO_PKG_VERSION"),
        git_commit: env!("GCHAIN_GIT_COMMIT"),
        backend: backend.info(&sweep.integration),
        precision: sweep.integration.precision,
        manifest: &finished.manifest,
        sweep,
        points_done: finished.items.len(),
        points_in_shard: finished.in_shard,
        points_resumed: finished.resumed,
        complete: !finished.interrupted,
        wall_time_s: start.elapsed().as_secs_f64(),
    };
    crate::io::write_json(&durable.dir.join("run.json"), &json)?;
    Ok(finished)
}

/// Combines scatter shard folders into `out` (scatter.csv, sweep.toml).
pub fn merge_scatter(dirs: &[PathBuf], out: &Path) -> Result<Vec<ScatterRow>> {
    let (_, rows) = merge::<ScatterRow>(dirs, "scatter", "sweep.toml", out)?;
    let rows: Vec<ScatterRow> = rows.into_values().collect();
    write_scatter(&out.join("scatter.csv"), rows.iter())?;
    Ok(rows)
}
