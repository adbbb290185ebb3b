//! `gchain bench`: a throughput table on stdout and in a CSV file.

use std::sync::atomic::{AtomicBool, Ordering};

use gchain::gpu::{AdapterChoice, GpuContext};
use gchain::throughput::{measure_cpu_ensemble, measure_gpu, GpuTuning, Measurement};
use gchain::{Precision, Result};

use crate::cli::args::BenchBackend;
use crate::cli::resolve::BenchConfig;
use crate::cli::Ending;

/// The GPU the measurements take: none unless the backends include it; where it does not
/// open, none if the backends were left at their default (both), an error if `--backend
/// gpu` was asked for (the plain table and `--compare` alike).
pub fn open_gpu(a: &BenchConfig, quiet: bool) -> Result<Option<GpuContext>> {
    if !a.backends.contains(&BenchBackend::Gpu) {
        return Ok(None);
    }
    match GpuContext::open(AdapterChoice::Any, a.adapter.as_deref()) {
        Ok(ctx) => Ok(Some(ctx)),
        Err(e) if !a.backends_named => {
            crate::cli::summary(quiet, format_args!("skipping the GPU: {e}"));
            Ok(None)
        }
        Err(e) => Err(e),
    }
}

/// Measures every combination of `a`; once `stop` is set, the measurement in flight is
/// the last, and those done are written as usual.
pub fn execute(a: &BenchConfig, quiet: bool, stop: &AtomicBool) -> Result<Ending> {
    if a.compare {
        return crate::cli::compare::execute(a, quiet, stop);
    }
    let backends = &a.backends;
    let ctx = open_gpu(a, quiet)?;
    let targets = &a.grains_per_thread;
    let mut rows: Vec<Measurement> = Vec::new();
    println!(
        "{:16} {:4} {:6} {:>6} {:>6} {:>6} {:>9} {:>10} {:>14} {:>14} {:>10} {:>8}",
        "backend",
        "prec",
        "method",
        "chains",
        "grains",
        "steps",
        "layout",
        "wall_s",
        "grain-steps/s",
        "device gs/s",
        "dispatches",
        "overhead"
    );
    let mut interrupted = false;
    'all: for &backend in backends {
        for &precision in &a.precisions {
            for &method in &a.methods {
                for &chains in &a.chains {
                    for &grains in &a.grains {
                        if stop.load(Ordering::SeqCst) {
                            interrupted = true;
                            break 'all;
                        }
                        let steps = a.steps(chains, grains);
                        let measured: Vec<Measurement> = match backend {
                            BenchBackend::Cpu => vec![measure_cpu_ensemble(
                                (a.chain, precision, method, a.forces),
                                chains,
                                grains,
                                steps,
                                rayon::current_num_threads(),
                            )?],
                            BenchBackend::Gpu => match &ctx {
                                Some(ctx) if precision == Precision::F64 && !ctx.supports_f64() => continue,
                                Some(ctx) => targets
                                    .iter()
                                    .map(|&g| {
                                        let tuning = GpuTuning {
                                            steps_per_dispatch: a.steps_per_dispatch,
                                            grains_per_thread: g,
                                            force_global: a.global_kernel,
                                            workgroup_halo: a.workgroup_halo,
                                        };
                                        measure_gpu(
                                            ctx,
                                            (a.chain, precision, method, a.forces),
                                            (chains, grains, steps),
                                            tuning,
                                        )
                                    })
                                    .collect::<Result<_>>()?,
                                None => continue,
                            },
                        };
                        for m in measured {
                            println!(
                                "{:16} {:4} {:6} {:>6} {:>6} {:>6} {:>9} {:>10.4} {:>14.3e} {:>14} {:>10} {:>8}",
                                m.backend,
                                m.precision.name(),
                                m.method.name(),
                                m.chains,
                                m.grains,
                                m.steps,
                                if m.layout.is_empty() { "-" } else { &m.layout },
                                m.wall_s,
                                m.rate(),
                                m.device_rate().map(|r| format!("{r:.3e}")).unwrap_or_else(|| "-".into()),
                                m.dispatches,
                                m.overhead().map(|o| format!("{:.1}%", 100.0 * o)).unwrap_or_else(|| "-".into())
                            );
                            rows.push(m);
                        }
                    }
                }
            }
        }
    }
    let path = &a.out;
    let header = [
        "backend",
        "device",
        "precision",
        "method",
        "chains",
        "grains",
        "steps",
        "layout",
        "wall_s",
        "device_s",
        "grain_steps_per_s",
        "device_grain_steps_per_s",
        "dispatches",
        "overhead",
    ];
    let opt = |x: Option<f64>| x.map(|x| x.to_string()).unwrap_or_default();
    gchain::io::write_csv(path, &header, |w| {
        for m in &rows {
            w.write_record(m.identity().into_iter().chain([
                m.layout.clone(),
                m.wall_s.to_string(),
                opt(m.device_s),
                m.rate().to_string(),
                opt(m.device_rate()),
                m.dispatches.to_string(),
                opt(m.overhead()),
            ]))?;
        }
        Ok(())
    })?;
    crate::cli::summary(quiet, format_args!("wrote {}", path.display()));
    Ok(ending(interrupted, rows.len()))
}

/// How a stopped or finished bench of `done` measurements ends, said on stderr.
pub fn ending(interrupted: bool, done: usize) -> Ending {
    if !interrupted {
        return Ending::Done;
    }
    eprintln!("gchain: interrupted after {done} measurement(s), written as above");
    Ending::Interrupted
}
