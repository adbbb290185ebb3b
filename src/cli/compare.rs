//! `gchain bench --compare`: the plain scalar loop, the native CPU path and the GPU
//! kernels measured side by side on one machine, with ratios, appended to a results file.

use std::sync::atomic::{AtomicBool, Ordering};

use gchain::gpu::GpuContext;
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
    let mut rows = Vec::new();
    let mut interrupted = false;
    for &precision in &a.grid.precisions {
        if stop.load(Ordering::SeqCst) {
            interrupted = true;
            break;
        }
        let gpu = gpu.as_ref().filter(|ctx| precision == Precision::F32 || ctx.supports_f64());
        let set = measure(a, precision, gpu, threads)?;
        rows.extend(report(set, threads));
    }
    append(&a.results, &machine, &card, &rows)?;
    crate::cli::summary(quiet, format_args!("appended {} rows to {}", rows.len(), a.results.display()));
    Ok(crate::cli::bench::ending(interrupted, rows.len()))
}

/// The grains of every chain of a set but the largest kernels'.
const GRAINS: usize = 1000;

/// One precision's measurements, and the rates their ratios and summary lines are taken
/// against.
struct Set {
    precision: Precision,
    measurements: Vec<Measurement>,
    /// The plain scalar loop of the same step, flush included: the Verlet rows' baseline.
    plain: f64,
    /// One core doing nothing but each grain-step's sqrt and division.
    ceiling: f64,
    /// One core doing nothing but each grain-step's small-strain polynomial, where the
    /// CPU rows take those forces.
    fma_ceiling: Option<f64>,
    /// The card's sqrt and division in the layout of the largest ensemble.
    gpu_ceiling: Option<f64>,
    /// The forces native CPU runs take by default on this processor.
    cpu_default: Forces,
}

/// A measurement as a row of the results file, with its ratios to the plain loop (Verlet
/// rows) and to the native CPU on all threads with the same scheme.
struct Row {
    measurement: Measurement,
    to_plain: Option<f64>,
    to_cpu: Option<f64>,
}

/// Every path of `precision` measured one after the other: the plain loops and the
/// ceilings, then for each scheme the native CPU path and the kernels of `gpu`.
fn measure(a: &BenchConfig, precision: Precision, gpu: Option<&GpuContext>, threads: usize) -> Result<Set> {
    let steps = |chains: usize, g: usize| a.steps(chains, g);
    // The loop as users write it (no flush) beside the baseline.
    let plain = measure_plain(precision, GRAINS, steps(1, GRAINS), true)?;
    let ceiling = measure_sqrt_div_ceiling(precision, steps(1, GRAINS));
    let (plain_rate, ceiling_rate) = (plain.rate(), ceiling.rate());
    let mut measurements = vec![measure_plain(precision, GRAINS, steps(1, GRAINS), false)?, plain, ceiling];
    // Both forces in f64, the exact forms alone in f32, whose CPU loops no processor
    // measured faster with the polynomial.
    let cpu_forces: &[Forces] = match precision {
        Precision::F64 => &[Forces::Exact, Forces::SmallStrain],
        Precision::F32 => &[Forces::Exact],
    };
    let fma_ceiling = cpu_forces.contains(&Forces::SmallStrain).then(|| {
        let m = measure_small_strain_ceiling(precision, steps(1, GRAINS));
        let rate = m.rate();
        measurements.push(m);
        rate
    });
    let tuning =
        GpuTuning { grains_per_thread: a.grid.grains_per_thread.first().copied().flatten(), ..a.grid.tuning };
    for method in [Method::Verlet, Method::Rk4] {
        measurements.extend(measure_cpu(a, (precision, method), cpu_forces, threads)?);
        if let Some(ctx) = gpu {
            measurements.extend(measure_kernels(a, ctx, (precision, method), tuning)?);
        }
    }
    let gpu_ceiling = match gpu {
        Some(ctx) => {
            let m = measure_gpu_ceiling(ctx, precision, (4096, 2000, steps(4096, 2000)), tuning)?;
            let rate = m.device_rate_or_rate();
            measurements.push(m);
            Some(rate)
        }
        None => None,
    };
    Ok(Set {
        precision,
        measurements,
        plain: plain_rate,
        ceiling: ceiling_rate,
        fma_ceiling,
        gpu_ceiling,
        cpu_default: cpu::forces_taken(Method::Verlet, precision, Forces::Auto),
    })
}

/// The native CPU rows of one scheme: the uniform chain with each of `forces` on one
/// thread and on all `threads`, then the general chain (exact forces) on one thread.
fn measure_cpu(
    a: &BenchConfig,
    (precision, method): (Precision, Method),
    forces: &[Forces],
    threads: usize,
) -> Result<Vec<Measurement>> {
    // A one-thread row is the numerator of a per-core ratio: timed like its denominator,
    // the plain loop, as the fastest of three runs.
    let one_thread = |chain: BenchChain, forces: Forces| {
        fastest(3, || {
            measure_cpu_ensemble((chain, precision, method, forces), 32, GRAINS, a.steps(32, GRAINS), 1)
        })
    };
    let mut rows = Vec::new();
    for &forces in forces {
        rows.push(one_thread(BenchChain::Uniform, forces)?);
        let chains = 64 * threads;
        rows.push(measure_cpu_ensemble(
            (BenchChain::Uniform, precision, method, forces),
            chains,
            GRAINS,
            a.steps(chains, GRAINS),
            threads,
        )?);
    }
    rows.push(one_thread(BenchChain::General, Forces::Exact)?);
    Ok(rows)
}

/// The kernels' rows of one scheme: the uniform chain at 256 x 1000 and 4096 x 2000 with
/// both forces, then the general chain (exact forces) at 256 x 1000.
fn measure_kernels(
    a: &BenchConfig,
    ctx: &GpuContext,
    (precision, method): (Precision, Method),
    tuning: GpuTuning,
) -> Result<Vec<Measurement>> {
    let shape = |chains: usize, grains: usize| (chains, grains, a.steps(chains, grains));
    let mut rows = Vec::new();
    for (chains, grains) in [(256, GRAINS), (4096, 2000)] {
        for forces in [Forces::Exact, Forces::SmallStrain] {
            rows.push(measure_gpu(
                ctx,
                (BenchChain::Uniform, precision, method, forces),
                shape(chains, grains),
                tuning,
            )?);
        }
    }
    rows.push(measure_gpu(
        ctx,
        (BenchChain::General, precision, method, Forces::Exact),
        shape(256, GRAINS),
        tuning,
    )?);
    Ok(rows)
}

/// Prints `set`'s table rows and its summary lines, and returns its rows with their
/// ratios (the measurements moved into them).
fn report(set: Set, threads: usize) -> Vec<Row> {
    let ratios: Vec<(Option<f64>, Option<f64>)> = {
        let ms = &set.measurements;
        let cpu_all = [Method::Verlet, Method::Rk4].map(|method| {
            row(ms, &backend_name("cpu", set.cpu_default), method, None, Some(&cpu_device(threads)))
                .map(|m| m.rate())
        });
        ms.iter()
            .map(|m| {
                (
                    (m.method == Method::Verlet).then(|| m.rate() / set.plain),
                    cpu_all[usize::from(m.method == Method::Rk4)].map(|r| m.rate() / r),
                )
            })
            .collect()
    };
    let summary = summary_lines(&set);
    let rows: Vec<Row> = set
        .measurements
        .into_iter()
        .zip(ratios)
        .map(|(measurement, (to_plain, to_cpu))| Row { measurement, to_plain, to_cpu })
        .collect();
    for r in &rows {
        print_row(r, threads);
    }
    for line in summary {
        println!("{line}");
    }
    println!();
    rows
}

/// The summary lines below `set`'s table: the fractions of the ceilings reached, the
/// forces CPU runs take, the general chain's cost and the kernel against the card's
/// ceiling.
fn summary_lines(set: &Set) -> Vec<String> {
    let ms = &set.measurements;
    let one_thread = |forces: Forces| {
        row(ms, &backend_name("cpu", forces), Method::Verlet, None, Some(&cpu_device(1))).map(|m| m.rate())
    };
    let precision = set.precision;
    let mut lines = Vec::new();
    if let Some(r) = one_thread(Forces::Exact) {
        lines.push(format!(
            "{precision}: native Verlet on one thread, exact forces, reaches {:.0}% of the one-core sqrt+division ceiling",
            100.0 * r / set.ceiling
        ));
    }
    // Where the CPU measured both forms, which one runs take here; else they keep one.
    match set.fma_ceiling.zip(one_thread(Forces::SmallStrain)) {
        Some((ceiling, r)) => {
            lines.push(format!(
                "{precision}: native Verlet on one thread, small-strain forces, reaches {:.0}% of the one-core FMA ceiling",
                100.0 * r / ceiling
            ));
            lines.push(format!(
                "{precision}: native CPU runs on this processor take the {} forces by default",
                set.cpu_default.name()
            ));
        }
        None => lines.push(format!(
            "{precision}: native CPU runs keep the {} forms (measured faster there); small-strain rows are the GPU's",
            set.cpu_default.name()
        )),
    }
    for method in [Method::Verlet, Method::Rk4] {
        lines.push(format!("{precision}: {}", general_cost(ms, method)));
    }
    let gpu_verlet = row(ms, &backend_name("gpu", Forces::Exact), Method::Verlet, Some(4096), None);
    if let (Some(ceiling), Some(m)) = (set.gpu_ceiling, gpu_verlet) {
        lines.push(format!(
            "{precision}: the exact-force Verlet kernel at 4096 x 2000 reaches {:.0}% of the card's sqrt+division ceiling ({})",
            100.0 * m.device_rate_or_rate() / ceiling,
            if m.device_rate().is_some() { "kernel time" } else { "wall time" }
        ));
    }
    lines
}

/// One line of the table: the path (a CPU path with its threads), the rates and the
/// ratios.
fn print_row(r: &Row, threads: usize) {
    let m = &r.measurement;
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
        f(r.to_plain),
        f(r.to_cpu)
    );
}

/// Appends `rows` to the results file `path`, each with the date, the build's commit, the
/// machine and the card.
fn append(path: &std::path::Path, machine: &str, card: &str, rows: &[Row]) -> Result<()> {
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
        for Row { measurement: m, to_plain, to_cpu } in rows {
            let provenance =
                [date.clone(), env!("GCHAIN_GIT_COMMIT").to_string(), machine.into(), card.into()];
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
    })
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
        "{}: the general chain (damping, drag, taper, precompression) against the uniform one per grain-step, both with exact forces and no energy recorded (so no dissipated work summed on the CPU): {}",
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
