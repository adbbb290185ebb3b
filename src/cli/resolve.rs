//! Raw arguments ([`crate::cli::args`]) resolved once into validated configurations,
//! on top of a run or sweep file when `--config` is given (only flags given on the
//! command line, as `explicit` tells, override the file): [`RunConfig`] for `run` and
//! `verify`, [`ScatterConfig`] for `scatter`, [`engine`] for `reproduce`, and
//! [`BenchConfig`] for `bench`.

use std::path::{Path, PathBuf};

use gchain::config;
use gchain::config::general;
use gchain::durable::Shard;
use gchain::experiment::sweep::Sweep;
use gchain::gpu::HaloExchange;
use gchain::io::Format;
use gchain::model::general::Disorder;
use gchain::model::{ChainSpec, Damping, Drive, Impurities, Kick, Profile};
use gchain::simulate::plan::default_snapshots;
use gchain::simulate::{Integration, Observation, RunPlan};
use gchain::throughput::{budget_steps, BenchBackend, BenchChain, BenchGrid, GpuTuning};
use gchain::{BackendChoice, Ensemble, EnsembleSpec, Error, Result};

use crate::cli::args::{BackendArg, BenchArgs, ChainArgs, EngineArgs, GeneralArgs, RunArgs, ScatterArgs};

/// Whether the flag with this clap id was given on the command line.
pub type Explicit<'a> = &'a dyn Fn(&str) -> bool;

/// `dst = src` for each flag given on the command line (by clap id), over a file's value.
macro_rules! over {
    ($explicit:expr; $($id:literal => $dst:expr, $src:expr;)*) => {$(if $explicit($id) { $dst = $src.clone(); })*};
}

/// A validated `gchain run`: the ensemble and its durable folder.
#[derive(Clone, Debug)]
pub struct RunConfig {
    pub ensemble: Ensemble,
    pub format: Format,
    pub resume: bool,
    pub shard: Shard,
    pub batch: usize,
    pub out: PathBuf,
}

/// A validated `gchain scatter`.
#[derive(Clone, Debug)]
pub struct ScatterConfig {
    pub sweep: Sweep,
    pub format: Format,
    pub backend: BackendChoice,
    pub adapter: Option<String>,
    pub resume: bool,
    pub shard: Shard,
    pub out: PathBuf,
}

/// The ensemble of the list-valued chain flags.
fn ensemble_spec(a: &ChainArgs, explicit: Explicit) -> Result<EnsembleSpec> {
    let g = &a.general;
    let kicks: Vec<Kick> =
        g.kick.iter().map(|k| general::parse_kicks(k)).collect::<Result<Vec<_>>>()?.concat();
    if !kicks.is_empty() && (explicit("impulse") || explicit("impulse_grain")) {
        return Err(Error::invalid(
            "kick",
            "--kick replaces --impulse and --impulse-grain; give the first kick as --kick GRAIN:V instead",
        ));
    }
    let (impulse, impulse_grain, kicks) = match kicks.split_first() {
        Some((first, rest)) => (vec![first.velocity], first.grain, rest.to_vec()),
        None => (a.impulse.clone(), a.impulse_grain, Vec::new()),
    };
    let (blocks, drive) = (blocks_of(g)?, drive_of(g)?);
    let profile = g.profile.iter().map(|p| general::read_profile(p)).collect::<Result<Vec<_>>>()?;
    let defaults = ChainSpec::default();
    Ok(EnsembleSpec {
        grains: a.grains.clone(),
        exponent: a.exponent.clone(),
        eta: a.eta.clone(),
        gravity: a.gravity.clone(),
        impurity_count: a.impurity_count.clone(),
        impurity_mass: a.impurity_mass.clone(),
        impurity_depth: a.impurity_depth.clone(),
        impulse,
        taper: g.taper.clone(),
        decoration: g.decoration.clone(),
        disorder: g.disorder.clone(),
        disorder_seed: g.disorder_seed.clone(),
        profile,
        precompression: g.precompression.clone(),
        damping: g.damping.clone(),
        drag: g.drag.clone(),
        zip: vec![],
        base: ChainSpec {
            grain_mass: a.grain_mass,
            diameter: a.diameter,
            impulse_grain,
            bottom: a.bottom.into(),
            kicks,
            blocks,
            profile: Profile {
                disorder: Disorder {
                    of: g.disorder_of.into(),
                    law: g.disorder_law.into(),
                    ..Disorder::default()
                },
                ..Profile::default()
            },
            damping: Damping { law: g.damping_law.into(), ..defaults.damping },
            drive,
            ..defaults
        },
    })
}

fn run_plan(a: &RunArgs) -> RunPlan {
    RunPlan {
        integration: Integration {
            method: a.method.into(),
            precision: a.precision.into(),
            dt: a.dt,
            rtol: a.rtol,
            atol: a.atol,
            t_end: a.t_end,
            allow_unstable: a.allow_unstable,
            forces: a.forces.into(),
        },
        observation: Observation {
            probes: a.probe.clone(),
            sample_dt: a.sample_dt,
            snapshot_times: if a.snapshot_at.is_empty() {
                default_snapshots(a.t_end)
            } else {
                a.snapshot_at.clone()
            },
            energy_dt: (!a.no_energy).then_some(a.energy_dt),
        },
    }
}

/// The backend a config file's `[run] backend = "..."` names.
fn backend_named(path: &Path, name: &str) -> Result<BackendChoice> {
    use clap::ValueEnum;
    BackendArg::from_str(name, false)
        .map(Into::into)
        .map_err(|_| Error::invalid("backend", format!("{}: {name:?}: use auto, cpu or gpu", path.display())))
}

/// Where to run, and into which folder: the flags, or the file's `[run]` section for
/// those not given on the command line.
fn place(
    run: &config::RunSection,
    path: &Path,
    explicit: Explicit,
    flags: (BackendChoice, Option<String>, PathBuf),
) -> Result<(BackendChoice, Option<String>, PathBuf)> {
    let (mut backend, mut adapter, mut out) = flags;
    if !explicit("backend") {
        if let Some(b) = &run.backend {
            backend = backend_named(path, b)?;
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
    Ok((backend, adapter, out))
}

impl RunConfig {
    pub fn from_args(a: &RunArgs, explicit: Explicit) -> Result<RunConfig> {
        let flags_spec = ensemble_spec(&a.chain, explicit)?;
        let flags_plan = run_plan(a);
        let flags_place = (a.device.backend.into(), a.device.adapter.clone(), a.out.clone());
        let (spec, plan, (backend, adapter, out)) = match &a.durable.config {
            None => (flags_spec, flags_plan, flags_place),
            Some(path) => {
                let (mut e, mut p, run) =
                    config::load_run(path, EnsembleSpec::default(), RunPlan::default())?;
                over! { explicit;
                    "grains" => e.grains, flags_spec.grains;
                    "exponent" => e.exponent, flags_spec.exponent;
                    "eta" => e.eta, flags_spec.eta;
                    "gravity" => e.gravity, flags_spec.gravity;
                    "impurity_count" => e.impurity_count, flags_spec.impurity_count;
                    "impurity_mass" => e.impurity_mass, flags_spec.impurity_mass;
                    "impurity_depth" => e.impurity_depth, flags_spec.impurity_depth;
                    "impulse" => e.impulse, flags_spec.impulse;
                    "grain_mass" => e.base.grain_mass, flags_spec.base.grain_mass;
                    "diameter" => e.base.diameter, flags_spec.base.diameter;
                    "impulse_grain" => e.base.impulse_grain, flags_spec.base.impulse_grain;
                    "bottom" => e.base.bottom, flags_spec.base.bottom;
                    "kick" => e.impulse, flags_spec.impulse;
                    "kick" => e.base.impulse_grain, flags_spec.base.impulse_grain;
                    "kick" => e.base.kicks, flags_spec.base.kicks;
                    "impurity_block" => e.base.blocks, flags_spec.base.blocks;
                    "taper" => e.taper, flags_spec.taper;
                    "decoration" => e.decoration, flags_spec.decoration;
                    "disorder" => e.disorder, flags_spec.disorder;
                    "disorder_seed" => e.disorder_seed, flags_spec.disorder_seed;
                    "disorder_of" => e.base.profile.disorder.of, flags_spec.base.profile.disorder.of;
                    "disorder_law" => e.base.profile.disorder.law, flags_spec.base.profile.disorder.law;
                    "profile" => e.profile, flags_spec.profile;
                    "precompression" => e.precompression, flags_spec.precompression;
                    "damping" => e.damping, flags_spec.damping;
                    "damping_law" => e.base.damping.law, flags_spec.base.damping.law;
                    "drag" => e.drag, flags_spec.drag;
                    "drive" => e.base.drive, flags_spec.base.drive;
                    "method" => p.integration.method, flags_plan.integration.method;
                    "precision" => p.integration.precision, flags_plan.integration.precision;
                    "dt" => p.integration.dt, flags_plan.integration.dt;
                    "rtol" => p.integration.rtol, flags_plan.integration.rtol;
                    "atol" => p.integration.atol, flags_plan.integration.atol;
                    "t_end" => p.integration.t_end, flags_plan.integration.t_end;
                    "forces" => p.integration.forces, flags_plan.integration.forces;
                    "allow_unstable" => p.integration.allow_unstable, flags_plan.integration.allow_unstable;
                    "probe" => p.observation.probes, flags_plan.observation.probes;
                    "sample_dt" => p.observation.sample_dt, flags_plan.observation.sample_dt;
                    "energy_dt" => p.observation.energy_dt, flags_plan.observation.energy_dt;
                    "no_energy" => p.observation.energy_dt, flags_plan.observation.energy_dt;
                    "snapshot_at" => p.observation.snapshot_times, flags_plan.observation.snapshot_times;
                }
                (e, p, place(&run, path, explicit, flags_place)?)
            }
        };
        plan.validate()?;
        // The first --kick became the impulse and its grain (`ensemble_spec`).
        let kicked = !a.chain.general.kick.is_empty();
        let ensemble = Ensemble::new(&spec).map_err(|e| {
            if kicked {
                e.renamed(&["impulse", "impulse-grain"], "kick")
            } else {
                e
            }
        })?;
        let mut ensemble = ensemble.plan(plan).backend(backend).verify(a.verify);
        ensemble.adapter = adapter;
        ensemble.f32_fallback = a.f32_fallback;
        Ok(RunConfig {
            ensemble,
            format: a.durable.format.into(),
            out,
            resume: a.durable.resume,
            shard: Shard::resolve(a.durable.shard.as_deref())?,
            batch: a.batch,
        })
    }
}

/// A validated `gchain bench`.
#[derive(Clone, Debug)]
pub struct BenchConfig {
    /// What a plain `bench` measures; `--compare` takes its precisions, budget and GPU
    /// tuning (the first layout) and measures its own sizes.
    pub grid: BenchGrid,
    /// Whether the backends were named (then a GPU that does not open is an error).
    pub backends_named: bool,
    pub adapter: Option<String>,
    pub out: PathBuf,
    pub compare: bool,
    pub results: PathBuf,
}

impl BenchConfig {
    pub fn from_args(a: &BenchArgs) -> Result<BenchConfig> {
        let grid = BenchGrid {
            backends: if a.backend.is_empty() {
                vec![BenchBackend::Cpu, BenchBackend::Gpu]
            } else {
                a.backend.iter().map(|&b| b.into()).collect()
            },
            precisions: a.precision.iter().map(|&p| p.into()).collect(),
            methods: a.method.iter().map(|&m| m.into()).collect(),
            chains: a.chains.clone(),
            grains: a.grains.clone(),
            chain: if a.general { BenchChain::General } else { BenchChain::Uniform },
            forces: a.forces.into(),
            budget: a.budget,
            grains_per_thread: if a.grains_per_thread.is_empty() {
                vec![None]
            } else {
                a.grains_per_thread.iter().map(|&g| Some(g)).collect()
            },
            tuning: GpuTuning {
                steps_per_dispatch: a.steps_per_dispatch,
                grains_per_thread: None,
                force_global: a.global_kernel,
                halo: if a.workgroup_halo { HaloExchange::Workgroup } else { HaloExchange::Auto },
            },
            threads: rayon::current_num_threads(),
        };
        // Every measurement's size, checked before any runs (--compare measures its own
        // sizes, of at least one chain of 1000 grains, from the same budget).
        budget_steps(a.budget, 1, 1000)?;
        grid.validate()?;
        Ok(BenchConfig {
            grid,
            backends_named: !a.backend.is_empty(),
            adapter: a.adapter.clone(),
            out: a.out.clone(),
            compare: a.compare,
            results: a.results.clone(),
        })
    }

    /// Steps of a measurement of `chains` x `grains` (sizes checked by `from_args`).
    pub fn steps(&self, chains: usize, grains: usize) -> u64 {
        budget_steps(self.grid.budget, chains, grains).expect("bench sizes are checked when resolved")
    }
}

/// Parses "300,500" and "300:1100:100" (inclusive) lists of grain numbers.
pub fn parse_grains(name: &str, text: &str) -> Result<Vec<usize>> {
    let bad = |why: String| {
        Error::invalid(
            name,
            format!("{why} in {text:?}; write values and START:STOP:STEP ranges, e.g. 300:1100:100"),
        )
    };
    let mut out = Vec::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let nums: Vec<&str> = part.split(':').collect();
        let num = |s: &str| s.parse::<usize>().map_err(|_| bad(format!("{s:?} is not a whole number")));
        match nums.as_slice() {
            [v] => out.push(num(v)?),
            [a, b, step] => {
                let (a, b, step) = (num(a)?, num(b)?, num(step)?);
                if step == 0 || b < a {
                    return Err(bad(format!("range {part} is empty")));
                }
                out.extend((a..=b).step_by(step));
            }
            _ => return Err(bad(format!("{part:?} is neither a value nor a range"))),
        }
    }
    if out.is_empty() {
        return Err(bad("no values".into()));
    }
    Ok(out)
}

/// The scheme, precision and step of the experiment commands.
pub fn engine(e: &EngineArgs) -> Integration {
    Integration {
        method: e.method.into(),
        precision: e.precision.into(),
        dt: e.dt,
        forces: e.forces.into(),
        ..Integration::default()
    }
}

/// A command whose chain takes one value of each general-chain flag, and why (for the
/// error that refuses a list).
#[derive(Clone, Copy)]
pub struct OneChain {
    pub command: &'static str,
    pub why: &'static str,
}

/// `scatter`: its axes are the impurity's.
const SCATTER: OneChain =
    OneChain { command: "scatter", why: "its axes are the impurity's; use gchain run to vary it" };

/// The one value of a general-chain flag.
fn single(of: OneChain, flag: &str, values: &[f64]) -> Result<f64> {
    match values {
        [x] => Ok(*x),
        _ => Err(Error::invalid(flag, format!("{} takes one value of --{flag} ({})", of.command, of.why))),
    }
}

/// The general-chain flags but the kicks, one value each, into a chain.
pub fn one_chain(g: &GeneralArgs, of: OneChain) -> Result<ChainSpec> {
    let defaults = ChainSpec::default();
    let profile = match &g.profile[..] {
        [] => None,
        [one] => Some(general::read_profile(one)?),
        _ => {
            return Err(Error::invalid("profile", format!("{} takes one --profile ({})", of.command, of.why)))
        }
    };
    Ok(ChainSpec {
        blocks: blocks_of(g)?,
        profile: Profile {
            taper: single(of, "taper", &g.taper)?,
            decoration: single(of, "decoration", &g.decoration)?,
            disorder: Disorder {
                spread: single(of, "disorder", &g.disorder)?,
                seed: match &g.disorder_seed[..] {
                    [s] => *s,
                    _ => {
                        return Err(Error::invalid(
                            "disorder-seed",
                            format!("{} takes one --disorder-seed ({})", of.command, of.why),
                        ))
                    }
                },
                of: g.disorder_of.into(),
                law: g.disorder_law.into(),
            },
            listed: profile,
        },
        precompression: single(of, "precompression", &g.precompression)?,
        damping: Damping {
            coefficient: single(of, "damping", &g.damping)?,
            law: g.damping_law.into(),
            drag: single(of, "drag", &g.drag)?,
        },
        drive: drive_of(g)?,
        ..defaults
    })
}

/// The general-chain flags of `scatter`, into the sweep's base chain (the impurity-free
/// twin keeps all of it but the blocks).
fn sweep_base(g: &GeneralArgs) -> Result<ChainSpec> {
    if !g.kick.is_empty() {
        return Err(Error::invalid(
            "kick",
            "scatter sweeps the impulse of grain 1; give further kicks as kick = [\"GRAIN:V\"] in a sweep \
             file's [general] section",
        ));
    }
    one_chain(g, SCATTER)
}

/// The `--impurity-block` flags.
fn blocks_of(g: &GeneralArgs) -> Result<Vec<Impurities>> {
    g.impurity_block.iter().map(|b| general::parse_block(b)).collect()
}

/// The `--drive` flag (a samples file named relative to the working directory).
fn drive_of(g: &GeneralArgs) -> Result<Option<Drive>> {
    g.drive.as_deref().map(|d| general::parse_drive(d, Path::new("."))).transpose()
}

fn sweep_of_flags(a: &ScatterArgs) -> Result<Sweep> {
    Ok(Sweep {
        base: ChainSpec {
            gravity: a.gravity,
            eta: a.eta,
            grain_mass: a.grain_mass,
            ..sweep_base(&a.general)?
        },
        impurity_depth: parse_grains("impurity-depth", &a.impurity_depth)?,
        probe_distance: parse_grains("probe-distance", &a.probe_distance)?,
        impulse: a.impulse.clone(),
        impurity_mass: a.impurity_mass.clone(),
        impurity_count: a.impurity_count.clone(),
        exponent: a.exponent.clone(),
        separation: a.separation.into(),
        grains: a.grains,
        t_end: a.t_end,
        noise: a.noise,
        integration: engine(&a.engine),
        sample_dt: a.sample_dt,
        ..Sweep::default()
    })
}

impl ScatterConfig {
    pub fn from_args(a: &ScatterArgs, explicit: Explicit) -> Result<ScatterConfig> {
        let flags = sweep_of_flags(a)?;
        let flags_place = (a.engine.device.backend.into(), a.engine.device.adapter.clone(), a.out.clone());
        let (sweep, (backend, adapter, out)) = match &a.durable.config {
            None => (flags, flags_place),
            Some(path) => {
                let (mut sweep, run) = config::load(path, Sweep::default())?;
                over! { explicit;
                    "impurity_depth" => sweep.impurity_depth, flags.impurity_depth;
                    "probe_distance" => sweep.probe_distance, flags.probe_distance;
                    "impulse" => sweep.impulse, flags.impulse;
                    "impurity_mass" => sweep.impurity_mass, flags.impurity_mass;
                    "impurity_count" => sweep.impurity_count, flags.impurity_count;
                    "exponent" => sweep.exponent, flags.exponent;
                    "separation" => sweep.separation, flags.separation;
                    "grains" => sweep.grains, flags.grains;
                    "t_end" => sweep.t_end, flags.t_end;
                    "noise" => sweep.noise, flags.noise;
                    "sample_dt" => sweep.sample_dt, flags.sample_dt;
                    "method" => sweep.integration.method, flags.integration.method;
                    "dt" => sweep.integration.dt, flags.integration.dt;
                    "precision" => sweep.integration.precision, flags.integration.precision;
                    "forces" => sweep.integration.forces, flags.integration.forces;
                    "gravity" => sweep.base.gravity, flags.base.gravity;
                    "eta" => sweep.base.eta, flags.base.eta;
                    "grain_mass" => sweep.base.grain_mass, flags.base.grain_mass;
                    "impurity_block" => sweep.base.blocks, flags.base.blocks;
                    "taper" => sweep.base.profile.taper, flags.base.profile.taper;
                    "decoration" => sweep.base.profile.decoration, flags.base.profile.decoration;
                    "disorder" => sweep.base.profile.disorder.spread, flags.base.profile.disorder.spread;
                    "disorder_seed" => sweep.base.profile.disorder.seed, flags.base.profile.disorder.seed;
                    "disorder_of" => sweep.base.profile.disorder.of, flags.base.profile.disorder.of;
                    "disorder_law" => sweep.base.profile.disorder.law, flags.base.profile.disorder.law;
                    "profile" => sweep.base.profile.listed, flags.base.profile.listed;
                    "precompression" => sweep.base.precompression, flags.base.precompression;
                    "damping" => sweep.base.damping.coefficient, flags.base.damping.coefficient;
                    "damping_law" => sweep.base.damping.law, flags.base.damping.law;
                    "drag" => sweep.base.damping.drag, flags.base.damping.drag;
                    "drive" => sweep.base.drive, flags.base.drive;
                }
                (sweep, place(&run, path, explicit, flags_place)?)
            }
        };
        Ok(ScatterConfig {
            sweep,
            format: a.durable.format.into(),
            backend,
            adapter,
            resume: a.durable.resume,
            shard: Shard::resolve(a.durable.shard.as_deref())?,
            out,
        })
    }
}

#[cfg(test)]
mod tests {
    use std::cell::RefCell;

    use clap::{CommandFactory, Parser};

    use super::*;
    use crate::cli::args::{Cli, Command};

    /// The clap ids `resolve` asks about for `subcommand`, with an empty config file.
    fn asked(subcommand: &str) -> Vec<String> {
        let file = tempfile::Builder::new().suffix(".toml").tempfile().unwrap();
        let cli = Cli::parse_from(["gchain", subcommand, "--config", file.path().to_str().unwrap()]);
        let ids = RefCell::new(Vec::new());
        let explicit = |id: &str| {
            ids.borrow_mut().push(id.to_string());
            false
        };
        match cli.command {
            Some(Command::Run(a)) => drop(RunConfig::from_args(&a, &explicit).unwrap()),
            Some(Command::Scatter(a)) => drop(ScatterConfig::from_args(&a, &explicit).unwrap()),
            _ => unreachable!(),
        }
        ids.into_inner()
    }

    #[test]
    fn every_flag_a_file_can_also_set_overrides_the_file() {
        // A flag whose key a run or sweep file may hold must be asked whether it was given,
        // or the file silently wins over it (as --forces once did). The rest act on their
        // own: files do not carry them (scatter refuses --kick).
        let own = [
            "batch",
            "config",
            "f32_fallback",
            "format",
            "help",
            "quiet",
            "resume",
            "shard",
            "verbose",
            "verify",
        ];
        for subcommand in ["run", "scatter"] {
            let command = Cli::command();
            let sub = command.find_subcommand(subcommand).unwrap();
            let ids = asked(subcommand);
            for arg in sub.get_arguments() {
                let id = arg.get_id().as_str();
                let refused = subcommand == "scatter" && id == "kick";
                assert!(
                    ids.iter().any(|x| x == id) || own.contains(&id) || refused,
                    "{subcommand}: --{id} is given with --config but never asked about"
                );
            }
        }
    }

    #[test]
    fn every_explicit_flag_override_id_is_a_real_clap_id() {
        for subcommand in ["run", "scatter"] {
            let command = Cli::command();
            let sub = command.find_subcommand(subcommand).unwrap();
            let real: Vec<&str> = sub.get_arguments().map(|a| a.get_id().as_str()).collect();
            let ids = asked(subcommand);
            assert!(ids.len() >= 14, "{subcommand}: only {ids:?} asked");
            for id in ids {
                assert!(
                    real.contains(&id.as_str()),
                    "{subcommand}: override id {id:?} is not a flag of the command"
                );
            }
        }
    }
}
