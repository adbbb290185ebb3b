//! `gchain fit`: the power-law fits of a scatter.csv, as a table on stdout and fit.csv.

use gchain::experiment::files::{read_scatter, write_fits};
use gchain::experiment::fit::{fit, Fits};
use gchain::Result;

use crate::cli::args::FitArgs;

fn print_fits(fits: &Fits) {
    println!(
        "{:5} {:>5} {:>8} {:>6} {:>5} {:>8} {:>6} {:>7} {:>7}",
        "ratio", "d", "v_i", "m_imp", "n_imp", "beta", "+-", "points", "d_imp"
    );
    for f in &fits.rows {
        println!(
            "{:5} {:>5} {:>8} {:>6} {:>5} {:>8.4} {:>6.4} {:>7} {:>3}-{}",
            f.ratio, f.d, f.v_i, f.m_imp, f.n_imp, f.beta, f.beta_error, f.points, f.d_imp_min, f.d_imp_max
        );
    }
}

/// Says why a table gave no fit at all, which an empty fit.csv would not.
pub fn note_if_none(quiet: bool, fits: &Fits) {
    if fits.rows.is_empty() {
        crate::cli::summary(
            quiet,
            format_args!(
                "no power law fitted: a fit takes 3 or more impurity depths of one (d, v_i, m_imp, n_imp, \
                 exponent, method) with a positive ratio, not flagged overlap (and at least --min-depth); \
                 sweep more depths"
            ),
        );
    }
}

pub fn execute(a: &FitArgs, quiet: bool) -> Result<()> {
    let fits = fit(&read_scatter(&a.scatter)?, a.min_depth);
    print_fits(&fits);
    note_if_none(quiet, &fits);
    let out = a.out.clone().unwrap_or_else(|| a.scatter.with_file_name("fit.csv"));
    write_fits(&out, &fits)?;
    crate::cli::summary(quiet, format_args!("wrote {}", out.display()));
    Ok(())
}
