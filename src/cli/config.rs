//! Resolves raw arguments into a validated [`RunConfig`]: the ensemble of chain specs
//! (the cartesian product of list-valued parameters) and the run plan.

use std::path::PathBuf;

use gchain::backend::BackendChoice;
use gchain::integrate::Method;
use gchain::model::{Bottom, ChainSpec, Impurities};
use gchain::simulate::{Integration, Observation, RunPlan};
use gchain::{Error, Precision, Result};

use crate::cli::args::{BackendArg, BottomArg, ChainArgs, MethodArg, PrecisionArg, RunArgs};

/// Snapshot times when none are given: the four panels of the paper's Fig. 1.
pub const DEFAULT_SNAPSHOTS: [f64; 4] = [5.0, 10.0, 15.0, 20.0];

/// A validated `gchain run`.
#[derive(Clone, Debug)]
pub struct RunConfig {
    pub chains: Vec<ChainSpec>,
    pub plan: RunPlan,
    pub backend: BackendChoice,
    pub adapter: Option<String>,
    pub f32_fallback: bool,
    pub verify: usize,
    pub out: PathBuf,
}

fn non_empty<T>(name: &str, v: &[T]) -> Result<()> {
    if v.is_empty() {
        return Err(Error::invalid(name, "the list is empty; give at least one value"));
    }
    Ok(())
}

/// The cartesian product of the list-valued chain parameters, in a fixed order
/// (grains, exponent, eta, gravity, impurity count, mass, depth, impulse; last fastest).
pub fn ensemble(a: &ChainArgs) -> Result<Vec<ChainSpec>> {
    non_empty("grains", &a.grains)?;
    non_empty("exponent", &a.exponent)?;
    non_empty("eta", &a.eta)?;
    non_empty("gravity", &a.gravity)?;
    non_empty("impurity-count", &a.impurity_count)?;
    non_empty("impurity-mass", &a.impurity_mass)?;
    non_empty("impurity-depth", &a.impurity_depth)?;
    non_empty("impulse", &a.impulse)?;
    let bottom = match a.bottom {
        BottomArg::Wall => Bottom::Wall,
        BottomArg::Free => Bottom::Free,
    };
    let mut out = Vec::new();
    for &grains in &a.grains {
        for &exponent in &a.exponent {
            for &eta in &a.eta {
                for &gravity in &a.gravity {
                    for &count in &a.impurity_count {
                        for &mass in &a.impurity_mass {
                            for &depth in &a.impurity_depth {
                                for &impulse in &a.impulse {
                                    let spec = ChainSpec {
                                        grains,
                                        exponent,
                                        eta,
                                        diameter: a.diameter,
                                        gravity,
                                        grain_mass: a.grain_mass,
                                        impurities: Impurities { count, mass, depth },
                                        bottom,
                                        impulse_grain: a.impulse_grain,
                                        impulse,
                                    };
                                    spec.validate()?;
                                    out.push(spec);
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    Ok(out)
}

pub fn backend_choice(b: BackendArg) -> BackendChoice {
    match b {
        BackendArg::Auto => BackendChoice::Auto,
        BackendArg::Cpu => BackendChoice::Cpu,
        BackendArg::Gpu => BackendChoice::Gpu,
    }
}

impl RunConfig {
    pub fn from_args(a: &RunArgs) -> Result<RunConfig> {
        let chains = ensemble(&a.chain)?;
        let plan = RunPlan {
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
        plan.validate()?;
        Ok(RunConfig {
            chains,
            plan,
            backend: backend_choice(a.backend),
            adapter: a.adapter.clone(),
            f32_fallback: a.f32_fallback,
            verify: a.verify,
            out: a.out.clone(),
        })
    }
}
