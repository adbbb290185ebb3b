//! `gchain run` and `gchain verify`: choose the backend, integrate the ensemble, write its
//! files, optionally cross-check chosen chains, summarise on stderr.

use std::time::Instant;

use gchain::backend::Backend;
use gchain::model::Chain;
use gchain::output;
use gchain::simulate::verify::{pick_chains, verify_chain, Verification};
use gchain::simulate::{cpu, ChainRecord};
use gchain::{Error, Result};

use crate::cli::config::RunConfig;

/// What a finished run reports back to `main`.
pub struct RunOutcome {
    pub complete: bool,
    pub verified: bool,
}

pub fn execute(config: &RunConfig) -> Result<RunOutcome> {
    let mut plan = config.plan.clone();
    let chains = cpu::prepare(&config.chains, &plan)?;
    output::prepare_dir(&config.out)?;
    let engine =
        Backend::choose(config.backend, config.adapter.as_deref(), config.f32_fallback, &chains, &mut plan)?;
    let backend = engine.info();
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
    let records = engine.run(&chains, &plan)?;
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
