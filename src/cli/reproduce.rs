//! `gchain reproduce [--quick]`.

use gchain::experiment::reproduce::{reproduce, Reproduction};
use gchain::Result;

use crate::cli::args::ReproduceArgs;
use crate::cli::resolve::engine;

pub fn execute(a: &ReproduceArgs, quiet: bool) -> Result<()> {
    let r = Reproduction {
        quick: a.quick,
        integration: engine(&a.engine),
        out: a.out.clone(),
        format: a.format.into(),
    };
    gchain::io::prepare_dir(&r.out)?;
    let chosen = r.choose_backend(a.engine.device.backend.into(), a.engine.device.adapter.as_deref())?;
    crate::cli::notes(quiet, &chosen.notes);
    let start = std::time::Instant::now();
    let files = reproduce(&r, &chosen.backend)?;
    for f in &files {
        crate::cli::summary(quiet, format_args!("wrote {}", f.display()));
    }
    crate::cli::summary(
        quiet,
        format_args!(
            "reproduction finished in {:.1} s; open {}",
            start.elapsed().as_secs_f64(),
            r.out.join("report.md").display()
        ),
    );
    Ok(())
}
