//! Durable, resumable, shardable result folders, and the one driver that fills them
//! ([`Durable::drive`]), shared by `run` ensembles ([`run`]) and `scatter` sweeps
//! (`experiment::production`).
//!
//! A folder holds the resolved configuration (`config_file`), a `manifest.json` (kind,
//! configuration hash, shard, item count, version and commit) and `results.jsonl`, an
//! append-only log with one line per finished item (`index`, `hash`, `item`), synced after
//! every append. A torn last line, from a crash mid-write, is ignored and cut before the
//! next append. A resumed run skips items whose line is there with a matching hash, and a
//! folder written by another configuration or shard is refused. [`merge`] combines shard
//! folders, checking that they share one configuration and that no item is missing or
//! duplicated.

pub mod run;

use std::collections::BTreeMap;
use std::fs::{self, OpenOptions};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::error::{Error, Result};
use crate::io::write_atomically;
use crate::progress::{reporting, Progress, UnderWay};

/// SHA-256 of `bytes`, hex.
pub fn hash_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// Which part of a sweep or ensemble a process runs: items whose index is `index` modulo `count`.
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

    /// `--shard` if given, else Slurm's array task, else everything.
    pub fn resolve(flag: Option<&str>) -> Result<Shard> {
        match flag {
            Some(s) => Shard::parse(s),
            None => Ok(Shard::from_slurm()?.unwrap_or(Shard::WHOLE)),
        }
    }

    pub fn contains(&self, item: usize) -> bool {
        item % self.count == self.index
    }

    /// The items of `all` in this shard.
    pub fn of<'a, T>(&self, all: &'a [T]) -> impl Iterator<Item = &'a T> + use<'a, T> {
        let shard = *self;
        all.iter().enumerate().filter(move |(i, _)| shard.contains(*i)).map(|(_, x)| x)
    }
}

/// What a folder holds.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Manifest {
    /// "scatter" or "run".
    pub kind: String,
    pub config_hash: String,
    pub shard: Shard,
    pub total_items: usize,
    pub gchain_version: String,
    pub git_commit: String,
}

impl Manifest {
    pub fn new(kind: &str, resolved_config: &str, shard: Shard, total_items: usize) -> Manifest {
        Manifest {
            kind: kind.into(),
            config_hash: hash_hex(resolved_config.as_bytes()),
            shard,
            total_items,
            gchain_version: env!("CARGO_PKG_VERSION").into(),
            git_commit: env!("GCHAIN_GIT_COMMIT").into(),
        }
    }

    /// Whether `other` records the same job: kind, configuration and shard (whichever
    /// build wrote it).
    pub fn same_job(&self, other: &Manifest) -> bool {
        self.kind == other.kind && self.config_hash == other.config_hash && self.shard == other.shard
    }
}

/// One finished item of the log.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Line<R> {
    pub index: usize,
    pub hash: String,
    pub item: R,
}

/// The intact lines of the log at `path` (up to a torn or unreadable one, which a crash
/// mid-write leaves) and their length in bytes. Read line by line: resuming a large run
/// holds one line of its log at a time beside the records read from it, not the whole
/// log (1.1 GB of text for 435 MB of records).
fn read_log<R: DeserializeOwned>(path: &Path) -> Result<(Vec<Line<R>>, u64)> {
    let file = match fs::File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((vec![], 0)),
        Err(e) => return Err(Error::io(path, e)),
    };
    let mut reader = std::io::BufReader::new(file);
    let (mut out, mut intact, mut line) = (Vec::new(), 0u64, Vec::new());
    loop {
        line.clear();
        let n = reader.read_until(b'\n', &mut line).map_err(|e| Error::io(path, e))?;
        if n == 0 || !line.ends_with(b"\n") {
            break;
        }
        match serde_json::from_slice::<Line<R>>(&line) {
            Ok(item) => out.push(item),
            Err(_) => break,
        }
        intact += n as u64;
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

/// An open result folder.
pub struct Folder {
    pub dir: PathBuf,
    pub manifest: Manifest,
    log_path: PathBuf,
}

impl Folder {
    /// Opens `dir` for `manifest`: refuses foreign results, writes the configuration and
    /// manifest, and returns the items already finished.
    pub fn open<R: DeserializeOwned>(
        dir: &Path,
        manifest: Manifest,
        config_file: &str,
        resolved_config: &str,
        resume: bool,
    ) -> Result<(Folder, Vec<Line<R>>)> {
        crate::io::prepare_dir(dir)?;
        let log_path = dir.join("results.jsonl");
        let old = read_manifest(dir)?;
        // The complete results of this very configuration are simply reused.
        let complete = old.as_ref().is_some_and(|m| m.same_job(&manifest)) && {
            let in_shard = (0..manifest.total_items).filter(|&i| manifest.shard.contains(i)).count();
            read_log::<serde::de::IgnoredAny>(&log_path)?.0.len() >= in_shard
        };
        if resume && old.is_none() {
            // A typo in --out would otherwise start a second run without a word.
            log::warn!("{} holds no earlier results, so --resume starts the run afresh there", dir.display());
        }
        if let Some(old) = &old {
            refuse_foreign(dir, old, &manifest, complete, resume, (config_file, resolved_config))?;
        }
        let config_path = dir.join(config_file);
        write_atomically(&config_path, |w| {
            w.write_all(resolved_config.as_bytes()).map_err(|e| Error::io(&config_path, e))
        })?;
        let manifest_path = dir.join("manifest.json");
        write_atomically(&manifest_path, |w| {
            serde_json::to_writer_pretty(&mut *w, &manifest).map_err(|e| Error::io(&manifest_path, e.into()))
        })?;
        let (lines, intact) = read_log(&log_path)?;
        let file = OpenOptions::new()
            .create(true)
            .write(true)
            .truncate(false)
            .open(&log_path)
            .map_err(|e| Error::io(&log_path, e))?;
        file.set_len(intact).map_err(|e| Error::io(&log_path, e))?;
        Ok((Folder { dir: dir.to_path_buf(), manifest, log_path }, lines))
    }

    /// Appends finished items and syncs them to disk. The lines are written as they are
    /// serialised: a batch of long records as one text took twice their memory again (a
    /// line is a record's numbers in decimal). A line cut short by a crash is dropped when
    /// the folder is next opened, as it would be from a single write.
    pub fn append<R: Serialize>(&self, lines: &[Line<R>]) -> Result<()> {
        let log =
            OpenOptions::new().append(true).open(&self.log_path).map_err(|e| Error::io(&self.log_path, e))?;
        let mut w = std::io::BufWriter::new(log);
        for line in lines {
            serde_json::to_writer(&mut w, line).map_err(|e| Error::io(&self.log_path, e.into()))?;
            w.write_all(b"\n").map_err(|e| Error::io(&self.log_path, e))?;
        }
        let log = w.into_inner().map_err(|e| Error::io(&self.log_path, e.into_error()))?;
        log.sync_data().map_err(|e| Error::io(&self.log_path, e))
    }
}

/// Refuses to open `dir`, holding the results of `old`, for `manifest`: without
/// `resume`, results of the same configuration not yet `complete` (they would be
/// overwritten) or of another; with it, those of another configuration or shard. The
/// errors say how the recorded configuration differs from `resolved_config`, the text
/// of `config_file`.
fn refuse_foreign(
    dir: &Path,
    old: &Manifest,
    manifest: &Manifest,
    complete: bool,
    resume: bool,
    (config_file, resolved_config): (&str, &str),
) -> Result<()> {
    let same = old.same_job(manifest);
    if !resume && !complete && same {
        return Err(Error::invalid(
            "out",
            format!(
                "{} already holds results; pass --resume to continue them, or choose another --out",
                dir.display()
            ),
        ));
    }
    if !resume && !same {
        return Err(Error::invalid(
            "out",
            format!(
                "{} holds the results of another configuration or shard (config {}){}; choose another --out, \
                 or remove the folder to start over",
                dir.display(),
                &old.config_hash[..12],
                differences(&dir.join(config_file), resolved_config)
            ),
        ));
    }
    if resume && !same {
        return Err(Error::invalid(
            "resume",
            format!(
                "refusing to resume: {} holds results of a different configuration or shard (config {}, shard {}/{}; \
                 now config {}, shard {}/{}){}; use another --out",
                dir.display(),
                &old.config_hash[..12],
                old.shard.index,
                old.shard.count,
                &manifest.config_hash[..12],
                manifest.shard.index,
                manifest.shard.count,
                differences(&dir.join(config_file), resolved_config)
            ),
        ));
    }
    Ok(())
}

/// Where the configuration a folder holds (`old_file`) and the one now asked for differ,
/// as ": it differs in plan.integration.forces (\"small-strain\", now \"auto\"), ...", so
/// that the refusal names what to change to continue it; empty where the file is missing
/// or unreadable (the refusal stands on the hashes alone).
fn differences(old_file: &Path, now: &str) -> String {
    let parse = |text: &str| text.parse::<toml::Table>().ok();
    let Some((old, now)) = fs::read_to_string(old_file).ok().and_then(|t| parse(&t)).zip(parse(now)) else {
        return String::new();
    };
    let mut found = Vec::new();
    differing(&toml::Value::Table(old), &toml::Value::Table(now), String::new(), &mut found);
    const SHOWN: usize = 4;
    let more = found.len().saturating_sub(SHOWN);
    let mut said: Vec<String> = found.into_iter().take(SHOWN).collect();
    if more > 0 {
        said.push(format!("{more} more"));
    }
    if said.is_empty() {
        String::new()
    } else {
        format!(": it differs in {}", said.join(", "))
    }
}

/// The dotted keys under `path` whose values differ between `old` and `now`, with both.
fn differing(old: &toml::Value, now: &toml::Value, path: String, found: &mut Vec<String>) {
    let key = |k: &str| if path.is_empty() { k.to_string() } else { format!("{path}.{k}") };
    // Long lists (an axis of many values) are cut: the key is what the user needs.
    let shown = |v: Option<&toml::Value>| match v.map(|v| v.to_string()) {
        None => "absent".to_string(),
        Some(text) if text.chars().count() > 40 => {
            format!("{}...", text.chars().take(37).collect::<String>())
        }
        Some(text) => text,
    };
    match (old, now) {
        (toml::Value::Table(a), toml::Value::Table(b)) => {
            let keys: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
            for k in keys {
                match (a.get(k), b.get(k)) {
                    (Some(x), Some(y)) => differing(x, y, key(k), found),
                    (x, y) => found.push(format!("{} ({}, now {})", key(k), shown(x), shown(y))),
                }
            }
        }
        (a, b) if a != b => found.push(format!("{path} ({}, now {})", shown(Some(a)), shown(Some(b)))),
        _ => {}
    }
}

/// What kind of results `dir` holds ("run" or "scatter").
pub fn kind_of(dir: &Path) -> Result<String> {
    Ok(manifest_of(dir)?.kind)
}

/// The manifest of result folder `dir`, which must have one.
fn manifest_of(dir: &Path) -> Result<Manifest> {
    read_manifest(dir)?.ok_or_else(|| {
        Error::invalid("merge", format!("{} holds no manifest.json: not a result folder", dir.display()))
    })
}

/// The items of shard folders `dirs` of one `kind`, by index, with the shared manifest;
/// `out` is created and given the shards' configuration file `config_file`.
pub fn merge<R: DeserializeOwned>(
    dirs: &[PathBuf],
    kind: &str,
    config_file: &str,
    out: &Path,
) -> Result<(Manifest, BTreeMap<usize, R>)> {
    let first = shared_manifest(dirs, kind)?;
    let items = items_of(dirs)?;
    refuse_missing(&first, &items)?;
    fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    fs::copy(dirs[0].join(config_file), out.join(config_file))
        .map_err(|e| Error::io(out.join(config_file), e))?;
    Ok((first, items))
}

/// The manifest the shard folders `dirs` share: each holds `kind` results of one
/// configuration and item count.
fn shared_manifest(dirs: &[PathBuf], kind: &str) -> Result<Manifest> {
    if dirs.is_empty() {
        return Err(Error::invalid("merge", "name at least one shard folder"));
    }
    let mut manifests = Vec::new();
    for d in dirs {
        let m = manifest_of(d)?;
        if m.kind != kind {
            return Err(Error::invalid(
                "merge",
                format!("{} holds {} results, not {kind}", d.display(), m.kind),
            ));
        }
        manifests.push(m);
    }
    let first = manifests[0].clone();
    for (d, m) in dirs.iter().zip(&manifests) {
        if m.config_hash != first.config_hash || m.total_items != first.total_items {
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
    Ok(first)
}

/// Every item of the shards' logs by index; an index in two shards is refused.
fn items_of<R: DeserializeOwned>(dirs: &[PathBuf]) -> Result<BTreeMap<usize, R>> {
    let mut by_index: BTreeMap<usize, (R, &PathBuf)> = BTreeMap::new();
    let mut duplicated = Vec::new();
    for d in dirs {
        let (lines, _) = read_log::<R>(&d.join("results.jsonl"))?;
        for line in lines {
            if let Some((_, other)) = by_index.get(&line.index) {
                duplicated.push(format!("item {} in {} and {}", line.index, other.display(), d.display()));
            } else {
                by_index.insert(line.index, (line.item, d));
            }
        }
    }
    if !duplicated.is_empty() {
        return Err(Error::invalid("merge", format!("duplicated points: {}", duplicated.join("; "))));
    }
    Ok(by_index.into_iter().map(|(i, (r, _))| (i, r)).collect())
}

/// Refuses `items` that lack any of the job's items, naming the shards that should
/// have held them.
fn refuse_missing<R>(manifest: &Manifest, items: &BTreeMap<usize, R>) -> Result<()> {
    let missing: Vec<usize> = (0..manifest.total_items).filter(|i| !items.contains_key(i)).collect();
    if missing.is_empty() {
        return Ok(());
    }
    let count = manifest.shard.count;
    let shards: std::collections::BTreeSet<String> =
        missing.iter().map(|&i| format!("{}/{count}", i % count)).collect();
    Err(Error::invalid(
        "merge",
        format!(
            "{} of {} points are missing (first: {:?}); shards without them: {}",
            missing.len(),
            manifest.total_items,
            &missing[..missing.len().min(8)],
            shards.into_iter().collect::<Vec<_>>().join(", ")
        ),
    ))
}

/// What a durable job is: its kind, its resolved configuration (written as
/// `config_file` and hashed into the manifest) and how many items it has.
pub struct Job<'a> {
    /// "run" or "scatter".
    pub kind: &'a str,
    pub config_file: &'a str,
    pub config: &'a str,
    pub items: usize,
}

/// Items a unit of work finished, and the grain-steps it integrated.
pub struct Done<R> {
    pub items: Vec<(usize, R)>,
    pub grain_steps: f64,
}

/// How a durable job went.
pub struct Finished<R> {
    /// Every finished item of this shard, resumed ones included, by index.
    pub items: BTreeMap<usize, R>,
    /// Items found finished in the folder and reused.
    pub resumed: usize,
    /// Items of this shard.
    pub in_shard: usize,
    /// Grain-steps integrated by this run (resumed items excluded).
    pub grain_steps: f64,
    /// Stopped by `stop` before every item ran.
    pub interrupted: bool,
    pub manifest: Manifest,
}

/// Where and how a durable job runs: the folder, resume or not, the shard, a stop flag
/// checked between units of work, and where progress goes.
pub struct Durable<'a> {
    pub dir: PathBuf,
    pub resume: bool,
    pub shard: Shard,
    pub stop: Option<&'a AtomicBool>,
    pub progress: &'a dyn Progress,
    /// How the large result files are written (CSV or Parquet).
    pub format: crate::io::Format,
}

impl Durable<'_> {
    /// The one durable loop. Opens the folder for `job`, keeps the finished items whose
    /// hash (`hash(index)`) still matches, splits the pending items of the shard into
    /// units of work (`units`), runs each through `work`, appends what it finished to
    /// the log (synced) and hands every finished item so far to `checkpoint`. While a
    /// unit runs, how far `work` has counted it in the [`UnderWay`] it is handed goes to
    /// [`Progress::part`].
    pub fn drive<R: Serialize + DeserializeOwned>(
        &self,
        job: &Job,
        unit: &str,
        hash: impl Fn(usize) -> String,
        units: impl FnOnce(&[usize]) -> Vec<Vec<usize>>,
        mut work: impl FnMut(&[usize], &UnderWay) -> Result<Done<R>>,
        mut checkpoint: impl FnMut(&BTreeMap<usize, R>) -> Result<()>,
    ) -> Result<Finished<R>> {
        let manifest = Manifest::new(job.kind, job.config, self.shard, job.items);
        let (folder, existing) =
            Folder::open::<R>(&self.dir, manifest, job.config_file, job.config, self.resume)?;
        let hashes: Vec<String> = (0..job.items).map(&hash).collect();
        let mut items: BTreeMap<usize, R> = BTreeMap::new();
        for line in existing {
            if line.index < job.items && line.hash == hashes[line.index] {
                items.insert(line.index, line.item);
            }
        }
        let resumed = items.len();
        let in_shard: Vec<usize> = (0..job.items).filter(|&i| self.shard.contains(i)).collect();
        let todo: Vec<usize> = in_shard.iter().copied().filter(|i| !items.contains_key(i)).collect();
        self.progress.start(todo.len(), unit);
        let start = Instant::now();
        let mut grain_steps = 0.0;
        let mut interrupted = false;
        for batch in units(&todo) {
            if self.stop.is_some_and(|s| s.load(Ordering::SeqCst)) {
                interrupted = true;
                break;
            }
            let under_way = UnderWay::default();
            let done = reporting(self.progress, &under_way, batch.len(), || work(&batch, &under_way))?;
            grain_steps += done.grain_steps;
            let lines: Vec<Line<&R>> = done
                .items
                .iter()
                .map(|(i, item)| Line { index: *i, hash: hashes[*i].clone(), item })
                .collect();
            folder.append(&lines)?;
            let count = done.items.len();
            items.extend(done.items);
            checkpoint(&items)?;
            self.progress.advance(
                count,
                &format!("{:.2e} grain-steps/s", grain_steps / start.elapsed().as_secs_f64()),
            );
        }
        self.progress.finish();
        Ok(Finished {
            items,
            resumed,
            in_shard: in_shard.len(),
            grain_steps,
            interrupted,
            manifest: folder.manifest,
        })
    }
}
