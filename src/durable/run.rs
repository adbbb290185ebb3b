//! `run` ensembles in a durable folder: `run.toml` (the resolved axes and plan),
//! `manifest.json`, `results.jsonl` (one chain record per line, appended as each batch
//! of chains finishes), and the files of [`crate::io::run`], written once from every
//! finished chain at the end.

use std::path::{Path, PathBuf};

use crate::backend::{Backend, BackendInfo};
use crate::durable::{hash_hex, merge, Done, Durable, Job};
use crate::ensemble::{Ensemble, ResolvedRun, Results};
use crate::error::{Error, Result};
use crate::io::Format;
use crate::model::Chain;
use crate::simulate::ChainRecord;

/// How a durable run went.
pub struct RunOutcome {
    /// Every finished chain of this shard (resumed ones included), verified unless interrupted.
    pub results: Results,
    /// Chains found finished in the folder and reused.
    pub resumed: usize,
    /// Grain-steps integrated by this run (resumed chains excluded).
    pub grain_steps: f64,
    pub interrupted: bool,
    pub files: Vec<PathBuf>,
}

/// An [`Ensemble`] run in batches into a durable folder.
pub struct DurableRun<'a> {
    pub ensemble: &'a Ensemble,
    pub durable: Durable<'a>,
    /// Chains per batch; each finished batch is saved before the next starts.
    pub batch: usize,
}

impl DurableRun<'_> {
    /// Runs (or resumes) the prepared `chains` of the ensemble on `backend`.
    pub fn run(&self, chains: &[Chain], backend: &Backend) -> Result<RunOutcome> {
        let ensemble = self.ensemble;
        ensemble.plan.validate_memory(self.durable.shard.of(chains).map(Chain::grains))?;
        let spec = ensemble.spec.clone().ok_or_else(|| {
            Error::invalid(
                "ensemble",
                "a durable run records its axes in run.toml: build it with Ensemble::new",
            )
        })?;
        let config = ResolvedRun { ensemble: spec, plan: ensemble.plan.clone() }.to_toml();
        let job = Job { kind: "run", config_file: "run.toml", config: &config, items: chains.len() };
        let plan_json = serde_json::to_string(&ensemble.plan).expect("plans serialise");
        let hash = |i: usize| {
            let spec = serde_json::to_string(&ensemble.chains[i]).expect("specs serialise");
            hash_hex(format!("{spec}|{plan_json}").as_bytes())
        };
        let start = std::time::Instant::now();
        let finished = self.durable.drive(
            &job,
            "chains",
            hash,
            |todo| todo.chunks(self.batch.max(1)).map(<[usize]>::to_vec).collect(),
            |batch, under_way| {
                let records = ensemble.run_batch(backend, chains, batch, Some(under_way))?;
                let grain_steps =
                    records.iter().map(|r| r.stats.steps as f64 * chains[r.chain].grains() as f64).sum();
                Ok(Done { items: records.into_iter().map(|r| (r.chain, r)).collect(), grain_steps })
            },
            |_| Ok(()),
        )?;
        let wall = start.elapsed().as_secs_f64();
        let records: Vec<ChainRecord> = finished.items.into_values().collect();
        let verification =
            if finished.interrupted { Vec::new() } else { ensemble.verification(chains, &records) };
        let mut results = ensemble.results(records, backend.info(&ensemble.plan.integration), wall);
        results.verification = verification;
        let files = crate::io::write_run(&self.durable.dir, &results, self.durable.format)?;
        Ok(RunOutcome {
            results,
            resumed: finished.resumed,
            grain_steps: finished.grain_steps,
            interrupted: finished.interrupted,
            files,
        })
    }
}

/// Combines the folders of a sharded run into `out`, rewriting its output files in `format`.
pub fn merge_run(dirs: &[PathBuf], out: &Path, format: Format) -> Result<Vec<PathBuf>> {
    let (_, records) = merge::<ChainRecord>(dirs, "run", "run.toml", out)?;
    let resolved = ResolvedRun::read(&out.join("run.toml"))?;
    let ensemble = Ensemble::new(&resolved.ensemble)?.plan(resolved.plan);
    // The shards may have run on different hardware, each resolving "auto" its own way
    // (their own run.json says how), so the merged record keeps what the plan asked.
    let info = BackendInfo {
        backend: "merged".into(),
        device: format!("{} shard folder(s)", dirs.len()),
        forces: ensemble.plan.integration.forces.name().into(),
    };
    let results = ensemble.results(records.into_values().collect(), info, 0.0);
    crate::io::write_run(out, &results, format)
}
