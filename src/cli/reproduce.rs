//! `gchain reproduce [--quick]`.

use gchain::experiment::reproduce::{reproduce, Reproduction};
use gchain::experiment::sweep::Sweep;
use gchain::Result;

use crate::cli::args::ReproduceArgs;
use crate::cli::scatter::{integration, open_backend};

pub fn execute(a: &ReproduceArgs, quiet: bool) -> Result<()> {
    let r = Reproduction { quick: a.quick, integration: integration(&a.engine), out: a.out.clone() };
    gchain::output::prepare_dir(&r.out)?;
    let probe = Sweep {
        v_i: vec![20.0],
        d: vec![100, 200],
        d_imp: vec![300, 2000],
        integration: r.integration.clone(),
        ..Sweep::default()
    };
    let backend = open_backend(&a.engine, &probe)?;
    let start = std::time::Instant::now();
    let files = reproduce(&r, &backend)?;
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
