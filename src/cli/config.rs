//! Resolves raw arguments into a validated [`RunConfig`]: the ensemble of chain specs
//! (the cartesian product of list-valued parameters) and the run plan.

use std::path::PathBuf;

use gchain::backend::BackendChoice;
use gchain::config;
use gchain::durable::Shard;
use gchain::ensemble::EnsembleSpec;
use gchain::integrate::Method;
use gchain::model::{Bottom, ChainSpec};
use gchain::simulate::{Integration, Observation, RunPlan};
use gchain::{Error, Precision, Result};

use crate::cli::args::{BackendArg, BottomArg, ChainArgs, MethodArg, PrecisionArg, RunArgs};

/// Snapshot times when none are given: the four panels of the paper's Fig. 1.
pub const DEFAULT_SNAPSHOTS: [f64; 4] = [5.0, 10.0, 15.0, 20.0];

/// A validated `gchain run`.
#[derive(Clone, Debug)]
pub struct RunConfig {
    pub chains: Vec<ChainSpec>,
    pub ensemble: EnsembleSpec,
    pub resume: bool,
    pub shard: Shard,
    pub batch: usize,
    pub plan: RunPlan,
    pub backend: BackendChoice,
    pub adapter: Option<String>,
    pub f32_fallback: bool,
    pub verify: usize,
    pub out: PathBuf,
}

/// The ensemble of the list-valued chain flags.
pub fn ensemble(a: &ChainArgs) -> EnsembleSpec {
    EnsembleSpec {
        grains: a.grains.clone(),
        exponent: a.exponent.clone(),
        eta: a.eta.clone(),
        gravity: a.gravity.clone(),
        impurity_count: a.impurity_count.clone(),
        impurity_mass: a.impurity_mass.clone(),
        impurity_depth: a.impurity_depth.clone(),
        impulse: a.impulse.clone(),
        zip: vec![],
        base: ChainSpec {
            grain_mass: a.grain_mass,
            diameter: a.diameter,
            impulse_grain: a.impulse_grain,
            bottom: match a.bottom {
                BottomArg::Wall => Bottom::Wall,
                BottomArg::Free => Bottom::Free,
            },
            ..ChainSpec::default()
        },
    }
}

/// The backend a config file's `[run] backend = "..."` names.
pub fn backend_named(path: &std::path::Path, name: &str) -> Result<BackendArg> {
    use clap::ValueEnum;
    BackendArg::from_str(name, false)
        .map_err(|_| Error::invalid("backend", format!("{}: {name:?}: use auto, cpu or gpu", path.display())))
}

pub fn backend_choice(b: BackendArg) -> BackendChoice {
    match b {
        BackendArg::Auto => BackendChoice::Auto,
        BackendArg::Cpu => BackendChoice::Cpu,
        BackendArg::Gpu => BackendChoice::Gpu,
    }
}

impl RunConfig {
    /// Resolves the flags, on top of the run file when `--config` is given (only flags
    /// given on the command line, as `explicit` tells, override the file).
    pub fn from_args(a: &RunArgs, explicit: &dyn Fn(&str) -> bool) -> Result<RunConfig> {
        let flags_ensemble = ensemble(&a.chain);
        let flags_plan = RunPlan {
            integration: Integration {
                method: match a.method {
                    MethodArg::Verlet => Method::Verlet,
                    MethodArg::Rk4 => Method::Rk4,
                    MethodArg::Bs => Method::Bs,
                },
                precision: match a.precision {
                    PrecisionArg::F32 => Precision::F32,
                    PrecisionArg::F64 => Precision::F64,
                },
                dt: a.dt,
                rtol: a.rtol,
                atol: a.atol,
                t_end: a.t_end,
                allow_unstable: a.allow_unstable,
            },
            observation: Observation {
                probes: a.probe.clone(),
                sample_dt: a.sample_dt,
                snapshot_times: if a.snapshot_at.is_empty() {
                    DEFAULT_SNAPSHOTS.iter().cloned().filter(|&t| t <= a.t_end).collect()
                } else {
                    a.snapshot_at.clone()
                },
                energy_dt: Some(a.energy_dt),
            },
        };
        let mut backend = backend_choice(a.backend);
        let mut adapter = a.adapter.clone();
        let mut out = a.out.clone();
        let (ensemble, plan) = match &a.config {
            None => (flags_ensemble, flags_plan),
            Some(path) => {
                let (mut e, mut p, run) =
                    config::load_run(path, EnsembleSpec::default(), RunPlan::default())?;
                macro_rules! over {
                    ($($id:literal => $dst:expr, $src:expr;)*) => {$(if explicit($id) { $dst = $src.clone(); })*};
                }
                over! {
                    "grains" => e.grains, flags_ensemble.grains;
                    "exponent" => e.exponent, flags_ensemble.exponent;
                    "eta" => e.eta, flags_ensemble.eta;
                    "gravity" => e.gravity, flags_ensemble.gravity;
                    "impurity_count" => e.impurity_count, flags_ensemble.impurity_count;
                    "impurity_mass" => e.impurity_mass, flags_ensemble.impurity_mass;
                    "impurity_depth" => e.impurity_depth, flags_ensemble.impurity_depth;
                    "impulse" => e.impulse, flags_ensemble.impulse;
                    "grain_mass" => e.base.grain_mass, flags_ensemble.base.grain_mass;
                    "diameter" => e.base.diameter, flags_ensemble.base.diameter;
                    "impulse_grain" => e.base.impulse_grain, flags_ensemble.base.impulse_grain;
                    "bottom" => e.base.bottom, flags_ensemble.base.bottom;
                    "method" => p.integration.method, flags_plan.integration.method;
                    "precision" => p.integration.precision, flags_plan.integration.precision;
                    "dt" => p.integration.dt, flags_plan.integration.dt;
                    "rtol" => p.integration.rtol, flags_plan.integration.rtol;
                    "atol" => p.integration.atol, flags_plan.integration.atol;
                    "t_end" => p.integration.t_end, flags_plan.integration.t_end;
                    "allow_unstable" => p.integration.allow_unstable, flags_plan.integration.allow_unstable;
                    "probe" => p.observation.probes, flags_plan.observation.probes;
                    "sample_dt" => p.observation.sample_dt, flags_plan.observation.sample_dt;
                    "energy_dt" => p.observation.energy_dt, flags_plan.observation.energy_dt;
                    "snapshot_at" => p.observation.snapshot_times, flags_plan.observation.snapshot_times;
                }
                if !explicit("backend") {
                    if let Some(b) = &run.backend {
                        backend = backend_choice(backend_named(path, b)?);
                    }
                }
                if !explicit("adapter") && run.adapter.is_some() {
                    adapter = run.adapter.clone();
                }
                if !explicit("out") {
                    if let Some(o) = &run.out {
                        out = o.clone();
                    }
                }
                (e, p)
            }
        };
        plan.validate()?;
        let chains = ensemble.chains()?;
        Ok(RunConfig {
            chains,
            ensemble,
            plan,
            backend,
            adapter,
            f32_fallback: a.f32_fallback,
            verify: a.verify,
            out,
            resume: a.resume,
            shard: Shard::resolve(a.shard.as_deref())?,
            batch: a.batch,
        })
    }
}
