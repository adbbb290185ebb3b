//! `gchain bench --compare`: the plain scalar loop, the native CPU path and the GPU
//! kernels measured side by side on one machine, with ratios, appended to a results file.

use std::sync::atomic::{AtomicBool, Ordering};

use gchain::integrate::Method;
use gchain::model::Forces;
use gchain::simulate::cpu;
use gchain::throughput::{
    backend_name, cpu_device, fastest, measure_cpu_ensemble, measure_gpu, measure_gpu_ceiling, measure_plain,
    measure_small_strain_ceiling, measure_sqrt_div_ceiling, BenchChain, GpuTuning, Measurement,
};
use gchain::{Precision, Result};

use crate::cli::resolve::BenchConfig;
use crate::cli::{cpu_model, Ending};

/// The side-by-side sets of `a`, one per precision; once `stop` is set, the set in flight
/// is the last (its ratios need all of it), and the sets done are appended as usual.
pub fn execute(a: &BenchConfig, quiet: bool, stop: &AtomicBool) -> Result<Ending> {
    let threads = rayon::current_num_threads();
    // `--backend cpu` leaves the GPU out; the CPU rows are the baseline of every ratio.
    let gpu = crate::cli::bench::open_gpu(a, quiet)?;
    let machine = format!("{}, {} threads", cpu_model(), threads);
    let card = gpu.as_ref().map(|g| g.describe()).unwrap_or_else(|| "none".into());
    let grains = 1000;
    let steps = |chains: usize, g: usize| a.steps(chains, g);
    let mut rows: Vec<(Measurement, Option<f64>, Option<f64>)> = Vec::new();
    println!("machine: {machine}\ncard: {card}\n");
    println!(
        "{:19} {:4} {:6} {:>6} {:>6} {:>14} {:>14} {:>12} {:>11}",
        "path",
        "prec",
        "method",
        "chains",
        "grains",
        "grain-steps/s",
        "device gs/s",
        "x plain loop",
        "x cpu (all)"
    );
    let mut interrupted = false;
    for &precision in &a.precisions {
        if stop.load(Ordering::SeqCst) {
            interrupted = true;
            break;
        }
        // The baseline is the plain loop of the same step, flush included; the loop as
        // users write it (no flush) is shown beside it.
        let plain = measure_plain(precision, grains, steps(1, grains), true)?;
        let base = plain.rate();
        // The ceiling: one core doing nothing but each grain-step's sqrt and division.
        let ceiling = measure_sqrt_div_ceiling(precision, steps(1, grains));
        let per_core_ceiling = ceiling.rate();
        let mut set = vec![measure_plain(precision, grains, steps(1, grains), false)?, plain, ceiling];
        // The forces the native CPU path takes by default on this processor, and the
        // forces measured: both in f64, the exact forms alone in f32, whose CPU loops no
        // processor measured faster with the polynomial.
        let cpu_default = cpu::forces_taken(Method::Verlet, precision, Forces::Auto);
        let cpu_forces: &[Forces] = match precision {
            Precision::F64 => &[Forces::Exact, Forces::SmallStrain],
            Precision::F32 => &[Forces::Exact],
        };
        // And the small-strain path's ceiling: one core doing nothing but each grain-step's
        // polynomial, in fused multiply-adds.
        let per_core_fma_ceiling = cpu_forces.contains(&Forces::SmallStrain).then(|| {
            let fma_ceiling = measure_small_strain_ceiling(precision, steps(1, grains));
            let rate = fma_ceiling.rate();
            set.push(fma_ceiling);
            rate
        });
        let gpu = gpu.as_ref().filter(|ctx| precision == Precision::F32 || ctx.supports_f64());
        let tuning = GpuTuning {
            steps_per_dispatch: a.steps_per_dispatch,
            grains_per_thread: a.grains_per_thread.first().copied().flatten(),
            force_global: a.global_kernel,
            workgroup_halo: a.workgroup_halo,
        };
        for method in [Method::Verlet, Method::Rk4] {
            // Each path with the exact forces (the previous code) beside the small-strain
            // ones, measured one after the other.
            for &forces in cpu_forces {
                // The one-thread row is the numerator of the per-core ratio: timed like
                // its denominator, the plain loop, as the fastest of three runs.
                set.push(fastest(3, || {
                    measure_cpu_ensemble(
                        (BenchChain::Uniform, precision, method, forces),
                        32,
                        grains,
                        steps(32, grains),
                        1,
                    )
                })?);
                set.push(measure_cpu_ensemble(
                    (BenchChain::Uniform, precision, method, forces),
                    64 * threads,
                    grains,
                    steps(64 * threads, grains),
                    threads,
                )?);
            }
            // The general chain, whose passes keep the exact forms, beside the uniform
            // one's exact rows: one thread timed as those are, and the kernels at 256 x 1000.
            set.push(fastest(3, || {
                measure_cpu_ensemble(
                    (BenchChain::General, precision, method, Forces::Exact),
                    32,
                    grains,
                    steps(32, grains),
                    1,
                )
            })?);
            if let Some(ctx) = gpu {
                for (chains, g) in [(256, 1000), (4096, 2000)] {
                    for forces in [Forces::Exact, Forces::SmallStrain] {
                        let shape = (chains, g, steps(chains, g));
                        set.push(measure_gpu(
                            ctx,
                            (BenchChain::Uniform, precision, method, forces),
                            shape,
                            tuning,
                        )?);
                    }
                }
                let shape = (256, grains, steps(256, grains));
                set.push(measure_gpu(
                    ctx,
                    (BenchChain::General, precision, method, Forces::Exact),
                    shape,
                    tuning,
                )?);
            }
        }
        // The card's ceiling in the layout of the largest ensemble: the sqrt and division
        // of each grain-step, and nothing else.
        let gpu_ceiling = match gpu {
            Some(ctx) => {
                let m = measure_gpu_ceiling(ctx, precision, (4096, 2000, steps(4096, 2000)), tuning)?;
                let rate = m.device_rate_or_rate();
                set.push(m);
                Some(rate)
            }
            None => None,
        };
        let gpu_verlet = row(&set, &backend_name("gpu", Forces::Exact), Method::Verlet, Some(4096), None)
            .map(|m| (m.device_rate_or_rate(), m.device_rate().is_some()));
        // Ratios: to the plain Verlet loop (Verlet rows), and to the native CPU on all
        // threads with the same scheme.
        let cpu_rate = |forces: Forces, method: Method, n: usize| {
            row(&set, &backend_name("cpu", forces), method, None, Some(&cpu_device(n))).map(|m| m.rate())
        };
        let cpu_all =
            [cpu_rate(cpu_default, Method::Verlet, threads), cpu_rate(cpu_default, Method::Rk4, threads)];
        let one_thread_verlet = cpu_rate(Forces::Exact, Method::Verlet, 1);
        let general_costs: Vec<String> =
            [Method::Verlet, Method::Rk4].into_iter().map(|method| general_cost(&set, method)).collect();
        let one_thread_small_strain =
            per_core_fma_ceiling.zip(cpu_rate(Forces::SmallStrain, Method::Verlet, 1));
        for m in set {
            let to_plain = if m.method == Method::Verlet { Some(m.rate() / base) } else { None };
            let to_cpu = cpu_all[usize::from(m.method == Method::Rk4)].map(|r| m.rate() / r);
            let path = match m.backend.as_str() {
                cpu if cpu.starts_with("cpu") => {
                    format!("{cpu} x{}", if m.device == cpu_device(threads) { threads } else { 1 })
                }
                other => other.to_string(),
            };
            let f = |x: Option<f64>| x.map(|x| format!("{x:.2}")).unwrap_or_else(|| "-".into());
            println!(
                "{:19} {:4} {:6} {:>6} {:>6} {:>14.3e} {:>14} {:>12} {:>11}",
                path,
                m.precision.name(),
                m.method.name(),
                m.chains,
                m.grains,
                m.rate(),
                m.device_rate().map(|r| format!("{r:.3e}")).unwrap_or_else(|| "-".into()),
                f(to_plain),
                f(to_cpu)
            );
            rows.push((m, to_plain, to_cpu));
        }
        if let Some(r) = one_thread_verlet {
            println!(
                "{precision}: native Verlet on one thread, exact forces, reaches {:.0}% of the one-core sqrt+division ceiling",
                100.0 * r / per_core_ceiling
            );
        }
        // Where the CPU measured both forms, which one runs take here; else they keep one.
        match one_thread_small_strain {
            Some((ceiling, r)) => {
                println!(
                    "{precision}: native Verlet on one thread, small-strain forces, reaches {:.0}% of the one-core FMA ceiling",
                    100.0 * r / ceiling
                );
                println!(
                    "{precision}: native CPU runs on this processor take the {} forces by default",
                    cpu_default.name()
                );
            }
            None => println!(
                "{precision}: native CPU runs keep the {} forms (measured faster there); small-strain rows are the GPU's",
                cpu_default.name()
            ),
        }
        for line in &general_costs {
            println!("{precision}: {line}");
        }
        if let (Some(ceiling), Some((r, timed))) = (gpu_ceiling, gpu_verlet) {
            println!(
                "{precision}: the exact-force Verlet kernel at 4096 x 2000 reaches {:.0}% of the card's sqrt+division ceiling ({})",
                100.0 * r / ceiling,
                if timed { "kernel time" } else { "wall time" }
            );
        }
        println!();
    }
    let path = &a.results;
    let header = [
        "date",
        "commit",
        "machine",
        "card",
        "path",
        "device",
        "precision",
        "method",
        "chains",
        "grains",
        "steps",
        "grain_steps_per_s",
        "device_grain_steps_per_s",
        "ratio_to_plain_loop",
        "ratio_to_cpu_all_threads",
        "dispatches",
        "overhead",
    ];
    let date = humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string();
    let opt = |x: Option<f64>| x.map(|x| x.to_string()).unwrap_or_default();
    gchain::io::append_csv(path, &header, |w| {
        for (m, to_plain, to_cpu) in &rows {
            let provenance =
                [date.clone(), env!("GCHAIN_GIT_COMMIT").to_string(), machine.clone(), card.clone()];
            w.write_record(provenance.into_iter().chain(m.identity()).chain([
                m.rate().to_string(),
                opt(m.device_rate()),
                opt(*to_plain),
                opt(*to_cpu),
                m.dispatches.to_string(),
                opt(m.overhead()),
            ]))?;
        }
        Ok(())
    })?;
    crate::cli::summary(quiet, format_args!("appended {} rows to {}", rows.len(), path.display()));
    Ok(crate::cli::bench::ending(interrupted, rows.len()))
}

/// What the general chain costs per grain-step against the uniform one with the same
/// (exact) forces, as measured in `set`: on one CPU thread and, where the set has them,
/// on the kernels at 256 chains.
fn general_cost(set: &[Measurement], method: Method) -> String {
    let rate = |chain: BenchChain, backend: &str, chains: usize, device: Option<&str>| {
        row(set, &chain.path(backend, Forces::Exact), method, Some(chains), device)
            .map(Measurement::device_rate_or_rate)
    };
    let one_thread = cpu_device(1);
    let ratio = |backend: &str, chains: usize, device: Option<&str>| {
        rate(BenchChain::Uniform, backend, chains, device)
            .zip(rate(BenchChain::General, backend, chains, device))
            .map(|(uniform, general)| uniform / general)
    };
    let mut parts = Vec::new();
    if let Some(r) = ratio("cpu", 32, Some(&one_thread)) {
        parts.push(format!("{r:.2}x on one CPU thread"));
    }
    if let Some(r) = ratio("gpu", 256, None) {
        parts.push(format!("{r:.2}x on the kernels at 256 chains"));
    }
    format!(
        "{}: the general chain (damping, drag, taper, precompression) against the uniform one per grain-step, both with exact forces: {}",
        method.name(),
        if parts.is_empty() { "-".to_string() } else { parts.join(", ") }
    )
}

/// The first row of `set` on `path` with `method` and, where given, with `chains` chains
/// on `device`: how every ratio finds its rows.
fn row<'a>(
    set: &'a [Measurement],
    path: &str,
    method: Method,
    chains: Option<usize>,
    device: Option<&str>,
) -> Option<&'a Measurement> {
    set.iter().find(|m| {
        m.backend == path
            && m.method == method
            && chains.is_none_or(|c| m.chains == c)
            && device.is_none_or(|d| m.device == d)
    })
}
