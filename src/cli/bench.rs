//! `gchain bench`: a throughput table on stdout and in a CSV file.

use std::sync::atomic::AtomicBool;

use gchain::gpu::{AdapterChoice, GpuContext};
use gchain::throughput::{BenchBackend, BenchRow};
use gchain::{Error, Result};

use crate::cli::resolve::BenchConfig;
use crate::cli::Ending;

/// The GPU the measurements take: none unless the backends include it; where it does not
/// open, none if the backends were left at their default (both), an error if `--backend
/// gpu` was asked for (the plain table and `--compare` alike).
pub fn open_gpu(a: &BenchConfig, quiet: bool) -> Result<Option<GpuContext>> {
    if !a.grid.backends.contains(&BenchBackend::Gpu) {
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

/// Measures every combination of `a`, each row printed as it comes; once `stop` is set,
/// the measurement in flight is the last, and those done are written as usual.
pub fn execute(a: &BenchConfig, quiet: bool, stop: &AtomicBool) -> Result<Ending> {
    if a.compare {
        return crate::cli::compare::execute(a, quiet, stop);
    }
    let ctx = open_gpu(a, quiet)?;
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
    let mut rows: Vec<BenchRow> = Vec::new();
    let done = a.grid.run(ctx.as_ref(), Some(stop), |m| {
        let row = m.row();
        print_row(&row);
        rows.push(row);
    });
    let interrupted = matches!(done, Err(Error::Interrupted));
    if !interrupted {
        done?;
    }
    gchain::io::write_rows(&a.out, &rows)?;
    crate::cli::summary(quiet, format_args!("wrote {}", a.out.display()));
    Ok(ending(interrupted, rows.len()))
}

/// One line of the table, as the file's row has it.
fn print_row(r: &BenchRow) {
    let or_dash = |x: Option<String>| x.unwrap_or_else(|| "-".into());
    println!(
        "{:16} {:4} {:6} {:>6} {:>6} {:>6} {:>9} {:>10.4} {:>14.3e} {:>14} {:>10} {:>8}",
        r.backend,
        r.precision,
        r.method,
        r.chains,
        r.grains,
        r.steps,
        if r.layout.is_empty() { "-" } else { &r.layout },
        r.wall_s,
        r.grain_steps_per_s,
        or_dash(r.device_grain_steps_per_s.map(|x| format!("{x:.3e}"))),
        r.dispatches,
        or_dash(r.overhead.map(|o| format!("{:.1}%", 100.0 * o)))
    );
}

/// How a stopped or finished bench of `done` measurements ends, said on stderr.
pub fn ending(interrupted: bool, done: usize) -> Ending {
    if !interrupted {
        return Ending::Done;
    }
    eprintln!("gchain: interrupted after {done} measurement(s), written as above");
    Ending::Interrupted
}
