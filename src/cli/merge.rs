//! `gchain merge`: shard folders of a scatter sweep or a run ensemble combined into one,
//! by what the folders hold.

use gchain::durable::run::merge_run;
use gchain::experiment::production::merge_scatter;
use gchain::{Error, Result};

use crate::cli::args::MergeArgs;

pub fn execute(a: &MergeArgs, quiet: bool) -> Result<()> {
    let first = a.shards.first().ok_or_else(|| Error::invalid("merge", "name at least one shard folder"))?;
    let shards = a.shards.len();
    let out = a.out.display();
    if gchain::durable::kind_of(first)? == "run" {
        let files = merge_run(&a.shards, &a.out, a.format.into())?;
        crate::cli::summary(
            quiet,
            format_args!("merged {shards} shard(s) of a run into {out} ({} files)", files.len()),
        );
    } else {
        let rows = merge_scatter(&a.shards, &a.out)?;
        let path = a.out.join("scatter.csv");
        crate::cli::summary(
            quiet,
            format_args!("merged {shards} shard(s), {} rows, into {}", rows.len(), path.display()),
        );
    }
    Ok(())
}
