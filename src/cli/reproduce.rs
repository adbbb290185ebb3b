//! `gchain reproduce [--quick]`.

use gchain::experiment::reproduce::{reproduce, Reproduction};
use gchain::experiment::sweep::Sweep;
use gchain::Result;

use crate::cli::args::ReproduceArgs;
use crate::cli::resolve::engine;
use crate::cli::scatter::open_backend;

pub fn execute(a: &ReproduceArgs, quiet: bool) -> Result<()> {
    let r = Reproduction { quick: a.quick, integration: engine(&a.engine), out: a.out.clone() };
    gchain::io::prepare_dir(&r.out)?;
    // The backend must run the reproduction's longest and strongest chains.
    let hardest = Sweep {
        impulse: vec![20.0],
        probe_distance: vec![100, 200],
        impurity_depth: vec![300, 2000],
        integration: r.integration.clone(),
        ..Sweep::default()
    };
    let chosen = open_backend(a.engine.device.backend.into(), a.engine.device.adapter.as_deref(), &hardest)?;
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
