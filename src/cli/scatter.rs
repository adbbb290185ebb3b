//! `gchain scatter`: a durable sweep ([`gchain::experiment::production`]), then its fits
//! and ratio figures when the whole sweep is in one folder.

use std::sync::atomic::AtomicBool;

use gchain::durable::{Durable, Shard};
use gchain::experiment::figures::figure;
use gchain::experiment::files::{read_scatter, write_fits};
use gchain::experiment::fit::fit;
use gchain::experiment::production;
use gchain::experiment::reproduce::ratio_panel;
use gchain::Result;

use crate::cli::resolve::ScatterConfig;
use crate::cli::{summary, Bar, Ending};

/// What `gchain scatter` ended with.
pub fn execute(c: &ScatterConfig, quiet: bool, stop: &AtomicBool) -> Result<Ending> {
    let sweep = &c.sweep;
    let chosen = sweep.choose_backend(c.backend, c.adapter.as_deref())?;
    crate::cli::notes(quiet, &chosen.notes);
    let info = chosen.backend.info(&sweep.integration);
    let points = sweep.points()?.len();
    let shard = if c.shard == Shard::WHOLE {
        String::new()
    } else {
        format!(", shard {}/{}", c.shard.index, c.shard.count)
    };
    summary(
        quiet,
        format_args!(
            "scatter sweep of {points} point(s){shard} ({} separation) on {}",
            sweep.separation.name(),
            info.describe()
        ),
    );
    let bar = Bar::new(quiet);
    let durable = Durable {
        dir: c.out.clone(),
        resume: c.resume,
        shard: c.shard,
        stop: Some(stop),
        progress: &bar,
        format: c.format,
    };
    let outcome = production::run(sweep, &durable, &chosen.backend)?;
    if outcome.interrupted {
        eprintln!(
            "gchain: interrupted: {} of {} point(s) of this shard are saved in {}; continue with:\n  {}",
            outcome.items.len(),
            outcome.in_shard,
            c.out.display(),
            crate::cli::resume_hint()
        );
        return Ok(Ending::Interrupted);
    }
    if c.shard == Shard::WHOLE {
        finish_whole_sweep(c, quiet, outcome.resumed)?;
    } else {
        summary(
            quiet,
            format_args!(
                "shard {}/{} done: {} point(s) in {}; combine shards with `gchain merge`",
                c.shard.index,
                c.shard.count,
                outcome.items.len(),
                c.out.display()
            ),
        );
    }
    Ok(Ending::Done)
}

/// The whole sweep in one folder: its fits (fit.csv) and, for up to 12 (distance,
/// impulse) pairs, the ratio figures, then the summary (`resumed` points were there).
fn finish_whole_sweep(c: &ScatterConfig, quiet: bool, resumed: usize) -> Result<()> {
    let sweep = &c.sweep;
    let table = read_scatter(&c.out.join("scatter.csv"))?;
    let fits = fit(&table, 0);
    crate::cli::fit::note_if_none(quiet, &fits);
    write_fits(&c.out.join("fit.csv"), &fits)?;
    let mut panels = Vec::new();
    for &d in &sweep.probe_distance {
        for &v in &sweep.impulse {
            let title = format!("d = {d}, v_i = {v}, {} separation", sweep.separation.name());
            let ratios = [("r11", "v_ref1/v_inc1"), ("r22", "v_ref2/v_inc2"), ("r21", "v_ref2/v_inc1")];
            panels.push(ratio_panel(&title, &table.rows, &fits, d, v, &ratios));
        }
    }
    if panels.len() <= 12 {
        figure(&c.out.join("ratios"), &panels)?;
    }
    let flagged = table.rows.iter().filter(|r| !r.flags.is_empty()).count();
    summary(
        quiet,
        format_args!(
            "{} rows ({resumed} resumed), {flagged} flagged (see the flags column); wrote {}",
            table.rows.len(),
            c.out.display()
        ),
    );
    Ok(())
}
