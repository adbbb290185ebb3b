//! `gchain run` and `gchain verify`: choose the backend, integrate the ensemble, write its
//! files, optionally cross-check chosen chains, summarise on stderr.

use std::time::Instant;

use gchain::gpu::{gpu_supports, AdapterChoice, GpuContext, GpuRun};
use gchain::model::Chain;
use gchain::output::{self, BackendInfo};
use gchain::simulate::verify::{pick_chains, verify_chain, Verification};
use gchain::simulate::{cpu, ChainRecord, RunPlan};
use gchain::{Error, Precision, Result};

use crate::cli::config::{Backend, RunConfig};

/// What a finished run reports back to `main`.
pub struct RunOutcome {
    pub complete: bool,
    pub verified: bool,
}

/// Where the chains will run, decided before any work starts.
enum Engine {
    Cpu,
    Gpu(Box<GpuContext>),
}

/// Picks the engine; may lower the plan to f32 where the user allowed it.
fn choose_engine(config: &RunConfig, chains: &[Chain], plan: &mut RunPlan) -> Result<Engine> {
    let check = |ctx: &GpuContext, plan: &mut RunPlan| -> Result<()> {
        if plan.integration.precision == Precision::F64 && !ctx.supports_f64() && config.f32_fallback {
            eprintln!(
                "gchain: warning: {} has no f64 shaders; running in f32 (--f32-fallback)",
                ctx.info.name
            );
            plan.integration.precision = Precision::F32;
        }
        chains.iter().try_for_each(|c| gpu_supports(ctx, c, plan))
    };
    match config.backend {
        Backend::Cpu => Ok(Engine::Cpu),
        Backend::Gpu => {
            let ctx = GpuContext::open(AdapterChoice::Any, config.adapter.as_deref())?;
            check(&ctx, plan)?;
            Ok(Engine::Gpu(Box::new(ctx)))
        }
        Backend::Auto => match GpuContext::open(AdapterChoice::Hardware, config.adapter.as_deref()) {
            Ok(ctx) => match check(&ctx, plan) {
                Ok(()) => Ok(Engine::Gpu(Box::new(ctx))),
                Err(why) => {
                    eprintln!(
                        "gchain: {} cannot run this plan ({why}); using the native CPU integrators",
                        ctx.info.name
                    );
                    Ok(Engine::Cpu)
                }
            },
            Err(_) => {
                eprintln!(
                    "gchain: no hardware GPU adapter; using the native CPU integrators (faster here than a \
                     software Vulkan adapter; --backend gpu forces one)"
                );
                Ok(Engine::Cpu)
            }
        },
    }
}

pub fn execute(config: &RunConfig) -> Result<RunOutcome> {
    let mut plan = config.plan.clone();
    let chains = cpu::prepare(&config.chains, &plan)?;
    output::prepare_dir(&config.out)?;
    let engine = choose_engine(config, &chains, &mut plan)?;
    let backend = match &engine {
        Engine::Cpu => BackendInfo {
            backend: "cpu".into(),
            device: format!("native CPU integrators, {} threads", rayon::current_num_threads()),
        },
        Engine::Gpu(ctx) => BackendInfo { backend: "gpu".into(), device: ctx.describe() },
    };
    let i = &plan.integration;
    eprintln!(
        "gchain: {} chain(s), {} {} dt={} t_end={} on {}: {}",
        chains.len(),
        i.method,
        i.precision,
        i.dt,
        i.t_end,
        backend.backend,
        backend.device
    );
    let start = Instant::now();
    let records: Vec<ChainRecord> = match &engine {
        Engine::Cpu => cpu::run_ensemble(&chains, &plan),
        Engine::Gpu(ctx) => {
            let mut run = GpuRun::new(ctx);
            let records = run.run(&chains, &plan)?;
            eprintln!(
                "gchain: GPU: {} batch(es), {} dispatches, kernel time {:.3} s",
                run.timings.batches, run.timings.dispatches, run.timings.device_s
            );
            records
        }
    };
    let wall = start.elapsed().as_secs_f64();
    let files = output::write_run(&config.out, &config.chains, &plan, &records, &backend, wall)?;
    summarise(config, &chains, &records, wall);

    let mut verified = true;
    if config.verify > 0 {
        let picks = pick_chains(&chains, config.verify);
        eprintln!(
            "gchain: verifying {} chain(s) against Bulirsch-Stoer (rtol 1e-11) on the CPU",
            picks.len()
        );
        let results: Vec<Verification> =
            picks.iter().map(|&c| verify_chain(&chains[c], &plan, &records[c])).collect();
        eprintln!(
            "  chain  deviation  expected(same scheme, {})  truncation(f64)  allowed  probes  result",
            plan.integration.precision
        );
        for v in &results {
            eprintln!(
                "  {:5}  {:9.3e}  {:25.3e}  {:15.3e}  {:7.1e}  {:6}  {}",
                v.chain,
                v.deviation,
                v.expected,
                v.truncation,
                v.allowed,
                v.probes_compared,
                if v.pass { "ok" } else { "FAILED" }
            );
        }
        let path = config.out.join("verify.csv");
        let mut w =
            csv::Writer::from_path(&path).map_err(|e| Error::Csv { path: path.clone(), source: e })?;
        for v in &results {
            w.serialize(v).map_err(|e| Error::Csv { path: path.clone(), source: e })?;
        }
        w.flush().map_err(|e| Error::io(&path, e))?;
        eprintln!("gchain: wrote {}", path.display());
        verified = results.iter().all(|v| v.pass);
        if !verified {
            eprintln!("gchain: error: verification failed: results deviate from the reference more than the scheme allows");
        }
    }
    for f in &files {
        eprintln!("gchain: wrote {}", f.display());
    }
    Ok(RunOutcome { complete: records.iter().all(|r| r.is_complete()), verified })
}

fn summarise(config: &RunConfig, chains: &[Chain], records: &[ChainRecord], wall: f64) {
    let grain_steps: f64 =
        records.iter().zip(chains).map(|(r, c)| r.stats.steps as f64 * c.grains() as f64).sum();
    eprintln!(
        "gchain: integrated in {:.3} s ({:.3e} grain-steps/s, {} force evaluations)",
        wall,
        grain_steps / wall,
        records.iter().map(|r| r.stats.force_evaluations).sum::<u64>()
    );
    let shown = 8;
    for r in records.iter().take(shown) {
        let chain = &config.chains[r.chain];
        if let Some(e) = r.energy.first() {
            let drift = r.energy.iter().map(|x| (x - e).abs()).fold(0.0, f64::max);
            eprintln!(
                "  chain {}: N={} v_i={} impurities {}x{} at {}: energy {:.6e}, max |dE|/E = {:.2e}",
                r.chain,
                chain.grains,
                chain.impulse,
                chain.impurities.count,
                chain.impurities.mass,
                chain.impurities.depth,
                e,
                if *e != 0.0 { drift / e.abs() } else { drift }
            );
        }
    }
    if records.len() > shown {
        eprintln!("  ... and {} more chains (see chains.csv, run.json)", records.len() - shown);
    }
    for r in records {
        if let Some(f) = &r.failure {
            eprintln!(
                "{}",
                Error::NonFinite { chain: r.chain, time: f.time, grain: f.grain, what: f.what.clone() }
            );
        }
    }
}
