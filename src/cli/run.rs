//! `gchain run`: integrate an ensemble, write its files, summarise on stderr.

use std::time::Instant;

use gchain::output::{self, BackendInfo};
use gchain::simulate::cpu;
use gchain::Error;

use crate::cli::config::{Backend, RunConfig};

/// What a finished run reports back to `main`.
pub struct RunOutcome {
    pub complete: bool,
}

pub fn execute(config: &RunConfig) -> Result<RunOutcome, Error> {
    let chains = cpu::prepare(&config.chains, &config.plan)?;
    output::prepare_dir(&config.out)?;
    let backend = match config.backend {
        Backend::Auto | Backend::Cpu => BackendInfo {
            backend: "cpu".into(),
            device: format!("native CPU integrators, {} threads", rayon::current_num_threads()),
        },
    };
    let plan = &config.plan;
    let i = &plan.integration;
    eprintln!(
        "gchain: {} chain(s), {} {} dt={} t_end={} on {} ({})",
        chains.len(),
        i.method,
        i.precision,
        i.dt,
        i.t_end,
        backend.backend,
        backend.device
    );
    let start = Instant::now();
    let records = cpu::run_ensemble(&chains, plan);
    let wall = start.elapsed().as_secs_f64();
    let files = output::write_run(&config.out, &config.chains, plan, &records, &backend, wall)?;

    let grain_steps: f64 =
        records.iter().zip(&chains).map(|(r, c)| r.stats.steps as f64 * c.grains() as f64).sum();
    eprintln!(
        "gchain: integrated in {:.3} s ({:.3e} grain-steps/s, {} force evaluations)",
        wall,
        grain_steps / wall,
        records.iter().map(|r| r.stats.force_evaluations).sum::<u64>()
    );
    for r in &records {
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
        if let Some(f) = &r.failure {
            eprintln!(
                "{}",
                Error::NonFinite { chain: r.chain, time: f.time, grain: f.grain, what: f.what.clone() }
            );
        }
    }
    for f in &files {
        eprintln!("gchain: wrote {}", f.display());
    }
    Ok(RunOutcome { complete: records.iter().all(|r| r.is_complete()) })
}
