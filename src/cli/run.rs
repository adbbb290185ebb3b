//! `gchain run` and `gchain verify`: the durable run of [`gchain::durable::run`], then
//! the summary, the verification table and the files written, on stderr.

use std::sync::atomic::AtomicBool;

use gchain::durable::run::{DurableRun, RunOutcome};
use gchain::durable::Durable;
use gchain::simulate::verify::{Verification, PULSE_FLOOR};
use gchain::{Error, Result, Results};

use crate::cli::resolve::RunConfig;
use crate::cli::{summary, Bar, Ending};

pub fn execute(mut config: RunConfig, quiet: bool, stop: &AtomicBool) -> Result<Ending> {
    let chains = config.ensemble.prepare()?;
    // Before anything is written; the durable run checks it again for library callers.
    config.ensemble.plan.validate_memory(config.shard.of(&chains).map(gchain::model::Chain::grains))?;
    gchain::io::prepare_dir(&config.out)?;
    let chosen = config.ensemble.open_backend(&chains)?;
    crate::cli::notes(quiet, &chosen.notes);
    let i = &config.ensemble.plan.integration;
    let info = chosen.backend.info(i);
    summary(
        quiet,
        format_args!(
            "{} chain(s), {} {} dt={} t_end={} on {}",
            chains.len(),
            i.method,
            i.precision,
            i.dt,
            i.t_end,
            info.describe()
        ),
    );
    let bar = Bar::new(quiet);
    let durable = Durable {
        dir: config.out.clone(),
        resume: config.resume,
        shard: config.shard,
        stop: Some(stop),
        progress: &bar,
        format: config.format,
    };
    let run = DurableRun { ensemble: &config.ensemble, durable, batch: config.batch };
    let done = run.run(&chains, &chosen.backend)?;
    if !quiet {
        if done.resumed > 0 {
            summary(
                quiet,
                format_args!(
                    "{} chain(s) were already finished in {} and reused",
                    done.resumed,
                    config.out.display()
                ),
            );
        }
        summarise(&done);
    }
    report_failures(&done.results);
    if done.interrupted {
        eprintln!(
            "gchain: interrupted: {} chain(s) are saved in {}; continue with:\n  {}",
            done.results.chains.len(),
            config.out.display(),
            crate::cli::resume_hint()
        );
        return Ok(Ending::Interrupted);
    }
    if config.ensemble.verify > 0 {
        report_verification(&done.results, quiet);
    }
    for f in &done.files {
        summary(quiet, format_args!("wrote {}", f.display()));
    }
    Ok(if done.results.is_complete() && done.results.verified() { Ending::Done } else { Ending::Failed })
}

/// What [`ChainResult::energy_drift`](gchain::ensemble::ChainResult::energy_drift) measures for `spec`.
fn balance_label(spec: &gchain::model::ChainSpec) -> &'static str {
    match (spec.damping.is_none(), spec.drive.is_none()) {
        (true, true) => "max |dE|/E",
        (false, true) => "max |E+W-E(0)|/E(0)",
        _ => "max |E+W-work-E(0)|/max(E(0), |work|)",
    }
}

fn summarise(done: &RunOutcome) {
    let r = &done.results;
    if done.grain_steps > 0.0 {
        let wall = r.provenance.wall_time_s;
        eprintln!(
            "gchain: integrated in {:.3} s ({:.3e} grain-steps/s, {} force evaluations)",
            wall,
            done.grain_steps / wall,
            r.force_evaluations()
        );
    }
    let shown = 8;
    for c in r.chains.iter().take(shown) {
        let spec = &r.specs[c.chain];
        if let (Some(e), Some(drift)) = (c.energy.first(), c.energy_drift()) {
            let blocks: Vec<String> =
                spec.all_blocks().map(|b| format!("{}x{} at {}", b.count, b.mass, b.depth)).collect();
            let impurities = if blocks.is_empty() { "none".to_string() } else { blocks.join(", ") };
            eprintln!(
                "  chain {}: N={} v_i={} impurities {}: energy {:.6e}, {} = {:.2e}",
                c.chain,
                spec.grains,
                spec.impulse,
                impurities,
                e,
                balance_label(spec),
                drift
            );
        }
    }
    if r.chains.len() > shown {
        eprintln!("  ... and {} more chains (see chains.csv, run.json)", r.chains.len() - shown);
    }
}

/// Each failed chain's cause, printed with or without `-q`: the run exits 1 for it, and a
/// batch job's log must say why.
fn report_failures(r: &Results) {
    for c in &r.chains {
        if let Some(f) = &c.failure {
            eprintln!(
                "gchain: error: {}",
                Error::NonFinite { chain: c.chain, time: f.time, grain: f.grain, what: f.what.clone() }
            );
        }
    }
}

fn report_verification(r: &Results, quiet: bool) {
    let results: &[Verification] = &r.verification;
    summary(
        quiet,
        format_args!("verifying {} chain(s) against Bulirsch-Stoer (rtol 1e-11) on the CPU", results.len()),
    );
    if !quiet {
        eprintln!(
            "  chain  deviation  expected(same scheme, {})  truncation(f64)  allowed  probes  result",
            r.plan.integration.precision
        );
        for v in results {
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
    let unseen: Vec<String> =
        results.iter().filter(|v| v.probes_compared == 0).map(|v| v.chain.to_string()).collect();
    if !unseen.is_empty() {
        eprintln!(
            "gchain: error: verification impossible for chain(s) {}: no probe saw the pulse by t-end (peak velocity \
             below {PULSE_FLOOR} of the impulse); add a --probe nearer the top or raise --t-end",
            unseen.join(", "),
        );
    } else if !r.verified() {
        eprintln!("gchain: error: verification failed: results deviate from the reference more than the scheme allows");
    }
}
