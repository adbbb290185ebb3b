//! `gchain run` and `gchain verify`: choose the backend, integrate the ensemble, write its
//! files, optionally cross-check chosen chains, summarise on stderr.

use std::time::Instant;

use gchain::backend::Backend;
use std::io::IsTerminal;
use std::sync::atomic::AtomicBool;

use gchain::ensemble::{DurableRun, ResolvedRun};
use gchain::simulate::verify::{pick_chains, verify_chain, Verification};
use gchain::simulate::{cpu, ChainRecord};
use gchain::{Error, Result};

use crate::cli::config::RunConfig;

/// What a finished run reports back to `main`.
pub struct RunOutcome {
    pub complete: bool,
    pub verified: bool,
    pub interrupted: bool,
}

pub fn execute(config: &RunConfig, quiet: bool, stop: &AtomicBool) -> Result<RunOutcome> {
    let mut plan = config.plan.clone();
    let chains = cpu::prepare(&config.chains, &plan)?;
    gchain::output::prepare_dir(&config.out)?;
    let engine =
        Backend::choose(config.backend, config.adapter.as_deref(), config.f32_fallback, &chains, &mut plan)?;
    let backend = engine.info();
    let i = &plan.integration;
    if !quiet {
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
    }
    let start = Instant::now();
    let resolved = ResolvedRun { ensemble: config.ensemble.clone(), plan: plan.clone() };
    let durable = DurableRun {
        resolved: &resolved,
        chains: &config.chains,
        dir: config.out.clone(),
        resume: config.resume,
        shard: config.shard,
        batch: config.batch,
        stop: Some(stop),
        progress: !quiet && std::io::stderr().is_terminal(),
    };
    let done = durable.run(&engine, &backend)?;
    let wall = start.elapsed().as_secs_f64();
    let (records, files) = (done.records, done.files);
    if !quiet {
        if done.resumed > 0 {
            eprintln!(
                "gchain: {} chain(s) were already finished in {} and reused",
                done.resumed,
                config.out.display()
            );
        }
        summarise(config, &records, done.grain_steps, wall);
    }
    if done.interrupted {
        let mut resume: Vec<String> = std::env::args().collect();
        if resume.len() == 1 {
            resume.push("run".into());
        }
        if !resume.iter().any(|a| a == "--resume") {
            resume.push("--resume".into());
        }
        eprintln!(
            "gchain: interrupted: {} chain(s) are saved in {}; continue with:\n  {}",
            records.len(),
            config.out.display(),
            resume.join(" ")
        );
        return Ok(RunOutcome { complete: false, verified: true, interrupted: true });
    }

    let mut verified = true;
    if config.verify > 0 {
        let picks = pick_chains(&chains, config.verify);
        crate::cli::summary(
            quiet,
            format_args!("verifying {} chain(s) against Bulirsch-Stoer (rtol 1e-11) on the CPU", picks.len()),
        );
        let results: Vec<Verification> =
            picks.iter().map(|&c| verify_chain(&chains[c], &plan, &records[c])).collect();
        if !quiet {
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
                    match (v.pass, v.probes_compared) {
                        (true, _) => "ok",
                        (false, 0) => "FAILED (no probe saw the pulse)",
                        (false, _) => "FAILED",
                    }
                );
            }
        }
        let path = config.out.join("verify.csv");
        let mut w =
            csv::Writer::from_path(&path).map_err(|e| Error::Csv { path: path.clone(), source: e })?;
        for v in &results {
            w.serialize(v).map_err(|e| Error::Csv { path: path.clone(), source: e })?;
        }
        w.flush().map_err(|e| Error::io(&path, e))?;
        crate::cli::summary(quiet, format_args!("wrote {}", path.display()));
        verified = results.iter().all(|v| v.pass);
        let unseen: Vec<String> =
            results.iter().filter(|v| v.probes_compared == 0).map(|v| v.chain.to_string()).collect();
        if !unseen.is_empty() {
            eprintln!(
                "gchain: error: verification impossible for chain(s) {}: no probe saw the pulse by t-end (peak velocity \
                 below {} of the impulse); add a --probe nearer the top or raise --t-end",
                unseen.join(", "),
                gchain::simulate::verify::PULSE_FLOOR
            );
        } else if !verified {
            eprintln!("gchain: error: verification failed: results deviate from the reference more than the scheme allows");
        }
    }
    if !quiet {
        for f in &files {
            eprintln!("gchain: wrote {}", f.display());
        }
    }
    Ok(RunOutcome { complete: records.iter().all(|r| r.is_complete()), verified, interrupted: false })
}

fn summarise(config: &RunConfig, records: &[ChainRecord], grain_steps: f64, wall: f64) {
    if grain_steps > 0.0 {
        eprintln!(
            "gchain: integrated in {:.3} s ({:.3e} grain-steps/s, {} force evaluations)",
            wall,
            grain_steps / wall,
            records.iter().map(|r| r.stats.force_evaluations).sum::<u64>()
        );
    }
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
