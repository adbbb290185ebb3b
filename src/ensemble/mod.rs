//! The front door: an [`Ensemble`] (the chains, the plan, where to run, how many chains
//! to verify) runs into [`Results`] in memory. The command line, the experiments and the
//! durable folders ([`crate::durable`]) all call it; writers ([`crate::io`]) take its
//! [`Results`] and run nothing.

mod results;
mod spec;

pub use results::{ChainResult, ProbeArray, Provenance, Results};
pub use spec::{EnsembleSpec, ResolvedRun, MAX_CHAINS, RUN_AXES};

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

use crate::backend::{Backend, BackendChoice, BackendInfo, Chosen};
use crate::error::Result;
use crate::integrate::Method;
use crate::model::{Chain, ChainSpec};
use crate::progress::{UnderWay, Watch};
use crate::real::Precision;
use crate::simulate::verify::{pick_chains, verify_chain, Verification};
use crate::simulate::{cpu, ChainRecord, RunPlan};

/// Chains to integrate, how, and where: the one call a program makes.
///
/// Build it from the axes of an [`EnsembleSpec`] (their cartesian product, zipped
/// groups varying together) or from explicit chains, adjust the plan with the builder
/// methods, then [`Ensemble::run`]. See the crate's front page for an example.
#[derive(Clone, Debug)]
pub struct Ensemble {
    /// The axes the chains came from, when they came from axes (run.toml records them).
    pub spec: Option<EnsembleSpec>,
    /// Every chain, in ensemble order (validated when built from axes).
    pub chains: Vec<ChainSpec>,
    pub plan: RunPlan,
    pub backend: BackendChoice,
    /// GPU adapter name substring.
    pub adapter: Option<String>,
    /// Where the adapter lacks f64 shaders, run in f32 instead of refusing.
    pub f32_fallback: bool,
    /// How many chains to re-run on the Bulirsch-Stoer reference and compare.
    pub verify: usize,
    /// Once set (from another thread, e.g. on Ctrl-C), the run ends soon with
    /// [`crate::Error::Interrupted`].
    pub stop: Option<Arc<AtomicBool>>,
}

impl Ensemble {
    /// The chains of `spec` (validated), with the default plan, on `auto`.
    pub fn new(spec: &EnsembleSpec) -> Result<Ensemble> {
        let chains = spec.chains()?;
        Ok(Ensemble { spec: Some(spec.clone()), ..Ensemble::of_chains(chains) })
    }

    /// Explicit chains (validated when the ensemble is prepared).
    pub fn of_chains(chains: Vec<ChainSpec>) -> Ensemble {
        Ensemble {
            spec: None,
            chains,
            plan: RunPlan::default(),
            backend: BackendChoice::Auto,
            adapter: None,
            f32_fallback: false,
            verify: 0,
            stop: None,
        }
    }

    pub fn plan(mut self, plan: RunPlan) -> Ensemble {
        self.plan = plan;
        self
    }

    pub fn method(mut self, method: Method) -> Ensemble {
        self.plan.integration.method = method;
        self
    }

    pub fn precision(mut self, precision: Precision) -> Ensemble {
        self.plan.integration.precision = precision;
        self
    }

    /// Fixed step (first guess for Bulirsch-Stoer) \[time\].
    pub fn dt(mut self, dt: f64) -> Ensemble {
        self.plan.integration.dt = dt;
        self
    }

    /// End time \[time\].
    pub fn t_end(mut self, t_end: f64) -> Ensemble {
        self.plan.integration.t_end = t_end;
        self
    }

    /// Probe grains (1 = top).
    pub fn probes(mut self, grains: &[usize]) -> Ensemble {
        self.plan.observation.probes = grains.to_vec();
        self
    }

    /// Probe sampling interval \[time\], a multiple of dt for the fixed-step schemes.
    pub fn sample_dt(mut self, sample_dt: f64) -> Ensemble {
        self.plan.observation.sample_dt = sample_dt;
        self
    }

    pub fn backend(mut self, backend: BackendChoice) -> Ensemble {
        self.backend = backend;
        self
    }

    /// Re-run up to `chains` chains on the CPU reference and compare ([`Results::verification`]).
    pub fn verify(mut self, chains: usize) -> Ensemble {
        self.verify = chains;
        self
    }

    /// Ends the run soon after `flag` is set, with [`crate::Error::Interrupted`].
    pub fn stop_on(mut self, flag: Arc<AtomicBool>) -> Ensemble {
        self.stop = Some(flag);
        self
    }

    /// Validates the plan, then each chain against it.
    pub fn prepare(&self) -> Result<Vec<Chain>> {
        cpu::prepare(&self.chains, &self.plan)
    }

    /// Opens the backend for the prepared `chains`. With `f32_fallback`, `self.plan` is
    /// lowered to f32 where the adapter lacks f64.
    pub fn open_backend(&mut self, chains: &[Chain]) -> Result<Chosen> {
        Backend::choose(self.backend, self.adapter.as_deref(), self.f32_fallback, chains, &mut self.plan)
    }

    /// Prepares, opens the backend, runs every chain and verifies the chosen ones.
    pub fn run(mut self) -> Result<Results> {
        let chains = self.prepare()?;
        let chosen = self.open_backend(&chains)?;
        let mut results = self.run_prepared(&chosen.backend, &chains, self.own_watch())?;
        results.notes = chosen.notes;
        Ok(results)
    }

    /// Like [`Ensemble::run`], on a backend already open.
    pub fn run_on(&self, backend: &Backend) -> Result<Results> {
        self.run_watched(backend, self.own_watch())
    }

    /// Like [`Ensemble::run_on`], watched by `watch` (its stop flag and its count) in place
    /// of the ensemble's own stop flag: how a loop that runs ensembles one after another
    /// (a sweep's groups) passes on its own.
    pub fn run_watched(&self, backend: &Backend, watch: Watch<'_>) -> Result<Results> {
        let chains = self.prepare()?;
        self.run_prepared(backend, &chains, watch)
    }

    fn run_prepared(&self, backend: &Backend, chains: &[Chain], watch: Watch<'_>) -> Result<Results> {
        self.plan.validate_memory(chains.iter().map(Chain::grains))?;
        let start = Instant::now();
        let all: Vec<usize> = (0..chains.len()).collect();
        let records = self.run_chains(backend, chains, &all, watch)?;
        let wall = start.elapsed().as_secs_f64();
        let verification = self.verification(chains, &records);
        let mut results = self.results(records, backend.info(&self.plan.integration), wall);
        results.verification = verification;
        Ok(results)
    }

    /// Runs the chains `indices` (of the prepared `chains`) on `backend`, counting how far
    /// they have come in `under_way`; each record carries its ensemble index.
    pub fn run_batch(
        &self,
        backend: &Backend,
        chains: &[Chain],
        indices: &[usize],
        under_way: Option<&UnderWay>,
    ) -> Result<Vec<ChainRecord>> {
        self.run_chains(backend, chains, indices, Watch { under_way, ..self.own_watch() })
    }

    /// What a run of the ensemble's own is watched by: its stop flag.
    fn own_watch(&self) -> Watch<'_> {
        Watch { stop: self.stop.as_deref(), under_way: None }
    }

    fn run_chains(
        &self,
        backend: &Backend,
        chains: &[Chain],
        indices: &[usize],
        watch: Watch<'_>,
    ) -> Result<Vec<ChainRecord>> {
        let batch: Vec<Chain> = indices.iter().map(|&i| chains[i].clone()).collect();
        let mut records = backend.run(&batch, &self.plan, watch)?;
        for (record, &i) in records.iter_mut().zip(indices) {
            record.chain = i;
        }
        Ok(records)
    }

    /// Checks up to [`Ensemble::verify`] of the finished `records` against the CPU's
    /// Bulirsch-Stoer reference (the first, the last, the strongest impulse, ...).
    pub fn verification(&self, chains: &[Chain], records: &[ChainRecord]) -> Vec<Verification> {
        if self.verify == 0 {
            return Vec::new();
        }
        let finished: Vec<Chain> = records.iter().map(|r| chains[r.chain].clone()).collect();
        pick_chains(&finished, self.verify)
            .into_iter()
            .map(|k| verify_chain(&finished[k], &self.plan, &records[k]))
            .collect()
    }

    /// The results of finished `records` (any subset of the chains, by ensemble index).
    pub fn results(&self, records: Vec<ChainRecord>, backend: BackendInfo, wall_time_s: f64) -> Results {
        Results::assemble(
            self.chains.clone(),
            self.plan.clone(),
            records,
            Provenance::new(backend, wall_time_s),
        )
    }
}
