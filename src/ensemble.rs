//! `run` ensembles: the chains of a product of parameter lists ([`EnsembleSpec`]), run
//! in batches into a durable folder ([`crate::durable`]): `run.toml` (the resolved
//! configuration), `manifest.json`, `results.jsonl` (one chain record per line, appended
//! as each batch finishes), and the output files of [`crate::output`] rewritten from all
//! finished chains after every batch.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use serde::{Deserialize, Serialize};

use crate::backend::Backend;
use crate::durable::{hash_hex, Folder, Line, Manifest, Shard};
use crate::error::{Error, Result};
use crate::model::{ChainSpec, Impurities};
use crate::output::{self, BackendInfo};
use crate::simulate::{cpu, ChainRecord, RunPlan};

/// Names of the ensemble axes, as in flags, run files and `zip` groups.
pub const RUN_AXES: [&str; 8] =
    ["grains", "exponent", "eta", "gravity", "impurity_count", "impurity_mass", "impurity_depth", "impulse"];

/// Most chains one ensemble may hold.
pub const MAX_CHAINS: usize = 10_000_000;

/// The parameter lists of an ensemble; its chains are their product (zipped groups vary together).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnsembleSpec {
    pub grains: Vec<usize>,
    pub exponent: Vec<f64>,
    pub eta: Vec<f64>,
    pub gravity: Vec<f64>,
    pub impurity_count: Vec<usize>,
    pub impurity_mass: Vec<f64>,
    pub impurity_depth: Vec<usize>,
    pub impulse: Vec<f64>,
    pub zip: Vec<Vec<String>>,
    /// Everything not swept: grain mass, diameter, impulse grain, bottom.
    pub base: ChainSpec,
}

impl Default for EnsembleSpec {
    fn default() -> Self {
        let d = ChainSpec::default();
        EnsembleSpec {
            grains: vec![d.grains],
            exponent: vec![d.exponent],
            eta: vec![d.eta],
            gravity: vec![d.gravity],
            impurity_count: vec![d.impurities.count],
            impurity_mass: vec![d.impurities.mass],
            impurity_depth: vec![d.impurities.depth],
            impulse: vec![d.impulse],
            zip: vec![],
            base: d,
        }
    }
}

impl EnsembleSpec {
    /// The chains, in a fixed order (the axes of [`RUN_AXES`], last fastest), each validated.
    pub fn chains(&self) -> Result<Vec<ChainSpec>> {
        let lens = [
            self.grains.len(),
            self.exponent.len(),
            self.eta.len(),
            self.gravity.len(),
            self.impurity_count.len(),
            self.impurity_mass.len(),
            self.impurity_depth.len(),
            self.impulse.len(),
        ];
        let names: Vec<String> = RUN_AXES.iter().map(|n| n.replace('_', "-")).collect();
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        let zip: Vec<Vec<String>> =
            self.zip.iter().map(|g| g.iter().map(|n| n.replace('_', "-")).collect()).collect();
        let indices = crate::axes::product(&lens, &names, &zip, MAX_CHAINS)
            .map_err(|(k, why)| Error::invalid(&k, why))?;
        indices
            .into_iter()
            .map(|i| {
                let spec = ChainSpec {
                    grains: self.grains[i[0]],
                    exponent: self.exponent[i[1]],
                    eta: self.eta[i[2]],
                    gravity: self.gravity[i[3]],
                    impurities: Impurities {
                        count: self.impurity_count[i[4]],
                        mass: self.impurity_mass[i[5]],
                        depth: self.impurity_depth[i[6]],
                    },
                    impulse: self.impulse[i[7]],
                    ..self.base.clone()
                };
                spec.validate()?;
                Ok(spec)
            })
            .collect()
    }
}

/// The resolved configuration of a run, as written to `run.toml`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ResolvedRun {
    pub ensemble: EnsembleSpec,
    pub plan: RunPlan,
}

impl ResolvedRun {
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("the resolved run serialises")
    }

    /// Reads a `run.toml` written by a run.
    pub fn read(path: &Path) -> Result<ResolvedRun> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        toml::from_str(&text)
            .map_err(|e| Error::invalid("config", format!("{}: {}", path.display(), e.message())))
    }
}

/// How a durable run went.
pub struct RunOutcome {
    pub records: Vec<ChainRecord>,
    pub resumed: usize,
    /// Grain-steps integrated by this run (resumed chains excluded).
    pub grain_steps: f64,
    pub interrupted: bool,
    pub manifest: Manifest,
    pub files: Vec<PathBuf>,
}

/// A run of an ensemble into a folder.
pub struct DurableRun<'a> {
    pub resolved: &'a ResolvedRun,
    pub chains: &'a [ChainSpec],
    pub dir: PathBuf,
    pub resume: bool,
    pub shard: Shard,
    /// Chains per batch; each finished batch is saved before the next starts.
    pub batch: usize,
    pub stop: Option<&'a AtomicBool>,
    pub progress: bool,
}

impl DurableRun<'_> {
    pub fn run(&self, backend: &Backend, info: &BackendInfo) -> Result<RunOutcome> {
        let plan = &self.resolved.plan;
        let toml = self.resolved.to_toml();
        let manifest = Manifest::new("run", &toml, self.shard, self.chains.len());
        let (folder, existing) =
            Folder::open::<ChainRecord>(&self.dir, manifest, "run.toml", &toml, self.resume)?;
        let plan_json = serde_json::to_string(plan).expect("plans serialise");
        let hash = |i: usize| {
            hash_hex(
                format!("{}|{plan_json}", serde_json::to_string(&self.chains[i]).expect("specs serialise"))
                    .as_bytes(),
            )
        };
        let mut done: BTreeMap<usize, ChainRecord> = BTreeMap::new();
        for line in existing {
            if line.index < self.chains.len() && line.hash == hash(line.index) {
                done.insert(line.index, line.item);
            }
        }
        let resumed = done.len();
        let todo: Vec<usize> =
            (0..self.chains.len()).filter(|&i| self.shard.contains(i) && !done.contains_key(&i)).collect();
        let bar = crate::experiment::production::progress_bar(self.progress, todo.len(), "chains");
        let start = std::time::Instant::now();
        let mut grain_steps = 0.0;
        let mut interrupted = false;
        for batch in todo.chunks(self.batch.max(1)) {
            if self.stop.is_some_and(|s| s.load(Ordering::SeqCst)) {
                interrupted = true;
                break;
            }
            let specs: Vec<ChainSpec> = batch.iter().map(|&i| self.chains[i].clone()).collect();
            let chains = cpu::prepare(&specs, plan)?;
            let mut records = backend.run(&chains, plan)?;
            let mut lines = Vec::new();
            for (record, &i) in records.iter_mut().zip(batch) {
                record.chain = i;
                grain_steps += record.stats.steps as f64 * self.chains[i].grains as f64;
                lines.push(Line { index: i, hash: hash(i), item: record.clone() });
            }
            folder.append(&lines)?;
            for (record, &i) in records.into_iter().zip(batch) {
                done.insert(i, record);
            }
            bar.inc(batch.len() as u64);
            bar.set_message(format!("{:.2e} grain-steps/s", grain_steps / start.elapsed().as_secs_f64()));
        }
        bar.finish_and_clear();
        // The log is the durable record; the output files are rebuilt from it once.
        let records: Vec<ChainRecord> = done.into_values().collect();
        let files =
            output::write_run(&self.dir, self.chains, plan, &records, info, start.elapsed().as_secs_f64())?;
        Ok(RunOutcome { records, resumed, grain_steps, interrupted, manifest: folder.manifest, files })
    }
}

/// Combines the folders of a sharded run into `out`, rewriting its output files.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<Vec<PathBuf>> {
    let (_, records) = crate::durable::merge::<ChainRecord>(dirs, "run")?;
    let resolved = ResolvedRun::read(&dirs[0].join("run.toml"))?;
    let chains = resolved.ensemble.chains()?;
    let records: Vec<ChainRecord> = records.into_values().collect();
    let info = BackendInfo { backend: "merged".into(), device: format!("{} shard folder(s)", dirs.len()) };
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    std::fs::copy(dirs[0].join("run.toml"), out.join("run.toml"))
        .map_err(|e| Error::io(out.join("run.toml"), e))?;
    output::write_run(out, &chains, &resolved.plan, &records, &info, 0.0)
}
